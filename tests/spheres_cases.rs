//! Spheres through cases and the time loop (the 3D lattice with
//! `[particles]`): the example case runs and restarts bit for bit from its
//! checkpoint, placed spheres land where the case puts them, the averaged
//! profile of the duct's cross-section (profiles_mean.csv) is the fields' mean
//! and is taken up again on a restart, and what the sphere side does not run
//! yet is refused by its key.

use psc_lbm::case::Case;
use psc_lbm::engine::Engine;
use psc_lbm::particles::dem3::{Motion3, Spheres};
use psc_lbm::sim::{Ending, Prepared};
use std::path::Path;

#[allow(dead_code)]
mod run_common;
use run_common::{columns, out_dir as tmp, prepare, run_engine};

/// Runs `prep` to `steps` (or its end) from `restart` on the CPU engine.
fn run(prep: &Prepared, steps: Option<u64>, restart: Option<&Path>) -> (Vec<f64>, Spheres, Ending) {
    let (mut e, ending) = run_engine(prep, steps, restart);
    (e.f().unwrap(), e.spheres().unwrap().unwrap(), ending)
}

/// The text of the shipped case `cases/{name}`.
fn shipped(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases")
        .join(name);
    std::fs::read_to_string(path).unwrap()
}

/// Why the case `text` is refused.
fn refused(text: &str) -> String {
    Case::parse(text).map(|_| ()).unwrap_err().to_string()
}

/// The spheres of the case `text` (`model::spheres`, no fluid) and its units.
fn spheres_of(text: &str) -> (Spheres, psc_lbm::units::Units) {
    let case = Case::parse(text).unwrap();
    let u = psc_lbm::units::Units::new(&case).unwrap();
    let s = psc_lbm::model::spheres(&case, &u, None)
        .unwrap()
        .unwrap()
        .spheres;
    (s, u)
}

