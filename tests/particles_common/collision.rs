//! Acceptance item 4, through the whole engine step: a head-on collision of two
//! disks run by an engine (PSC coupling on, fluid at rest, DEM contacts from
//! the case), against the linear spring-dashpot solution that the unit tests in
//! src/particles/dem.rs check on the bare `Dem`: contact time
//! t_c = pi / sqrt(k / m_eff - (gamma / 2 m_eff)^2) and restitution e (e.g.
//! Schwager & Poeschel 2007, Phys. Rev. E 75:051304). What this adds to the unit
//! tests: the case's DEM keys reach the engine (stiffness_lattice,
//! restitution, substeps), four-way coupling turns the particle contacts on and
//! two-way leaves them off. The disks are 1e5 times denser than the fluid so
//! that the hydrodynamic forces (lubrication in the closing gap, drag) do not
//! disturb the dry collision: at a density ratio of 1000 they already take 2 %
//! of the approach speed and 3 % off the restitution (wet restitution, real
//! physics, but not what this test checks); at 1e5 they change the velocities
//! by ~1e-4.
//!
//! Run on the CPU by tests/particles_dem.rs and on the GPU (f32) by
//! tests/cuda_parity.rs.

use super::{Backend, Sim};
use psc_lbm::case::{Case, Coupling};
use std::f64::consts::PI;

/// Periodic box 128 x 64 (dx = 1 mm, tau 0.8 -> dt = 0.1 s), fluid at rest, two
/// disks of radius 4 cells 2 cells apart approaching at 0.01 (lattice) each.
const CASE: &str = r#"
title = "Head-on collision of two heavy disks through the engine"
[physical]
width = 0.064
length = 0.128
velocity = 0.0
velocity_kind = "max"
viscosity = 1.0e-6
density = 1000.0
[numerical]
cells_across = 64
tau = 0.8
boundary_x = "periodic"
boundary_y = "periodic"
initial = "rest"
steps = 250
[particles]
coupling = "four-way"
diameter = 0.008
density = 1.0e8
fraction_method = "exact"
# the weighting of the measured numbers (docs/VALIDATION.md section 5.4)
psc_weight = "noble"
substeps = 10
stiffness_lattice = 1.0
restitution = 0.7
[[particles.placed]]
x = [0.060, 0.032]
v = [1.0e-4, 0.0]
[[particles.placed]]
x = [0.070, 0.032]
v = [-1.0e-4, 0.0]
"#;

/// Runs the collision; returns (gaps after each step, velocities before contact
/// and at the end, expected contact time, restitution). `second`: the second
/// disk's diameter (m) and density (kg/m^3), else the first's.
fn collide(
    coupling: Coupling,
    backend: Backend,
    second: Option<(f64, f64)>,
) -> (Vec<f64>, [f64; 2], [f64; 2], f64, f64) {
    let mut case = Case::parse(CASE).unwrap();
    let spec = case.particles.as_mut().unwrap();
    spec.coupling = coupling;
    let (m0, m1) = masses(second);
    if let Some((d, rho)) = second {
        // keep the 2-cell gap: centre at 0.060 + 0.004 + d / 2 + 0.002
        let b = &mut spec.placed[1];
        b.diameter = Some(d);
        b.density = Some(rho);
        b.x[0] = 0.066 + 0.5 * d;
    }
    // k so that the undamped contact lasts 25 steps: k = m_eff (pi / 25)^2
    let m_eff = m0 * m1 / (m0 + m1);
    let k = m_eff * (PI / 25.0f64).powi(2);
    spec.stiffness_lattice = Some(k);
    let e: f64 = spec.restitution.unwrap();
    let gamma = -2.0 * e.ln() * (m_eff * k).sqrt() / (PI * PI + e.ln().powi(2)).sqrt();
    let tc = PI / (k / m_eff - (gamma / (2.0 * m_eff)).powi(2)).sqrt();
    let mut sim = Sim::on(backend, case, |_| {});
    let gap =
        |p: &psc_lbm::particles::dem::Particles| p.x[1][0] - p.x[0][0] - p.radius[0] - p.radius[1];
    let mut gaps = vec![gap(&sim.particles())];
    let mut before = [0.0; 2];
    let mut touched = false;
    for s in 0..sim.units.steps {
        sim.step(s % 50 == 49);
        let p = sim.particles();
        let g = gap(&p);
        touched |= g <= 0.0;
        if !touched {
            before = [p.v[0][0], p.v[1][0]];
        }
        gaps.push(g);
    }
    let p = sim.particles();
    (gaps, before, [p.v[0][0], p.v[1][0]], tc, e)
}

/// Lattice masses of the two disks (dx = 1 mm, fluid density 1000 kg/m^3).
fn masses(second: Option<(f64, f64)>) -> (f64, f64) {
    let m = |d_m: f64, rho: f64| rho / 1000.0 * PI * (0.5 * d_m / 1.0e-3).powi(2);
    let m0 = m(0.008, 1.0e8);
    (m0, second.map_or(m0, |(d, rho)| m(d, rho)))
}

