//! The CUDA engine: the kernels of kernels/*.cu (compiled by build.rs into one
//! fatbin embedded in the binary) driven through cudarc's driver API, loaded at
//! run time (`dynamic-loading`), so the same binary runs on machines without a
//! GPU or driver: [`open`] then fails with a clear message and `--backend auto`
//! falls back to the CPU.
//!
//! [`CudaEngine`] mirrors `cpu::CpuEngine` method for method; every kernel `name`
//! has a host wrapper `CudaEngine::name` and a CPU twin `cpu::name`
//! (docs/DESIGN.md). The launches of each stage sit in the file named as its
//! kernels' (`fluid`, `psc`, `dem`, `drag`; docs/DESIGN.md, "Source layout"),
//! the engine that strings them together in `engine`, and run through one of
//! the two launchers of `launch`: a card ([`Gpu`]) or the host-compiled kernels
//! ([`Host`], serially, for checks without a GPU). Precision: f32 (default)
//! or f64 (verification), chosen by the case's `numerical.precision`. Design:
//! docs/DESIGN.md ("CUDA engine"); measured figures: docs/PERFORMANCE.md and
//! docs/VALIDATION.md.
pub mod bench;
pub mod bench_particles;
mod dem;
pub mod dem3;
mod drag;
mod engine;
mod fluid;
pub mod launch;
mod psc;
pub mod psc3;

pub use engine::{CudaEngine, CudaOptions};
pub use launch::{Gpu, Host, Launcher};
pub use psc::PscSlots;

use crate::engine::{Engine, EngineInit};
use crate::lattice::W;
use anyhow::{anyhow, bail, Context, Result};
use cudarc::driver::{CudaContext, DeviceRepr, ValidAsZeroBits};
use std::sync::Arc;

/// The embedded kernels (one fatbin), when build.rs found nvcc. A `static`, so
/// that the bytes exist once in a binary (a `const` is copied into every crate
/// that instantiates the generic engine).
#[cfg(psc_lbm_kernels)]
pub(crate) static FATBIN: Option<&[u8]> = Some(include_bytes!(concat!(
    env!("OUT_DIR"),
    "/psc_lbm_kernels.fatbin"
)));
#[cfg(not(psc_lbm_kernels))]
pub(crate) static FATBIN: Option<&[u8]> = None;

/// The same kernels as PTX for compute_61 (Pascal), from CUDA 12's NVRTC
/// (build.rs, scripts/ptx61.py), when the build had it.
#[cfg(psc_lbm_ptx61)]
pub(crate) static PTX61: Option<&str> = Some(include_str!(concat!(
    env!("OUT_DIR"),
    "/psc_lbm_kernels_sm61.ptx"
)));
#[cfg(not(psc_lbm_ptx61))]
pub(crate) static PTX61: Option<&str> = None;

/// The kernel image a card runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Image {
    /// The fatbin: SASS for the card, or its highest PTX JIT-compiled.
    Fatbin,
    /// The compute_61 PTX, JIT-compiled by the driver (Pascal cards; on any
    /// card with PSC_LBM_FORCE_PTX61=1).
    Ptx61,
}

/// The smallest compute capability the fatbin has SASS for (`sm_XY` in
/// KERNEL_TARGETS), 0 without a fatbin.
fn fatbin_min_cc() -> u32 {
    KERNEL_TARGETS
        .split([',', ' '])
        .filter_map(|t| t.strip_prefix("sm_")?.parse().ok())
        .min()
        .unwrap_or(0)
}

/// The image a card of compute capability `cc` (e.g. 61, 90) gets: the fatbin
/// from its lowest target up, else the compute_61 PTX from 6.1 up;
/// `force_ptx61` (PSC_LBM_FORCE_PTX61=1) takes the PTX on any card, to check
/// that image where no Pascal card is at hand.
pub fn image_for(cc: u32, force_ptx61: bool) -> Result<Image> {
    if force_ptx61 {
        return match PTX61 {
            Some(_) => Ok(Image::Ptx61),
            None => bail!("PSC_LBM_FORCE_PTX61=1, but this build has no compute_61 PTX (run scripts/nvrtc12, then rebuild)"),
        };
    }
    if FATBIN.is_some() && cc >= fatbin_min_cc() {
        return Ok(Image::Fatbin);
    }
    if PTX61.is_some() && cc >= 61 {
        return Ok(Image::Ptx61);
    }
    bail!(
        "no kernel image for this card (compute capability {}.{}): this build has {}{}",
        cc / 10,
        cc % 10,
        if FATBIN.is_some() {
            KERNEL_TARGETS
        } else {
            "no fatbin"
        },
        if PTX61.is_some() {
            ", and compute_61 PTX (6.1 and up)"
        } else {
            "; for Pascal cards (6.1) build with scripts/nvrtc12 first"
        }
    )
}

