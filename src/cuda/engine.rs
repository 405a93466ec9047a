//! `CudaEngine`: the lattice in the launcher's memory, kernels launched in the
//! order `cpu::CpuEngine` runs its functions, on two lanes (cuda::launch): the
//! fluid (`stream_collide`, `psc_collide`) and the particles (mapping, force
//! reduction, DEM, drag; on a card a stream of higher priority). Two orderings
//! join them: `psc_collide` waits for the mapping of the same step, the
//! reduction for `psc_collide`. So on a card the `stream_collide` of step n + 1,
//! which needs only the populations, runs while the particles of step n are
//! reduced, moved and mapped again (docs/DESIGN.md). The launch sequence is
//! written once, over the launcher `L`: [`Gpu`] (a card, the default) or
//! [`Host`] (the host-compiled kernels, serially: tests/host_parity.rs).
use super::launch::{arg, Gpu, Kernel, Lane, Launcher};
use super::psc::GpuParticles;
use super::Real;
use crate::cpu::fluid3::cells3 as cells;
use crate::engine::{is_3d, lattice_of, Engine, EngineInit, Unstable};
use crate::lattice::Q;
use crate::params::{LbmParams, BOUNDARY_X_PERIODIC, KERNEL_FILL_EQUILIBRIUM, KERNEL_SAMPLE_MACRO};
use crate::particles::dem::{Domain, Particles};
use crate::particles::dem3::Spheres;
use anyhow::{ensure, Context, Result};
use cudarc::driver::{CudaContext, CudaStream, LaunchConfig};
use std::sync::Arc;

pub(crate) use super::launch::Ctx;

/// The CUDA engine of precision `T` on launcher `L`.
pub struct CudaEngine<T: Real, L: Launcher = Gpu> {
    /// First, so that it drops first: `Gpu` waits for both streams before the
    /// buffers below are freed (cudarc's per-buffer event tracking is off).
    pub(crate) l: L,
    pub(crate) params: LbmParams,
    pub(crate) n: usize,
    pub(crate) f: L::Buf<T>,
    pub(crate) f_next: L::Buf<T>,
    pub(crate) rho: L::Buf<T>,
    pub(crate) u: L::Buf<T>,
    pub(crate) bad: L::Buf<u64>,
    /// The 3D inlet's u_x(y, z) (`developed::inlet_profile`, ny nz values;
    /// one unread value without an inlet or in 2D).
    pub(crate) inlet3: L::Buf<T>,
    /// Threads per block along x for `stream_collide`.
    pub(crate) block: u32,
    /// Rows of blocks of `stream_collide` (each block loops over every
    /// `grid_rows`-th row); 0: one row of the lattice per block row.
    pub(crate) grid_rows: u32,
    /// 64-bit indexing (9 n does not fit 32 bits).
    pub(crate) wide: bool,
    /// Streaming (evict-first) stores in `stream_collide`.
    pub(crate) streaming: bool,
    pub(crate) parts: Option<GpuParticles<T, L>>,
    /// The spheres of the 3D lattice.
    pub(crate) spheres: Option<super::psc3::EngineSpheres<T, L>>,
    /// A one-way drag on the particle lane read rho and u since the last
    /// `stream_collide`, which must wait for it before rewriting them.
    pub(crate) drag_pending: bool,
    /// A `psc_collide` was queued that the particle lane has not waited for.
    pub(crate) psc_unseen: bool,
}

/// Default threads per block of `stream_collide` (docs/PERFORMANCE.md).
pub const DEFAULT_BLOCK: u32 = 128;
/// Default store kind of `stream_collide` (docs/PERFORMANCE.md).
pub const DEFAULT_STREAMING: bool = false;

