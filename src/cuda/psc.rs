//! PSC stage of the CUDA engine and its particle side (`GpuParticles`): the PSC
//! mapping, collision and force reduction (kernels/psc.cu; CPU twin cpu::psc).
//! The DEM (cuda::dem) and the one-way drag (cuda::drag) run through the
//! launcher too (default: the state stays there and the host copy is refreshed
//! only when asked for) or, with `CudaOptions::host_dem`, on the host with the
//! CPU reference code (`particles::dem::Dem`, `particles::drag`): then the
//! kernels read the host particles as `ParticleState` before each mapping and
//! the reduced forces come back every step.
//!
//! The PSC kernels' arguments, `PscArgs` (kernels/params.h), are filled here
//! ([`PscBuffers::args`]) with the launcher's addresses.
use super::dem::GpuDem;
use super::engine::{CudaEngine, CudaOptions};
use super::launch::{arg, Kernel, Lane, Launcher};
use super::Real;
use crate::cpu::particle_states;
use crate::engine::ParticleInit;
use crate::params::{
    LbmParams, ParticleState, PscArgs, SphereState, BOUNDARY_X_PERIODIC, FRACTION_EXACT,
    FRACTION_POLYGON, FRACTION_POLYGON_SECTORS, FRACTION_SUPERSAMPLE, KERNEL_MAP_SOLID_FRACTION,
    KERNEL_PSC_CLEAR, KERNEL_PSC_COLLIDE, KERNEL_PSC_COLLIDE_CELLS, KERNEL_PSC_FINALIZE,
    KERNEL_PSC_FINALIZE_CELLS, KERNEL_REDUCE_PARTICLE_FORCES, KERNEL_STREAM_COLLIDE_PSC, PSC_SLOTS,
};
use crate::particles::dem::{Dem, Domain, Particles};
use crate::particles::geometry::SolidFractionMethod;
use crate::particles::ParticleModel;
use anyhow::{bail, Result};
use cudarc::driver::LaunchConfig;

pub(super) const SLOTS: usize = PSC_SLOTS as usize;
/// Capacity of the list of third and further particles reaching a cell.
pub(crate) const OVERFLOW_CAP: usize = 1 << 16;
/// Largest polygon the kernels clip (kernels/psc.cu PSC_MAX_SIDES).
const MAX_SIDES: u32 = 128;
/// Most threads per block of the per-particle kernels (kernels/params.h).
const PART_THREADS: u32 = crate::params::PART_THREADS as u32;
/// From this fraction of the lattice covered by disks the engine fuses the PSC
/// pass into the fluid kernel (CudaOptions::fused_psc): at 10 and 20 % the
/// fused step is 9-16 % faster on the H100 and 3-13 % on the H200, at 5 %
/// equal on the H100 and 6 % slower on the H200.
const FUSED_PSC_FROM: f64 = 0.075;
/// From this fraction of the lattice covered by disks the engine finalizes the
/// mapping over the lattice and runs `psc_collide` over the covered cells in
/// lattice order (CudaOptions::psc_cells); below it box by box.
const PSC_CELLS_FROM: f64 = 0.025;

/// The disks' area pi r^2, summed.
fn solid_area(p: &Particles) -> f64 {
    p.radius.iter().map(|r| std::f64::consts::PI * r * r).sum()
}

/// From this many particles `map_solid_fraction` runs in blocks of one warp
/// (CudaOptions::map_warps): 5 % faster at 10 %, 6 % at 20 % on the H200, 16 %
/// slower for the paper's 64 particles.
const MAP_WARPS_FROM: usize = 1024;

/// Threads per block of the per-particle kernels (one block per particle, one
/// thread per cell of its box): the box of the largest particle, as a power of
/// two from 32 to PART_THREADS (larger boxes loop). A 5-cell disk's box has at
/// most 7 x 7 cells: 64 threads, not 256 idle ones.
fn part_threads(p: &Particles) -> u32 {
    let rmax = p.radius.iter().copied().fold(0.0f64, f64::max);
    let side = box_side(rmax) as u32;
    (side * side).next_power_of_two().clamp(32, PART_THREADS)
}

