//! Helpers shared by the kernel-against-CPU tests (tests/cuda_parity.rs on the
//! card, tests/host_parity.rs with the kernels compiled for the CPU): lattice
//! parameters of every boundary kind, random near-equilibrium populations, the
//! particle set with every mapping situation, the error measures.
#![allow(dead_code)]

use psc_lbm::case::{Coupling, DragLaw};
use psc_lbm::engine::ParticleInit;
use psc_lbm::lattice::{feq, trt_omega_minus, Q, W};
use psc_lbm::params::*;
use psc_lbm::particles::dem::{DemParams, Motion, Particles};
use psc_lbm::particles::geometry::SolidFractionMethod;
use psc_lbm::particles::ParticleModel;

/// ||a - b|| / ||b|| (L2).
pub fn rel_l2(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let (mut num, mut den) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        assert!(x.is_finite(), "non-finite value");
        num += (x - y) * (x - y);
        den += y * y;
    }
    (num / den.max(1e-300)).sqrt()
}

pub fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub fn params(nx: i32, ny: i32, collision: i32, bx: i32, by: i32, force: bool) -> LbmParams {
    let tau = 0.8;
    LbmParams {
        nx,
        ny,
        collision,
        boundary_x: bx,
        boundary_y: by,
        inlet_profile: INLET_PARABOLIC,
        psc_weight: PSC_WEIGHT_NOBLE,
        write_macro: 0,
        slip_bottom: 0,
        slip_top: 0,
        psc_operator: PSC_OPERATOR_NOBLE,
        absorb_cells: 0,
        omega_plus: 1.0 / tau,
        omega_minus: if collision == COLLISION_TRT {
            trt_omega_minus(tau, 3.0 / 16.0)
        } else {
            1.0 / tau
        },
        tau,
        force_x: if force { 1e-5 } else { 0.0 },
        force_y: if force { -2e-6 } else { 0.0 },
        u_inlet: 0.03,
        rho_outlet: 1.0,
        u_wall_bottom: 0.01,
        u_wall_top: -0.02,
        absorb_strength: 0.0,
        absorb_drho_dx: 0.0,
        nz: 1,
        boundary_z: psc_lbm::params::BOUNDARY_Z_PERIODIC,
        force_z: 0.0,
    }
}

/// Random post-collision populations near equilibrium of a random flow.
pub fn random_f(n: usize, seed: u64) -> Vec<f64> {
    let mut r = Rng(seed);
    let mut f = vec![0.0; Q * n];
    for c in 0..n {
        let (rho, ux, uy) = (
            1.0 + 0.02 * (r.next() - 0.5),
            0.05 * (r.next() - 0.5),
            0.05 * (r.next() - 0.5),
        );
        for i in 0..Q {
            f[i * n + c] = feq(i, rho, ux, uy) + 0.002 * W[i] * (r.next() - 0.5);
        }
    }
    f
}

pub fn particle_init(
    p: LbmParams,
    method: SolidFractionMethod,
    coupling: Coupling,
    placed: &[([f64; 2], [f64; 2], f64, f64)],
) -> ParticleInit {
    let mut parts = Particles::default();
    for &(x, v, omega, r) in placed {
        parts.push(x, v, omega, r, 1.5, Motion::Free);
    }
    ParticleInit {
        particles: parts,
        model: ParticleModel {
            coupling,
            method,
            drag: DragLaw::Constant,
            drag_coefficient: 1.2,
            nu_lb: (p.tau - 0.5) / 3.0,
            wrap_x: p.boundary_x == BOUNDARY_X_PERIODIC,
        },
        dem: DemParams {
            stiffness: 0.05,
            restitution: Some(0.8),
            tangential_stiffness: 0.02,
            friction: 0.3,
            walls: p.boundary_y == BOUNDARY_Y_WALLS,
            wall_velocity: [0.0; 2],
            gravity: [0.0, 0.0],
            buoyancy: true,
            skin: 2.0,
            substeps: 10,
        },
        frozen_u: None,
        frozen_rho: None,
        dem_history: vec![],
    }
}