/// cases/spheres_channel.toml, shortened to `steps`.
fn channel(steps: u64) -> String {
    shipped("spheres_channel.toml")
        .replace("steps = 400", &format!("steps = {steps}"))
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
    let (s, u) = spheres_of(&text);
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

/// The drawn spheres start at `particles.initial_velocity` (m/s, three
/// components on the 3D lattice), in lattice units to round-off, instead of
/// the fluid's; two components are refused for spheres, three on the 2D
/// lattice, naming the key and what is allowed.
#[test]
fn drawn_spheres_take_the_initial_velocity() {
    let text = BOX.replace(
        "density = 2000.0",
        "density = 2000.0\ncount = 3\ninitial_velocity = [0.1, -0.02, 0.03]",
    );
    let (s, u) = spheres_of(&text);
    assert_eq!(s.len(), 3);
    for k in 0..3 {
        for (got, want) in s.v[k].iter().zip([0.1, -0.02, 0.03]) {
            assert!((got - u.velocity_lb(want)).abs() < 1e-15, "{:?}", s.v[k]);
        }
    }
    let e = refused(&BOX.replace(
        "density = 2000.0",
        "density = 2000.0\ncount = 3\ninitial_velocity = [0.1, 0.0]",
    ));
    assert!(
        e.contains("particles.initial_velocity") && e.contains("3 components"),
        "{e}"
    );
    let flat = BOX
        .replace("depth = 0.5e-3\n", "")
        .replace("boundary_z = \"walls\"\n", "")
        .replace(
            "density = 2000.0",
            "density = 2000.0\ncount = 3\ninitial_velocity = [0.1, 0.0, 0.0]",
        );
    let e = refused(&flat);
    assert!(
        e.contains("particles.initial_velocity") && e.contains("2 components"),
        "{e}"
    );
}

/// What spheres do not run yet, a placed particle of the wrong dimension and
/// `output.average_after` without the forces rows it averages are refused
/// naming the key and what is allowed.
#[test]
fn sphere_cases_refuse_what_they_lack() {
    let placed = "\n[[particles.placed]]\nx = [0.5e-3, 0.5e-3, 0.25e-3]\n";
    let replaced = BOX
        .replace("boundary_x = \"periodic\"", "boundary_x = \"inlet-outlet\"")
        .replace("density = 2000.0", "density = 2000.0\nrecycle = false");
    let e = refused(&format!("{replaced}{placed}"));
    assert!(
        e.contains("particles.recycle") && e.contains("not yet for spheres"),
        "{e}"
    );
    let e = refused(&format!("{BOX}{placed}[output]\naverage_after = 4\n"));
    assert!(
        e.contains("output.average_after = 4") && e.contains("needs output.forces_every"),
        "{e}"
    );
    let e = refused(&format!(
        "{BOX}\n[[particles.placed]]\nx = [0.5e-3, 0.5e-3]\n"
    ));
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

/// `physical.gravity` takes a third component on the 3D lattice: the sphere
/// DEM gets [gx, gy, gz] in lattice units, and a free sphere released at rest
/// (`v = [0, 0, 0]` given) in the box of fluid at rest falls along -z only, at close to its buoyant free-fall
/// speed after a few steps (the fluid's drag and added mass slow it, by less
/// than half this early: the bound's reason). Four components are refused.
/// The force log writes the sphere's state and kinetic energy in SI units.
#[test]
fn sphere_gravity_has_three_components() {
    let text = format!(
        "{}\n[[particles.placed]]\nx = [0.5e-3, 0.5e-3, 0.25e-3]\nv = [0.0, 0.0, 0.0]\n\
         [output]\nforces_every = 4\nparticle_history = true\n",
        BOX.replace(
            "velocity = 1.0\n",
            "velocity = 1.0\ngravity = [0.0, 0.0, -1.0e4]\n"
        )
        .replace(
            "steps = 10",
            "steps = 8\ninitial = \"rest\"\ndrive = \"none\""
        )
    );
    let case = Case::parse(&text).unwrap();
    let u = psc_lbm::units::Units::new(&case).unwrap();
    let init = psc_lbm::model::spheres(&case, &u, None).unwrap().unwrap();
    let gz = u.acceleration_lb(-1.0e4);
    assert_eq!(init.dem.gravity, [0.0, 0.0, gz]);
    let dir = tmp("sph-g3");
    let prep = prepare(&text, &dir);
    let (_, s, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    let free_fall = (1.0 - 1.205 / 2000.0) * gz * 8.0;
    let v = s.v[0];
    eprintln!(
        "after 8 steps: v = {v:?}, buoyant free fall {free_fall:e}: ratio {:.3}",
        v[2] / free_fall
    );
    assert!(v[2] < 0.0 && v[2] / free_fall > 0.5 && v[2] / free_fall <= 1.0 + 1e-9);
    assert!(v[0].abs() < 1e-3 * v[2].abs() && v[1].abs() < 1e-3 * v[2].abs());
    // the force log's sphere rows: the state at step 8 in SI units, and the
    // kinetic energy of the one sphere
    let h = columns(&dir.join("particles.csv"));
    assert_eq!(h.len(), 18);
    assert_eq!(h["step"], vec![4.0, 8.0]);
    assert_eq!(h["vz_m_per_s"][1], u.velocity(v[2]));
    assert_eq!(h["z_m"][1], u.length(s.x[0][2]));
    let f = columns(&dir.join("forces.csv"));
    assert_eq!(f.len(), 9);
    let m = 2000.0 * std::f64::consts::PI / 6.0 * 2.0e-4_f64.powi(3);
    let kinetic = 0.5 * m * h["vz_m_per_s"][1].powi(2);
    assert!(
        (f["particle_kinetic_j"][1] / kinetic - 1.0).abs() < 1e-6,
        "{} against {kinetic}",
        f["particle_kinetic_j"][1]
    );
    let e = refused(&BOX.replace(
        "velocity = 1.0\n",
        "velocity = 1.0\ngravity = [0.0, 0.0, -9.8, 1.0]\n",
    ));
    assert!(
        e.contains("physical.gravity") && e.contains("[gx, gy, gz]"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// cases/validation/sphere_drag.toml (a fixed sphere in a uniform stream,
/// periodic 10 d x 10 d section) at Re 10 and 6 cells per diameter, tau 0.65,
/// through the time loop and its force log: C_D = 2 F_x / (rho U^2 pi d^2 / 4)
/// from forces.csv, averaged over steps 1000 to 2000 (0.6 to 1.2 flow-throughs:
/// the drag holds within +-0.5 % of its mean from step 800 on, measured over
/// three flow-throughs), against Schiller & Naumann's C_D = 24/Re (1 + 0.15
/// Re^0.687) = 4.151. Measured +1.8 % (scripts/sphere_drag.py runs Re 1 to 100
/// at 8 to 24 cells per diameter, docs/VALIDATION.md 5c). Bound 5 %: the
/// correlation's own spread about the measured drag curve for Re < 800 (Clift,
/// Grace & Weber 1978); the PSC radius deficit (0.15 to 0.2 cells, about -3 %
/// in drag at a = 3) and the periodic images' blockage (+) sit inside it.
/// The sphere is held: no lateral force by symmetry, no kinetic energy.
#[test]
fn fixed_sphere_drag_follows_schiller_naumann() {
    let text = shipped("validation/sphere_drag.toml")
        .replace("cells_across = 80", "cells_across = 60")
        .replace(
            "lattice_velocity = 0.05",
            &format!("lattice_velocity = {}", 10.0 * 0.05 / 6.0),
        )
        .replace("steps = 12000", "steps = 2000")
        .replace("forces_every = 100", "forces_every = 20");
    let dir = tmp("sph-drag");
    let prep = prepare(&text, &dir);
    assert!(
        (prep.units.tau - 0.65).abs() < 1e-12,
        "tau {}",
        prep.units.tau
    );
    let (_, _, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    let c = columns(&dir.join("forces.csv"));
    let (d, u, rho) = (1.0e-3, 0.1, 1000.0);
    let cd: Vec<f64> = c["hydro_fx_n"]
        .iter()
        .map(|f| 2.0 * f / (rho * u * u * std::f64::consts::PI * d * d / 4.0))
        .collect();
    let window: Vec<f64> = c["step"]
        .iter()
        .zip(&cd)
        .filter(|(s, _)| **s > 1000.0)
        .map(|(_, v)| *v)
        .collect();
    assert_eq!(window.len(), 50);
    let mean = window.iter().sum::<f64>() / 50.0;
    let spread = window
        .iter()
        .map(|v| (v / mean - 1.0).abs())
        .fold(0.0, f64::max);
    let re = 10.0_f64;
    let sn = 24.0 / re * (1.0 + 0.15 * re.powf(0.687));
    eprintln!(
        "fixed sphere, Re 10, d = 6 cells: C_D {mean:.4} over steps 1000..2000 (spread {spread:.1e}), Schiller-Naumann {sn:.4}: {:+.2} %",
        100.0 * (mean / sn - 1.0)
    );
    // the pressure waves between the inlet and the outlet ring by about 1 %
    assert!(spread < 0.02, "the drag has not settled: spread {spread:e}");
    assert!((mean / sn - 1.0).abs() < 0.05, "C_D {mean} against {sn}");
    let fx_max = c["hydro_fx_n"].iter().fold(0.0_f64, |a, f| a.max(f.abs()));
    for k in ["hydro_fy_n", "hydro_fz_n", "particle_kinetic_j"] {
        let m = c[k].iter().fold(0.0_f64, |a, f| a.max(f.abs()));
        assert!(m < 1e-9 * fx_max, "{k}: {m:e} against F_x {fx_max:e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Faxen's mobility of a sphere midway between two walls moving parallel to
/// them, k = a / l (Happel & Brenner 1965, eq. 7-4.39).
fn faxen(k: f64) -> f64 {
    1.0 - 1.004 * k + 0.418 * k.powi(3) + 0.21 * k.powi(4) - 0.169 * k.powi(5)
}

/// cases/validation/sphere_settling_walls.toml: a free sphere (d = 8 cells,
/// density ratio 1.1) settles under `physical.gravity` along x midway between
/// the walls y = 0 and y = 4 d (k = a / l = 0.25), through its periodic images
/// 12 d apart, at Re 0.04; the body force of the case cancels the mean flow its
/// weight would drive. The fall velocity from particles.csv, averaged over
/// steps 2400 to 3000 (steady from about 2600: within 6e-4 of the value at
/// 8000 steps), against Faxen's U = U_Stokes (1 - 1.004 k + 0.418 k^3 +
/// 0.21 k^4 - 0.169 k^5) = 0.7561 U_Stokes. Measured +6.3 %
/// (scripts/sphere_settling.py: the images at 16 d apart give +6.9 %; finer
/// lattices in docs/VALIDATION.md 5c: -0.3 % at d = 24). Bound 10 %: the PSC sphere is hydrodynamically smaller than its radius
/// by 0.15 to 0.2 cells at tau 1 (5c), which alone makes it 5 to 8 % faster at
/// a = 4 cells; with the radius a - 0.18 of 5c's rotlet fit in both Stokes'
/// drag and Faxen's k the fall matches to 2 % (Faxen's series itself is good
/// to better than 1 % at k = 0.25; the images and the residual settling make
/// the rest). The sphere stays on the mid-plane.
#[test]
fn settling_sphere_between_walls_follows_faxen() {
    let text = shipped("validation/sphere_settling_walls.toml")
        .replace("steps = 8000", "steps = 3000")
        .replace("forces_every = 200", "forces_every = 100");
    let dir = tmp("sph-faxen");
    let prep = prepare(&text, &dir);
    let (_, _, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    let h = columns(&dir.join("particles.csv"));
    let fall: Vec<f64> = h["step"]
        .iter()
        .zip(&h["vx_m_per_s"])
        .filter(|(s, _)| **s >= 2400.0)
        .map(|(_, v)| -v)
        .collect();
    assert_eq!(fall.len(), 7);
    let u_fall = fall.iter().sum::<f64>() / 7.0;
    let (a, l, mu) = (0.5e-3, 2.0e-3, 1000.0 * 3.4e-5);
    let u_stokes = 2.0 / 9.0 * 100.0 * 9.81 * a * a / mu;
    let u_faxen = u_stokes * faxen(a / l);
    let a_eff = a - 0.18 * prep.units.dx;
    let u_eff = 2.0 / 9.0 * 100.0 * 9.81 * a * a * a / (mu * a_eff) * faxen(a_eff / l);
    eprintln!(
        "sphere between walls, d = 8 cells: U = {u_fall:.5e} m/s = {:.4} U_Stokes; Faxen {:.4}: {:+.2} %; with a - 0.18 cells: {:+.2} %",
        u_fall / u_stokes,
        faxen(0.25),
        100.0 * (u_fall / u_faxen - 1.0),
        100.0 * (u_fall / u_eff - 1.0)
    );
    assert!(
        (u_fall / u_faxen - 1.0).abs() < 0.10,
        "{u_fall} against {u_faxen}"
    );
    assert!(
        (u_fall / u_eff - 1.0).abs() < 0.02,
        "{u_fall} against {u_eff}"
    );
    let y = h["y_m"].iter().fold(0.0_f64, |m, y| m.max((y - l).abs()));
    assert!(y < 1e-9 * l, "left the mid-plane by {y:e} m");
    let _ = std::fs::remove_dir_all(&dir);
}

/// One-way coupling of spheres: a sphere released at rest (density ratio 2,
/// d = 4 cells) on the axis of the frozen duct flow of `BOX`, Stokes' drag
/// law. Its velocity follows v_n = u (1 - (1 - 1/T)^n), the response time
/// T = (rho_p / rho_f) d^2 / (18 nu) in steps (the drag held over each step,
/// as the DEM holds it), to round-off (1e-9 relative), which is the analytic
/// Stokes relaxation u (1 - exp(-t / T)) to within 1 / T of u (the difference
/// of the two is at most u / (2 T e) for t = T). It stays on the axis (no
/// lateral velocity, 1e-12 of u). A run stopped at step 60 and restarted from
/// its checkpoint (which carries the frozen fields) ends with the same
/// sphere, bit for bit.
#[test]
fn one_way_sphere_relaxes_with_the_stokes_time() {
    let text = format!(
        "{}\n[[particles.placed]]\nx = [0.3e-3, 0.5e-3, 0.25e-3]\nv = [0.0, 0.0, 0.0]\n\
         [output]\nforces_every = 10\nparticle_history = true\n",
        BOX.replace("velocity = 1.0\n", "velocity = 1.0\ndensity = 1000.0\n")
            .replace(
                "coupling = \"two-way\"",
                "coupling = \"one-way\"\ndrag = \"stokes\""
            )
            .replace("steps = 10", "steps = 120")
    );
    let dir = tmp("sph-oneway");
    let prep = prepare(&text, &dir);
    let u = &prep.units;
    let init = psc_lbm::model::engine_init(&prep.case, u).unwrap();
    let si = init.spheres.as_ref().unwrap();
    let frozen = si.drag.frozen_u.as_ref().unwrap();
    let mut uc = [0.0; 3];
    psc_lbm::particles::drag::interpolate3(
        frozen,
        3,
        [u.nx, u.ny, u.nz],
        [true, false, false],
        si.spheres.x[0],
        &mut uc,
    );
    let d = 2.0 * si.spheres.radius[0];
    let t = 2.0 * d * d / (18.0 * u.nu_lb);
    let (_, s, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    let h = columns(&dir.join("particles.csv"));
    let mut worst = (0.0_f64, 0.0_f64);
    for (k, &step) in h["step"].iter().enumerate() {
        let v = u.velocity_lb(h["vx_m_per_s"][k]);
        let discrete = uc[0] * (1.0 - (1.0 - 1.0 / t).powf(step));
        let stokes = uc[0] * (1.0 - (-step / t).exp());
        worst.0 = worst.0.max((v / discrete - 1.0).abs());
        worst.1 = worst.1.max((v - stokes).abs() / uc[0]);
        for c in ["vy_m_per_s", "vz_m_per_s"] {
            assert!(
                u.velocity_lb(h[c][k]).abs() < 1e-12 * uc[0],
                "{c}: {}",
                h[c][k]
            );
        }
    }
    eprintln!(
        "one-way sphere, T = {t:.2} steps, u = {:.5}: against the discrete relaxation {:.1e}, against u (1 - exp(-t/T)) {:.2e} of u (1/T = {:.2e})",
        uc[0],
        worst.0,
        worst.1,
        1.0 / t
    );
    assert_eq!(h["step"].len(), 12);
    assert!(worst.0 < 1e-9, "discrete relaxation: {:e}", worst.0);
    assert!(worst.1 < 1.0 / t, "Stokes relaxation: {:e}", worst.1);
    // stopped at 60 and restarted: the same sphere at 120
    let dir_b = tmp("sph-oneway-b");
    let b = prepare(&text, &dir_b);
    let (_, _, stop) = run(&b, Some(60), None);
    let Ending::StepLimit(ck) = stop else {
        panic!("expected a step-limit stop, got {stop:?}")
    };
    let (_, sb, end) = run(&b, None, Some(&ck));
    assert_eq!(end, Ending::Done);
    assert!(s.x == sb.x && s.v == sb.v, "the restart differs");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir_b);
}

/// Moving spheres with an inlet and outlet are recycled (particles.recycle,
/// the default): four-way spheres in the duct of `BOX` fed at its inlet, one
/// placed fast before the outlet. After 200 steps it has come back at the
/// inlet and moved on (its x smaller than where it started), every sphere is
/// inside the box and finite, and none was lost.
#[test]
fn spheres_leaving_through_the_outlet_come_back_at_the_inlet() {
    let text = format!(
        "{}\n[[particles.placed]]\nx = [0.88e-3, 0.5e-3, 0.25e-3]\nv = [1.5, 0.0, 0.0]\n\
         [[particles.placed]]\nx = [0.4e-3, 0.3e-3, 0.2e-3]\n\
         [[particles.placed]]\nx = [0.6e-3, 0.7e-3, 0.3e-3]\n",
        BOX.replace("boundary_x = \"periodic\"", "boundary_x = \"inlet-outlet\"")
            .replace("coupling = \"two-way\"", "coupling = \"four-way\"")
            .replace("steps = 10", "steps = 200")
    );
    let dir = tmp("sph-recycle");
    let prep = prepare(&text, &dir);
    let (_, s, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    let x0 = 0.88e-3 / prep.units.dx;
    eprintln!(
        "after 200 steps: the fast sphere at x = {:.2} cells (from {x0:.2}, {} long)",
        s.x[0][0], prep.units.nx
    );
    assert_eq!(s.len(), 3);
    assert!(s.x[0][0] < x0 - 2.0, "not recycled: x = {:?}", s.x[0]);
    let n = [prep.units.nx, prep.units.ny, prep.units.nz].map(|v| v as f64);
    for k in 0..3 {
        assert!(
            (0..3).all(|a| s.x[k][a].is_finite() && s.x[k][a] >= 0.0 && s.x[k][a] < n[a]),
            "sphere {k} at {:?}",
            s.x[k]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Drawn spheres of two size classes (d = 4 and 2.4 cells, 30 and 70 % by
/// number, the small ones of their own density) and of a log-normal size
/// distribution, at 5 % by volume of the duct of `BOX`: the counts follow
/// the shares (largest remainder), the drawn volume is the target to within
/// one sphere of the largest size, every diameter is a class's or inside the
/// distribution's bounds, no two spheres overlap and none crosses a wall;
/// and 20 four-way steps of the mixture run.
#[test]
fn spheres_are_drawn_in_size_classes_and_distributions() {
    let dx = 1.0e-3 / 20.0;
    let classes = "[[particles.classes]]\ndiameter = 2.0e-4\nfraction = 0.3\n\
                   [[particles.classes]]\ndiameter = 1.2e-4\nfraction = 0.7\ndensity = 3000.0\n";
    let distribution =
        "[particles.size_distribution]\nmedian = 1.5e-4\ngsd = 1.3\nmin = 1.0e-4\nmax = 2.2e-4\n";
    for (name, sizes) in [("classes", classes), ("distribution", distribution)] {
        let text = format!(
            "{}volume_fraction = 0.05\nseed = 3\n{sizes}",
            BOX.replace("coupling = \"two-way\"", "coupling = \"four-way\"")
                .replace("steps = 10", "steps = 20")
        );
        let (s, _) = spheres_of(&text);
        let ball = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        // the region: the duct less the default wall margin of half a cell
        let volume = 20.0 * 19.0 * 9.0;
        let filled: f64 = s.radius.iter().map(|&r| ball(r)).sum();
        let rmax = s.radius.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "{name}: {} spheres, volume fraction {:.4} (target 0.05), radii {:.2} to {rmax:.2} cells",
            s.len(),
            filled / volume,
            s.radius.iter().copied().fold(f64::MAX, f64::min)
        );
        assert!(
            (filled - 0.05 * volume).abs() <= ball(rmax),
            "{name}: {filled}"
        );
        if name == "classes" {
            let big = s
                .radius
                .iter()
                .filter(|&&r| (r - 0.5 * 2.0e-4 / dx).abs() < 1e-12)
                .count();
            let small = s
                .radius
                .iter()
                .filter(|&&r| (r - 0.5 * 1.2e-4 / dx).abs() < 1e-12)
                .count();
            assert_eq!(big + small, s.len());
            let want = 0.3 * s.len() as f64;
            assert!(
                (big as f64 - want).abs() <= 1.0,
                "{big} large of {}",
                s.len()
            );
            for k in 0..s.len() {
                let rho = if s.radius[k] < 2.0 { 3000.0 } else { 2000.0 } / 1.205;
                assert!(
                    (s.density[k] / rho - 1.0).abs() < 1e-12,
                    "density {}",
                    s.density[k]
                );
            }
        } else {
            let (lo, hi) = (0.5 * 1.0e-4 / dx, 0.5 * 2.2e-4 / dx);
            assert!(s.radius.iter().all(|&r| (lo..=hi).contains(&r)));
            let distinct = s.radius.windows(2).filter(|w| w[0] != w[1]).count();
            assert!(distinct > s.len() / 2, "too few distinct sizes");
        }
        for i in 0..s.len() {
            for a in [1, 2] {
                let n = if a == 1 { 20.0 } else { 10.0 };
                assert!(s.x[i][a] - s.radius[i] >= 0.0 && s.x[i][a] + s.radius[i] <= n);
            }
            for j in 0..i {
                let mut d2 = 0.0;
                for a in 0..3 {
                    let mut d = s.x[i][a] - s.x[j][a];
                    if a == 0 {
                        d -= 20.0 * (d / 20.0).round();
                    }
                    d2 += d * d;
                }
                assert!(
                    d2.sqrt() >= s.radius[i] + s.radius[j],
                    "{name}: {i} and {j} overlap"
                );
            }
        }
        let dir = tmp(&format!("sph-{name}"));
        let prep = prepare(&text, &dir);
        let (_, s2, end) = run(&prep, None, None);
        assert_eq!(end, Ending::Done);
        assert_eq!(s2.len(), s.len());
        assert!(s2.x.iter().flatten().all(|v| v.is_finite()));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// The drawn spheres' `particles.spin`: a rate (rad/s) turns each about z, in
/// lattice units to round-off; `"flow"` gives each half the fluid's curl at
/// its centre. The field here is linear in y and z, u = (a y + b z, c z,
/// e y) in cells, whose curl (e - c, b, -a) the differences (central, or
/// one-sided of second order next to the walls) and the trilinear weights
/// give exactly: so to round-off (1e-12 of the rates, which are 1e-3 a step).
#[test]
fn drawn_spheres_take_the_spin() {
    let text = BOX.replace(
        "density = 2000.0",
        "density = 2000.0\ncount = 4\nspin = 250.0",
    );
    let (s, u) = spheres_of(&text);
    assert_eq!(s.len(), 4);
    for w in &s.omega {
        assert_eq!(w[0], 0.0);
        assert_eq!(w[1], 0.0);
        assert!(
            (w[2] - 250.0 * u.dt).abs() < 1e-15 * (250.0 * u.dt),
            "{w:?}"
        );
    }
    let text = BOX.replace(
        "density = 2000.0",
        "density = 2000.0\ncount = 4\nspin = \"flow\"",
    );
    let case = Case::parse(&text).unwrap();
    let u = psc_lbm::units::Units::new(&case).unwrap();
    let (a, b, c, e) = (2.0e-3, -1.0e-3, 0.5e-3, 1.5e-3);
    let mut vel = vec![0.0; 3 * u.nx * u.ny * u.nz];
    for z in 0..u.nz {
        for y in 0..u.ny {
            for x in 0..u.nx {
                let (yc, zc) = (y as f64 + 0.5, z as f64 + 0.5);
                let k = 3 * ((z * u.ny + y) * u.nx + x);
                vel[k] = a * yc + b * zc;
                vel[k + 1] = c * zc;
                vel[k + 2] = e * yc;
            }
        }
    }
    let s = psc_lbm::model::spheres(&case, &u, Some(&vel))
        .unwrap()
        .unwrap()
        .spheres;
    let want = [0.5 * (e - c), 0.5 * b, -0.5 * a];
    for (k, w) in s.omega.iter().enumerate() {
        for d in 0..3 {
            assert!(
                (w[d] - want[d]).abs() < 1e-12 * a.abs(),
                "sphere {k} at {:?}: omega {w:?}, want {want:?}",
                s.x[k]
            );
        }
    }
}

/// `particles.wall_contacts = false` reaches the sphere DEM (the walls then do
/// not touch the spheres: tests/parity `dem3_matches_cpu`, on both engines);
/// by default the walls touch them.
#[test]
fn sphere_wall_contacts_can_be_off() {
    let init = |text: &str| {
        let case = Case::parse(text).unwrap();
        let u = psc_lbm::units::Units::new(&case).unwrap();
        psc_lbm::model::spheres(&case, &u, None).unwrap().unwrap()
    };
    let on = init(&BOX.replace("density = 2000.0", "density = 2000.0\ncount = 2"));
    assert!(on.dem.walls);
    let off = init(&BOX.replace(
        "density = 2000.0",
        "density = 2000.0\ncount = 2\nwall_contacts = false",
    ));
    assert!(!off.dem.walls);
}

/// `BOX` with `spheres` (its `[particles]` lines), `steps`, frames every
/// `every` steps (0: at the end only) and profiles_mean.csv from the
/// forces rows every `forces` steps after step `after`.
fn averaged(spheres: &str, steps: u64, every: u64, forces: u64, after: u64) -> String {
    format!(
        "{}{spheres}\n[output]\nevery = {every}\nforces_every = {forces}\naverage_after = {after}\n",
        BOX.replace("steps = 10", &format!("steps = {steps}"))
    )
}

/// profiles_mean.csv of spheres: u_x, u_y, u_z averaged over x and over the
/// forces rows after `output.average_after`, a row per (y, z) of the duct's
/// cross-section, y fastest. Three drawn two-way spheres in `BOX` (20 x 20 x
/// 10), rows at steps 6, 8 and 10 after step 4: each row equals the mean over
/// x of the frames of those steps (their u in m/s) to 1e-12 of the largest
/// |u| (round-off: the file converts the lattice mean to m/s once, the test
/// every frame's value, and they sum in another order; measured 5.7e-16),
/// each position is its
/// cell's centre, and the header comment counts the rows, the steps and the
/// lattice.
#[test]
fn sphere_mean_profile_is_the_average_of_the_fields() {
    let text = averaged("count = 3\n", 10, 2, 2, 4);
    let dir = tmp("sph-mean");
    let prep = prepare(&text, &dir);
    let (_, s, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    assert_eq!(s.len(), 3);
    let u = &prep.units;
    let (nx, ny, nz) = (u.nx, u.ny, u.nz);
    assert_eq!((nx, ny, nz), (20, 20, 10));
    let frames: Vec<_> = [6, 8, 10]
        .iter()
        .map(|k| {
            psc_lbm::output::read_fields3(&dir.join(format!("fields_{k:09}.h5")))
                .unwrap()
                .u
        })
        .collect();
    let text = std::fs::read_to_string(dir.join("profiles_mean.csv")).unwrap();
    let head = text.lines().next().unwrap();
    assert!(
        head.contains("over 3 rows of forces.csv after step 4, through step 10")
            && head.contains("lattice nx 20, ny 20, nz 10,")
            && head.ends_with("a row per (y, z), y fastest"),
        "{head}"
    );
    let m = columns(&dir.join("profiles_mean.csv"));
    assert_eq!(m.len(), 5);
    assert_eq!(m["y_m"].len(), ny * nz);
    let umax = frames.iter().flatten().fold(0.0_f64, |a, v| a.max(v.abs()));
    let mut worst: f64 = 0.0;
    for z in 0..nz {
        for y in 0..ny {
            let r = z * ny + y;
            assert_eq!(m["y_m"][r], u.length(y as f64 + 0.5));
            assert_eq!(m["z_m"][r], u.length(z as f64 + 0.5));
            for (a, name) in ["ux_m_per_s", "uy_m_per_s", "uz_m_per_s"]
                .iter()
                .enumerate()
            {
                let sum: f64 = frames
                    .iter()
                    .flat_map(|f| (0..nx).map(move |x| f[3 * (r * nx + x) + a]))
                    .sum();
                let mean = sum / (3 * nx) as f64;
                worst = worst.max((m[*name][r] - mean).abs() / umax);
            }
        }
    }
    eprintln!("spheres' mean profile against the frames' mean: {worst:.1e} of the largest |u| ({umax:.3e} m/s)");
    assert!(umax > 0.0);
    assert!(worst < 1e-12, "mean profile off by {worst:e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run of three drawn four-way spheres stopped at step 11 and restarted from
/// its checkpoint gives the uninterrupted run's profiles_mean.csv (rows after
/// step 6 to step 20): the same header, the values to 1e-12 of the largest
/// |u_x| (the sums are rebuilt from the written means, as in 2D:
/// tests/forces.rs; measured 3.6e-16). A profile of the 2D form left in the folder is not
/// continued: the average starts again at the restart (its 5 rows).
#[test]
fn a_restarted_sphere_run_continues_the_mean_profile() {
    let text = averaged("count = 3\n", 20, 0, 2, 6)
        .replace("coupling = \"two-way\"", "coupling = \"four-way\"");
    let (whole, parts, flat) = (tmp("sph-mean-a"), tmp("sph-mean-b"), tmp("sph-mean-c"));
    run(&prepare(&text, &whole), None, None);
    let stopped = |dir: &Path| {
        let prep = prepare(&text, dir);
        let (_, _, stop) = run(&prep, Some(11), None);
        let Ending::StepLimit(ck) = stop else {
            panic!("expected a step-limit stop, got {stop:?}")
        };
        (prep, ck)
    };
    let (prep, ck) = stopped(&parts);
    run(&prep, None, Some(&ck));
    let (a, b) = (
        columns(&whole.join("profiles_mean.csv")),
        columns(&parts.join("profiles_mean.csv")),
    );
    let umax = a["ux_m_per_s"].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(umax > 0.0);
    let mut worst: f64 = 0.0;
    for k in ["y_m", "z_m", "ux_m_per_s", "uy_m_per_s", "uz_m_per_s"] {
        assert_eq!(a[k].len(), b[k].len());
        for (x, y) in a[k].iter().zip(&b[k]) {
            worst = worst.max((x - y).abs() / umax);
        }
    }
    eprintln!(
        "restarted spheres' mean profile against the uninterrupted one: {worst:.1e} of u_max"
    );
    assert!(
        worst < 1e-12,
        "restart changed the mean profile by {worst:e}"
    );
    let head = |d: &Path| {
        let text = std::fs::read_to_string(d.join("profiles_mean.csv")).unwrap();
        text.lines().next().unwrap().to_string()
    };
    assert_eq!(head(&whole), head(&parts));
    assert!(head(&whole).contains("over 7 rows"), "{}", head(&whole));
    // the stopped run's profile rewritten in the 2D form (y, u_x, u_y)
    let (prep, ck) = stopped(&flat);
    let path = flat.join("profiles_mean.csv");
    let old = std::fs::read_to_string(&path).unwrap();
    let mut lines = old.lines();
    let mut text2 = format!("{}\ny_m,ux_m_per_s,uy_m_per_s\n", lines.next().unwrap());
    for l in lines.skip(1) {
        let v: Vec<&str> = l.split(',').collect();
        text2.push_str(&format!("{},{},{}\n", v[0], v[2], v[3]));
    }
    std::fs::write(&path, text2).unwrap();
    run(&prep, None, Some(&ck));
    let h = head(&flat);
    assert!(
        h.contains("over 5 rows of forces.csv after step 6, through step 20"),
        "{h}"
    );
    for d in [whole, parts, flat] {
        let _ = std::fs::remove_dir_all(&d);
    }
}

/// A fixed sphere on the axis of the duct of `BOX` (20 x 20 x 10, the centre
/// of the box): the averaged profile over the rows at steps 5 to 20 has the
/// mirror symmetries of the duct and the sphere, u_x(y, z) = u_x(ny-1-y, z) =
/// u_x(y, nz-1-z), u_y odd in y and even in z, u_z even in y and odd in z, to
/// 1e-12 of u_x's largest (the lattice and the sphere's cells are mirror
/// images; only the order of the sums is not: measured 8.7e-16). The sphere
/// holds back the fluid of its row: u_x at a cell next to the axis is 0.71
/// of the profile's largest (measured), which without it would lie there;
/// bound 0.9.
#[test]
fn a_centred_sphere_leaves_the_mean_profile_symmetric() {
    let text = averaged(
        "\n[[particles.placed]]\nx = [0.5e-3, 0.5e-3, 0.25e-3]\nmotion = \"fixed\"\n",
        20,
        0,
        5,
        0,
    );
    let dir = tmp("sph-mean-sym");
    let prep = prepare(&text, &dir);
    let (_, _, end) = run(&prep, None, None);
    assert_eq!(end, Ending::Done);
    let (ny, nz) = (prep.units.ny, prep.units.nz);
    let m = columns(&dir.join("profiles_mean.csv"));
    let at = |k: &str, y: usize, z: usize| m[k][z * ny + y];
    let umax = m["ux_m_per_s"].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let mut worst: f64 = 0.0;
    for z in 0..nz {
        for y in 0..ny {
            let (my, mz) = (ny - 1 - y, nz - 1 - z);
            for (k, sy, sz) in [
                ("ux_m_per_s", 1.0, 1.0),
                ("uy_m_per_s", -1.0, 1.0),
                ("uz_m_per_s", 1.0, -1.0),
            ] {
                let v = at(k, y, z);
                worst = worst
                    .max((v - sy * at(k, my, z)).abs() / umax)
                    .max((v - sz * at(k, y, mz)).abs() / umax);
            }
        }
    }
    let centre = at("ux_m_per_s", ny / 2, nz / 2);
    eprintln!(
        "centred sphere: mean profile off its mirror images by {worst:.1e} of u_max ({umax:.3e} m/s); u_x on the axis {:.3} of u_max",
        centre / umax
    );
    assert!(worst < 1e-12, "asymmetric by {worst:e}");
    assert!(centre < 0.9 * umax, "the sphere does not slow the axis");
    let _ = std::fs::remove_dir_all(&dir);
}