/// Cells along a side of the largest box of a disk of radius `r`
/// (kernels/psc.cu disk_box: at most floor(2 r) + 2).
fn box_side(r: f64) -> usize {
    (2.0 * r).ceil().clamp(0.0, 1e4) as usize + 2
}

/// A thread per covered cell (psc_collide3: grid-stride over the mapping's
/// list of at most `cells`).
/// `psc_finalize_cells` over a lattice of `cells` (particle lane), disks and
/// spheres: blocks of LIST_THREADS, a chunk of LIST_ROUNDS rounds of
/// LIST_THREADS cells each (kernels/params.h), grid-stride beyond 8192 blocks.
pub(super) fn finalize_cells<T: Real, L: Launcher>(l: &L, a: &PscArgs, cells: usize) -> Result<()> {
    use crate::params::{LIST_ROUNDS, LIST_THREADS};
    let chunk = (LIST_THREADS * LIST_ROUNDS) as usize;
    let cfg = LaunchConfig {
        grid_dim: (cells.div_ceil(chunk).clamp(1, 8192) as u32, 1, 1),
        block_dim: (LIST_THREADS as u32, 1, 1),
        shared_mem_bytes: 0,
    };
    // SAFETY: (PscArgs), the addresses of the caller's PSC buffers
    unsafe {
        l.launch(
            Lane::Particles,
            Kernel::of::<T>(KERNEL_PSC_FINALIZE_CELLS),
            cfg,
            &mut [arg(a)],
        )
    }
}

pub(super) fn per_covered_cell(cells: usize) -> LaunchConfig {
    LaunchConfig {
        grid_dim: (cells.div_ceil(256).clamp(1, 4096) as u32, 1, 1),
        block_dim: (256, 1, 1),
        shared_mem_bytes: 0,
    }
}

/// The kernels' (method, argument) of a solid-fraction method. Polygons:
/// FRACTION_POLYGON_SECTORS, the Green form over the sectors a cell spans
/// (kernels/psc.cu), equal to the CPU's to round-off; FRACTION_POLYGON
/// (`polygon_mirror`) the CPU's own clipping.
pub(crate) fn kernel_method(
    method: SolidFractionMethod,
    polygon_mirror: bool,
) -> Result<(i32, u32)> {
    Ok(match method {
        SolidFractionMethod::Exact => (FRACTION_EXACT, 0),
        SolidFractionMethod::Polygon { sides } => {
            if sides > MAX_SIDES {
                bail!(
                    "particles.polygon_sides = {sides}: the CUDA engine clips polygons of at most {MAX_SIDES} sides"
                );
            }
            (
                if polygon_mirror {
                    FRACTION_POLYGON
                } else {
                    FRACTION_POLYGON_SECTORS
                },
                sides,
            )
        }
        SolidFractionMethod::Supersample { n } => (FRACTION_SUPERSAMPLE, n),
    })
}