/// Disks in a 90 x 40 box: one crossing x = 0 (periodic), one at a wall, three
/// nearly touching (cells with three candidates: the overflow rule), spinning.
pub fn disks() -> Vec<([f64; 2], [f64; 2], f64, f64)> {
    vec![
        ([1.3, 20.2], [0.01, 0.002], 0.001, 4.3),
        ([30.25, 4.6], [0.02, -0.001], -0.002, 3.9),
        ([55.0, 20.0], [0.015, 0.0], 0.0, 5.0),
        ([64.7, 20.3], [-0.01, 0.003], 0.003, 4.6),
        ([59.6, 28.4], [0.0, -0.01], 0.0015, 4.2),
        ([75.5, 33.1], [0.005, 0.0], 0.0, 2.6),
    ]
}

/// Values in short scientific notation: "[1.2e-15, ...]".
pub fn sci(v: &[f64]) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x:.2e}")).collect();
    format!("[{}]", s.join(", "))
}

/// Largest distance between corresponding points.
pub fn max_dist(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

/// `count` disks in rows of `per_row` at `pitch` from (4, 4), jittered by up to a
/// cell, radii 2.5-3.5, random velocities up to `speed` / 2 and spins (seeded).
pub fn disk_rows(
    seed: u64,
    count: usize,
    per_row: usize,
    pitch: [f64; 2],
    speed: f64,
) -> Vec<([f64; 2], [f64; 2], f64, f64)> {
    let mut r = Rng(seed);
    (0..count)
        .map(|k| {
            let (cx, cy) = (
                4.0 + pitch[0] * (k % per_row) as f64 + r.next(),
                4.0 + pitch[1] * (k / per_row) as f64 + r.next(),
            );
            (
                [cx, cy],
                [speed * (r.next() - 0.5), speed * (r.next() - 0.5)],
                0.01 * (r.next() - 0.5),
                2.5 + r.next(),
            )
        })
        .collect()
}

/// 40 four-way disks settling under gravity in rows, stiff springs, held
/// hydrodynamic forces and torques: the DEM comparison set.
pub fn settling_disks(p: LbmParams) -> ParticleInit {
    let placed = disk_rows(99, 40, 8, [7.5, 8.0], 0.02);
    let mut pi = particle_init(p, SolidFractionMethod::Exact, Coupling::FourWay, &placed);
    pi.dem.gravity = [0.0, -2e-4];
    pi.dem.stiffness = 0.2;
    for k in 0..pi.particles.len() {
        pi.particles.force[k] = [1e-4 * (k as f64 - 20.0), 0.0];
        pi.particles.torque[k] = 1e-5;
    }
    pi
}

/// Free-slip walls on either or both sides, periodic and inlet-outlet x, both
/// operators, with the body force and a moving no-slip wall where there is one
/// (37 x 23: not a multiple of any block size).
pub fn slip_params() -> Vec<LbmParams> {
    let mut v = Vec::new();
    for (sb, st) in [(1, 0), (0, 1), (1, 1)] {
        for bx in [BOUNDARY_X_PERIODIC, BOUNDARY_X_INLET_OUTLET] {
            for col in [COLLISION_BGK, COLLISION_TRT] {
                let mut p = params(37, 23, col, bx, BOUNDARY_Y_WALLS, true);
                p.slip_bottom = sb;
                p.slip_top = st;
                p.inlet_profile = INLET_UNIFORM;
                p.u_wall_top = 0.01;
                p.write_macro = 1;
                v.push(p);
            }
        }
    }
    v
}

/// One stream_collide of the CPU reference: (f, rho, u).
pub fn cpu_step(p: &LbmParams, f: &[f64]) -> [Vec<f64>; 3] {
    let n = (p.nx * p.ny) as usize;
    let mut g = vec![0.0; Q * n];
    let (mut rho, mut u) = (vec![0.0; n], vec![0.0; 2 * n]);
    let out = psc_lbm::cpu::fluid::Macro {
        rho: &mut rho,
        u: &mut u,
    };
    psc_lbm::cpu::fluid::stream_collide(p, f, &mut g, Some(out));
    [g, rho, u]
}