/// Choices of the CUDA engine beyond the case: how the same step is scheduled,
/// never what it computes (tests/cuda_parity.rs checks each against the CPU).
/// `Default` is the engine's own schedule; [`CudaOptions::from_env`] lets the
/// environment override it for debugging (what `psc-lbm run` uses; the
/// variables are listed in docs/DESIGN.md, "Engine options").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CudaOptions {
    /// DEM (and one-way drag) on the host with the CPU code instead of the GPU
    /// kernels (PSC_LBM_HOST_DEM=1).
    pub host_dem: bool,
    /// The particle work on the fluid stream: no overlap of the two
    /// (PSC_LBM_CUDA_ONE_STREAM=1).
    pub one_stream: bool,
    /// The DEM on a cooperative grid (`Some(true)`, PSC_LBM_DEM_GRID=1) or in one
    /// block (`Some(false)`, =0); `None`: the grid from 1024 particles.
    pub dem_grid: Option<bool>,
    /// The one-block DEM stages the per-particle arrays in shared memory when
    /// they fit (PSC_LBM_DEM_STAGE=0 turns it off).
    pub dem_stage: bool,
    /// Polygon solid fractions by the CPU's own clipping algorithm instead of the
    /// sector form, equal to round-off (PSC_LBM_POLYGON_MIRROR=1).
    pub polygon_mirror: bool,
    /// The PSC pass inside the fluid kernel (`stream_collide_psc`: one pass over
    /// f, after the mapping; `Some(true)`, PSC_LBM_CUDA_FUSED_PSC=1) or a second
    /// kernel over the covered cells (`Some(false)`, =0); `None`: fused for
    /// disks covering at least 7.5 % of the lattice, two kernels otherwise and
    /// for spheres (docs/PERFORMANCE.md).
    pub fused_psc: Option<bool>,
    /// The disks' mapping finalized over the lattice with the covered cells
    /// listed in lattice order (`psc_finalize_cells`), and `psc_collide` a
    /// thread per listed cell (`psc_collide_cells`): `Some(true)`,
    /// PSC_LBM_CUDA_PSC_CELLS=1; or `psc_finalize` and `psc_collide` a block
    /// per disk over its box (`Some(false)`, =0); `None`: over the lattice for
    /// disks covering 2.5 % of it (docs/PERFORMANCE.md).
    pub psc_cells: Option<bool>,
    /// `map_solid_fraction` in blocks of one warp (`Some(true)`,
    /// PSC_LBM_CUDA_MAP_WARPS=1: twice the particles a multiprocessor holds at
    /// its register count) or of the box's power of two (`Some(false)`, =0);
    /// `None`: one warp from 1024 particles (docs/PERFORMANCE.md).
    pub map_warps: Option<bool>,
    /// Threads per block along x of `stream_collide`, a multiple of 32 up to 256
    /// (PSC_LBM_CUDA_BLOCK).
    pub block: u32,
    /// Streaming (evict-first) stores in `stream_collide` (PSC_LBM_CUDA_STREAMING=1).
    pub streaming: bool,
    /// Wait after every launch and name the kernel that failed (PSC_LBM_CUDA_SYNC=1).
    pub sync_each: bool,
    /// Programmatic dependent launch (sm_90 and later) of the kernels that
    /// wait for the one before them on the card (`Kernel::programmatic`: the
    /// fluid steps, the disks' PSC kernels, the one-block DEM): each is
    /// scheduled while the one before it on its stream drains
    /// (PSC_LBM_CUDA_PDL=1).
    pub pdl: bool,
}

impl Default for CudaOptions {
    fn default() -> Self {
        Self {
            host_dem: false,
            one_stream: false,
            dem_grid: None,
            dem_stage: true,
            polygon_mirror: false,
            fused_psc: None,
            map_warps: None,
            psc_cells: None,
            block: DEFAULT_BLOCK,
            streaming: DEFAULT_STREAMING,
            sync_each: false,
            pdl: false,
        }
    }
}

