//! The two launchers of the CUDA engine. The engine's launch sequence
//! (cuda::engine and its stages fluid, psc, dem, drag) is written once over
//! [`Launcher`], which has two implementations:
//!
//! - [`Gpu`]: a card through cudarc's driver API: the embedded fatbin (or the
//!   compute_61 PTX), a fluid and a particle stream ordered by events;
//! - [`Host`]: the same kernels compiled for the CPU by the C++ compiler
//!   (kernels/host/host.cpp, build.rs), each launch run serially on the calling
//!   thread, its buffers in host memory. With it the real engine runs on any
//!   machine, and tests/host_parity.rs checks it against the CPU reference
//!   where there is no GPU (the same test bodies as tests/cuda_parity.rs).
//!
//! What the host launcher does not check: several threads or blocks at once,
//! the launch configurations of the per-particle and DEM kernels (it runs them
//! with one thread per block, where `__syncthreads` is a no-op, and the DEM as
//! one unstaged block), FMA contraction (off on the host), the overlap of the
//! two streams. The parity tests on a card do.
//!
//! Kernels are named by their number (kernels/params.h `KERNEL_*`), the
//! driver's table of names is [`KERNEL_NAMES`]; arguments go as the driver's
//! `kernelParams`: one pointer per kernel parameter, to a value of that
//! parameter's type (device addresses as `u64`, argument structs by value).
use super::{CudaOptions, Real, FATBIN, GIB, NOT_BUILT, PTX61};
use crate::params::*;
use anyhow::{anyhow, bail, ensure, Result};
use cudarc::driver::{
    CudaContext, CudaEvent, CudaFunction, CudaModule, CudaSlice, CudaStream, DevicePtr, DeviceRepr,
    LaunchConfig, ValidAsZeroBits,
};
use cudarc::nvrtc::Ptx;
use std::cell::UnsafeCell;
use std::ffi::c_void;
use std::sync::Arc;

/// The kernels' names in the fatbin by number (kernels/params.h `KERNEL_*`),
/// and whether each has an `_f32` and an `_f64` form (the lattice precision).
pub const KERNEL_NAMES: [(&str, bool); KERNEL_COUNT as usize] = [
    ("stream_collide", true),
    ("stream_collide_wide", true),
    ("stream_collide_cs", true),
    ("stream_collide_wide_cs", true),
    ("check_stability", true),
    ("sample_macro", true),
    ("fill_equilibrium", true),
    ("absorb", true),
    ("psc_clear", false),
    ("map_solid_fraction", true),
    ("psc_finalize", true),
    ("psc_collide", true),
    ("stream_collide_psc", true),
    ("reduce_particle_forces", true),
    ("dem_step", false),
    ("dem_step_grid", false),
    ("drag_force", true),
    ("stream_collide3", true),
    ("map_solid_fraction3", true),
    ("psc_collide3", true),
    ("reduce_particle_forces3", true),
    ("dem3_step", false),
    ("dem3_step_grid", false),
    ("drag_force3", true),
    ("stream_collide3_psc", true),
    ("psc_finalize_cells", true),
    ("psc_collide_cells", true),
];

/// Every kernel symbol of the fatbin (and of the compute_61 PTX).
pub fn kernel_symbols() -> Vec<String> {
    KERNEL_NAMES
        .iter()
        .flat_map(|&(name, typed)| {
            if typed {
                vec![format!("{name}_f32"), format!("{name}_f64")]
            } else {
                vec![name.to_string()]
            }
        })
        .collect()
}

/// A kernel: its number (`KERNEL_*`) and the precision of its typed form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernel {
    pub id: i32,
    pub f64: bool,
}

impl Kernel {
    /// Kernel `id` in the lattice precision `T`.
    pub fn of<T: Real>(id: i32) -> Self {
        Self {
            id,
            f64: T::NAME == "f64",
        }
    }

    /// Kernel `id` in f64 (e.g. the one-way drag on the frozen f64 fields).
    pub fn f64(id: i32) -> Self {
        Self { id, f64: true }
    }