/// Whether PSC_LBM_FORCE_PTX61=1 (debugging: the compute_61 PTX on any card).
pub(crate) fn force_ptx61() -> bool {
    std::env::var("PSC_LBM_FORCE_PTX61").is_ok_and(|v| v == "1")
}

/// What `info` says of the images of this build.
pub fn images() -> String {
    let fat = if FATBIN.is_some() {
        KERNEL_TARGETS.to_string()
    } else {
        NOT_BUILT.to_string()
    };
    match PTX61 {
        Some(_) => format!("{fat}; compute_61 PTX for Pascal (CUDA 12.0 NVRTC)"),
        None => format!("{fat}; no compute_61 PTX (Pascal cards: build after scripts/nvrtc12)"),
    }
}

/// Why the CUDA engine cannot run in a build without kernels.
pub const NOT_BUILT: &str =
    "built without CUDA kernels (no nvcc found: set CUDA_HOME or run scripts/nvcc-venv)";

/// The GPU targets in the embedded fatbin ("" without kernels).
pub const KERNEL_TARGETS: &str = env!("PSC_LBM_KERNEL_TARGETS");

/// Whether this build carries the CUDA kernels (a fatbin or the compute_61 PTX).
pub fn built_with_kernels() -> bool {
    FATBIN.is_some() || PTX61.is_some()
}

/// Working precision of the CUDA engine's lattice.
pub trait Real: launch::Elem + Sync + Into<f64> {
    /// Kernel name suffix and description ("f32" or "f64").
    const NAME: &'static str;
    /// The kernels store f - w, not f (kernels/common.cuh `centred`).
    const CENTRED: bool;
    fn from_f64(v: f64) -> Self;
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    const CENTRED: bool = true;
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    const CENTRED: bool = false;
    fn from_f64(v: f64) -> Self {
        v
    }
}

/// The populations f (layout of docs/DESIGN.md) in the form the kernels store
/// them in precision T: h_i = f_i - w_i in f32 (kernels/common.cuh: the
/// deviation from rest keeps the digits that f itself would round away), f in
/// f64 (exact round trips, as the CPU reference). [`unstore`] is the inverse.
pub fn store<T: Real>(f: &[f64]) -> Vec<T> {
    store_with::<T>(f, &W)
}

/// f from the kernels' stored form of precision T (already widened to f64).
pub fn unstore<T: Real>(stored: Vec<f64>) -> Vec<f64> {
    unstore_with::<T>(stored, &W)
}

/// [`store`] for the 3D lattice (D3Q19 weights).
pub fn store3<T: Real>(f: &[f64]) -> Vec<T> {
    store_with::<T>(f, &crate::lattice3::W3)
}

/// [`unstore`] for the 3D lattice.
pub fn unstore3<T: Real>(stored: Vec<f64>) -> Vec<f64> {
    unstore_with::<T>(stored, &crate::lattice3::W3)
}

/// The stored form of f in precision T for a lattice of weights `w` (f holds
/// one plane per velocity).
fn store_with<T: Real>(f: &[f64], w: &[f64]) -> Vec<T> {
    if !T::CENTRED {
        return f.iter().map(|&v| T::from_f64(v)).collect();
    }
    let n = f.len() / w.len();
    f.iter()
        .enumerate()
        .map(|(k, &v)| T::from_f64(v - w[k / n]))
        .collect()
}

fn unstore_with<T: Real>(mut stored: Vec<f64>, w: &[f64]) -> Vec<f64> {
    if T::CENTRED {
        let n = (stored.len() / w.len()).max(1);
        for (plane, w) in stored.chunks_mut(n).zip(w) {
            plane.iter_mut().for_each(|v| *v += w);
        }
    }
    stored
}