impl CudaOptions {
    /// The defaults, overridden by the PSC_LBM_* variables named on each field.
    pub fn from_env() -> Self {
        let var = |k: &str| std::env::var(k).ok();
        let d = Self::default();
        Self {
            host_dem: var("PSC_LBM_HOST_DEM").map_or(d.host_dem, |v| v == "1"),
            one_stream: var("PSC_LBM_CUDA_ONE_STREAM").map_or(d.one_stream, |v| v == "1"),
            dem_grid: match var("PSC_LBM_DEM_GRID").as_deref() {
                Some("0") => Some(false),
                Some("1") => Some(true),
                _ => d.dem_grid,
            },
            dem_stage: var("PSC_LBM_DEM_STAGE").map_or(d.dem_stage, |v| v != "0"),
            polygon_mirror: var("PSC_LBM_POLYGON_MIRROR").map_or(d.polygon_mirror, |v| v == "1"),
            fused_psc: match var("PSC_LBM_CUDA_FUSED_PSC").as_deref() {
                Some("0") => Some(false),
                Some("1") => Some(true),
                _ => d.fused_psc,
            },
            psc_cells: match var("PSC_LBM_CUDA_PSC_CELLS").as_deref() {
                Some("0") => Some(false),
                Some("1") => Some(true),
                _ => d.psc_cells,
            },
            map_warps: match var("PSC_LBM_CUDA_MAP_WARPS").as_deref() {
                Some("0") => Some(false),
                Some("1") => Some(true),
                _ => d.map_warps,
            },
            block: var("PSC_LBM_CUDA_BLOCK")
                .and_then(|s| s.parse().ok())
                .filter(|&b: &u32| (32..=256).contains(&b) && b % 32 == 0)
                .unwrap_or(d.block),
            streaming: var("PSC_LBM_CUDA_STREAMING").map_or(d.streaming, |v| v == "1"),
            sync_each: var("PSC_LBM_CUDA_SYNC").map_or(d.sync_each, |v| v == "1"),
            pdl: var("PSC_LBM_CUDA_PDL").map_or(d.pdl, |v| v == "1"),
        }
    }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// Opens device `ordinal` (of launcher `L`), checks its free memory, uploads
    /// the lattice; the schedule of [`CudaOptions::from_env`].
    pub fn new(init: EngineInit, ordinal: usize) -> Result<Self> {
        Self::new_with(init, ordinal, CudaOptions::from_env())
    }

    /// [`CudaEngine::new`] with explicit options.
    pub fn new_with(init: EngineInit, ordinal: usize, opts: CudaOptions) -> Result<Self> {
        Self::start(Self::open(ordinal, opts)?, init, opts)
    }

    fn open(ordinal: usize, opts: CudaOptions) -> Result<L> {
        let l = L::open(ordinal, &opts)?;
        if T::NAME == "f64" && l.describe().contains("GeForce") {
            tracing::warn!(
                "numerical.precision = \"f64\" on {}: GeForce cards run f64 at 1/32 (Pascal) to 1/64 of \
                 the f32 rate; f32 (the default) is the one to run there",
                l.describe()
            );
        }
        Ok(l)
    }

    /// A fluid-only engine whose lattice is filled by the kernel
    /// `fill_equilibrium` with the equilibrium of the inlet profile (benchmarks:
    /// no host copy of f).
    /// On the 3D lattice (f32 only) the lattice is left at rest: zero in the
    /// centred storage is f = w.
    pub fn new_filled(p: LbmParams, ordinal: usize) -> Result<Self> {
        let opts = CudaOptions::from_env();
        if is_3d(&p) {
            ensure!(
                T::NAME == "f32",
                "new_filled: the 3D lattice in f32 only (zero is the rest state of its centred storage)"
            );
            return Self::allocate(Self::open(ordinal, opts)?, p, None, opts);
        }
        let e = Self::allocate(Self::open(ordinal, opts)?, p, None, opts)?;
        let n = e.n as u64;
        let cfg = LaunchConfig {
            grid_dim: (n.div_ceil(256).min(1 << 20) as u32, 1, 1),
            block_dim: (256, 1, 1),
            shared_mem_bytes: 0,
        };
        for buf in [e.l.addr(&e.f), e.l.addr(&e.f_next)] {
            // SAFETY: (LbmParams, T *f) of 9 n values
            unsafe {
                e.l.launch(
                    Lane::Fluid,
                    Kernel::of::<T>(KERNEL_FILL_EQUILIBRIUM),
                    cfg,
                    &mut [arg(&p), arg(&buf)],
                )
            }?;
        }
        e.l.synchronize()?;
        Ok(e)
    }
}

impl<T: Real> CudaEngine<T, Gpu> {
    /// CudaOptions::pdl from now on (the benchmark).
    pub fn set_programmatic(&mut self, on: bool) {
        self.l.pdl = on;
    }

    /// The device (name and compute capability).
    pub fn device(&self) -> &str {
        self.l.name()
    }

    /// The driver context (benchmarks).
    pub fn context(&self) -> &Arc<CudaContext> {
        &self.l.ctx
    }