    /// Whether it waits in `grid_dependency` (kernels/common.cuh) before its
    /// first load, so that `CudaOptions::pdl` may launch it programmatically:
    /// the fluid steps, the absorbing layer, the disks' PSC kernels and the
    /// one-block DEM (not the cooperative grid DEM).
    pub fn programmatic(self) -> bool {
        use crate::params::*;
        [
            KERNEL_STREAM_COLLIDE,
            KERNEL_STREAM_COLLIDE_WIDE,
            KERNEL_STREAM_COLLIDE_CS,
            KERNEL_STREAM_COLLIDE_WIDE_CS,
            KERNEL_STREAM_COLLIDE3,
            KERNEL_ABSORB,
            KERNEL_PSC_CLEAR,
            KERNEL_MAP_SOLID_FRACTION,
            KERNEL_PSC_FINALIZE,
            KERNEL_PSC_FINALIZE_CELLS,
            KERNEL_PSC_COLLIDE,
            KERNEL_PSC_COLLIDE_CELLS,
            KERNEL_STREAM_COLLIDE_PSC,
            KERNEL_REDUCE_PARTICLE_FORCES,
            KERNEL_DEM_STEP,
        ]
        .contains(&self.id)
    }

    /// Its symbol in the fatbin.
    pub fn symbol(self) -> String {
        let Some(&(name, typed)) = usize::try_from(self.id)
            .ok()
            .and_then(|i| KERNEL_NAMES.get(i))
        else {
            return format!("kernel number {}", self.id);
        };
        match (typed, self.f64) {
            (false, _) => name.to_string(),
            (true, false) => format!("{name}_f32"),
            (true, true) => format!("{name}_f64"),
        }
    }
}

/// Which of the engine's two queues a launch or copy goes to. On a card, two
/// streams (the particles' of higher priority); on the host, one and the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// `stream_collide`, `psc_collide`, the absorbing layer, the checks.
    Fluid,
    /// The mapping, the force reduction, the DEM and the drag.
    Particles,
}

/// An element of a launcher's buffers.
pub trait Elem: DeviceRepr + ValidAsZeroBits + Copy + Default + Send + Unpin + 'static {}
impl Elem for u8 {}
impl Elem for u32 {}
impl Elem for u64 {}
impl Elem for i64 {}
impl Elem for f32 {}
impl Elem for f64 {}
impl Elem for [i32; 4] {}
impl Elem for ParticleState {}
impl Elem for SphereState {}

/// One kernel parameter for [`Launcher::launch`]: a pointer to its value.
pub fn arg<A>(a: &A) -> *mut c_void {
    a as *const A as *mut c_void
}

