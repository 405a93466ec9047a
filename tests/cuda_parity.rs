//! The CUDA engine on a card against the CPU reference: the parity tests of
//! tests/parity (the same bodies as tests/host_parity.rs, which runs them with
//! the host-compiled kernels), on device 0 through cudarc.
//!
//! Without a CUDA device (or a build without kernels) every test is reported as
//! ignored, with the reason printed above the results (tests/harness), unless
//! PSC_LBM_REQUIRE_GPU=1, which makes them fail. Run on the GPU machine:
//! scripts/gpu.sh. PSC_LBM_CUDA_ONE_STREAM=1 PSC_LBM_DEM_GRID=0 reruns every
//! test on one stream and the one-block DEM (CudaOptions::from_env).
use particles_common::Backend;
use psc_lbm::cuda;

#[path = "harness/mod.rs"]
mod harness;
#[path = "kernel_common/mod.rs"]
mod kernel_common;
#[path = "parity/mod.rs"]
mod parity;
#[path = "particles_common/mod.rs"]
mod particles_common;

/// The launcher these tests run on: a card.
type L = cuda::Gpu;
/// Not the host launcher (the card's bounds).
const HOST: bool = false;

fn backend(precision: &'static str) -> Backend {
    Backend::Cuda(precision)
}

/// Why these tests cannot run here, or None where a CUDA device is usable.
fn no_gpu() -> Option<String> {
    if !cuda::built_with_kernels() {
        return Some(cuda::NOT_BUILT.to_string());
    }
    match cuda::devices() {
        Ok(d) if !d.is_empty() => None,
        Ok(_) => Some("the driver reports no device".into()),
        Err(e) => Some(format!("{e:#}")),
    }
}

fn main() {
    let tests = parity::all("a CUDA device");
    harness::run(
        tests,
        |_| no_gpu(),
        &[("a CUDA device", "PSC_LBM_REQUIRE_GPU")],
    )
}