    /// The engine's fluid stream (benchmarks).
    pub fn stream(&self) -> &Arc<CudaStream> {
        &self.l.stream
    }

    /// The engine's particle stream (benchmarks).
    pub fn particle_stream(&self) -> &Arc<CudaStream> {
        &self.l.pstream
    }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// The engine on launcher `l` with the lattice and particles of `init`.
    fn start(l: L, init: EngineInit, opts: CudaOptions) -> Result<Self> {
        crate::engine::check_3d(&init)?;
        let p = init.params;
        let n = cells(&p);
        let (q, _) = lattice_of(&p);
        ensure!(
            init.f.len() == q * n,
            "initial f has {} values, expected {}",
            init.f.len(),
            q * n
        );
        let np = match (&init.particles, &init.spheres) {
            (Some(pi), _) => Some(pi.particles.len()),
            (_, Some(si)) => Some(si.spheres.len()),
            _ => None,
        };
        let mut e = Self::allocate(l, p, np, opts)?;
        let host: Vec<T> = if is_3d(&p) {
            super::store3(&init.f)
        } else {
            super::store(&init.f)
        };
        e.l.write(Lane::Fluid, &host, &mut e.f, "uploading f")?;
        e.l.write(Lane::Fluid, &host, &mut e.f_next, "uploading f")?;
        if let Some(pi) = init.particles {
            e.parts = Some(GpuParticles::new(&e.l, pi, n, p, opts)?);
        }
        if let Some(si) = init.spheres {
            e.spheres = Some(super::psc3::EngineSpheres::new(&e.l, si, &p, opts)?);
        }
        e.l.synchronize().context("uploading the initial state")?;
        Ok(e)
    }

    /// Bytes of device memory the engine needs for an `nx x ny (x nz)` lattice
    /// and `np` particles (disks in 2D, spheres in 3D).
    pub fn bytes_needed(nx: usize, ny: usize, nz: usize, np: Option<usize>) -> usize {
        let lattice = if nz > 1 {
            (crate::lattice3::Q3, 3)
        } else {
            (Q, 2)
        };
        Self::bytes_for(nx * ny * nz, lattice, np)
    }

    /// Bytes for `n` cells of a lattice of `(q, dims)` ([`lattice_of`]) and `np` particles.
    pub(crate) fn bytes_for(n: usize, (q, dims): (usize, usize), np: Option<usize>) -> usize {
        let t = std::mem::size_of::<T>();
        let fluid = 2 * q * n * t + (1 + dims) * n * t;
        fluid
            + np.map_or(0, |np| {
                if dims == 3 {
                    super::psc3::EngineSpheres::<T, L>::bytes_needed(n, np)
                } else {
                    GpuParticles::<T, L>::bytes_needed(n, np)
                }
            })
    }

    fn allocate(l: L, p: LbmParams, np: Option<usize>, opts: CudaOptions) -> Result<Self> {
        let (nx, ny) = (p.nx as usize, p.ny as usize);
        ensure!(nx >= 3 && ny >= 1, "lattice too small: {nx} x {ny}");
        ensure!(
            !is_3d(&p) || (ny <= 65535 && p.nz <= 65535),
            "the 3D lattice's ny and nz are at most 65535 (the launch grid): {ny} x {}",
            p.nz
        );
        ensure!(
            (32..=256).contains(&opts.block) && opts.block % 32 == 0,
            "CudaOptions::block = {}: a multiple of 32 from 32 to 256",
            opts.block
        );
        let n = cells(&p);
        let (q, dims) = lattice_of(&p);
        l.check_memory(
            Self::bytes_for(n, (q, dims), np),
            &format!(
                "the {} lattice ({}{})",
                crate::sim::lattice_text(nx, ny, p.nz.max(1) as usize),
                T::NAME,
                np.map_or(String::new(), |np| format!(", {np} particles"))
            ),
        )?;
        let f = l.zeros::<T>(q * n, "allocating f")?;
        let f_next = l.zeros::<T>(q * n, "allocating f_next")?;
        let rho = l.upload(Lane::Fluid, &vec![T::from_f64(1.0); n], "allocating rho")?;
        let u = l.zeros::<T>(dims * n, "allocating u")?;
        let bad = l.zeros::<u64>(1, "allocating")?;
        let inlet3 = if is_3d(&p) && p.boundary_x == crate::params::BOUNDARY_X_INLET_OUTLET {
            let prof: Vec<T> = crate::developed::inlet_profile(&p)
                .into_iter()
                .map(T::from_f64)
                .collect();
            l.upload(Lane::Fluid, &prof, "allocating the inlet profile")?
        } else {
            l.zeros::<T>(1, "allocating")?
        };
        Ok(Self {
            l,
            params: p,
            n,
            f,
            f_next,
            rho,
            u,
            bad,
            inlet3,
            block: opts.block,
            grid_rows: 0,
            wide: (q * n) as u64 > u32::MAX as u64,
            streaming: opts.streaming,
            parts: None,
            spheres: None,
            drag_pending: false,
            psc_unseen: false,
        })
    }

