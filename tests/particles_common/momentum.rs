//! Acceptance item 1: total momentum of fluid plus particles is conserved.
//!
//! Fully periodic box (no walls, no body force, no inlet): the only momentum
//! exchanges are streaming (a permutation), the fluid collision (conserves
//! momentum exactly without a force), the PSC operator (whatever it gives the
//! fluid in a covered cell, F_s = -sum_i B_s Omega_s,i c_i, is what the particle
//! is given, docs/DESIGN.md) and the DEM contacts (equal and opposite). So
//! P = sum_cells sum_i c_i f*_i + sum_p m_p v_p is a constant of the discrete
//! scheme; only floating-point round-off may change it.
//!
//! Run on the CPU by tests/particles_momentum.rs and on the GPU (f64) by
//! tests/cuda_parity.rs.

use super::{particle_momentum, Backend, Sim};

const CASE: &str = include_str!("../../cases/validation/momentum_periodic.toml");

pub fn fluid_plus_particle_momentum_is_conserved_to_round_off(backend: Backend) {
    conserved(
        backend,
        psc_lbm::case::Case::parse(CASE).unwrap(),
        "one size",
    );
}

/// The same box with three sizes and densities (placed particles' own
/// `diameter` and `density`): disk 1 of radius 4 cells at 8000 kg/m^3, disk 2
/// of radius 8 at 6000, disk 0 as before (radius 6, 4000); disks 0 and 1
/// collide. The argument and
/// the tolerance are those of one size: nothing in the exchange depends on the
/// sizes being equal, and a size mixed up between the PSC, the DEM and the
/// momentum (say the mass of one disk from another's radius) breaks it at once.
pub fn bidisperse_momentum_is_conserved_to_round_off(backend: Backend) {
    let mut case = psc_lbm::case::Case::parse(CASE).unwrap();
    let spec = case.particles.as_mut().unwrap();
    spec.placed[1].diameter = Some(0.008);
    spec.placed[1].density = Some(8000.0);
    // the same half-cell gap to disk 0 as with one size
    spec.placed[1].x[0] = 0.0405;
    spec.placed[2].diameter = Some(0.016);
    spec.placed[2].density = Some(6000.0);
    conserved(backend, case, "three sizes");
}

fn conserved(backend: Backend, case: psc_lbm::case::Case, what: &str) {
    let mut sim = Sim::on(backend, case, |_| {});
    let p0 = sim.particles();
    let (m0, j0) = sim.fluid_moments();
    let start = particle_momentum(&p0);
    let total0 = [j0[0] + start[0], j0[1] + start[1]];
    let scale = total0[0].hypot(total0[1]);
    assert!(
        scale > 1.0,
        "the test needs a sizeable initial momentum: {total0:?}"
    );
    let mut worst: f64 = 0.0;
    let mut worst_mass: f64 = 0.0;
    let mut min_gap = f64::INFINITY;
    let mut max_fluid: f64 = 0.0;
    for s in 1..=sim.units.steps {
        sim.step(s % 50 == 0);
        let p = sim.particles();
        let (m, j) = sim.fluid_moments();
        let pp = particle_momentum(&p);
        let err = (j[0] + pp[0] - total0[0]).hypot(j[1] + pp[1] - total0[1]) / scale;
        worst = worst.max(err);
        worst_mass = worst_mass.max(((m - m0) / m0).abs());
        max_fluid = max_fluid.max(j[0].hypot(j[1]) / scale);
        let d = (p.x[1][0] - p.x[0][0]).hypot(p.x[1][1] - p.x[0][1]);
        min_gap = min_gap.min(d - p.radius[0] - p.radius[1]);
    }
    let p = sim.particles();
    eprintln!(
        "momentum, {what} ({backend:?}): P0 = {total0:?}, worst |dP|/|P0| = {worst:.2e}, worst |dM|/M = {worst_mass:.2e}, \
         max |P_fluid|/|P0| = {max_fluid:.3}, min gap {min_gap:.3} cells, final v {:?}",
        p.v
    );
    // The exchange must really have happened (else the test proves nothing): the
    // fluid carries a good part of the momentum, and disks 0 and 1 touched.
    assert!(
        max_fluid > 0.2,
        "fluid took only {max_fluid} of the momentum"
    );
    assert!(min_gap < 0.0, "disks 0 and 1 never touched (gap {min_gap})");
    // Tolerance 1e-12 relative to |P0| (measured: 2.5e-14 after 300 steps). The
    // scheme conserves momentum exactly in exact arithmetic, so only round-off
    // remains: about one ulp (1e-16 of |f| < 0.5) per population and cell per
    // step. In the quiescent part of the box every cell rounds alike, so the
    // error grows linearly, ~1e-16 |P0| per step here, 3e-14 after 300 steps;
    // 1e-12 leaves a factor 30 while any real mismatch of the exchange (a
    // missing Guo half-force, the force of the wrong step, a sign) would be of
    // the order of the per-step PSC force, ~1e-3 of |P0| at the first steps.
    assert!(worst < 1e-12, "momentum drifts: {worst:e} of |P0|");
    // Mass: streaming, collision and Omega_s (sum_i Omega_s,i = 0) all conserve
    // sum_i f_i exactly; the same round-off argument (measured 1.9e-14).
    assert!(worst_mass < 1e-12, "mass drifts: {worst_mass:e}");
}

