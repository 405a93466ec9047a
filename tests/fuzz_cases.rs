//! A mutation fuzzer over every key of every shipped case: each leaf value
//! (numbers, strings, booleans, array elements) is replaced in turn by NaN,
//! infinities, 0, negatives, 1e308 and huge integers, and the case goes through
//! what `check` does (parse, units, particles, memory). Every mutant must either
//! be refused with a message that names a key, or, where the lattice is small
//! enough to run here, run 20 CPU steps and either stay finite or stop with the
//! unstable-run message. Nothing may panic or hang (each mutant has 60 s).
//! The counts are printed for the README's reliability figures.
use psc_lbm::case::Case;
use psc_lbm::cpu::CpuEngine;
use psc_lbm::engine::Engine;
use psc_lbm::sim::{self, Backend, Prepared, RunOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{mpsc, Arc};
use std::time::Duration;
use toml::Value;

/// Lattices up to this many cells are run, larger ones only checked.
const RUN_CELLS: usize = 40_000;

fn shipped() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let mut v = Vec::new();
    let mut dirs = vec![root];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

/// Paths to every leaf: table keys and array indices.
fn leaves(v: &Value, path: Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                let mut p = path.clone();
                p.push(k.clone());
                leaves(x, p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                let mut p = path.clone();
                p.push(format!("#{i}"));
                leaves(x, p, out);
            }
        }
        _ => out.push(path),
    }
}

fn get_mut<'a>(v: &'a mut Value, path: &[String]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match k.strip_prefix('#') {
        Some(i) => &mut v.as_array_mut().unwrap()[i.parse::<usize>().unwrap()],
        None => v.as_table_mut().unwrap().get_mut(k).unwrap(),
    })
}

fn mutations(v: &Value) -> Vec<Value> {
    let floats = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -1.0,
        1e308,
        -1e308,
        1e-308,
    ];
    let ints = [0i64, -1, 4_000_000_000, 1_000_000_000_000, i64::MAX];
    match v {
        Value::Float(_) | Value::Integer(_) => floats
            .iter()
            .map(|&f| Value::Float(f))
            .chain(ints.iter().map(|&i| Value::Integer(i)))
            .collect(),
        Value::String(_) => vec![Value::String(String::new()), Value::String("bogus".into())],
        Value::Boolean(b) => vec![Value::Boolean(!b)],
        _ => vec![],
    }
}

#[derive(Debug)]
enum Outcome {
    /// Refused with this message.
    Refused(String),
    /// Ran its steps, fields finite (or the lattice was too big to run here).
    Ran,
    Checked,
    /// Stopped by the stability check (fluid or particles).
    Unstable,
    /// Ran, but a field is not finite at the end.
    NotFinite,
}

fn try_case(text: String, out: PathBuf) -> Outcome {
    let refused = |e: anyhow::Error| Outcome::Refused(format!("{e:#}"));
    let case = match Case::parse(&text) {
        Ok(c) => c,
        Err(e) => return refused(e.into()),
    };
    let prep = match Prepared::new(case, text, Path::new("fuzz.toml"), Some(out)) {
        Ok(p) => p,
        Err(e) => return refused(e),
    };
    if let Err(e) = prep.preflight(Backend::Cpu, false) {
        return refused(e);
    }
    if prep.units.nx * prep.units.ny > RUN_CELLS {
        return Outcome::Checked;
    }
    let (init, start) = match sim::start(&prep, None) {
        Ok(s) => s,
        Err(e) => return refused(e),
    };
    let frozen = init.frozen();
    let mut e = match CpuEngine::new(init) {
        Ok(e) => e,
        Err(e) => return refused(e),
    };
    let opts = RunOptions {
        steps: Some(20),
        ..Default::default()
    };
    match sim::run(
        &prep,
        &mut e,
        start,
        &opts,
        frozen,
        Arc::new(AtomicBool::new(false)),
    ) {
        Ok(_) => {
            let f = e.f().unwrap();
            let parts = e.particles().unwrap();
            let finite = f.iter().all(|v| v.is_finite())
                && parts.is_none_or(|p| p.x.iter().flatten().all(|v| v.is_finite()));
            if finite {
                Outcome::Ran
            } else {
                Outcome::NotFinite
            }
        }
        Err(e) => {
            let m = format!("{e:#}");
            if m.contains("unstable at step") {
                Outcome::Unstable
            } else {
                Outcome::Refused(m)
            }
        }
    }
}

/// A clear message names the key (or the case file, or the command-line flag)
/// it is about.
fn names_a_key(m: &str) -> bool {
    [
        "physical.",
        "numerical.",
        "particles.",
        "output.",
        "case file",
        "title",
    ]
    .iter()
    .any(|k| m.contains(k))
}

#[test]
fn every_key_of_every_shipped_case_survives_mutation() {
    let scratch = std::env::temp_dir().join(format!("psc-lbm-fuzz-{}", std::process::id()));
    let mut inputs = 0;
    let (mut refused, mut ran, mut checked, mut unstable) = (0, 0, 0, 0);
    let mut failures = Vec::new();
    for path in shipped() {
        let base: Value = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut paths = Vec::new();
        leaves(&base, vec![], &mut paths);
        for leaf in paths {
            let original = get_mut(&mut base.clone(), &leaf).clone();
            for m in mutations(&original) {
                let mut v = base.clone();
                *get_mut(&mut v, &leaf) = m.clone();
                let text = toml::to_string(&v).unwrap();
                inputs += 1;
                let what = format!(
                    "{}: {} = {m}",
                    path.file_name().unwrap().to_string_lossy(),
                    leaf.join(".")
                );
                let out = scratch.join(format!("m{inputs}"));
                let (tx, rx) = mpsc::channel();
                std::thread::spawn(move || {
                    let r = std::panic::catch_unwind(|| try_case(text, out));
                    let _ = tx.send(r);
                });
                match rx.recv_timeout(Duration::from_secs(60)) {
                    Err(_) => failures.push(format!("{what}: no answer in 60 s (hang)")),
                    Ok(Err(_)) => failures.push(format!("{what}: panicked")),
                    Ok(Ok(Outcome::Refused(msg))) => {
                        refused += 1;
                        if !names_a_key(&msg) {
                            failures.push(format!("{what}: refused without naming a key: {msg}"));
                        }
                    }
                    Ok(Ok(Outcome::Ran)) => ran += 1,
                    Ok(Ok(Outcome::Checked)) => checked += 1,
                    Ok(Ok(Outcome::Unstable)) => unstable += 1,
                    Ok(Ok(Outcome::NotFinite)) => {
                        failures.push(format!("{what}: ran to non-finite values"))
                    }
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    eprintln!(
        "fuzz: {inputs} inputs over {} cases: {refused} refused with a named key, {ran} ran 20 steps finite, \
         {unstable} stopped as unstable, {checked} accepted by check (too large to run here); {} failures",
        shipped().len(),
        failures.len()
    );
    assert!(inputs > 1000, "only {inputs} inputs");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