    /// Streaming (evict-first) stores in `stream_collide`, or plain ones.
    pub fn set_streaming(&mut self, on: bool) {
        self.streaming = on;
    }

    /// Rows of blocks of `stream_collide` (0: one per lattice row; the bench
    /// compares a few).
    pub fn set_grid_rows(&mut self, rows: u32) {
        self.grid_rows = rows;
    }

    /// Threads per block along x of `stream_collide` (multiple of 32, <= 256).
    pub fn set_block(&mut self, block: u32) {
        assert!((32..=256).contains(&block) && block % 32 == 0);
        self.block = block;
    }

    /// Waits for the queued work of both lanes, reporting an asynchronous kernel fault.
    pub fn synchronize(&self) -> Result<()> {
        self.l.synchronize()
    }

    /// The particle lane waits for the work queued so far on the fluid lane.
    pub(crate) fn particles_wait_fluid(&mut self) -> Result<()> {
        self.l.order(Lane::Particles, Lane::Fluid)?;
        self.psc_unseen = false;
        Ok(())
    }

    /// The particle lane waits for the last `psc_collide`, unless it already
    /// did (in the time loop the reduction waits; the DEM and the next mapping,
    /// which rewrite what psc_collide read, then need no wait of their own).
    pub(crate) fn particles_wait_psc(&mut self) -> Result<()> {
        if self.psc_unseen {
            self.particles_wait_fluid()?;
        }
        Ok(())
    }

    /// The fluid lane waits for the work queued so far on the particle lane.
    pub(crate) fn fluid_wait_particles(&self) -> Result<()> {
        self.l.order(Lane::Fluid, Lane::Particles)
    }

    pub(crate) fn download(&self, buf: &L::Buf<T>) -> Result<Vec<f64>> {
        let v: Vec<T> = self.l.read(Lane::Fluid, buf, "copying from the device")?;
        Ok(v.into_iter().map(Into::into).collect())
    }

    pub(crate) fn periodic_x(&self) -> bool {
        self.params.boundary_x == BOUNDARY_X_PERIODIC
    }

    /// The particles' box: x wraps when the fluid is periodic or particles are
    /// recycled from outlet to inlet (as cpu::CpuEngine).
    pub(crate) fn domain(&self) -> Domain {
        crate::particles::particle_domain(&self.params, self.parts.as_ref().map(|cp| &cp.model))
    }

    /// Swaps `f` and `f_next` (after a step).
    pub fn swap(&mut self) {
        std::mem::swap(&mut self.f, &mut self.f_next);
    }

    fn value_at(&self, buf: &L::Buf<T>, k: usize) -> Result<f64> {
        Ok(self
            .l
            .read_one(Lane::Fluid, buf, k, "copying from the device")?
            .into())
    }
}

impl<T: Real, L: Launcher> Engine for CudaEngine<T, L> {
    fn describe(&self) -> String {
        format!("cuda ({}, {})", self.l.describe(), T::NAME)
    }

    fn params(&self) -> &LbmParams {
        &self.params
    }

    fn map_solid_fraction(&mut self) -> Result<()> {
        if self.spheres.is_some() {
            return self.map_spheres();
        }
        self.map_solid_fraction_impl()
    }

