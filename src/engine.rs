//! The backend trait. Physics decisions (what to run, in which order, with which
//! parameters) live above it, in `model` and `sim`; an engine only executes them.
//! Two engines of the same shape implement it: `cpu::CpuEngine` (f64 reference)
//! and `cuda::CudaEngine`. Every method that runs a kernel has the kernel's name.

use crate::params::LbmParams;
use crate::particles::dem::{DemParams, Particles};
use crate::particles::ParticleModel;
use anyhow::Result;

/// Everything an engine needs to start: lattice parameters, the initial
/// post-collision distributions and, optionally, particles.
#[derive(Clone)]
pub struct EngineInit {
    pub params: LbmParams,
    /// 9 n post-collision populations, SoA (docs/DESIGN.md).
    pub f: Vec<f64>,
    pub particles: Option<ParticleInit>,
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

/// (rho, ux, uy) at `cells` of host fields (`u` interleaved): the CPU twin of the
/// `sample_macro` kernel.
pub fn sample_fields(rho: &[f64], u: &[f64], cells: &[u64]) -> Vec<[f64; 3]> {
    cells
        .iter()
        .map(|&c| {
            let c = c as usize;
            [rho[c], u[2 * c], u[2 * c + 1]]
        })
        .collect()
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
    /// `substeps` DEM sub-steps (contacts if `contacts`), integrating the particles.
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
    /// DEM state beyond the particles (tangential spring history), flat, for checkpoints.
    fn dem_history(&mut self) -> Result<Vec<f64>>;
    /// The post-collision populations as f64 (for checkpoints and parity tests).
    fn f(&mut self) -> Result<Vec<f64>>;
}