/// Where the engine's buffers live and how its kernels run.
pub trait Launcher: Sized + 'static {
    /// A buffer of `E` (device memory, or host memory the host kernels address).
    type Buf<E: Elem>;

    /// The launcher of device `ordinal` (the host launcher has one), with the
    /// stream choices of `opts`.
    fn open(ordinal: usize, opts: &CudaOptions) -> Result<Self>;

    /// What runs the kernels, for `describe` (e.g. "NVIDIA H100 80GB HBM3, sm_90").
    fn describe(&self) -> String;

    /// Fails when `bytes` would not fit in the launcher's memory.
    fn check_memory(&self, bytes: usize, what: &str) -> Result<()>;

    /// `len` zeros.
    fn zeros<E: Elem>(&self, len: usize, what: &str) -> Result<Self::Buf<E>>;

    /// A copy of `src`, queued on `lane`.
    fn upload<E: Elem>(&self, lane: Lane, src: &[E], what: &str) -> Result<Self::Buf<E>>;

    /// `src` into the start of `dst`, queued on `lane`.
    fn write<E: Elem>(
        &self,
        lane: Lane,
        src: &[E],
        dst: &mut Self::Buf<E>,
        what: &str,
    ) -> Result<()>;

    /// The contents of `b` after the work queued on `lane` (waits for it).
    fn read<E: Elem>(&self, lane: Lane, b: &Self::Buf<E>, what: &str) -> Result<Vec<E>>;

    /// Element `k` of `b`, as [`Launcher::read`].
    fn read_one<E: Elem>(&self, lane: Lane, b: &Self::Buf<E>, k: usize, what: &str) -> Result<E>;

    /// The address the kernels get for `b`.
    fn addr<E: Elem>(&self, b: &Self::Buf<E>) -> u64;

    /// Queues kernel `k` on `lane`.
    ///
    /// # Safety
    /// `params` holds one pointer per parameter of the kernel, to a value of
    /// that parameter's type, and every address in them is of a live buffer of
    /// this launcher as large as the kernel reads or writes.
    unsafe fn launch(
        &self,
        lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()>;

    /// As [`Launcher::launch`], for a kernel whose blocks synchronise with each
    /// other (all resident at once; the DEM's `dem_step_grid`).
    ///
    /// # Safety
    /// As [`Launcher::launch`].
    unsafe fn launch_cooperative(
        &self,
        lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()>;

    /// Blocks of `threads` of kernel `k` that can be resident at once.
    fn resident_blocks(&self, k: Kernel, threads: u32) -> Result<u32>;

    /// Work queued on `waiter` from now on waits for the work queued so far on `on`.
    fn order(&self, waiter: Lane, on: Lane) -> Result<()>;

    /// Waits for all queued work, reporting a kernel fault.
    fn synchronize(&self) -> Result<()>;
}

/// Converts a driver error into anyhow with what was being done.
pub(crate) trait Ctx<R> {
    fn cx(self, what: &str) -> Result<R>;
}
impl<R> Ctx<R> for std::result::Result<R, cudarc::driver::DriverError> {
    fn cx(self, what: &str) -> Result<R> {
        self.map_err(|e| anyhow!("{what}: {e:?}"))
    }
}

/// cudarc's `launch_kernel` and `launch_cooperative_kernel`.
type DriverLaunch = unsafe fn(
    cudarc::driver::sys::CUfunction,
    (u32, u32, u32),
    (u32, u32, u32),
    u32,
    cudarc::driver::sys::CUstream,
    &mut [*mut c_void],
) -> std::result::Result<(), cudarc::driver::DriverError>;

/// A card: its context, the fluid and particle streams, the two events that
/// order them, and the kernels of the image it runs (cuda::image_for).
pub struct Gpu {
    pub(crate) ctx: Arc<CudaContext>,
    /// The fluid stream.
    pub(crate) stream: Arc<CudaStream>,
    /// The particle stream (higher priority), or the fluid stream itself
    /// (`CudaOptions::one_stream`).
    pub(crate) pstream: Arc<CudaStream>,
    /// Recorded on the particle stream for the fluid stream to wait on.
    ev_particles: CudaEvent,
    /// Recorded on the fluid stream for the particle stream to wait on.
    ev_fluid: CudaEvent,
    /// By kernel number: the f32 and the f64 form (the same for untyped ones).
    funcs: Vec<[CudaFunction; 2]>,
    _module: Arc<CudaModule>,
    name: String,
    /// Synchronise after every launch and name the kernel that failed
    /// (`CudaOptions::sync_each`).
    sync_each: bool,
    /// The fluid kernels launched with programmatic stream serialization
    /// (`CudaOptions::pdl`).
    pub(crate) pdl: bool,
}

/// cuLaunchKernelEx with programmatic stream serialization: the kernel may
/// be scheduled while the stream's previous kernel drains, and waits in
/// `grid_dependency` (kernels/common.cuh) for it to complete.
///
/// # Safety
/// As cudarc's `launch_kernel`; the kernel calls `grid_dependency` before
/// it reads anything the previous kernel writes.
unsafe fn launch_programmatic(
    f: cudarc::driver::sys::CUfunction,
    grid: (u32, u32, u32),
    block: (u32, u32, u32),
    shared: u32,
    stream: cudarc::driver::sys::CUstream,
    params: &mut [*mut c_void],
) -> std::result::Result<(), cudarc::driver::DriverError> {
    use cudarc::driver::sys;
    // SAFETY: a plain C struct; zero is a valid value of its union
    let mut attr: sys::CUlaunchAttribute = unsafe { std::mem::zeroed() };
    attr.id = sys::CUlaunchAttributeID::CU_LAUNCH_ATTRIBUTE_PROGRAMMATIC_STREAM_SERIALIZATION;
    attr.value.programmaticStreamSerializationAllowed = 1;
    let cfg = sys::CUlaunchConfig {
        gridDimX: grid.0,
        gridDimY: grid.1,
        gridDimZ: grid.2,
        blockDimX: block.0,
        blockDimY: block.1,
        blockDimZ: block.2,
        sharedMemBytes: shared,
        hStream: stream,
        attrs: &mut attr,
        numAttrs: 1,
    };
    // SAFETY: the caller's
    unsafe { sys::cuLaunchKernelEx(&cfg, f, params.as_mut_ptr(), std::ptr::null_mut()) }.result()
}

impl Gpu {
    /// Device `ordinal` with its kernels loaded; `one_stream`: the particle work
    /// on the fluid stream; `sync_each`: wait after every launch.
    pub fn device(ordinal: usize, one_stream: bool, sync_each: bool, pdl: bool) -> Result<Self> {
        let ctx = super::context(ordinal)?;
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
        let ev_particles = ctx.new_event(None).cx("creating an event")?;
        let ev_fluid = ctx.new_event(None).cx("creating an event")?;
        let (ma, mi) = ctx.compute_capability().cx("compute capability")?;
        let image = super::image_for((10 * ma + mi) as u32, super::force_ptx61())?;
        let (ptx, what) = match image {
            super::Image::Fatbin => (
                Ptx::from_binary(FATBIN.ok_or_else(|| anyhow!(NOT_BUILT))?.to_vec()),
                super::KERNEL_TARGETS,
            ),
            super::Image::Ptx61 => (
                Ptx::from_src(PTX61.expect("image_for checked it")),
                "compute_61 PTX from NVRTC 12.0",
            ),
        };
        let module = ctx.load_module(ptx).map_err(|e| {
            anyhow!(
                "loading the CUDA kernels ({what}) failed: {e:?}; the driver may be older than the \
                 compiler that built them, or the GPU not among the targets"
            )
        })?;
        let get = |k: Kernel| -> Result<CudaFunction> {
            let s = k.symbol();
            module
                .load_function(&s)
                .map_err(|e| anyhow!("kernel {s} not found in the kernel image: {e:?}"))
        };
        let funcs = (0..KERNEL_COUNT)
            .map(|id| {
                Ok([
                    get(Kernel { id, f64: false })?,
                    get(Kernel { id, f64: true })?,
                ])
            })
            .collect::<Result<Vec<_>>>()?;
        let name = ctx.name().cx("device name")?;
        Ok(Self {
            name: format!("{name}, sm_{ma}{mi}"),
            ctx,
            stream,
            pstream,
            ev_particles,
            ev_fluid,
            funcs,
            _module: module,
            sync_each,
            // (griddepcontrol is sm_90's)
            pdl: pdl && ma >= 9,
        })
    }

    /// The card's name as the driver gives it (with its compute capability).
    pub fn name(&self) -> &str {
        &self.name
    }

    fn lane(&self, lane: Lane) -> &Arc<CudaStream> {
        match lane {
            Lane::Fluid => &self.stream,
            Lane::Particles => &self.pstream,
        }
    }

    fn func(&self, k: Kernel) -> &CudaFunction {
        &self.funcs[k.id as usize][k.f64 as usize]
    }

    /// Kernel `k` on `lane` through the driver's `launch` (cuLaunchKernel or
    /// its cooperative form); with `sync_each`, waits and names a failure.
    ///
    /// # Safety
    /// As [`Launcher::launch`].
    unsafe fn driver_launch(
        &self,
        launch: DriverLaunch,
        lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()> {
        self.ctx.bind_to_thread().cx("binding the context")?;
        // SAFETY: the caller's (the parameters); the function is of this context
        unsafe {
            launch(
                self.func(k).cu_function(),
                cfg.grid_dim,
                cfg.block_dim,
                cfg.shared_mem_bytes,
                self.lane(lane).cu_stream(),
                params,
            )
        }
        // the message is built only on failure: this runs on every launch
        .map_err(|e| anyhow!("launching {}: {e:?}", k.symbol()))?;
        if self.sync_each {
            self.synchronize()
                .map_err(|e| anyhow!("kernel {} failed: {e}", k.symbol()))?;
        }
        Ok(())
    }
}

impl Drop for Gpu {
    /// The engine's buffers are freed on the fluid stream: the particle stream
    /// finishes with them first (cudarc's per-buffer event tracking is off).
    fn drop(&mut self) {
        let _ = self.pstream.synchronize();
        let _ = self.stream.synchronize();
    }
}

impl Launcher for Gpu {
    type Buf<E: Elem> = CudaSlice<E>;

    fn open(ordinal: usize, opts: &CudaOptions) -> Result<Self> {
        Gpu::device(ordinal, opts.one_stream, opts.sync_each, opts.pdl)
    }

    fn describe(&self) -> String {
        self.name.clone()
    }

    fn check_memory(&self, bytes: usize, what: &str) -> Result<()> {
        let (free, total) = self.ctx.mem_get_info().cx("device memory")?;
        if bytes as f64 > 0.97 * free as f64 {
            bail!(
                "{what} needs {:.2} GiB of device memory; {} has {:.2} GiB free of {:.2} GiB",
                bytes as f64 / GIB,
                self.name,
                free as f64 / GIB,
                total as f64 / GIB
            );
        }
        Ok(())
    }

    fn zeros<E: Elem>(&self, len: usize, what: &str) -> Result<CudaSlice<E>> {
        self.stream.alloc_zeros::<E>(len).cx(what)
    }

    fn upload<E: Elem>(&self, lane: Lane, src: &[E], what: &str) -> Result<CudaSlice<E>> {
        self.lane(lane).clone_htod(src).cx(what)
    }

    fn write<E: Elem>(
        &self,
        lane: Lane,
        src: &[E],
        dst: &mut CudaSlice<E>,
        what: &str,
    ) -> Result<()> {
        self.lane(lane).memcpy_htod(src, dst).cx(what)
    }

    fn read<E: Elem>(&self, lane: Lane, b: &CudaSlice<E>, what: &str) -> Result<Vec<E>> {
        let s = self.lane(lane);
        let v = s.clone_dtoh(b).cx(what)?;
        s.synchronize().cx(what)?;
        Ok(v)
    }

    fn read_one<E: Elem>(&self, lane: Lane, b: &CudaSlice<E>, k: usize, what: &str) -> Result<E> {
        let s = self.lane(lane);
        let v = s.clone_dtoh(&b.slice(k..k + 1)).cx(what)?;
        s.synchronize().cx(what)?;
        Ok(v[0])
    }

    fn addr<E: Elem>(&self, b: &CudaSlice<E>) -> u64 {
        // event tracking is off (cuda::context): the guard orders nothing
        b.device_ptr(&self.stream).0
    }

    unsafe fn launch(
        &self,
        lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()> {
        let launch: DriverLaunch = if self.pdl && k.programmatic() {
            launch_programmatic
        } else {
            cudarc::driver::result::launch_kernel
        };
        // SAFETY: the caller's
        unsafe { self.driver_launch(launch, lane, k, cfg, params) }
    }

    unsafe fn launch_cooperative(
        &self,
        lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()> {
        // SAFETY: the caller's; it sized the grid by `resident_blocks`
        unsafe {
            self.driver_launch(
                cudarc::driver::result::launch_cooperative_kernel,
                lane,
                k,
                cfg,
                params,
            )
        }
    }

    fn resident_blocks(&self, k: Kernel, threads: u32) -> Result<u32> {
        let per_sm = self
            .func(k)
            .occupancy_max_active_blocks_per_multiprocessor(threads, 0, None)
            .cx("occupancy")?;
        let sms = self
            .ctx
            .attribute(
                cudarc::driver::sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_MULTIPROCESSOR_COUNT,
            )
            .cx("multiprocessors")?;
        Ok(per_sm * sms.max(1) as u32)
    }

    fn order(&self, waiter: Lane, on: Lane) -> Result<()> {
        if waiter == on {
            return Ok(());
        }
        let ev = match on {
            Lane::Fluid => &self.ev_fluid,
            Lane::Particles => &self.ev_particles,
        };
        ev.record(self.lane(on)).cx("recording an event")?;
        self.lane(waiter).wait(ev).cx("waiting for an event")
    }

    fn synchronize(&self) -> Result<()> {
        self.pstream.synchronize().cx("CUDA particle stream")?;
        self.stream.synchronize().cx("CUDA stream")
    }
}

/// Why the host launcher cannot run in a build without a C++ compiler.
pub const HOST_NOT_BUILT: &str =
    "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)";

/// Whether this build carries the host-compiled kernels.
pub fn host_available() -> bool {
    cfg!(psc_lbm_host_kernels)
}

#[cfg(psc_lbm_host_kernels)]
extern "C" {
    /// kernels/host/host.cpp: kernel `id` in precision `f64` over `grid` x
    /// `block` (three each), serially; 0, or -1 for an unknown number.
    fn host_launch(
        id: i32,
        f64: i32,
        grid: *const u32,
        block: *const u32,
        params: *mut *mut c_void,
    ) -> i32;
}

/// A stand-in that is never called (`Host::new` refuses first).
#[cfg(not(psc_lbm_host_kernels))]
unsafe fn host_launch(_: i32, _: i32, _: *const u32, _: *const u32, _: *mut *mut c_void) -> i32 {
    unreachable!("{HOST_NOT_BUILT}")
}

/// The host-compiled kernels, launched serially on the calling thread.
#[derive(Debug)]
pub struct Host(());

impl Host {
    /// The host launcher, where this build has the host-compiled kernels.
    pub fn new() -> Result<Self> {
        ensure!(host_available(), HOST_NOT_BUILT);
        Ok(Self(()))
    }
}

/// A host buffer the host kernels write through its address.
pub struct HostBuf<E>(Box<[UnsafeCell<E>]>);

impl<E: Copy> HostBuf<E> {
    fn get(&self) -> Vec<E> {
        // SAFETY: no kernel runs while the host reads (launches are synchronous)
        self.0.iter().map(|c| unsafe { *c.get() }).collect()
    }
}

impl Launcher for Host {
    type Buf<E: Elem> = HostBuf<E>;

    fn open(ordinal: usize, _opts: &CudaOptions) -> Result<Self> {
        ensure!(
            ordinal == 0,
            "the host launcher has one device (0), not {ordinal}"
        );
        Host::new()
    }

    fn describe(&self) -> String {
        "host-compiled kernels, serial".into()
    }

    fn check_memory(&self, _bytes: usize, _what: &str) -> Result<()> {
        Ok(())
    }

    fn zeros<E: Elem>(&self, len: usize, _what: &str) -> Result<HostBuf<E>> {
        Ok(HostBuf(
            (0..len).map(|_| UnsafeCell::new(E::default())).collect(),
        ))
    }

    fn upload<E: Elem>(&self, _lane: Lane, src: &[E], _what: &str) -> Result<HostBuf<E>> {
        Ok(HostBuf(src.iter().map(|&v| UnsafeCell::new(v)).collect()))
    }

    fn write<E: Elem>(&self, _: Lane, src: &[E], dst: &mut HostBuf<E>, what: &str) -> Result<()> {
        ensure!(
            src.len() <= dst.0.len(),
            "{what}: {} values into {}",
            src.len(),
            dst.0.len()
        );
        for (d, &s) in dst.0.iter_mut().zip(src) {
            *d.get_mut() = s;
        }
        Ok(())
    }

    fn read<E: Elem>(&self, _: Lane, b: &HostBuf<E>, _what: &str) -> Result<Vec<E>> {
        Ok(b.get())
    }

    fn read_one<E: Elem>(&self, _: Lane, b: &HostBuf<E>, k: usize, what: &str) -> Result<E> {
        let c =
            b.0.get(k)
                .ok_or_else(|| anyhow!("{what}: index {k} of {}", b.0.len()))?;
        // SAFETY: as HostBuf::get
        Ok(unsafe { *c.get() })
    }

    fn addr<E: Elem>(&self, b: &HostBuf<E>) -> u64 {
        // UnsafeCell<E> has E's layout; writes through it are allowed
        b.0.as_ptr() as u64
    }

    unsafe fn launch(
        &self,
        _lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()> {
        let g = [cfg.grid_dim.0, cfg.grid_dim.1, cfg.grid_dim.2];
        let b = [cfg.block_dim.0, cfg.block_dim.1, cfg.block_dim.2];
        // SAFETY: the caller's
        let r = unsafe {
            host_launch(
                k.id,
                k.f64 as i32,
                g.as_ptr(),
                b.as_ptr(),
                params.as_mut_ptr(),
            )
        };
        ensure!(r == 0, "the host kernels have no kernel {}", k.symbol());
        Ok(())
    }

    unsafe fn launch_cooperative(
        &self,
        lane: Lane,
        k: Kernel,
        cfg: LaunchConfig,
        params: &mut [*mut c_void],
    ) -> Result<()> {
        // host.cpp runs the grid kernel as one block, whose barrier passes at once
        unsafe { self.launch(lane, k, cfg, params) }
    }

    fn resident_blocks(&self, _k: Kernel, _threads: u32) -> Result<u32> {
        Ok(1)
    }

    fn order(&self, _waiter: Lane, _on: Lane) -> Result<()> {
        Ok(())
    }

    fn synchronize(&self) -> Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table of names is in the order of the numbers of kernels/params.h
    /// (each number against the name its kernel has in kernels/*.cu).
    #[test]
    fn kernel_names_follow_the_numbers() {
        let by_number = [
            (KERNEL_STREAM_COLLIDE, "stream_collide_f32"),
            (KERNEL_STREAM_COLLIDE_WIDE, "stream_collide_wide_f32"),
            (KERNEL_STREAM_COLLIDE_CS, "stream_collide_cs_f32"),
            (KERNEL_STREAM_COLLIDE_WIDE_CS, "stream_collide_wide_cs_f32"),
            (KERNEL_CHECK_STABILITY, "check_stability_f32"),
            (KERNEL_SAMPLE_MACRO, "sample_macro_f32"),
            (KERNEL_FILL_EQUILIBRIUM, "fill_equilibrium_f32"),
            (KERNEL_ABSORB, "absorb_f32"),
            (KERNEL_PSC_CLEAR, "psc_clear"),
            (KERNEL_MAP_SOLID_FRACTION, "map_solid_fraction_f32"),
            (KERNEL_PSC_FINALIZE, "psc_finalize_f32"),
            (KERNEL_PSC_COLLIDE, "psc_collide_f32"),
            (KERNEL_STREAM_COLLIDE_PSC, "stream_collide_psc_f32"),
            (KERNEL_REDUCE_PARTICLE_FORCES, "reduce_particle_forces_f32"),
            (KERNEL_DEM_STEP, "dem_step"),
            (KERNEL_DEM_STEP_GRID, "dem_step_grid"),
            (KERNEL_DRAG_FORCE, "drag_force_f32"),
            (KERNEL_STREAM_COLLIDE3, "stream_collide3_f32"),
            (KERNEL_MAP_SOLID_FRACTION3, "map_solid_fraction3_f32"),
            (KERNEL_PSC_COLLIDE3, "psc_collide3_f32"),
            (
                KERNEL_REDUCE_PARTICLE_FORCES3,
                "reduce_particle_forces3_f32",
            ),
            (KERNEL_DEM3_STEP, "dem3_step"),
            (KERNEL_DEM3_STEP_GRID, "dem3_step_grid"),
            (KERNEL_DRAG_FORCE3, "drag_force3_f32"),
            (KERNEL_STREAM_COLLIDE3_PSC, "stream_collide3_psc_f32"),
            (KERNEL_PSC_FINALIZE_CELLS, "psc_finalize_cells_f32"),
            (KERNEL_PSC_COLLIDE_CELLS, "psc_collide_cells_f32"),
        ];
        assert_eq!(by_number.len(), KERNEL_COUNT as usize);
        for (id, name) in by_number {
            assert_eq!(Kernel { id, f64: false }.symbol(), name);
        }
        assert_eq!(Kernel::f64(KERNEL_DRAG_FORCE).symbol(), "drag_force_f64");
        assert_eq!(Kernel::of::<f64>(KERNEL_DEM_STEP).symbol(), "dem_step");
    }

    /// The host launcher refuses a number it has no kernel for, and its buffers
    /// read back what was written.
    #[test]
    fn host_launcher_buffers_and_unknown_kernels() {
        if !host_available() {
            assert!(Host::new().is_err());
            return;
        }
        let h = Host::new().unwrap();
        let mut b = h.zeros::<f64>(4, "test").unwrap();
        h.write(Lane::Fluid, &[1.0, 2.0], &mut b, "test").unwrap();
        assert_eq!(
            h.read(Lane::Fluid, &b, "test").unwrap(),
            vec![1.0, 2.0, 0.0, 0.0]
        );
        assert_eq!(h.read_one(Lane::Particles, &b, 1, "test").unwrap(), 2.0);
        assert!(h.read_one(Lane::Fluid, &b, 4, "test").is_err());
        assert!(h.write(Lane::Fluid, &[0.0; 5], &mut b, "test").is_err());
        let cfg = LaunchConfig {
            grid_dim: (1, 1, 1),
            block_dim: (1, 1, 1),
            shared_mem_bytes: 0,
        };
        let k = Kernel {
            id: KERNEL_COUNT,
            f64: false,
        };
        // SAFETY: refused before any kernel runs
        let e = unsafe { h.launch(Lane::Fluid, k, cfg, &mut []) };
        assert!(e.is_err());
    }
}
