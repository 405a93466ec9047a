//! Spheres through cases and the time loop (the 3D lattice with
//! `[particles]`): the example case runs and restarts bit for bit from its
//! checkpoint, placed spheres land where the case puts them, and what the
//! sphere side does not run yet is refused by its key.

use psc_lbm::case::Case;
use psc_lbm::engine::Engine;
use psc_lbm::particles::dem3::{Motion3, Spheres};
use psc_lbm::sim::{Ending, Prepared};
use std::path::Path;

#[allow(dead_code)]
mod run_common;
use run_common::{out_dir as tmp, prepare, run_engine};

/// Runs `prep` to `steps` (or its end) from `restart` on the CPU engine.
fn run(prep: &Prepared, steps: Option<u64>, restart: Option<&Path>) -> (Vec<f64>, Spheres, Ending) {
    let (mut e, ending) = run_engine(prep, steps, restart);
    (e.f().unwrap(), e.spheres().unwrap().unwrap(), ending)
}

/// cases/spheres_channel.toml, shortened to `steps`.
fn channel(steps: u64) -> String {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/cases/spheres_channel.toml"
    ))
    .unwrap();
    text.replace("steps = 400", &format!("steps = {steps}"))
        .replace("every = 200", "every = 60")
}

/// The example case (four-way spheres in a plane channel) at 25 %, 100 spheres:
/// stopped at step 70 by a step limit and restarted from its checkpoint, it
/// ends at step 120 with the f and the sphere state of the uninterrupted run,
/// bit for bit; the spheres moved, and touched with tangential springs
/// (the checkpoint carries pair histories).
#[test]
fn sphere_channel_restarts_bit_for_bit() {
    // with tangential springs, so that contacts carry a history over the stop
    let text = channel(120)
        .replace(
            "restitution = 0.8",
            "restitution = 0.8\ntangential_ratio = 0.5",
        )
        .replace("volume_fraction = 0.10", "volume_fraction = 0.25");
    let (a_dir, b_dir) = (tmp("sph-a"), tmp("sph-b"));
    let a = prepare(&text, &a_dir);
    let (fa, sa, end) = run(&a, None, None);
    assert_eq!(end, Ending::Done);
    assert_eq!(sa.len(), 100);
    let b = prepare(&text, &b_dir);
    let (_, _, stop) = run(&b, Some(70), None);
    let Ending::StepLimit(ck) = stop else {
        panic!("expected a step-limit stop, got {stop:?}")
    };
    let saved = psc_lbm::output::read_checkpoint(&ck).unwrap();
    let h = &saved
        .particles
        .iter()
        .find(|(n, _)| n == "dem_history")
        .unwrap()
        .1;
    eprintln!(
        "checkpoint at step {}: {} pair histories, {} values",
        saved.step,
        h[0],
        h.len()
    );
    assert!(h[0] > 0.0, "no contact history at the stop");
    let (fb, sb, end) = run(&b, None, Some(&ck));
    assert_eq!(end, Ending::Done);
    let s0 = psc_lbm::model::spheres(&a.case, &a.units, None)
        .unwrap()
        .unwrap()
        .spheres;
    let moved =
        s0.x.iter()
            .zip(&sa.x)
            .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
    eprintln!("the spheres moved up to {moved:.3} cells in 120 steps");
    assert!(fa == fb, "f differs after the restart");
    assert!(
        sa.x == sb.x && sa.v == sb.v && sa.omega == sb.omega,
        "the spheres differ after the restart"
    );
    assert!(moved > 0.1, "the spheres barely moved: {moved}");
    // the frames carry the spheres: an XYZ point grid of 100 in the index
    let xdmf = std::fs::read_to_string(a_dir.join("fields.xdmf")).unwrap();
    assert!(
        xdmf.contains("GeometryType=\"XYZ\"") && xdmf.contains("Dimensions=\"100 3\""),
        "no sphere grid in fields.xdmf"
    );
    let _ = std::fs::remove_dir_all(&a_dir);
    let _ = std::fs::remove_dir_all(&b_dir);
}

