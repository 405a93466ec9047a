//! `CudaEngine`: the lattice on the device, kernels launched in the order
//! `cpu::CpuEngine` runs its functions, on two streams: the fluid (`stream`:
//! `stream_collide`, `psc_collide`) and the particles (`pstream`, higher priority:
//! mapping, force reduction, DEM, drag). Two events order them: `psc_collide` waits
//! for the mapping of the same step, the reduction for `psc_collide`. So the
//! `stream_collide` of step n + 1, which needs only the populations, runs while the
//! particles of step n are reduced, moved and mapped again (docs/DESIGN.md).
use super::psc::GpuParticles;
use super::{context, Real, FATBIN, GIB};
use crate::engine::{Engine, EngineInit, Unstable};
use crate::lattice::Q;
use crate::params::{LbmParams, BOUNDARY_X_PERIODIC};
use crate::particles::dem::{Domain, Particles};
use anyhow::{anyhow, bail, ensure, Context, Result};
use cudarc::driver::{
    CudaContext, CudaEvent, CudaFunction, CudaModule, CudaSlice, CudaStream, LaunchConfig,
    PushKernelArg,
};
use cudarc::nvrtc::Ptx;
use std::sync::Arc;

/// Converts a driver error into anyhow with what was being done.
pub(crate) trait Ctx<R> {
    fn cx(self, what: &str) -> Result<R>;
}
impl<R> Ctx<R> for std::result::Result<R, cudarc::driver::DriverError> {
    fn cx(self, what: &str) -> Result<R> {
        self.map_err(|e| anyhow!("{what}: {e:?}"))
    }
}

/// The kernels of one precision, by name (`name_f32` / `name_f64` in the fatbin).
pub(crate) struct Kernels {
    pub stream_collide: CudaFunction,
    pub stream_collide_wide: CudaFunction,
    pub stream_collide_cs: CudaFunction,
    pub stream_collide_wide_cs: CudaFunction,
    pub check_stability: CudaFunction,
    pub sample_macro: CudaFunction,
    pub fill_equilibrium: CudaFunction,
    pub absorb: CudaFunction,
    pub psc_clear: CudaFunction,
    pub map_solid_fraction: CudaFunction,
    pub psc_finalize: CudaFunction,
    pub psc_collide: CudaFunction,
    pub stream_collide_psc: CudaFunction,
    pub reduce_particle_forces: CudaFunction,
    pub dem_step: CudaFunction,
    pub dem_step_grid: CudaFunction,
    pub drag_force_f64: CudaFunction,
    pub drag_force: CudaFunction,
    _module: Arc<CudaModule>,
}

impl Kernels {
    fn load<T: Real>(ctx: &Arc<CudaContext>) -> Result<Self> {
        let (ma, mi) = ctx.compute_capability().cx("compute capability")?;
        let image = super::image_for((10 * ma + mi) as u32, super::force_ptx61())?;
        let (ptx, what) = match image {
            super::Image::Fatbin => (
                Ptx::from_binary(FATBIN.ok_or_else(|| anyhow!(super::NOT_BUILT))?.to_vec()),
                super::KERNEL_TARGETS,
            ),
            super::Image::Ptx61 => (
                Ptx::from_src(super::PTX61.expect("image_for checked it")),
                "compute_61 PTX from NVRTC 12.0",
            ),
        };
        let module = ctx.load_module(ptx).map_err(|e| {
            anyhow!(
                "loading the CUDA kernels ({what}) failed: {e:?}; the driver may be older than the \
                 compiler that built them, or the GPU not among the targets"
            )
        })?;
        let get = |name: &str| -> Result<CudaFunction> {
            module
                .load_function(name)
                .map_err(|e| anyhow!("kernel {name} not found in the fatbin: {e:?}"))
        };
        let t = T::NAME;
        Ok(Self {
            stream_collide: get(&format!("stream_collide_{t}"))?,
            stream_collide_wide: get(&format!("stream_collide_wide_{t}"))?,
            stream_collide_cs: get(&format!("stream_collide_cs_{t}"))?,
            stream_collide_wide_cs: get(&format!("stream_collide_wide_cs_{t}"))?,
            check_stability: get(&format!("check_stability_{t}"))?,
            sample_macro: get(&format!("sample_macro_{t}"))?,
            fill_equilibrium: get(&format!("fill_equilibrium_{t}"))?,
            absorb: get(&format!("absorb_{t}"))?,
            psc_clear: get("psc_clear")?,
            map_solid_fraction: get(&format!("map_solid_fraction_{t}"))?,
            psc_finalize: get(&format!("psc_finalize_{t}"))?,
            psc_collide: get(&format!("psc_collide_{t}"))?,
            stream_collide_psc: get(&format!("stream_collide_psc_{t}"))?,
            reduce_particle_forces: get(&format!("reduce_particle_forces_{t}"))?,
            dem_step: get("dem_step")?,
            dem_step_grid: get("dem_step_grid")?,
            drag_force_f64: get("drag_force_f64")?,
            drag_force: get(&format!("drag_force_{t}"))?,
            _module: module,
        })
    }
}

