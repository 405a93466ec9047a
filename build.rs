//! Build script.
//!
//! 1. Compiles kernels/layout_check.c (the C side of the layout assertions for
//!    kernels/params.h) with the C compiler through `cc`.
//! 2. Compiles the CUDA kernels for the CPU as well (kernels/host/host.cpp, the
//!    .cu files with kernels/host/shim.h) with the C++ compiler, no FMA
//!    contraction: the CUDA engine's host launcher (src/cuda/launch.rs `Host`) runs them serially, tests/host_parity.rs
//!    checks them against the CPU reference on machines without a GPU.
//! 3. Compiles the CUDA kernels (kernels/all.cu, which includes the others) with
//!    nvcc into ONE fatbin in OUT_DIR, embedded by src/cuda with `include_bytes!`,
//!    and sets `cfg(psc_lbm_kernels)`. nvcc is looked for in CUDA_HOME, CUDA_PATH,
//!    on PATH, in /usr/local/cuda and in target/nvcc-venv (scripts/nvcc-venv).
//!    Targets: SASS for sm_75, sm_80, sm_86, sm_89, sm_90 and sm_120 where
//!    `nvcc --list-gpu-arch` knows them (sm_61 too with a CUDA 12 nvcc) plus PTX
//!    of the highest; PSC_LBM_CUDA_ARCHS (e.g. "sm_90,sm_80") overrides the list.
//!    Without nvcc the build succeeds with a warning and the CUDA engine reports
//!    that it was built without kernels. With nvcc, a kernel compile error fails
//!    the build. No --use_fast_math: the f64 kernels are checked against the CPU.
//! 4. With CUDA 12's NVRTC (PSC_LBM_NVRTC12, the path of libnvrtc.so.12, else
//!    target/nvrtc12-venv from scripts/nvrtc12): the same kernels as PTX for
//!    compute_61 (Pascal, the GeForce GTX 10 series, which CUDA 13 does not
//!    target), by scripts/ptx61.py, embedded beside the fatbin with
//!    `cfg(psc_lbm_ptx61)`; the engine loads it on cards the fatbin has no image
//!    for. Without NVRTC the build goes on without it (PSC_LBM_REQUIRE_PTX61=1
//!    makes that an error).
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=kernels");
    println!("cargo:rerun-if-changed=kernels/params.h");
    println!("cargo:rerun-if-changed=kernels/layout_check.c");
    for v in [
        "CUDA_HOME",
        "CUDA_PATH",
        "PSC_LBM_CUDA_ARCHS",
        "PSC_LBM_NO_CUDA",
        "PSC_LBM_NVRTC12",
        "PSC_LBM_REQUIRE_PTX61",
    ] {
        println!("cargo:rerun-if-env-changed={v}");
    }
    println!("cargo::rustc-check-cfg=cfg(psc_lbm_kernels)");
    cc::Build::new()
        .file("kernels/layout_check.c")
        .include(Path::new("kernels"))
        .warnings(true)
        .compile("psc_layout_check");
    build_host_kernels();
    build_kernels();
    build_ptx61();
}

/// libnvrtc.so.12 from PSC_LBM_NVRTC12 or target/nvrtc12-venv.
fn find_nvrtc12() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("PSC_LBM_NVRTC12") {
        return Some(PathBuf::from(p));
    }
    let lib = manifest_dir().join("target/nvrtc12-venv/lib");
    std::fs::read_dir(lib).ok()?.flatten().find_map(|e| {
        let p = e
            .path()
            .join("site-packages/nvidia/cuda_nvrtc/lib/libnvrtc.so.12");
        p.exists().then_some(p)
    })
}