/// Crossing times of the gap through 0, by linear interpolation between steps.
fn crossings(gap: &[f64]) -> Option<(f64, f64)> {
    let cross = |k: usize| k as f64 + gap[k] / (gap[k] - gap[k + 1]);
    let tin = (0..gap.len() - 1).find(|&k| gap[k] > 0.0 && gap[k + 1] <= 0.0)?;
    let tout = (tin + 1..gap.len() - 1).find(|&k| gap[k] <= 0.0 && gap[k + 1] > 0.0)?;
    Some((cross(tin), cross(tout)))
}

pub fn four_way_collision_through_the_engine_matches_the_spring_dashpot(backend: Backend) {
    let (gaps, before, after, tc, e) = collide(Coupling::FourWay, backend, None);
    let (tin, tout) = crossings(&gaps).expect("the disks must touch and separate");
    let e_meas = -(after[1] - after[0]) / (before[1] - before[0]);
    eprintln!(
        "engine collision ({backend:?}): t_c = {:.3} steps (expected {tc:.3}), e = {e_meas:.4} (expected {e}), \
         approach speed {:.5} (thrown at 0.02), max overlap {:.3} cells",
        tout - tin,
        before[0] - before[1],
        -gaps.iter().cloned().fold(f64::INFINITY, f64::min)
    );
    // 1 %, as the bare-DEM unit tests (sub-step and sampling errors ~1e-3 of
    // t_c, see src/particles/dem.rs) plus the hydrodynamic impulse (~1e-4).
    assert!(((tout - tin) / tc - 1.0).abs() < 0.01, "t_c {}", tout - tin);
    assert!((e_meas / e - 1.0).abs() < 0.01, "e {e_meas}");
    // momentum of the pair: equal masses, so v0 + v1 changes only by the
    // hydrodynamic impulse, equal and opposite by symmetry (round-off)
    assert!((after[0] + after[1]).abs() < 1e-3 * (before[0] - before[1]));
}

pub fn two_way_coupling_has_no_particle_contacts(backend: Backend) {
    let (gaps, before, after, _, _) = collide(Coupling::TwoWay, backend, None);
    let min = gaps.iter().cloned().fold(f64::INFINITY, f64::min);
    eprintln!(
        "two-way ({backend:?}): deepest overlap {:.2} cells, v {before:?} -> {after:?}",
        -min
    );
    // The disks run into each other unhindered: overlap 3 cells by the end,
    // where the four-way contact stops them at 0.13, and they still approach.
    // (At a density ratio of 1000 instead of 1e5 they lose ~15 % of their
    // speed while interpenetrating: two solid velocities fight over the
    // shared cells, an unphysical state only two-way coupling can reach.)
    assert!(min < -2.0, "deepest overlap only {}", -min);
    assert!(after[0] > 0.5 * before[0] && after[1] < 0.5 * before[1]);
}

/// Two disks of different size and density (radius 4 and 6 cells, density
/// ratio 1e5 and 5e4: masses 1.6e5 pi and 1.8e5 pi) in a head-on collision: the
/// contact time of the reduced mass, the restitution of the relative velocity,
/// and each disk's velocity after it from the momentum and restitution of the
/// pair: v0' = v_cm - e m1 / (m0 + m1) (v0 - v1), v1' = v_cm + e m0 / (m0 + m1)
/// (v0 - v1). Tolerances as for equal disks: 1 % on t_c and e (sub-step and
/// sampling), 1e-3 of the approach speed on the momentum and on each velocity
/// (the hydrodynamic impulse, ~1e-4).
pub fn bidisperse_collision_through_the_engine_matches_the_spring_dashpot(backend: Backend) {
    let second = Some((0.012, 5.0e7));
    let (m0, m1) = masses(second);
    let (gaps, before, after, tc, e) = collide(Coupling::FourWay, backend, second);
    let (tin, tout) = crossings(&gaps).expect("the disks must touch and separate");
    let approach = before[0] - before[1];
    let e_meas = (after[1] - after[0]) / approach;
    let v_cm = (m0 * before[0] + m1 * before[1]) / (m0 + m1);
    let want = [
        v_cm - e * m1 / (m0 + m1) * approach,
        v_cm + e * m0 / (m0 + m1) * approach,
    ];
    eprintln!(
        "bidisperse collision ({backend:?}): t_c = {:.3} steps (expected {tc:.3}), e = {e_meas:.4} (expected {e}), \
         v after {after:?} (expected {want:?}), momentum {:.3e} -> {:.3e}",
        tout - tin,
        m0 * before[0] + m1 * before[1],
        m0 * after[0] + m1 * after[1]
    );
    assert!(((tout - tin) / tc - 1.0).abs() < 0.01, "t_c {}", tout - tin);
    assert!((e_meas / e - 1.0).abs() < 0.01, "e {e_meas}");
    let dp = (m0 * (after[0] - before[0]) + m1 * (after[1] - before[1])) / (m0 + m1);
    assert!(dp.abs() < 1e-3 * approach, "momentum changed by {dp:e}");
    for k in 0..2 {
        assert!(
            (after[k] - want[k]).abs() < 1e-3 * approach,
            "disk {k}: {} vs {}",
            after[k],
            want[k]
        );
    }
}
