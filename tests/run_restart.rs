//! Whole runs through the time loop: checkpoint and restart equal an
//! uninterrupted run bit for bit; an unstable run stops with the step and cell
//! and keeps the earlier output.

use psc_lbm::cpu::CpuEngine;
use psc_lbm::engine::Engine;
use psc_lbm::sim::{self, Ending, Prepared, RunOptions};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

#[allow(dead_code)]
mod run_common;
use run_common::{out_dir as tmp, prepare, run_engine};

/// Runs `prep` to `steps` (or its end) from `restart`; returns the final engine state.
fn run(
    prep: &Prepared,
    steps: Option<u64>,
    restart: Option<&Path>,
) -> (Vec<f64>, Option<psc_lbm::particles::dem::Particles>, Ending) {
    let (mut e, ending) = run_engine(prep, steps, restart);
    (e.f().unwrap(), e.particles().unwrap(), ending)
}

const FLUID: &str = r#"
[physical]
width = 1.0e-3
length = 2.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 50.0
[numerical]
cells_across = 24
lattice_velocity = 0.05
collision = "trt"
initial = "rest"
steps = 300
[output]
every = 100
profiles_at = [1.0e-3]
probes_every = 25
"#;

/// The 3D lattice: a duct (walls in y and z), periodic in x, body force,
/// frames of every second cell and probes at mid-depth.
const DUCT: &str = r#"
[physical]
width = 1.0e-3
depth = 0.75e-3
length = 1.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 50.0
[numerical]
cells_across = 8
lattice_velocity = 0.05
collision = "trt"
boundary_x = "periodic"
boundary_z = "walls"
initial = "rest"
steps = 300
[output]
every = 100
stride = 2
profiles_at = [0.5e-3]
probes_every = 25
"#;

fn with_particles(coupling: &str) -> String {
    format!(
        r#"{FLUID}
[particles]
coupling = "{coupling}"
diameter = 2.0e-4
density = 2.0
count = 6
substeps = 4
stiffness_lattice = 0.05
restitution = 0.7
tangential_ratio = 0.5
friction = 0.3
"#
    )
    .replace("initial = \"rest\"", "initial = \"poiseuille\"")
}

fn assert_bits(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len());
    let diff = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(diff, 0, "{what}: {diff} values differ");
}

/// A run stopped at a step limit and restarted from its checkpoint ends in
/// exactly the same state (every bit of f and of the particles) as one run
/// straight through, for fluid only (2D and 3D) and for each coupling model.
#[test]
fn restart_equals_uninterrupted_run_bit_for_bit() {
    let cases = [
        ("fluid", FLUID.to_string()),
        ("duct-3d", DUCT.to_string()),
        ("four-way", with_particles("four-way")),
        ("two-way", with_particles("two-way")),
        ("one-way", with_particles("one-way")),
    ];
    for (name, text) in cases {
        let d1 = tmp(&format!("{name}-straight"));
        let d2 = tmp(&format!("{name}-split"));
        let (f1, p1, e1) = run(&prepare(&text, &d1), None, None);
        assert_eq!(e1, Ending::Done);
        let prep2 = prepare(&text, &d2);
        let (_, _, e2) = run(&prep2, Some(130), None);
        let ck = match e2 {
            Ending::StepLimit(ck) => ck,
            other => panic!("{name}: expected a step-limit stop, got {other:?}"),
        };
        assert!(ck.exists());
        let (f2, p2, e3) = run(&prep2, None, Some(&ck));
        assert_eq!(e3, Ending::Done);
        assert_bits(&f1, &f2, name);
        if let (Some(a), Some(b)) = (p1, p2) {
            let flat = |p: &psc_lbm::particles::dem::Particles| {
                let mut v: Vec<f64> =
                    p.x.iter()
                        .chain(&p.v)
                        .chain(&p.force)
                        .flatten()
                        .copied()
                        .collect();
                v.extend(&p.omega);
                v.extend(&p.torque);
                v
            };
            assert_bits(&flat(&a), &flat(&b), &format!("{name} particles"));
        }
        // the probes of the split run equal those of the straight run
        let probes = |d: &Path| std::fs::read_to_string(d.join("probes.csv")).unwrap();
        assert_eq!(probes(&d1), probes(&d2), "{name}: probes.csv");
        assert_eq!(
            probes(&d1).lines().count(),
            1 + 300 / 25,
            "{name}: probe rows"
        );
        if name == "fluid" {
            probe_row_matches_the_state(&prepare(&text, &d1), &f1, &probes(&d1));
        }
        // both folders hold the same frames
        for s in [100, 200, 300] {
            let f = format!("fields_{s:09}.h5");
            assert!(d1.join(&f).exists() && d2.join(&f).exists(), "{name}: {f}");
        }
        let _ = std::fs::remove_dir_all(d1);
        let _ = std::fs::remove_dir_all(d2);
    }
}