/// Step 4 of the module doc: the compute_61 PTX.
fn build_ptx61() {
    println!("cargo::rustc-check-cfg=cfg(psc_lbm_ptx61)");
    println!("cargo:rerun-if-changed=scripts/ptx61.py");
    if std::env::var("PSC_LBM_NO_CUDA").is_ok_and(|v| v == "1") {
        return;
    }
    let Some(lib) = find_nvrtc12() else {
        if std::env::var("PSC_LBM_REQUIRE_PTX61").is_ok_and(|v| v == "1") {
            panic!(
                "PSC_LBM_REQUIRE_PTX61 is set but no CUDA 12 NVRTC was found: run scripts/nvrtc12"
            );
        }
        return;
    };
    let out =
        PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("psc_lbm_kernels_sm61.ptx");
    let r = Command::new("python3")
        .arg(manifest_dir().join("scripts/ptx61.py"))
        .arg(&lib)
        .arg(manifest_dir().join("kernels"))
        .arg(&out)
        .output()
        .unwrap_or_else(|e| panic!("running python3 scripts/ptx61.py: {e}"));
    if !r.status.success() {
        panic!(
            "NVRTC ({}) failed compiling kernels/all.cu for compute_61:\n{}",
            lib.display(),
            String::from_utf8_lossy(&r.stderr)
        );
    }
    println!("cargo:rustc-cfg=psc_lbm_ptx61");
}

/// kernels/host/host.cpp with the C++ compiler, when there is one (else the
/// build goes on without, cuda::launch::Host says so and its tests skip).
fn build_host_kernels() {
    println!("cargo::rustc-check-cfg=cfg(psc_lbm_host_kernels)");
    let mut b = cc::Build::new();
    b.cpp(true)
        .file("kernels/host/host.cpp")
        .include(Path::new("kernels"))
        .std("c++14")
        .opt_level(2)
        .flag("-ffp-contract=off")
        .flag_if_supported("-Wno-unknown-pragmas")
        .cpp_link_stdlib(None) // no C++ library is used
        .warnings(true);
    let cxx = b.get_compiler();
    let runs = Command::new(cxx.path())
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !runs {
        println!(
            "cargo:warning=no C++ compiler ({}): building without the host-compiled kernels \
             (tests/host_parity.rs skips); install g++ to check the kernel source on the CPU",
            cxx.path().display()
        );
        return;
    }
    b.compile("psc_host_kernels");
    println!("cargo:rustc-cfg=psc_lbm_host_kernels");
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"))
}

/// nvcc candidates in the documented order; the first that runs wins.
fn find_nvcc() -> Option<PathBuf> {
    let mut cands: Vec<PathBuf> = Vec::new();
    for v in ["CUDA_HOME", "CUDA_PATH"] {
        if let Ok(h) = std::env::var(v) {
            if !h.is_empty() {
                cands.push(Path::new(&h).join("bin/nvcc"));
            }
        }
    }
    if let Some(path) = std::env::var_os("PATH") {
        for d in std::env::split_paths(&path) {
            cands.push(d.join("nvcc"));
        }
    }
    cands.push(PathBuf::from("/usr/local/cuda/bin/nvcc"));
    let venv_lib = manifest_dir().join("target/nvcc-venv/lib");
    if let Ok(rd) = std::fs::read_dir(&venv_lib) {
        let mut py: Vec<PathBuf> = rd.flatten().map(|e| e.path()).collect();
        py.sort();
        for p in py {
            cands.push(p.join("site-packages/nvidia/cu13/bin/nvcc"));
        }
    }
    cands.into_iter().find(|c| {
        c.is_file()
            && Command::new(c)
                .arg("--version")
                .output()
                .map(|o| o.status.success())
                .unwrap_or(false)
    })
}