/// The buffers of the PSC kernels (kernels/params.h `PscArgs`) of launcher `L`,
/// with T the lattice precision.
pub struct PscBuffers<L: Launcher, T: Real> {
    /// Particle states the mapping and the collision read (np; spheres: 1, unused).
    pub state: L::Buf<ParticleState>,
    /// Sphere states (np; disks: 1, unused).
    pub sphere: L::Buf<SphereState>,
    /// Each particle's box, two int4 ((x0, y0, z0, width), (height, depth, 0, 0)),
    /// written by the mapping.
    pub bbox: L::Buf<[i32; 4]>,
    pub raw_count: L::Buf<u32>,
    pub raw_pid: L::Buf<u32>,
    pub raw_eps: L::Buf<T>,
    /// [0]: entries of the mapping being built; [1]: of the last finished one;
    /// [2]: the cells it covered (spheres: `covered`).
    pub ovf_n: L::Buf<u32>,
    pub ovf_cell: L::Buf<u32>,
    pub ovf_pid: L::Buf<u32>,
    pub ovf_eps: L::Buf<T>,
    /// Final slots (the CPU's `PscMap::count`, `pid`, `eps`).
    pub count: L::Buf<u8>,
    pub pid: L::Buf<u32>,
    pub eps: L::Buf<T>,
    pub slot_force: L::Buf<T>,
    /// Per-particle force (2 np; spheres 3 np) and torque (np; spheres 3 np)
    /// after the reduction.
    pub force: L::Buf<f64>,
    pub torque: L::Buf<f64>,
    /// Spheres: the cells the last mapping covered (psc_finalize's list,
    /// psc_collide3's cells); disks: one word, unused.
    pub covered: L::Buf<u32>,
    /// (cos, sin) of the polygon's vertex angles (2 sides; else 2, unused).
    pub poly: L::Buf<f64>,
    poly_inner: f64,
    spheres: bool,
}

impl<L: Launcher, T: Real> PscBuffers<L, T> {
    /// Zeros for `np` disks (or `spheres`) on a lattice of `n` cells, with the
    /// kernels' solid-fraction `method` ([`kernel_method`]).
    pub fn new(s: &L, n: usize, np: usize, spheres: bool, method: (i32, u32)) -> Result<Self> {
        let m = "PSC map";
        let sides = match method.0 {
            FRACTION_POLYGON | FRACTION_POLYGON_SECTORS => method.1.max(3),
            _ => 1,
        };
        // geometry::polygon_vertices' angles: the kernels' vertices are the CPU's
        let dphi = 2.0 * std::f64::consts::PI / f64::from(sides);
        let poly: Vec<f64> = (0..sides)
            .flat_map(|k| {
                let (sn, cs) = (dphi * f64::from(k)).sin_cos();
                [cs, sn]
            })
            .collect();
        let mut pb = s.zeros(poly.len(), m)?;
        s.write(Lane::Fluid, &poly, &mut pb, m)?;
        // values per slot and per particle's force and torque
        let (k, nf, nt) = if spheres { (6, 3, 3) } else { (3, 2, 1) };
        let (nd, ns) = if spheres { (1, np) } else { (np, 1) };
        Ok(Self {
            state: s.zeros(nd, "particles")?,
            sphere: s.zeros(ns, "particles")?,
            bbox: s.zeros(2 * np, "particles")?,
            raw_count: s.zeros(n, m)?,
            raw_pid: s.zeros(SLOTS * n, m)?,
            raw_eps: s.zeros(SLOTS * n, m)?,
            ovf_n: s.zeros(3, m)?,
            ovf_cell: s.zeros(OVERFLOW_CAP, m)?,
            ovf_pid: s.zeros(OVERFLOW_CAP, m)?,
            ovf_eps: s.zeros(OVERFLOW_CAP, m)?,
            count: s.zeros(n, m)?,
            pid: s.zeros(SLOTS * n, m)?,
            eps: s.zeros(SLOTS * n, m)?,
            slot_force: s.zeros(k * SLOTS * n, "PSC forces")?,
            force: s.zeros(nf * np, "particle forces")?,
            torque: s.zeros(nt * np, "particle forces")?,
            covered: s.zeros(n, m)?,
            poly: pb,
            poly_inner: (std::f64::consts::PI / f64::from(sides.max(3))).cos(),
            spheres,
        })
    }