/// The last probe row (step 300) holds the mean pressure of the columns next
/// to the inlet and the outlet, as the final state gives it (rho = sum of the
/// post-collision populations: collision conserves mass). Tolerance 1e-9 of the
/// pressure scale: only the order of the sums differs.
fn probe_row_matches_the_state(prep: &Prepared, f: &[f64], probes: &str) {
    let u = &prep.units;
    let (nx, ny) = (u.nx, u.ny);
    let n = nx * ny;
    let rho = |c: usize| (0..9).map(|i| f[i * n + c]).sum::<f64>();
    let mean_p = |x: usize| (0..ny).map(|y| u.pressure(rho(y * nx + x))).sum::<f64>() / ny as f64;
    let last: Vec<f64> = probes
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(last[0], 300.0);
    let scale = u.pressure(2.0);
    for (k, x) in [(2, 1), (3, nx - 2)] {
        let want = mean_p(x);
        assert!(
            (last[k] - want).abs() < 1e-9 * scale,
            "probe column {k}: {} against {want} from the state",
            last[k]
        );
    }
    assert!((last[4] - (last[2] - last[3])).abs() < 1e-12 * scale);
}

/// A run that goes unstable stops with an error naming the step and the cell,
/// and the frames written before stay intact.
#[test]
fn unstable_run_stops_and_keeps_last_good_output() {
    // tau barely above 1/2 and a Taylor-Green vortex at Mach 0.6: BGK blows up
    // after about a thousand steps
    let text = r#"
[physical]
width = 1.0
length = 1.0
velocity = 1.0
velocity_kind = "max"
viscosity = 1.0e-7
[numerical]
cells_across = 32
lattice_velocity = 0.35
boundary_x = "periodic"
boundary_y = "periodic"
initial = "taylor-green"
steps = 5000
check_every = 10
mach_limit = 0.9
[output]
every = 100
"#;
    let d = tmp("unstable");
    let prep = prepare(text, &d);
    let (init, start) = sim::start(&prep, None).unwrap();
    let mut e = CpuEngine::new(init).unwrap();
    let err = sim::run(
        &prep,
        &mut e,
        start,
        &RunOptions::default(),
        None,
        Arc::new(AtomicBool::new(false)),
    )
    .expect_err("this case must go unstable");
    let msg = format!("{err:#}");
    assert!(msg.contains("unstable at step"), "{msg}");
    assert!(msg.contains("cell (x = "), "{msg}");
    let step: u64 = msg["unstable at step ".len()..]
        .split(':')
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    // every frame before the failure exists and reads back; none at or after it
    let frames: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("fields_") && n.ends_with(".h5"))
        .collect();
    assert!(!frames.is_empty(), "no good frame kept");
    for name in &frames {
        let s: u64 = name[7..16].parse().unwrap();
        assert!(
            s < step,
            "frame {name} written at or after the failure step {step}"
        );
        let (_, _, rho, _) = psc_lbm::output::read_fields(&d.join(name)).unwrap();
        assert!(rho.iter().all(|r| r.is_finite()));
    }
    let _ = std::fs::remove_dir_all(d);
}
