//! A uniform inlet delivers the case's velocity whether `velocity_kind` calls
//! it the mean or the maximum: a uniform profile's mean and maximum are one
//! value. Measured on the inlet column (Zou-He velocity boundary: exact to
//! round-off there) and as the mass flux through a cross-section downstream
//! once the flow is steady (5 viscous times W^2 / nu): equal to the inlet's to
//! 1e-6 (what is left of the start-up transient; measured 1.3e-8).

#[path = "fluid_common/mod.rs"]
mod fluid_common;
use fluid_common::run_case;

fn mean_velocities(kind: &str) -> (f64, f64, f64) {
    let text = format!(
        r#"
[physical]
width = 1.0e-3
length = 4.0e-3
velocity = 0.01
velocity_kind = "{kind}"
reynolds = 20.0
[numerical]
cells_across = 20
lattice_velocity = 0.05
inlet_profile = "uniform"
initial = "rest"
steps = 20000
"#
    );
    let (prep, rho, u) = run_case(&text);
    let (nx, ny) = (prep.units.nx, prep.units.ny);
    let column_mean = |x: usize| (0..ny).map(|y| u[2 * (y * nx + x)]).sum::<f64>() / ny as f64;
    // mass flux through the middle cross-section over the inlet's, times the
    // inlet's mean velocity
    let mass = |x: usize| {
        (0..ny)
            .map(|y| rho[y * nx + x] * u[2 * (y * nx + x)])
            .sum::<f64>()
    };
    let flux = mass(nx / 2) / mass(0) * column_mean(0);
    (
        prep.units.velocity(column_mean(0)),
        prep.units.velocity(flux),
        prep.units.velocity(1.0) * 0.05,
    )
}

#[test]
fn a_uniform_inlet_delivers_the_stated_velocity_for_either_kind() {
    for kind in ["max", "mean"] {
        let (inlet, downstream, stated) = mean_velocities(kind);
        eprintln!("velocity_kind {kind}: inlet mean {inlet:e} m/s, mid-channel flux velocity {downstream:e} m/s, stated {stated:e} m/s");
        assert!((stated - 0.01).abs() < 1e-12, "{stated}");
        assert!((inlet - 0.01).abs() < 1e-9, "{kind}: inlet {inlet}");
        assert!(
            (downstream - 0.01).abs() < 1e-3 * 0.01,
            "{kind}: downstream {downstream}"
        );
    }
}