/// Major CUDA release of this nvcc ("release 13.0" in `nvcc --version`).
fn nvcc_major(nvcc: &Path) -> u32 {
    let out = Command::new(nvcc)
        .arg("--version")
        .output()
        .expect("nvcc --version");
    let text = String::from_utf8_lossy(&out.stdout);
    text.split("release ")
        .nth(1)
        .and_then(|s| s.split('.').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(0)
}

/// Compute capabilities nvcc knows (`compute_90` -> 90).
fn known_archs(nvcc: &Path) -> Vec<u32> {
    let Ok(out) = Command::new(nvcc).arg("--list-gpu-arch").output() else {
        return Vec::new();
    };
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter_map(|w| w.strip_prefix("compute_"))
        .filter_map(|s| s.parse().ok())
        .collect()
}

fn build_kernels() {
    if std::env::var_os("PSC_LBM_NO_CUDA").is_some() {
        println!("cargo:warning=PSC_LBM_NO_CUDA is set: building without CUDA kernels");
        println!("cargo:rustc-env=PSC_LBM_KERNEL_TARGETS=");
        return;
    }
    println!("cargo:rerun-if-env-changed=PSC_LBM_REQUIRE_KERNELS");
    let Some(nvcc) = find_nvcc() else {
        if std::env::var_os("PSC_LBM_REQUIRE_KERNELS").is_some() {
            panic!(
                "PSC_LBM_REQUIRE_KERNELS is set but no nvcc was found (CUDA_HOME, CUDA_PATH, PATH, \
                 /usr/local/cuda, target/nvcc-venv): run scripts/nvcc-venv"
            );
        }
        println!(
            "cargo:warning=no nvcc found (CUDA_HOME, CUDA_PATH, PATH, /usr/local/cuda, target/nvcc-venv): \
             building without CUDA kernels; set CUDA_HOME or run scripts/nvcc-venv"
        );
        println!("cargo:rustc-env=PSC_LBM_KERNEL_TARGETS=");
        return;
    };
    let major = nvcc_major(&nvcc);
    let known = known_archs(&nvcc);
    let archs: Vec<u32> = match std::env::var("PSC_LBM_CUDA_ARCHS") {
        Ok(s) if !s.trim().is_empty() => s
            .split(',')
            .map(|a| {
                let t = a
                    .trim()
                    .trim_start_matches("sm_")
                    .trim_start_matches("compute_");
                t.parse::<u32>().unwrap_or_else(|_| {
                    panic!("PSC_LBM_CUDA_ARCHS: cannot read {a:?} (expected e.g. sm_90,sm_80)")
                })
            })
            .collect(),
        _ => {
            let mut want = vec![75, 80, 86, 89, 90, 120];
            if major > 0 && major < 13 {
                want.insert(0, 61);
            }
            let v: Vec<u32> = want.into_iter().filter(|a| known.contains(a)).collect();
            if v.is_empty() {
                vec![known.iter().copied().max().unwrap_or(75)]
            } else {
                v
            }
        }
    };
    let mut archs = archs;
    archs.sort_unstable();
    archs.dedup();
    let highest = *archs.last().expect("at least one arch");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    let fatbin = out_dir.join("psc_lbm_kernels.fatbin");
    let log = out_dir.join("ptxas.log");
    let mut cmd = Command::new(&nvcc);
    cmd.arg("-fatbin")
        .args(["-O3", "-lineinfo", "-std=c++17", "--threads", "0"])
        .arg("-Xptxas=-v")
        .arg("-I")
        .arg(manifest_dir().join("kernels"));
    for a in &archs {
        cmd.arg(format!("-gencode=arch=compute_{a},code=sm_{a}"));
    }
    cmd.arg(format!(
        "-gencode=arch=compute_{highest},code=compute_{highest}"
    ));
    cmd.arg(manifest_dir().join("kernels/all.cu"))
        .arg("-o")
        .arg(&fatbin);
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", nvcc.display()));
    let _ = std::fs::write(
        &log,
        [out.stdout.as_slice(), out.stderr.as_slice()].concat(),
    );
    if !out.status.success() {
        panic!(
            "nvcc failed compiling kernels/all.cu ({}):\n{}\n{}",
            nvcc.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let targets: Vec<String> = archs
        .iter()
        .map(|a| format!("sm_{a}"))
        .chain(std::iter::once(format!("compute_{highest}")))
        .collect();
    println!("cargo:rustc-cfg=psc_lbm_kernels");
    println!(
        "cargo:rustc-env=PSC_LBM_KERNEL_TARGETS={} (nvcc {}, CUDA {major})",
        targets.join(","),
        nvcc.display()
    );
}
