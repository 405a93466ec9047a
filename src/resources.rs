//! What a run needs of the machine, worked out before anything large is
//! allocated: host memory per engine (the CUDA engine's device memory is
//! `cuda::CudaEngine::bytes_needed`, checked against the card when it opens),
//! against the memory this process may still take.
//!
//! The host figures count the arrays alive together at the worst moment of a
//! run (bytes per cell, D2Q9; on the 3D lattice the same arrays with 19
//! populations and 3 velocity components):
//!
//! * CPU engine: `f` and `f_next` (2 x 9 f64 = 144), rho and u (24), flags (2),
//!   and, while a frame or checkpoint is written, copies of the fields or of
//!   `f` (at most 80); with particles the PSC map (count, 2 slots of id,
//!   fraction and force: 77), one-way runs the frozen flow twice (engine and
//!   time loop: 48, 64 in 3D); a restart reads the checkpoint's `f` (72) while the start
//!   still holds the initial one. `--backend auto` copies the start once more
//!   (72) to try the CUDA engine first.
//! * CUDA engine: the start (`f` as f64 72, rho and u 24) and its upload copy
//!   (9 T), then the downloads of frames and checkpoints (at most 9 T + 72).
//!
//! The resulting estimates are checked against the measured peak of real runs
//! by tests/reliability.rs.

use crate::case::Coupling;

/// Bytes per particle beyond the per-cell arrays (state, DEM pair list, its
/// bins and history, on either side), generous.
pub const BYTES_PER_PARTICLE: u64 = 2048;

/// The engine a run uses, for its memory needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineKind {
    Cpu,
    /// The CUDA engine in f32 (`false`) or f64 (`true`).
    Cuda {
        f64: bool,
    },
}

/// What a run holds, for its memory needs.
#[derive(Debug, Clone, Copy)]
pub struct Footprint {
    pub cells: u64,
    /// On the 3D lattice (19 populations and 3 velocity components a cell, not 9 and 2).
    pub three_d: bool,
    /// Particle count and coupling, if any.
    pub particles: Option<(u64, Coupling)>,
    /// The run starts from a checkpoint.
    pub restart: bool,
    /// `--backend auto`: the start is copied to try the CUDA engine.
    pub auto: bool,
}

/// Host bytes the run needs with `engine`.
pub fn host_bytes(fp: &Footprint, engine: EngineKind) -> u64 {
    let n = fp.cells;
    // populations and velocity components a cell; f64 f is 8 q bytes a cell
    let (q, d): (u64, u64) = if fp.three_d { (19, 3) } else { (9, 2) };
    let (f, fields) = (8 * q, 8 * (1 + d));
    let per_cell: u64 = match engine {
        EngineKind::Cpu => {
            let mut b = 2 * f + fields + 2 + f + 8;
            if let Some((_, c)) = fp.particles {
                b += 77;
                if c == Coupling::OneWay {
                    b += 2 * fields;
                }
            }
            if fp.restart {
                b += f;
            }
            b
        }
        EngineKind::Cuda { f64 } => {
            let t = if f64 { 8 } else { 4 };
            let mut b = f + fields + 2 + q * t + f + 8;
            if let Some((_, Coupling::OneWay)) = fp.particles {
                b += fields;
            }
            if fp.restart {
                b += f;
            }
            b
        }
    };
    let auto = if fp.auto { f + fields } else { 0 };
    let np = fp.particles.map_or(0, |(np, _)| np);
    n.saturating_mul(per_cell + auto)
        .saturating_add(np.saturating_mul(BYTES_PER_PARTICLE))
        .saturating_add(64 << 20)
}

/// Memory this process may still allocate, and what limits it: the least of the
/// kernel's MemAvailable, the cgroup limit (v2 `memory.max` less
/// `memory.current`, or v1) and the address-space and data-segment limits
/// (`ulimit -v`, `-d`) less what the process already maps. `None` where none of
/// them can be read (not Linux).
pub fn available_host_bytes() -> Option<(u64, String)> {
    let mut best: Option<(u64, String)> = None;
    let mut offer = |bytes: u64, what: String| {
        if best.as_ref().is_none_or(|(b, _)| bytes < *b) {
            best = Some((bytes, what));
        }
    };
    let kib_field = |text: &str, key: &str| -> Option<u64> {
        text.lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l[key.len()..].split_whitespace().next())
            .and_then(|v| v.parse::<u64>().ok())
            .map(|k| k * 1024)
    };
    if let Ok(m) = std::fs::read_to_string("/proc/meminfo") {
        if let Some(b) = kib_field(&m, "MemAvailable:") {
            offer(b, "available memory (MemAvailable)".into());
        }
    }
    let read_u64 = |p: &str| -> Option<u64> {
        std::fs::read_to_string(p)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
    };
    if let Some(cg) = cgroup_dir() {
        let d = cg.display();
        if let (Some(max), Some(cur)) = (
            read_u64(&format!("{d}/memory.max")),
            read_u64(&format!("{d}/memory.current")),
        ) {
            offer(max.saturating_sub(cur), "the cgroup's memory.max".into());
        }
    }
    if let (Some(max), Some(cur)) = (
        read_u64("/sys/fs/cgroup/memory/memory.limit_in_bytes"),
        read_u64("/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ) {
        if max < (1 << 60) {
            offer(max.saturating_sub(cur), "the cgroup's memory limit".into());
        }
    }
    if let (Ok(limits), Ok(status)) = (
        std::fs::read_to_string("/proc/self/limits"),
        std::fs::read_to_string("/proc/self/status"),
    ) {
        for (name, field, flag) in [
            ("Max address space", "VmSize:", "-v"),
            ("Max data size", "VmData:", "-d"),
        ] {
            let soft = limits
                .lines()
                .find(|l| l.starts_with(name))
                .and_then(|l| l[name.len()..].split_whitespace().next())
                .and_then(|v| v.parse::<u64>().ok());
            if let (Some(lim), Some(used)) = (soft, kib_field(&status, field)) {
                offer(
                    lim.saturating_sub(used),
                    format!("the process limit (ulimit {flag})"),
                );
            }
        }
    }
    best
}

/// The process's own cgroup v2 folder, if the unified hierarchy is mounted.
fn cgroup_dir() -> Option<std::path::PathBuf> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let rel = text.lines().find_map(|l| l.strip_prefix("0::"))?;
    let dir = std::path::Path::new("/sys/fs/cgroup").join(rel.trim_start_matches('/'));
    dir.join("memory.max").exists().then_some(dir)
}

/// The peak resident memory of this process so far (VmHWM), where Linux tells.
pub fn peak_resident_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let l = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    l["VmHWM:".len()..]
        .split_whitespace()
        .next()?
        .parse::<u64>()
        .ok()
        .map(|k| k * 1024)
}

/// `bytes` as GiB with two decimals.
pub fn gib(bytes: u64) -> String {
    format!("{:.2} GiB", bytes as f64 / (1u64 << 30) as f64)
}