/// The CUDA engine of precision `T`.
pub struct CudaEngine<T: Real> {
    pub(crate) ctx: Arc<CudaContext>,
    /// The fluid stream.
    pub(crate) stream: Arc<CudaStream>,
    /// The particle stream (higher priority than `stream`).
    pub(crate) pstream: Arc<CudaStream>,
    /// Recorded on `pstream` after a mapping; `psc_collide` waits for it.
    pub(crate) ev_mapped: CudaEvent,
    /// Recorded on `stream` after `psc_collide` (or before one-way drag); the
    /// particle stream waits for it before reading the fluid's results.
    pub(crate) ev_fluid: CudaEvent,
    pub(crate) k: Kernels,
    device: String,
    pub(crate) params: LbmParams,
    pub(crate) n: usize,
    pub(crate) f: CudaSlice<T>,
    pub(crate) f_next: CudaSlice<T>,
    pub(crate) rho: CudaSlice<T>,
    pub(crate) u: CudaSlice<T>,
    pub(crate) bad: CudaSlice<u64>,
    /// Threads per block along x for `stream_collide`.
    pub(crate) block: u32,
    /// Rows of blocks of `stream_collide` (each block loops over every
    /// `grid_rows`-th row); 0: one row of the lattice per block row.
    pub(crate) grid_rows: u32,
    /// 64-bit indexing (9 n does not fit 32 bits).
    pub(crate) wide: bool,
    /// Streaming (evict-first) stores in `stream_collide`.
    pub(crate) streaming: bool,
    /// Synchronise after every launch (PSC_LBM_CUDA_SYNC=1), for debugging.
    sync_each: bool,
    pub(crate) parts: Option<GpuParticles<T>>,
    /// A one-way drag on the particle stream read rho and u since the last
    /// `stream_collide`, which must wait for it before rewriting them.
    pub(crate) drag_pending: bool,
    /// A `psc_collide` was queued that the particle stream has not waited for.
    pub(crate) psc_unseen: bool,
}

/// Default threads per block of `stream_collide` (docs/PERFORMANCE.md).
pub const DEFAULT_BLOCK: u32 = 128;
/// Default store kind of `stream_collide` (docs/PERFORMANCE.md).
pub const DEFAULT_STREAMING: bool = false;

/// Choices of the CUDA engine beyond the case: how the same step is scheduled,
/// never what it computes (tests/cuda_parity.rs checks each against the CPU).
/// `Default` is the engine's own schedule; [`CudaOptions::from_env`] lets the
/// environment override it (what `CudaEngine::new`, and so `psc-lbm run`, use).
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
    /// f, after the mapping) instead of a second kernel over the covered cells
    /// (PSC_LBM_CUDA_FUSED_PSC=1).
    pub fused_psc: bool,
}

impl Default for CudaOptions {
    fn default() -> Self {
        Self {
            host_dem: false,
            one_stream: false,
            dem_grid: None,
            dem_stage: true,
            polygon_mirror: false,
            fused_psc: false,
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
            fused_psc: var("PSC_LBM_CUDA_FUSED_PSC").map_or(d.fused_psc, |v| v == "1"),
        }
    }
}

impl<T: Real> CudaEngine<T> {
    /// Opens device `ordinal`, checks its free memory, uploads the lattice; the
    /// schedule of [`CudaOptions::from_env`].
    pub fn new(init: EngineInit, ordinal: usize) -> Result<Self> {
        Self::new_with(init, ordinal, CudaOptions::from_env())
    }

