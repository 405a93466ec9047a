//! The backend trait. Physics decisions (what to run, in which order, with which
//! parameters) live above it, in `model` and `sim`; an engine only executes them.
//! Two engines of the same shape implement it: `cpu::CpuEngine` (f64 reference)
//! and `cuda::CudaEngine`. Every method that runs a kernel has the kernel's name.

use crate::case::Coupling;
use crate::params::LbmParams;
use crate::particles::dem::{DemParams, Particles};
use crate::particles::dem3::{Dem3Params, Domain3, Motion3, Spheres};
use crate::particles::sphere::SphereFractionMethod;
use crate::particles::ParticleModel;
use anyhow::Result;

/// Everything an engine needs to start: lattice parameters, the initial
/// post-collision distributions and, optionally, particles.
#[derive(Clone)]
pub struct EngineInit {
    pub params: LbmParams,
    /// 9 n post-collision populations, SoA (docs/DESIGN.md).
    pub f: Vec<f64>,
    /// Disks on the 2D lattice.
    pub particles: Option<ParticleInit>,
    /// Spheres on the 3D lattice.
    pub spheres: Option<SphereInit>,
}

impl EngineInit {
    /// The frozen fields (rho, u) of one-way coupling, of disks or spheres,
    /// when it has them: what the time loop writes as the fluid and keeps in
    /// checkpoints.
    pub fn frozen(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        match (&self.particles, &self.spheres) {
            (Some(p), _) => p.frozen_rho.clone().zip(p.frozen_u.clone()),
            (_, Some(s)) => s.drag.frozen_rho.clone().zip(s.drag.frozen_u.clone()),
            _ => None,
        }
    }
}

/// Spheres on the 3D lattice and how they are coupled, in lattice units: the
/// 3D twin of [`ParticleInit`].
#[derive(Debug, Clone)]
pub struct SphereInit {
    pub spheres: Spheres,
    pub coupling: Coupling,
    pub method: SphereFractionMethod,
    pub dem: Dem3Params,
    /// DEM tangential history to restore (checkpoint, `Dem3::history`), else empty.
    pub dem_history: Vec<f64>,
    /// The one-way drag (used with `Coupling::OneWay` only).
    pub drag: SphereDrag,
    /// Spheres that leave through the outlet come back at the inlet (x wraps
    /// for them, not for the fluid: `sphere_domain`).
    pub recycle: bool,
}

/// One-way coupling of spheres: the drag law (`particles::drag::drag3`) and the
/// frozen fields it reads (f64, lattice units; `u` interleaved by 3). Without
/// frozen fields the drag reads the engine's last rho and u.
#[derive(Debug, Clone)]
pub struct SphereDrag {
    pub law: crate::case::DragLaw,
    /// C_D of the constant law.
    pub cd: f64,
    /// Lattice kinematic viscosity.
    pub nu: f64,
    pub frozen_u: Option<Vec<f64>>,
    pub frozen_rho: Option<Vec<f64>>,
}

impl Default for SphereDrag {
    fn default() -> Self {
        Self {
            law: crate::case::DragLaw::Constant,
            cd: 1.2,
            nu: 0.0,
            frozen_u: None,
            frozen_rho: None,
        }
    }
}

/// The spheres' box: the lattice's, each axis periodic as the fluid is, and x
/// also when spheres are recycled from the outlet to the inlet.
pub fn sphere_domain(p: &LbmParams, recycle: bool) -> Domain3 {
    let (dims, mut periodic) = crate::cpu::psc3::axes(p);
    periodic[0] |= recycle;
    Domain3 {
        n: dims.map(|v| v as f64),
        periodic,
    }
}

/// Particles and how they are coupled, in lattice units.
#[derive(Clone)]
pub struct ParticleInit {
    pub particles: Particles,
    pub model: ParticleModel,
    pub dem: DemParams,
    /// Frozen fluid velocity (interleaved, lattice units) for one-way coupling.
    pub frozen_u: Option<Vec<f64>>,
    /// Frozen fluid density for one-way coupling.
    pub frozen_rho: Option<Vec<f64>>,
    /// DEM tangential history to restore (checkpoint), else empty.
    pub dem_history: Vec<f64>,
}

/// The first cell found out of range by `check_stability`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unstable {
    pub cell: usize,
    pub rho: f64,
    pub ux: f64,
    pub uy: f64,
}

/// (rho, ux, uy) at `cells` of host fields (`u` interleaved, two components a
/// cell, or three on the 3D lattice): the CPU twin of the `sample_macro` kernel.
pub fn sample_fields(rho: &[f64], u: &[f64], cells: &[u64]) -> Vec<[f64; 3]> {
    let d = u.len() / rho.len().max(1);
    cells
        .iter()
        .map(|&c| {
            let c = c as usize;
            [rho[c], u[d * c], u[d * c + 1]]
        })
        .collect()
}