    fn stream_collide(&mut self, write_macro: bool) -> Result<()> {
        if is_3d(&self.params) {
            if !self.stream_collide3_psc(write_macro)? {
                self.launch_stream_collide3(write_macro)?;
                self.collide_spheres()?;
            }
            self.swap();
            return Ok(());
        }
        if !self.stream_collide_psc(write_macro)? {
            self.launch_stream_collide(write_macro)?;
            self.psc_collide(write_macro)?;
        }
        self.absorb()?;
        self.swap();
        Ok(())
    }

    fn reduce_particle_forces(&mut self) -> Result<()> {
        if self.spheres.is_some() {
            return self.reduce_spheres();
        }
        self.reduce_particle_forces_impl()
    }

    fn drag_force(&mut self) -> Result<()> {
        self.drag_force_impl()
    }

    fn dem_step(&mut self, contacts: bool) -> Result<()> {
        if self.spheres.is_some() {
            return self.dem_spheres(contacts);
        }
        self.dem_step_impl(contacts)
    }

    fn macro_fields(&mut self) -> Result<(Vec<f64>, Vec<f64>)> {
        Ok((self.download(&self.rho)?, self.download(&self.u)?))
    }

    fn sample(&mut self, cells: &[u64]) -> Result<Vec<[f64; 3]>> {
        if cells.is_empty() {
            return Ok(vec![]);
        }
        let m = cells.len() as u64;
        let dims = lattice_of(&self.params).1 as u32;
        let idx = self.l.upload(Lane::Fluid, cells, "sample_macro")?;
        let out = self.l.zeros::<f64>(3 * cells.len(), "sample_macro")?;
        let cfg = LaunchConfig {
            grid_dim: (m.div_ceil(256) as u32, 1, 1),
            block_dim: (256, 1, 1),
            shared_mem_bytes: 0,
        };
        let (rho, u) = (self.l.addr(&self.rho), self.l.addr(&self.u));
        let (idx_a, out_a) = (self.l.addr(&idx), self.l.addr(&out));
        // SAFETY: (rho, u of dims n, m cell indices below n, m, 3 m outputs, dims)
        unsafe {
            self.l.launch(
                Lane::Fluid,
                Kernel::of::<T>(KERNEL_SAMPLE_MACRO),
                cfg,
                &mut [
                    arg(&rho),
                    arg(&u),
                    arg(&idx_a),
                    arg(&m),
                    arg(&out_a),
                    arg(&dims),
                ],
            )
        }?;
        let v: Vec<f64> = self.l.read(Lane::Fluid, &out, "sample_macro")?;
        Ok(v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
    }

    fn check_stability(&mut self, range: [f64; 2]) -> Result<Option<Unstable>> {
        if let Some(cp) = &self.parts {
            cp.check(&self.l)?;
        }
        if let Some(cs) = &self.spheres {
            cs.dem.check(&self.l)?;
        }
        let Some(c) = self.check_stability_cell(range)? else {
            return Ok(None);
        };
        let dims = lattice_of(&self.params).1;
        Ok(Some(Unstable {
            cell: c,
            rho: self.value_at(&self.rho, c)?,
            ux: self.value_at(&self.u, dims * c)?,
            uy: self.value_at(&self.u, dims * c + 1)?,
        }))
    }

    fn solid_fraction(&mut self) -> Result<Vec<f64>> {
        if self.spheres.is_some() {
            return self.sphere_fraction();
        }
        self.solid_fraction_impl()
    }

    fn particles(&mut self) -> Result<Option<Particles>> {
        self.particles_impl()
    }

    fn spheres(&mut self) -> Result<Option<Spheres>> {
        self.spheres_now()
    }

    fn dem_history(&mut self) -> Result<Vec<f64>> {
        if let Some(cs) = &self.spheres {
            return cs.dem.history(&self.l);
        }
        self.dem_history_impl()
    }

    fn f(&mut self) -> Result<Vec<f64>> {
        let stored = self
            .download(&self.f)
            .context("copying f from the device")?;
        Ok(if is_3d(&self.params) {
            super::unstore3::<T>(stored)
        } else {
            super::unstore::<T>(stored)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::CudaOptions;
    use crate::cuda::{image_for, Image, FATBIN, PTX61};

    /// Which image a card gets, by compute capability (no device needed), and
    /// the compute_61 PTX, when built, targets sm_61 and holds every kernel
    /// `Kernels::load` asks for, in both precisions.
    #[test]
    fn kernel_images_by_compute_capability() {
        if FATBIN.is_some() {
            assert_eq!(image_for(90, false).unwrap(), Image::Fatbin);
            assert_eq!(image_for(120, false).unwrap(), Image::Fatbin);
        }
        assert!(image_for(52, false).is_err(), "Maxwell has no image");
        match PTX61 {
            Some(ptx) => {
                assert_eq!(image_for(61, false).unwrap(), Image::Ptx61);
                assert_eq!(image_for(90, true).unwrap(), Image::Ptx61);
                assert!(ptx.contains(".target sm_61"));
                let names = crate::cuda::launch::kernel_symbols();
                assert_eq!(names.len(), 49, "{names:?}");
                for name in names {
                    assert!(
                        ptx.contains(&format!(".entry {name}(")),
                        "{name} missing from the compute_61 PTX"
                    );
                }
            }
            None => {
                let e = image_for(61, false).unwrap_err().to_string();
                assert!(e.contains("scripts/nvrtc12"), "{e}");
                assert!(image_for(90, true).is_err());
            }
        }
    }

    /// The environment overrides exactly the field it names, and `Default` is the
    /// engine's own schedule (no device needed). The only test of this binary
    /// that sets these variables, so no other test sees them.
    #[test]
    fn options_from_env() {
        let d = CudaOptions::default();
        assert_eq!(
            d,
            CudaOptions {
                host_dem: false,
                one_stream: false,
                dem_grid: None,
                dem_stage: true,
                polygon_mirror: false,
                fused_psc: None,
                map_warps: None,
                psc_cells: None,
                block: 128,
                streaming: false,
                sync_each: false,
                pdl: false,
            }
        );
        type Set = fn(&mut CudaOptions);
        let cases: [(&str, &str, Set); 20] = [
            ("PSC_LBM_HOST_DEM", "1", |o| o.host_dem = true),
            ("PSC_LBM_HOST_DEM", "0", |_| {}),
            ("PSC_LBM_CUDA_ONE_STREAM", "1", |o| o.one_stream = true),
            ("PSC_LBM_DEM_GRID", "1", |o| o.dem_grid = Some(true)),
            ("PSC_LBM_DEM_GRID", "0", |o| o.dem_grid = Some(false)),
            ("PSC_LBM_DEM_GRID", "auto", |_| {}),
            ("PSC_LBM_DEM_STAGE", "0", |o| o.dem_stage = false),
            ("PSC_LBM_POLYGON_MIRROR", "1", |o| o.polygon_mirror = true),
            ("PSC_LBM_CUDA_FUSED_PSC", "1", |o| o.fused_psc = Some(true)),
            ("PSC_LBM_CUDA_FUSED_PSC", "0", |o| o.fused_psc = Some(false)),
            ("PSC_LBM_CUDA_PSC_CELLS", "1", |o| o.psc_cells = Some(true)),
            ("PSC_LBM_CUDA_PSC_CELLS", "0", |o| o.psc_cells = Some(false)),
            ("PSC_LBM_CUDA_MAP_WARPS", "1", |o| o.map_warps = Some(true)),
            ("PSC_LBM_CUDA_MAP_WARPS", "0", |o| o.map_warps = Some(false)),
            ("PSC_LBM_CUDA_BLOCK", "64", |o| o.block = 64),
            ("PSC_LBM_CUDA_BLOCK", "100", |_| {}),
            ("PSC_LBM_CUDA_BLOCK", "512", |_| {}),
            ("PSC_LBM_CUDA_STREAMING", "1", |o| o.streaming = true),
            ("PSC_LBM_CUDA_SYNC", "1", |o| o.sync_each = true),
            ("PSC_LBM_CUDA_PDL", "1", |o| o.pdl = true),
        ];
        for (k, _, _) in cases {
            std::env::remove_var(k);
        }
        assert_eq!(CudaOptions::from_env(), d);
        for (k, v, set) in cases {
            let mut want = d;
            set(&mut want);
            std::env::set_var(k, v);
            assert_eq!(CudaOptions::from_env(), want, "{k}={v}");
            std::env::remove_var(k);
        }
    }
}