    /// [`CudaEngine::new`] with explicit options.
    pub fn new_with(init: EngineInit, ordinal: usize, opts: CudaOptions) -> Result<Self> {
        let p = init.params;
        let n = (p.nx as usize) * (p.ny as usize);
        ensure!(
            init.f.len() == Q * n,
            "initial f has {} values, expected {}",
            init.f.len(),
            Q * n
        );
        let mut e = Self::allocate(
            p,
            ordinal,
            init.particles.as_ref().map(|pi| pi.particles.len()),
            opts.one_stream,
        )?;
        let host: Vec<T> = super::store(&init.f);
        e.stream.memcpy_htod(&host, &mut e.f).cx("uploading f")?;
        e.stream
            .memcpy_htod(&host, &mut e.f_next)
            .cx("uploading f")?;
        if let Some(pi) = init.particles {
            e.parts = Some(GpuParticles::new(&e.stream, pi, n, p, opts)?);
        }
        e.stream.synchronize().cx("uploading the initial state")?;
        Ok(e)
    }

    /// A fluid-only engine whose lattice is filled on the device with the
    /// equilibrium of the inlet profile (benchmarks: no host copy of f).
    pub fn new_filled(p: LbmParams, ordinal: usize) -> Result<Self> {
        let mut e = Self::allocate(p, ordinal, None, false)?;
        let n = e.n as u64;
        let cfg = LaunchConfig {
            grid_dim: (n.div_ceil(256).min(1 << 20) as u32, 1, 1),
            block_dim: (256, 1, 1),
            shared_mem_bytes: 0,
        };
        for buf in [&mut e.f, &mut e.f_next] {
            unsafe {
                e.stream
                    .launch_builder(&e.k.fill_equilibrium)
                    .arg(&p)
                    .arg(buf)
                    .launch(cfg)
            }
            .cx("fill_equilibrium")?;
        }
        e.stream.synchronize().cx("fill_equilibrium")?;
        Ok(e)
    }

    /// Bytes of device memory the engine needs for an `nx x ny` lattice and `np`
    /// particles.
    pub fn bytes_needed(nx: usize, ny: usize, np: Option<usize>) -> usize {
        let n = nx * ny;
        let t = std::mem::size_of::<T>();
        let fluid = 2 * Q * n * t + 3 * n * t;
        fluid + np.map_or(0, |np| GpuParticles::<T>::bytes_needed(n, np))
    }