/// Whether `p` is the 3D lattice (D3Q19: `nz` > 1).
pub fn is_3d(p: &LbmParams) -> bool {
    p.nz > 1
}

/// The velocities of the lattice of `p` (9, or 19 in 3D) and its components (2 or 3).
pub fn lattice_of(p: &LbmParams) -> (usize, usize) {
    if is_3d(p) {
        (crate::lattice3::Q3, 3)
    } else {
        (crate::lattice::Q, 2)
    }
}

/// Disks belong to the 2D lattice and spheres to the 3D one; moving spheres
/// with an inlet need recycling; the 3D lattice has no free-slip walls or
/// absorbing layer yet, refused with what is missing (docs/DESIGN.md, "3D").
pub fn check_3d(init: &EngineInit) -> Result<()> {
    let p = &init.params;
    if !is_3d(p) {
        anyhow::ensure!(
            init.spheres.is_none(),
            "spheres belong to the 3D lattice (nz > 1); this one is 2D"
        );
        return Ok(());
    }
    anyhow::ensure!(
        init.particles.is_none(),
        "the 3D lattice (nz = {}) takes spheres, not disks",
        p.nz
    );
    if let Some(si) = &init.spheres {
        anyhow::ensure!(
            p.boundary_x == crate::params::BOUNDARY_X_PERIODIC
                || si.recycle
                || si.spheres.motion.iter().all(|m| *m == Motion3::Fixed),
            "moving spheres with an inlet and outlet need recycling (SphereInit::recycle): nothing else takes them out at the outlet"
        );
        if si.coupling == Coupling::OneWay {
            let n = crate::cpu::fluid3::cells3(p);
            let d = &si.drag;
            anyhow::ensure!(
                d.frozen_u.as_ref().is_none_or(|u| u.len() == 3 * n)
                    && d.frozen_rho.as_ref().is_none_or(|r| r.len() == n),
                "the frozen fields of one-way spheres must have 3 n and n values (n = {n} cells)"
            );
        }
    }
    anyhow::ensure!(
        p.absorb_cells == 0 && p.slip_bottom == 0 && p.slip_top == 0,
        "the 3D lattice has no absorbing layer and no free-slip walls yet"
    );
    Ok(())
}

pub trait Engine {
    /// Human-readable engine description (backend, device, precision).
    fn describe(&self) -> String;
    /// The lattice parameters the engine runs with.
    fn params(&self) -> &LbmParams;

    /// Maps the particles to the cells they cover (solid fraction, PSC slots).
    fn map_solid_fraction(&mut self) -> Result<()>;
    /// One fluid step: `stream_collide` over all cells, `psc_collide` over the
    /// covered cells (if particles are mapped), swap. Writes rho and u when asked.
    fn stream_collide(&mut self, write_macro: bool) -> Result<()>;
    /// Sums the PSC momentum exchange of each particle's cells into its force and torque.
    fn reduce_particle_forces(&mut self) -> Result<()>;
    /// One-way coupling: the drag law from the frozen flow at each particle.
    fn drag_force(&mut self) -> Result<()>;
    /// `substeps` DEM sub-steps (contacts if `contacts`), integrating the
    /// particles. The stages above run on disks or spheres, whichever the engine holds.
    fn dem_step(&mut self, contacts: bool) -> Result<()>;

    /// rho and u (interleaved) of the last step that wrote them, lattice units.
    fn macro_fields(&mut self) -> Result<(Vec<f64>, Vec<f64>)>;
    /// `sample_macro`: (rho, ux, uy) at the given cells, of the last step that
    /// wrote them; what the probes read, without copying the whole fields.
    fn sample(&mut self, cells: &[u64]) -> Result<Vec<[f64; 3]>>;
    /// First cell whose density lies outside `range` or is not finite, in the
    /// fields of the last step that wrote them.
    fn check_stability(&mut self, range: [f64; 2]) -> Result<Option<Unstable>>;
    /// Solid fraction per cell (sum over slots), of the last mapping.
    fn solid_fraction(&mut self) -> Result<Vec<f64>>;
    /// The particles as they are now (positions, velocities, last forces).
    fn particles(&mut self) -> Result<Option<Particles>>;
    /// The spheres of the 3D lattice as they are now, as `particles`.
    fn spheres(&mut self) -> Result<Option<Spheres>>;
    /// DEM state beyond the particles (tangential spring history), flat, for checkpoints.
    fn dem_history(&mut self) -> Result<Vec<f64>>;
    /// The post-collision populations as f64 (for checkpoints and parity tests).
    fn f(&mut self) -> Result<Vec<f64>>;
}