// SAFETY: plain `#[repr(C)]` structs of fixed-width fields (bindgen mirrors of
// kernels/params.h, layout asserted by tests/bindings.rs), copied as the
// kernels declare them.
unsafe impl DeviceRepr for crate::params::ParticleState {}
unsafe impl ValidAsZeroBits for crate::params::ParticleState {}
unsafe impl DeviceRepr for crate::params::SphereState {}
unsafe impl ValidAsZeroBits for crate::params::SphereState {}

/// Runs a driver call that may panic when no driver library is present
/// (cudarc's dynamic loading panics on a missing libcuda) and turns the panic
/// into an error.
pub(crate) fn guarded<R>(what: &str, f: impl FnOnce() -> Result<R>) -> Result<R> {
    // SAFETY: only probes whether libcuda can be loaded.
    let present = std::panic::catch_unwind(|| unsafe { cudarc::driver::sys::is_culib_present() })
        .unwrap_or(false);
    if !present {
        bail!("no CUDA driver found on this machine (libcuda could not be loaded)");
    }
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    match r {
        Ok(r) => r.with_context(|| what.to_string()),
        Err(e) => {
            let msg = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panic".into());
            Err(anyhow!("{what}: the CUDA driver failed: {msg}"))
        }
    }
}

/// A context on device `ordinal`, with cudarc's per-buffer event tracking off
/// (the engine orders its two streams with events itself).
pub(crate) fn context(ordinal: usize) -> Result<Arc<CudaContext>> {
    guarded("opening the CUDA device", || {
        let count = CudaContext::device_count().map_err(|e| anyhow!("{e:?}"))?;
        if count <= 0 {
            bail!("no CUDA device");
        }
        if ordinal >= count as usize {
            bail!("CUDA device {ordinal} requested, the driver reports {count}");
        }
        let ctx = CudaContext::new(ordinal).map_err(|e| anyhow!("{e:?}"))?;
        // SAFETY: the engine orders its fluid and particle streams with explicit
        // events and synchronises both before freeing (launch::Gpu's Drop).
        unsafe { ctx.disable_event_tracking() };
        Ok(ctx)
    })
}

/// One line per device the driver reports: name, memory, compute capability.
pub fn devices() -> Result<Vec<String>> {
    guarded("listing CUDA devices", || {
        let count = CudaContext::device_count().map_err(|e| anyhow!("{e:?}"))?;
        let mut out = Vec::new();
        for k in 0..count.max(0) as usize {
            let ctx = CudaContext::new(k).map_err(|e| anyhow!("{e:?}"))?;
            let name = ctx.name().map_err(|e| anyhow!("{e:?}"))?;
            let total = ctx.total_mem().map_err(|e| anyhow!("{e:?}"))?;
            let (free, _) = ctx.mem_get_info().map_err(|e| anyhow!("{e:?}"))?;
            let (ma, mi) = ctx.compute_capability().map_err(|e| anyhow!("{e:?}"))?;
            let image = match image_for((10 * ma + mi) as u32, force_ptx61()) {
                Ok(Image::Fatbin) => "kernels: the fatbin".to_string(),
                Ok(Image::Ptx61) => {
                    "kernels: the compute_61 PTX, JIT-compiled by the driver".to_string()
                }
                Err(e) => format!("{e}"),
            };
            out.push(format!(
                "{name}, {:.1} GiB ({:.1} GiB free), sm_{ma}{mi}; {image}",
                total as f64 / GIB,
                free as f64 / GIB
            ));
        }
        Ok(out)
    })
}

pub(crate) const GIB: f64 = (1u64 << 30) as f64;

/// Opens the CUDA engine on device `ordinal` in `precision` ("f32" or "f64").
pub fn open(init: EngineInit, ordinal: usize, precision: &str) -> Result<Box<dyn Engine>> {
    if !built_with_kernels() {
        bail!(NOT_BUILT);
    }
    open_on::<Gpu>(init, ordinal, precision)
}

/// [`open`] on launcher `L` (e.g. [`Host`], the host-compiled kernels).
pub fn open_on<L: Launcher>(
    init: EngineInit,
    ordinal: usize,
    precision: &str,
) -> Result<Box<dyn Engine>> {
    Ok(match precision {
        "f32" => Box::new(CudaEngine::<f32, L>::new(init, ordinal)?),
        "f64" => Box::new(CudaEngine::<f64, L>::new(init, ordinal)?),
        other => bail!("precision {other:?}: the CUDA engine runs \"f32\" or \"f64\""),
    })
}
