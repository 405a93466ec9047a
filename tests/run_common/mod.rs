//! Whole runs through the time loop into an output folder, and their CSV
//! files read back by column (tests/budget.rs, tests/forces.rs; tests/sweep.rs
//! takes its folders; tests/run_restart.rs and tests/spheres_cases.rs the
//! engine at the end).

use psc_lbm::case::Case;
use psc_lbm::cpu::CpuEngine;
use psc_lbm::sim::{self, Ending, Prepared, RunOptions};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// A fresh folder under the temporary directory for the test `name`.
pub fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("psc-lbm-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The case `text` prepared to write into `out`.
pub fn prepare(text: &str, out: &Path) -> Prepared {
    let case = Case::parse(text).unwrap();
    Prepared::new(
        case,
        text.to_string(),
        Path::new("t.toml"),
        Some(out.to_path_buf()),
    )
    .unwrap()
}

/// Runs `prep` on the CPU engine up to `steps` (or its end) from `restart`
/// (one-way: in the frozen fields the start carries); returns the engine at
/// the end and how the run ended.
pub fn run_engine(
    prep: &Prepared,
    steps: Option<u64>,
    restart: Option<&Path>,
) -> (CpuEngine, Ending) {
    let (init, start) = sim::start(prep, restart).unwrap();
    let frozen = init.frozen();
    let mut e = CpuEngine::new(init).unwrap();
    let opts = RunOptions {
        steps,
        ..Default::default()
    };
    let rep = sim::run(
        prep,
        &mut e,
        start,
        &opts,
        frozen,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    (e, rep.ending)
}

/// Runs the case `text` on the CPU engine into `out`, up to `steps` (or its
/// end), from `restart`.
pub fn run(text: &str, out: &Path, steps: Option<u64>, restart: Option<&Path>) -> Prepared {
    let prep = prepare(text, out);
    run_engine(&prep, steps, restart);
    prep
}

/// The CSV's columns by name (lines starting with # skipped).
pub fn columns(path: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let names: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: HashMap<String, Vec<f64>> = names.iter().map(|n| (n.clone(), vec![])).collect();
    for l in lines {
        for (n, v) in names.iter().zip(l.split(',')) {
            cols.get_mut(n).unwrap().push(v.parse().unwrap());
        }
    }
    cols
}