const BOX: &str = r#"
[physical]
width = 1.0e-3
depth = 0.5e-3
length = 1.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 20.0
[numerical]
cells_across = 20
lattice_velocity = 0.05
boundary_x = "periodic"
boundary_y = "walls"
boundary_z = "walls"
steps = 10
[particles]
coupling = "two-way"
diameter = 2.0e-4
density = 2000.0
"#;

/// Placed spheres: centres, velocities and spins (a vector) in lattice
/// units, their motions, and the velocity of a free one given none (the
/// fluid's at its centre, times particles.velocity_fraction).
#[test]
fn placed_spheres_land_where_the_case_puts_them() {
    let text = format!(
        "{BOX}
[[particles.placed]]
x = [0.25e-3, 0.5e-3, 0.25e-3]
motion = \"fixed\"
[[particles.placed]]
x = [0.75e-3, 0.4e-3, 0.2e-3]
v = [0.1, 0.0, -0.05]
omega = [0.0, 0.0, 1000.0]
diameter = 1.5e-4
"
    );
    let case = Case::parse(&text).unwrap();
    let u = psc_lbm::units::Units::new(&case).unwrap();
    let s = psc_lbm::model::spheres(&case, &u, None)
        .unwrap()
        .unwrap()
        .spheres;
    assert_eq!(s.len(), 2);
    let dx = 1.0e-3 / 20.0;
    for (k, x) in [[0.25e-3, 0.5e-3, 0.25e-3], [0.75e-3, 0.4e-3, 0.2e-3]]
        .iter()
        .enumerate()
    {
        for (got, want) in s.x[k].iter().zip(x) {
            assert!((got - want / dx).abs() < 1e-12);
        }
    }
    assert_eq!(s.motion[0], Motion3::Fixed);
    assert_eq!(s.motion[1], Motion3::Free);
    assert!((s.radius[1] - 0.5 * 1.5e-4 / dx).abs() < 1e-12);
    assert!(
        (s.v[1][0] - u.velocity_lb(0.1)).abs() < 1e-15
            && (s.v[1][2] - u.velocity_lb(-0.05)).abs() < 1e-15
    );
    assert!((s.omega[1][2] - 1000.0 * u.dt).abs() < 1e-15);
}

/// What spheres do not run yet, and a placed particle of the wrong
/// dimension, are refused naming the key and what is allowed.
#[test]
fn sphere_cases_refuse_what_they_lack() {
    let placed = "\n[[particles.placed]]\nx = [0.5e-3, 0.5e-3, 0.25e-3]\n";
    for (edit, key, says) in [
        ("coupling = \"two-way\"", "particles.coupling", "one-way"),
        (
            "boundary_x = \"periodic\"",
            "numerical.boundary_x",
            "periodic",
        ),
        (
            "density = 2000.0",
            "particles.initial_velocity",
            "initial velocity",
        ),
    ] {
        let replaced = match key {
            "particles.coupling" => BOX.replace(edit, "coupling = \"one-way\"\ndrag = \"stokes\""),
            "numerical.boundary_x" => BOX.replace(edit, "boundary_x = \"inlet-outlet\""),
            _ => BOX.replace(edit, "density = 2000.0\ninitial_velocity = [0.1, 0.0]"),
        };
        let text = format!("{replaced}{placed}");
        let e = Case::parse(&text).map(|_| ()).unwrap_err().to_string();
        eprintln!("{key}: {e}");
        assert!(e.contains(key) && e.contains(says), "{key}: {e}");
    }
    let e = Case::parse(&format!(
        "{BOX}\n[[particles.placed]]\nx = [0.5e-3, 0.5e-3]\n"
    ))
    .map(|_| ())
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("particles.placed[0].x") && e.contains("3 components"),
        "{e}"
    );
    let e = Case::parse(&format!(
        "{BOX}\n[[particles.placed]]\nx = [0.5e-3, 0.99e-3, 0.25e-3]\n"
    ))
    .unwrap();
    let u = psc_lbm::units::Units::new(&e).unwrap();
    let err = psc_lbm::model::spheres(&e, &u, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("particles.placed[0].x") && err.contains("inside the box"),
        "{err}"
    );
}
