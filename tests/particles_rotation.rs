//! Acceptance item 3: a disk free to rotate (centre held: motion "rotating") in
//! plane Couette flow turns at half the shear rate, omega = -gamma / 2
//! (cases/validation/shear_rotation.toml).
//!
//! Reference: a torque-free circular cylinder in unbounded simple shear
//! u = gamma y at zero Reynolds number rotates rigidly with the fluid's
//! vorticity, omega = -gamma / 2 (counter-clockwise positive: clockwise for u
//! increasing with y); the 2D case of Jeffery (1922, Proc. R. Soc. A 102:161),
//! e.g. Mikulencak & Morris (2004, J. Fluid Mech. 520:215) for the confined
//! cylinder at finite Re. Two corrections separate the simulation from it:
//! * confinement by the walls: the torque-free cylinder's stresslet
//!   disturbance (strength ~ gamma a^2, decaying as 1/r in 2D) is reflected by
//!   the walls at distance ~H/2, and its image's vorticity at the centre is
//!   ~ gamma (a / H)^2, so omega / (-gamma/2) = 1 - c (D/H)^2 + ...;
//! * inertia: the rotation rate falls with Re_p = gamma a^2 / nu (Mikulencak &
//!   Morris 2004); here Re_p = 0.12 and 0.06. Measured at H = 4 D: 0.96483,
//!   0.96419, 0.95241 at Re_p = 0.06, 0.12, 0.48, a shortfall ~0.06 Re_p^2, so
//!   under 0.1 % in these runs.
//! * periodic images in x: 0.96419 with L = 2H, 0.96390 with L = 4H (0.03 %).
//!
//! The test runs H = 4 D and H = 8 D at the same disk resolution (radius 8
//! cells) and checks both the size and the (D/H)^2 scaling of the shortfall,
//! then the value extrapolated to an unconfined disk.

mod particles_common;
use particles_common::Sim;
use psc_lbm::case::Case;

const CASE: &str = include_str!("../cases/validation/shear_rotation.toml");

/// omega / (-gamma/2) at steady state for a disk of radius `r` cells in a
/// channel of `h` x `l` cells (dx = 1 mm, wall speeds +-0.01 in lattice units).
fn spin_ratio(h: usize, l: usize, r: f64) -> (f64, f64) {
    let mut case = Case::parse(CASE).unwrap();
    let dx = 1e-3;
    case.physical.width = h as f64 * dx;
    case.physical.length = l as f64 * dx;
    case.numerical.cells_across = h;
    let spec = case.particles.as_mut().unwrap();
    spec.diameter = 2.0 * r * dx;
    spec.placed[0].x = vec![0.5 * l as f64 * dx, 0.5 * h as f64 * dx];
    let mut sim = Sim::new(case);
    let p = sim.params();
    let gamma = (p.u_wall_top - p.u_wall_bottom) / h as f64;
    let re = gamma * r * r / sim.units.nu_lb;
    // Steady when omega changes by less than 1e-5 of gamma/2 over 500 steps (the
    // approach is geometric, so the remaining change is of the same order).
    let mut last = f64::NAN;
    let mut ratio = 0.0;
    for _ in 0..100 {
        sim.run(500);
        let part = sim.particles();
        assert_eq!(part.v[0], [0.0, 0.0], "the centre must be held");
        ratio = part.omega[0] / (-0.5 * gamma);
        if (ratio - last).abs() < 1e-5 {
            break;
        }
        last = ratio;
    }
    assert!(
        (ratio - last).abs() < 1e-5,
        "omega not steady after {} steps",
        sim.steps
    );
    eprintln!(
        "rotation: H = {h}, L = {l}, r = {r}: omega / (-gamma/2) = {ratio:.5}, Re_p = {re:.3}, {} steps",
        sim.steps
    );
    (ratio, re)
}

#[test]
fn disk_in_shear_spins_at_half_the_shear_rate() {
    let (r4, _) = spin_ratio(64, 128, 8.0); // H = 4 D
    let (r8, _) = spin_ratio(128, 256, 8.0); // H = 8 D
                                             // Clockwise, as the sign convention says (a sign error gives -1).
    assert!(r4 > 0.0 && r8 > 0.0);
    // H = 8 D: within 2 % of 1/2 gamma (measured 0.9896). The confinement
    // shortfall c (D/H)^2 with c ~ 0.6 (from the two runs) is 0.9 % at
    // D/H = 1/8; the rest (measured 0.2 %, below) is PSC resolution at a
    // radius of 8 cells.
    assert!((r8 - 1.0).abs() < 0.02, "H = 8 D: {r8}");
    // The shortfall scales as (D/H)^2: halving D/H divides it by ~4 (measured
    // 3.5; 2.5..5 allows for the higher-order terms and the PSC offset).
    let q = (1.0 - r4) / (1.0 - r8);
    assert!((2.5..5.0).contains(&q), "shortfall ratio {q}");
    // Extrapolated to D/H -> 0 assuming 1 - c (D/H)^2: (4 r8 - r4) / 3
    // (measured 0.998). Within 0.5 % of the unconfined value 1: what remains is
    // the resolution error of a disk of radius 8 cells, which is small: at
    // H = 4 D a disk of radius 12 gives 0.96288 against 0.96419 at radius 8,
    // a difference the Re_p^2 term (Re_p 0.18 vs 0.12) explains by itself.
    let r0 = (4.0 * r8 - r4) / 3.0;
    eprintln!("rotation: extrapolated to an unconfined disk: {r0:.5}");
    assert!((r0 - 1.0).abs() < 0.005, "extrapolated {r0}");
}