    /// The PSC kernels' arguments: the addresses of these buffers, `np`
    /// particles on the lattice of `p`, the kernels' solid-fraction `method`
    /// ([`kernel_method`]) and which axes the particles wrap along. The per-particle
    /// sums go to `sums` (force, torque addresses: the device DEM's held
    /// hydrodynamic force) where given, else to `force` and `torque`.
    pub fn args(
        &self,
        s: &L,
        p: &LbmParams,
        np: usize,
        method: (i32, u32),
        periodic: [bool; 3],
        sums: Option<(u64, u64)>,
    ) -> PscArgs {
        let (force, torque) = sums.unwrap_or_else(|| (s.addr(&self.force), s.addr(&self.torque)));
        PscArgs {
            state: s.addr(&self.state),
            sphere: s.addr(&self.sphere),
            bbox: s.addr(&self.bbox),
            raw_count: s.addr(&self.raw_count),
            raw_pid: s.addr(&self.raw_pid),
            raw_eps: s.addr(&self.raw_eps),
            ovf_n: s.addr(&self.ovf_n),
            ovf_cell: s.addr(&self.ovf_cell),
            ovf_pid: s.addr(&self.ovf_pid),
            ovf_eps: s.addr(&self.ovf_eps),
            count: s.addr(&self.count),
            pid: s.addr(&self.pid),
            eps: s.addr(&self.eps),
            slot_force: s.addr(&self.slot_force),
            force,
            torque,
            covered: s.addr(&self.covered),
            poly: s.addr(&self.poly),
            poly_inner: self.poly_inner,
            np: np as i32,
            nx: p.nx,
            ny: p.ny,
            nz: p.nz,
            periodic: periodic[0] as i32,
            periodic_y: periodic[1] as i32,
            periodic_z: periodic[2] as i32,
            method: method.0,
            method_arg: method.1,
            ovf_cap: OVERFLOW_CAP as u32,
            list_covered: i32::from(self.spheres),
        }
    }
}

/// The slots of a mapping (`CudaEngine::psc_slots`): per cell the number of
/// particles (at most PSC_SLOTS), their indices and solid fractions, and the
/// entries of third and further particles (the overflow list).
#[derive(Debug, Clone, PartialEq)]
pub struct PscSlots {
    pub count: Vec<u8>,
    pub pid: Vec<u32>,
    pub eps: Vec<f64>,
    pub overflow_entries: usize,
}

pub(crate) struct GpuParticles<T: Real, L: Launcher> {
    pub particles: Particles,
    pub model: ParticleModel,
    pub dem: Dem,
    pub frozen_u: Option<Vec<f64>>,
    pub frozen_rho: Option<Vec<f64>>,
    states: Vec<ParticleState>,
    /// The PSC buffers.
    pub(super) b: PscBuffers<L, T>,
    /// The PSC kernels' arguments (the addresses of `b`, or of the kernel DEM's
    /// hydrodynamic force for the sums).
    args: PscArgs,
    /// Threads per block of the per-particle kernels (`part_threads`).
    threads: u32,
    /// Threads per block of `map_solid_fraction`: `threads`, or one warp
    /// (CudaOptions::map_warps).
    map_threads: u32,
    mapped: bool,
    /// The raw slots are all clear (reduce_particle_forces cleared them after the
    /// last mapping, or none was done): the next mapping needs no psc_clear.
    raw_clean: bool,
    /// The DEM of the kernels (None: the CPU's, `CudaOptions::host_dem`).
    pub(super) gpu: Option<GpuDem<L>>,
    /// The host copy of the particles is older than the device state.
    pub(super) host_stale: bool,
    /// CudaOptions::fused_psc.
    fused: bool,
    /// The mapping finalized over the lattice, the covered cells listed in
    /// lattice order (`psc_finalize_cells`) and `psc_collide` over them
    /// (`psc_collide_cells`; CudaOptions::psc_cells).
    cells: bool,
    /// Cells of the lattice.
    n: usize,
}