/// The same box with a uniform body force F on the fluid (set in lattice units
/// on the engine's parameters). docs/DESIGN.md: a covered cell collides as
/// f* = f + (1 - B) [fluid collision incl. Guo forcing] + sum_s B_s Omega_s, and
/// the particle of slot s is given -sum_i B_s Omega_s,i c_i + B_s F. The fluid
/// collision adds exactly F to a cell's momentum, so the fluid gets
/// (1 - B) F; Omega_s moves momentum between fluid and particle only (the
/// half-force shift inside Omega_s, whose velocity is u = (j + F/2) / rho, is
/// given back to the fluid by the particle, not created); the solid part B_s F
/// goes to the particle, as a pressure gradient's force on its volume would.
/// So fluid plus particles must gain exactly F per cell, F n over the box, per
/// step. Disks apart (no shared cells), two-way (no contacts).
pub fn body_force_adds_exactly_f_per_cell_to_fluid_plus_particles(backend: Backend) {
    let mut case = psc_lbm::case::Case::parse(CASE).unwrap();
    let spec = case.particles.as_mut().unwrap();
    spec.coupling = psc_lbm::case::Coupling::TwoWay;
    spec.placed.truncate(2);
    spec.placed[1].x = vec![0.065, 0.040]; // 23 cells from disk 0: no shared cell
    let force = [2.0e-5, -1.0e-5];
    let mut sim = Sim::on(backend, case, |init| {
        init.params.force_x = force[0];
        init.params.force_y = force[1];
    });
    let n = (sim.units.nx * sim.units.ny) as f64;
    let tau = sim.params().tau;
    let weight = |eps: f64| eps * (tau - 0.5) / ((1.0 - eps) + (tau - 0.5));
    let moments = |sim: &mut Sim| {
        let (_, j) = sim.fluid_moments();
        (j, particle_momentum(&sim.particles()))
    };
    let (mut fluid, mut part) = moments(&mut sim);
    let mut worst: f64 = 0.0;
    let mut solid = 0.0;
    let mut covered = 0;
    let mut particle_share: f64 = 0.0;
    for _ in 0..100 {
        sim.step(false);
        let eps = sim.engine.solid_fraction().unwrap();
        solid = eps.iter().map(|&e| weight(e)).sum::<f64>();
        covered = eps.iter().filter(|&&e| e > 0.0).count();
        let (j, pp) = moments(&mut sim);
        for d in 0..2 {
            let gain = (j[d] - fluid[d]) + (pp[d] - part[d]);
            worst = worst.max((gain - force[d] * n).abs() / (force[d].abs() * n));
        }
        particle_share = particle_share.max(((pp[0] - part[0]) / (force[0] * n)).abs());
        (fluid, part) = (j, pp);
    }
    eprintln!(
        "body force ({backend:?}): per-step momentum gain of fluid plus particles matches F n to {worst:.2e} \
         (relative); sum B = {solid:.3} over {covered} covered of {n} cells; largest particle share of a step's gain {particle_share:.3}"
    );
    // The particles do take part in the budget (else the test proves nothing):
    // in some steps their momentum changes by more than F n (measured 17 F n,
    // the impulsive start of the thrown disks).
    assert!(
        particle_share > 1.0,
        "particles gained at most {particle_share:e} of F n in a step"
    );
    // Tolerance 1e-8 relative to the per-step gain |F_d| n = 0.12, 0.06 (measured
    // 2.6e-12): the gain is the difference of two totals of size ~18 (|P| read
    // to ~1e-15 relative, see above), so round-off alone allows
    // ~2e-14 / 0.1 ~ 1e-13 per step; the alternatives it tells apart differ by
    // F sum B = 3.4 % of the gain (the body force on the fluid fraction only,
    // the operator before the particles got B_s F) or F/2 per covered cell
    // (2.3 %).
    assert!(worst < 1e-8, "per-step momentum gain off by {worst:e}");
}
