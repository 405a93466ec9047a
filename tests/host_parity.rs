//! The CUDA engine on its host launcher (src/cuda/launch.rs `Host`: the
//! kernels of kernels/*.cu compiled for the CPU by the C++ compiler, run
//! serially) against the CPU reference: the parity tests of tests/parity, the
//! same bodies as tests/cuda_parity.rs runs on a card, here on any machine. The
//! engine's launch sequence, argument structs and buffers are the ones a card
//! runs; what only a card checks is listed in src/cuda/launch.rs.
//!
//! In a build without the host kernels (no C++ compiler) every test is
//! reported as ignored, with the reason (tests/harness), unless
//! PSC_LBM_REQUIRE_HOST_KERNELS=1 (set by .ci/run), which makes them fail.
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

/// The launcher these tests run on: the host-compiled kernels.
type L = cuda::Host;
/// The host launcher (its tighter bounds: no FMA contraction).
const HOST: bool = true;

fn backend(precision: &'static str) -> Backend {
    Backend::Host(precision)
}

fn main() {
    let tests = parity::all("the host-compiled kernels");
    harness::run(
        tests,
        |_| (!cuda::launch::host_available()).then(|| cuda::launch::HOST_NOT_BUILT.to_string()),
        &[("the host-compiled kernels", "PSC_LBM_REQUIRE_HOST_KERNELS")],
    )
}