impl<T: Real, L: Launcher> GpuParticles<T, L> {
    pub fn bytes_needed(n: usize, np: usize) -> usize {
        let t = std::mem::size_of::<T>();
        n * (4 + 4 * SLOTS + t * SLOTS + 1 + 4 * SLOTS + t * SLOTS + 3 * t * SLOTS + 4)
            + OVERFLOW_CAP * (8 + t)
            + np.max(1) * (48 + 32 + 24)
    }

    pub fn new(l: &L, pi: ParticleInit, n: usize, p: LbmParams, opts: CudaOptions) -> Result<Self> {
        let method = kernel_method(pi.model.method, opts.polygon_mirror)?;
        let np = pi.particles.len().max(1);
        let threads = part_threads(&pi.particles);
        let fused = opts
            .fused_psc
            .unwrap_or(solid_area(&pi.particles) >= FUSED_PSC_FROM * (p.nx as f64 * p.ny as f64));
        let mut dem = Dem::new(pi.dem);
        if !pi.dem_history.is_empty() {
            dem.set_history(&pi.dem_history);
        }
        let gpu = if opts.host_dem {
            None
        } else {
            let d = Domain {
                nx: p.nx as f64,
                ny: p.ny as f64,
                periodic_x: pi.model.wrap_x,
            };
            let frozen = pi.frozen_u.as_deref().zip(pi.frozen_rho.as_deref());
            Some(GpuDem::new(l, &pi, &d, frozen, opts)?)
        };
        let mut states = Vec::with_capacity(np);
        particle_states(&pi.particles, &mut states);
        states.resize(np, ParticleState::default());
        let mut b = PscBuffers::new(l, n, np, false, method)?;
        l.write(Lane::Fluid, &states, &mut b.state, "particles")?;
        // the kernels' DEM holds the hydrodynamic force the reduction writes
        let sums = gpu
            .as_ref()
            .map(|g| (l.addr(&g.b.hforce), l.addr(&g.b.htorque)));
        let periodic = p.boundary_x == BOUNDARY_X_PERIODIC;
        let mut args = b.args(
            l,
            &p,
            pi.particles.len(),
            method,
            [periodic, false, false],
            sums,
        );
        let cells = opts
            .psc_cells
            .unwrap_or(solid_area(&pi.particles) >= PSC_CELLS_FROM * (p.nx as f64 * p.ny as f64));
        if cells {
            // the fused pass reads every cell's count: no list of the covered
            args.list_covered = if fused { 3 } else { 2 };
        }
        Ok(Self {
            states,
            b,
            args,
            particles: pi.particles,
            model: pi.model,
            dem,
            frozen_u: pi.frozen_u,
            frozen_rho: pi.frozen_rho,
            threads,
            // (not the CPU's clipping, whose polygons live in local memory: 643
            // -> 1088 us at 10 % in one warp on the H200)
            map_threads: if opts
                .map_warps
                .unwrap_or(np >= MAP_WARPS_FROM && method.0 != FRACTION_POLYGON)
            {
                32
            } else {
                threads
            },
            mapped: false,
            raw_clean: true,
            gpu,
            host_stale: false,
            fused,
            cells,
            n,
        })
    }

    /// Reports a kernel DEM failure (pair-list overflow).
    pub fn check(&self, l: &L) -> Result<()> {
        match &self.gpu {
            Some(g) => g.check(l),
            None => Ok(()),
        }
    }
}