    /// `one_stream`: the particle stream is the fluid stream.
    fn allocate(p: LbmParams, ordinal: usize, np: Option<usize>, one_stream: bool) -> Result<Self> {
        let (nx, ny) = (p.nx as usize, p.ny as usize);
        ensure!(nx >= 3 && ny >= 1, "lattice too small: {nx} x {ny}");
        let n = nx * ny;
        let ctx = context(ordinal)?;
        let stream = ctx.new_stream().cx("creating the fluid stream")?;
        // one stream: no overlap; the events then order nothing the stream
        // does not already
        let pstream = if one_stream {
            stream.clone()
        } else {
            let (_, greatest) =
                cudarc::driver::result::stream::get_priority_range().cx("stream priorities")?;
            ctx.new_stream_with_priority(greatest)
                .cx("creating the particle stream")?
        };
        let ev_mapped = ctx.new_event(None).cx("creating an event")?;
        let ev_fluid = ctx.new_event(None).cx("creating an event")?;
        let k = Kernels::load::<T>(&ctx)?;
        let name = ctx.name().cx("device name")?;
        let (ma, mi) = ctx.compute_capability().cx("compute capability")?;
        if T::NAME == "f64" && name.contains("GeForce") {
            tracing::warn!(
                "numerical.precision = \"f64\" on {name}: GeForce cards run f64 at 1/32 (Pascal) to 1/64 of \
                 the f32 rate; f32 (the default) is the one to run there"
            );
        }
        let (free, total) = ctx.mem_get_info().cx("device memory")?;
        let need = Self::bytes_needed(nx, ny, np);
        if need as f64 > 0.97 * free as f64 {
            bail!(
                "the {nx} x {ny} lattice ({}{}) needs {:.2} GiB of device memory; {name} has {:.2} GiB free of {:.2} GiB",
                T::NAME,
                np.map_or(String::new(), |np| format!(", {np} particles")),
                need as f64 / GIB,
                free as f64 / GIB,
                total as f64 / GIB
            );
        }
        let f = stream.alloc_zeros::<T>(Q * n).cx("allocating f")?;
        let f_next = stream.alloc_zeros::<T>(Q * n).cx("allocating f_next")?;
        let ones = vec![T::from_f64(1.0); n];
        let rho = stream.clone_htod(&ones).cx("allocating rho")?;
        let u = stream.alloc_zeros::<T>(2 * n).cx("allocating u")?;
        let bad = stream.alloc_zeros::<u64>(1).cx("allocating")?;
        let block = std::env::var("PSC_LBM_CUDA_BLOCK")
            .ok()
            .and_then(|s| s.parse().ok())
            .filter(|&b: &u32| (32..=256).contains(&b) && b % 32 == 0)
            .unwrap_or(DEFAULT_BLOCK);
        Ok(Self {
            device: format!("{name}, sm_{ma}{mi}"),
            ctx,
            stream,
            pstream,
            ev_mapped,
            ev_fluid,
            k,
            params: p,
            n,
            f,
            f_next,
            rho,
            u,
            bad,
            block,
            grid_rows: 0,
            wide: (Q * n) as u64 > u32::MAX as u64,
            streaming: std::env::var("PSC_LBM_CUDA_STREAMING")
                .map_or(DEFAULT_STREAMING, |v| v == "1"),
            sync_each: std::env::var("PSC_LBM_CUDA_SYNC").is_ok_and(|v| v == "1"),
            parts: None,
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

    /// After a launch: with PSC_LBM_CUDA_SYNC=1, wait and report a fault here.
    pub(crate) fn launched(&self, name: &str) -> Result<()> {
        if self.sync_each {
            self.synchronize()
                .map_err(|e| anyhow!("kernel {name} failed: {e}"))?;
        }
        Ok(())
    }

    /// Waits for the queued work of both streams, reporting an asynchronous kernel fault.
    pub fn synchronize(&self) -> Result<()> {
        self.pstream.synchronize().cx("CUDA particle stream")?;
        self.stream.synchronize().cx("CUDA stream")
    }

    /// The particle stream waits for the work queued so far on the fluid stream.
    pub(crate) fn particles_wait_fluid(&mut self) -> Result<()> {
        self.ev_fluid
            .record(&self.stream)
            .cx("recording an event")?;
        self.pstream
            .wait(&self.ev_fluid)
            .cx("waiting for an event")?;
        self.psc_unseen = false;
        Ok(())
    }

    /// The particle stream waits for the last `psc_collide`, unless it already
    /// did (in the time loop the reduction waits; the DEM and the next mapping,
    /// which rewrite what psc_collide read, then need no wait of their own).
    pub(crate) fn particles_wait_psc(&mut self) -> Result<()> {
        if self.psc_unseen {
            self.particles_wait_fluid()?;
        }
        Ok(())
    }

    /// The fluid stream waits for the work queued so far on the particle stream.
    pub(crate) fn fluid_wait_particles(&self) -> Result<()> {
        self.ev_mapped
            .record(&self.pstream)
            .cx("recording an event")?;
        self.stream.wait(&self.ev_mapped).cx("waiting for an event")
    }

    pub(crate) fn download(&self, buf: &CudaSlice<T>) -> Result<Vec<f64>> {
        let v: Vec<T> = self.stream.clone_dtoh(buf).cx("copying from the device")?;
        self.stream.synchronize().cx("copying from the device")?;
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

    /// The device (name and compute capability).
    pub fn device(&self) -> &str {
        &self.device
    }

    /// The driver context (benchmarks).
    pub fn context(&self) -> &Arc<CudaContext> {
        &self.ctx
    }

    /// The engine's fluid stream (benchmarks).
    pub fn stream(&self) -> &Arc<CudaStream> {
        &self.stream
    }

    /// The engine's particle stream (benchmarks).
    pub fn particle_stream(&self) -> &Arc<CudaStream> {
        &self.pstream
    }

    fn value_at(&self, buf: &CudaSlice<T>, k: usize) -> Result<f64> {
        let v: Vec<T> = self
            .stream
            .clone_dtoh(&buf.slice(k..k + 1))
            .cx("copying from the device")?;
        self.stream.synchronize().cx("copying from the device")?;
        Ok(v[0].into())
    }
}

impl<T: Real> Drop for CudaEngine<T> {
    /// The buffers are freed on the fluid stream: let the particle stream finish
    /// with them first (cudarc's per-buffer event tracking is off).
    fn drop(&mut self) {
        let _ = self.pstream.synchronize();
        let _ = self.stream.synchronize();
    }
}

impl<T: Real> Engine for CudaEngine<T> {
    fn describe(&self) -> String {
        format!("cuda ({}, {})", self.device, T::NAME)
    }

    fn params(&self) -> &LbmParams {
        &self.params
    }

    fn map_solid_fraction(&mut self) -> Result<()> {
        self.map_solid_fraction_impl()
    }

    fn stream_collide(&mut self, write_macro: bool) -> Result<()> {
        if !self.stream_collide_psc(write_macro)? {
            self.launch_stream_collide(write_macro)?;
            self.psc_collide(write_macro)?;
        }
        self.absorb()?;
        self.swap();
        Ok(())
    }

    fn reduce_particle_forces(&mut self) -> Result<()> {
        self.reduce_particle_forces_impl()
    }

    fn drag_force(&mut self) -> Result<()> {
        self.drag_force_impl()
    }

    fn dem_step(&mut self, contacts: bool) -> Result<()> {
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
        let idx = self.stream.clone_htod(cells).cx("sample_macro")?;
        let mut out = self
            .stream
            .alloc_zeros::<f64>(3 * cells.len())
            .cx("sample_macro")?;
        let cfg = LaunchConfig {
            grid_dim: (m.div_ceil(256) as u32, 1, 1),
            block_dim: (256, 1, 1),
            shared_mem_bytes: 0,
        };
        unsafe {
            self.stream
                .launch_builder(&self.k.sample_macro)
                .arg(&self.rho)
                .arg(&self.u)
                .arg(&idx)
                .arg(&m)
                .arg(&mut out)
                .launch(cfg)
        }
        .cx("launching sample_macro")?;
        let v: Vec<f64> = self.stream.clone_dtoh(&out).cx("sample_macro")?;
        self.stream.synchronize().cx("sample_macro")?;
        Ok(v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
    }

    fn check_stability(&mut self, range: [f64; 2]) -> Result<Option<Unstable>> {
        if let Some(cp) = &self.parts {
            cp.check(&self.pstream)?;
        }
        let Some(c) = self.check_stability_cell(range)? else {
            return Ok(None);
        };
        Ok(Some(Unstable {
            cell: c,
            rho: self.value_at(&self.rho, c)?,
            ux: self.value_at(&self.u, 2 * c)?,
            uy: self.value_at(&self.u, 2 * c + 1)?,
        }))
    }

    fn solid_fraction(&mut self) -> Result<Vec<f64>> {
        self.solid_fraction_impl()
    }

    fn particles(&mut self) -> Result<Option<Particles>> {
        self.particles_impl()
    }

    fn dem_history(&mut self) -> Result<Vec<f64>> {
        self.dem_history_impl()
    }

    fn f(&mut self) -> Result<Vec<f64>> {
        let stored = self
            .download(&self.f)
            .context("copying f from the device")?;
        Ok(super::unstore::<T>(stored))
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
                let each = [
                    "stream_collide",
                    "stream_collide_wide",
                    "stream_collide_cs",
                    "stream_collide_wide_cs",
                    "check_stability",
                    "sample_macro",
                    "fill_equilibrium",
                    "absorb",
                    "map_solid_fraction",
                    "psc_finalize",
                    "psc_collide",
                    "stream_collide_psc",
                    "reduce_particle_forces",
                    "drag_force",
                ];
                let names = each
                    .iter()
                    .flat_map(|k| [format!("{k}_f32"), format!("{k}_f64")])
                    .chain(["psc_clear", "dem_step", "dem_step_grid"].map(String::from));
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
                fused_psc: false,
            }
        );
        type Set = fn(&mut CudaOptions);
        let cases: [(&str, &str, Set); 9] = [
            ("PSC_LBM_HOST_DEM", "1", |o| o.host_dem = true),
            ("PSC_LBM_HOST_DEM", "0", |_| {}),
            ("PSC_LBM_CUDA_ONE_STREAM", "1", |o| o.one_stream = true),
            ("PSC_LBM_DEM_GRID", "1", |o| o.dem_grid = Some(true)),
            ("PSC_LBM_DEM_GRID", "0", |o| o.dem_grid = Some(false)),
            ("PSC_LBM_DEM_GRID", "auto", |_| {}),
            ("PSC_LBM_DEM_STAGE", "0", |o| o.dem_stage = false),
            ("PSC_LBM_POLYGON_MIRROR", "1", |o| o.polygon_mirror = true),
            ("PSC_LBM_CUDA_FUSED_PSC", "1", |o| o.fused_psc = true),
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