pub(super) fn per_particle(np: usize, threads: u32) -> LaunchConfig {
    LaunchConfig {
        grid_dim: (np as u32, 1, 1),
        block_dim: (threads, 1, 1),
        shared_mem_bytes: 0,
    }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// `psc_clear`, `map_solid_fraction`, `psc_finalize` kernels.
    pub(crate) fn map_solid_fraction_impl(&mut self) -> Result<()> {
        if self.parts.is_none() {
            return Ok(());
        }
        // psc_collide (fluid lane) reads the mapping and the states this rewrites
        self.particles_wait_psc()?;
        let cp = self.parts.as_mut().expect("particles");
        let np = cp.particles.len();
        if np == 0 {
            cp.mapped = true;
            return Ok(());
        }
        let l = &self.l;
        if cp.gpu.is_none() {
            particle_states(&cp.particles, &mut cp.states);
            l.write(
                Lane::Particles,
                &cp.states,
                &mut cp.b.state,
                "uploading particle states",
            )?;
        }
        let cfg = per_particle(np, cp.threads);
        let a = cp.args;
        let run = |id| {
            // SAFETY: (PscArgs), the addresses of cp.b (and of the DEM's forces)
            unsafe { l.launch(Lane::Particles, Kernel::of::<T>(id), cfg, &mut [arg(&a)]) }
        };
        if !cp.raw_clean {
            // no reduce_particle_forces since the last mapping cleared the raw slots
            run(KERNEL_PSC_CLEAR)?;
        }
        cp.raw_clean = false;
        let cfg_map = per_particle(np, cp.map_threads);
        // SAFETY: as `run`
        unsafe {
            l.launch(
                Lane::Particles,
                Kernel::of::<T>(KERNEL_MAP_SOLID_FRACTION),
                cfg_map,
                &mut [arg(&a)],
            )
        }?;
        if cp.cells {
            finalize_cells::<T, L>(l, &a, cp.n)?;
        } else {
            run(KERNEL_PSC_FINALIZE)?;
        }
        cp.mapped = true;
        Ok(())
    }

    /// `psc_collide` kernel (after `stream_collide`, before the swap).
    pub(crate) fn psc_collide(&mut self, write_macro: bool) -> Result<()> {
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        if !self
            .parts
            .as_ref()
            .is_some_and(|cp| cp.mapped && !cp.particles.is_empty())
        {
            return Ok(());
        }
        // the mapping of this step (particle lane)
        self.fluid_wait_particles()?;
        self.psc_unseen = true;
        let cp = self.parts.as_ref().expect("particles");
        let (f, g) = (self.l.addr(&self.f), self.l.addr(&self.f_next));
        let (id, cfg) = if cp.cells {
            let most = (cp.threads as usize * cp.particles.len()).min(cp.n);
            (KERNEL_PSC_COLLIDE_CELLS, per_covered_cell(most))
        } else {
            (
                KERNEL_PSC_COLLIDE,
                per_particle(cp.particles.len(), cp.threads),
            )
        };
        // SAFETY: (LbmParams, f, g of 9 n, PscArgs)
        unsafe {
            self.l.launch(
                Lane::Fluid,
                Kernel::of::<T>(id),
                cfg,
                &mut [arg(&p), arg(&f), arg(&g), arg(&cp.args)],
            )
        }
        // rho and u of the covered cells: stream_collide wrote them from the same
        // pull, as the CPU engine rewrites them.
    }

    /// Whether the disks' PSC pass runs inside the fluid kernel
    /// (CudaOptions::fused_psc).
    pub(crate) fn psc_fused(&self) -> bool {
        self.parts.as_ref().is_some_and(|cp| cp.fused)
    }

    /// `stream_collide_psc` kernel (CudaOptions::fused_psc): the fluid step with
    /// the PSC pass, when the particles are mapped; false (nothing launched)
    /// otherwise, and the engine launches `stream_collide` and `psc_collide`.
    pub(crate) fn stream_collide_psc(&mut self, write_macro: bool) -> Result<bool> {
        // (32-bit indices: a lattice too large for them takes the two kernels)
        if self.wide
            || !self
                .parts
                .as_ref()
                .is_some_and(|cp| cp.fused && cp.mapped && !cp.particles.is_empty())
        {
            return Ok(false);
        }
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        let cfg = self.fluid_grid();
        // the mapping of this step (particle lane)
        self.fluid_wait_particles()?;
        self.drag_pending = false;
        self.psc_unseen = true;
        let cp = self.parts.as_ref().expect("particles");
        self.launch_fluid(KERNEL_STREAM_COLLIDE_PSC, cfg, &p, Some(&cp.args))?;
        Ok(true)
    }

    /// `reduce_particle_forces` kernel, then the forces to the host particles.
    pub(crate) fn reduce_particle_forces_impl(&mut self) -> Result<()> {
        if !self
            .parts
            .as_ref()
            .is_some_and(|cp| cp.mapped && !cp.particles.is_empty())
        {
            return Ok(());
        }
        // the slot forces of this step's psc_collide
        self.particles_wait_psc()?;
        let cp = self.parts.as_mut().expect("particles");
        let np = cp.particles.len();
        let l = &self.l;
        // into the kernel DEM's hydrodynamic force where there is one (PscArgs::force)
        // SAFETY: (PscArgs)
        unsafe {
            l.launch(
                Lane::Particles,
                Kernel::of::<T>(KERNEL_REDUCE_PARTICLE_FORCES),
                per_particle(np, cp.threads),
                &mut [arg(&cp.args)],
            )
        }?;
        cp.raw_clean = true;
        if cp.gpu.is_some() {
            cp.host_stale = true;
            return Ok(());
        }
        let f: Vec<f64> = l.read(Lane::Particles, &cp.b.force, "particle forces")?;
        let t: Vec<f64> = l.read(Lane::Particles, &cp.b.torque, "particle forces")?;
        for k in 0..np {
            cp.particles.force[k] = [f[2 * k], f[2 * k + 1]];
            cp.particles.torque[k] = t[k];
        }
        Ok(())
    }

    /// The slots of the last mapping as the kernels left them (the CPU's
    /// `cpu::psc::PscMap` count, pid and eps), None before a mapping.
    pub fn psc_slots(&self) -> Result<Option<PscSlots>> {
        let Some(cp) = self.parts.as_ref().filter(|cp| cp.mapped) else {
            return Ok(None);
        };
        let (l, what) = (&self.l, "PSC slots");
        let eps: Vec<T> = l.read(Lane::Particles, &cp.b.eps, what)?;
        let ovf: Vec<u32> = l.read(Lane::Particles, &cp.b.ovf_n, what)?;
        Ok(Some(PscSlots {
            count: l.read(Lane::Particles, &cp.b.count, what)?,
            pid: l.read(Lane::Particles, &cp.b.pid, what)?,
            eps: eps.into_iter().map(Into::into).collect(),
            // ovf_n[1]: the entries of the last mapping, published by psc_finalize
            overflow_entries: ovf[1] as usize,
        }))
    }

    /// The particle states the next mapping reads (written by the kernels' DEM,
    /// or uploaded from the host particles at the mapping).
    pub fn psc_states(&self) -> Result<Option<Vec<ParticleState>>> {
        let Some(cp) = self.parts.as_ref() else {
            return Ok(None);
        };
        let mut s = self
            .l
            .read(Lane::Particles, &cp.b.state, "particle states")?;
        s.truncate(cp.particles.len());
        Ok(Some(s))
    }

    pub(crate) fn solid_fraction_impl(&mut self) -> Result<Vec<f64>> {
        let n = self.n;
        let slots = match self.psc_slots()? {
            Some(s)
                if !self
                    .parts
                    .as_ref()
                    .is_some_and(|cp| cp.particles.is_empty()) =>
            {
                s
            }
            _ => return Ok(vec![0.0; n]),
        };
        super::psc3::solid_fraction_of(&slots, n)
    }

    pub(crate) fn particles_impl(&mut self) -> Result<Option<Particles>> {
        let Some(cp) = self.parts.as_mut() else {
            return Ok(None);
        };
        if cp.host_stale {
            if let Some(g) = &cp.gpu {
                g.download(&self.l, &mut cp.particles)?;
            }
            cp.host_stale = false;
        }
        Ok(Some(cp.particles.clone()))
    }
}
