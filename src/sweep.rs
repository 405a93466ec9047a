//! `psc-lbm sweep SWEEP.toml`: the runs of a parameter study from one base case,
//! each a `psc-lbm run` of its own (a child process of this binary, so one run's
//! failure or its memory cannot take the others down), with resume and one CSV
//! summary.
//!
//! ```toml
//! base = "../cases/paper/fourway_64.toml"   # relative to the sweep file
//! out = "out/loading"                        # default out/<sweep file name>
//! [set]                                      # every run
//! "numerical.steps" = 20000
//! [vary]                                     # every combination (keys sorted, the last fastest)
//! "particles.count" = [16, 64, 256]
//! "numerical.lattice_velocity" = [0.05, 0.025]
//! # or, instead of [vary], a table of runs:
//! # [[runs]]
//! # name = "dense"                          # its folder
//! # unset = ["particles.count"]             # removed from the base first
//! # set = { "particles.volume_fraction" = 0.1 }
//! [summary]
//! columns = ["probes.csv:dp_pa", "probes.csv:ux_centre_m_per_s"]
//! after = 0.5     # mean over the rows from this fraction of the run's steps; default the last row
//! ```
//!
//! Each run writes into `OUT/<name>`, by default `NNNN_<its keys>` (NNNN its
//! place in the sweep). A run
//! that finished is marked by `sweep-done` there and not run again; one that
//! stopped (Ctrl-C, a job's time limit, a crash after a checkpoint) continues
//! from its `checkpoint.h5`. Runs go one per slot: `--devices 0,1` gives one
//! slot per GPU, `--per-device N` several runs on each card (small ones that
//! fit together), `--jobs N` the slots of the CPU engine. `--shard i/N` takes
//! the runs whose place is i modulo N: a scheduler's job array runs the sweep
//! with no other glue, each job writing `summary_i_of_N.csv`.
use anyhow::{bail, ensure, Context, Result};
use serde::Deserialize;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// A sweep file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// The base case, relative to the sweep file.
    pub base: PathBuf,
    /// Output folder of the sweep, relative to the working directory.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Keys set in every run.
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Keys varied: every combination of their values is a run.
    #[serde(default)]
    pub vary: BTreeMap<String, Vec<toml::Value>>,
    /// Or a table of runs.
    #[serde(default)]
    pub runs: Vec<RunSpec>,
    #[serde(default)]
    pub summary: Summary,
}

/// One run of a table of runs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Folder name; default NNNN_<its keys>.
    #[serde(default)]
    pub name: Option<String>,
    /// Keys or tables removed from the base case (before `set`), e.g.
    /// ["particles"] for the fluid-only reference.
    #[serde(default)]
    pub unset: Vec<String>,
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
}

/// What the summary CSV holds beyond each run's keys and status.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// "FILE:COLUMN" of a run's CSV output (probes.csv, forces.csv, budget.csv).
    #[serde(default)]
    pub columns: Vec<String>,
    /// Mean over the rows from this fraction of the last row's step; absent:
    /// the last row.
    #[serde(default)]
    pub after: Option<f64>,
}

/// One run of the sweep: its place, folder name and keys.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    pub index: usize,
    /// Its folder under the sweep's output.
    pub name: String,
    pub unsets: Vec<String>,
    pub sets: Vec<(String, String)>,
}

/// How to run the sweep.
#[derive(Debug, Clone)]
pub struct Options {
    /// "cpu", "cuda" or "auto", passed to each run.
    pub backend: String,
    /// CUDA device ordinals, a slot each (times `per_device`).
    pub devices: Vec<usize>,
    pub per_device: usize,
    /// Slots of the CPU engine.
    pub jobs: usize,
    /// (i, N): the runs whose place is i modulo N.
    pub shard: Option<(usize, usize)>,
    /// Print each run's start and end.
    pub progress: bool,
}

/// Parses "i/N" (0 <= i < N).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .with_context(|| format!("--shard {s:?}: give i/N, e.g. 0/4"))?;
    let (i, n): (usize, usize) = (
        i.trim()
            .parse()
            .with_context(|| format!("--shard {s:?}: i"))?,
        n.trim()
            .parse()
            .with_context(|| format!("--shard {s:?}: N"))?,
    );
    ensure!(n >= 1 && i < n, "--shard {s:?}: needs 0 <= i < N");
    Ok((i, n))
}

impl Sweep {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<(Sweep, PathBuf)> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read sweep file {}", path.display()))?;
        let sweep: Sweep =
            toml::from_str(&text).with_context(|| format!("sweep file {}", path.display()))?;
        if !sweep.vary.is_empty() && !sweep.runs.is_empty() {
            bail!(
                "sweep file {}: give [vary] or [[runs]], not both",
                path.display()
            );
        }
        let mut names = std::collections::BTreeSet::new();
        for r in &sweep.runs {
            if let Some(n) = &r.name {
                ensure!(
                    !n.is_empty() && folder_name(n) == *n,
                    "sweep file {}: run name {n:?}: a folder name of letters, digits, '.', '-' and '_'",
                    path.display()
                );
                ensure!(
                    names.insert(n.clone()),
                    "sweep file {}: two runs named {n:?}",
                    path.display()
                );
            }
        }
        for (k, v) in &sweep.vary {
            ensure!(
                !v.is_empty(),
                "sweep file {}: vary.{k:?} has no values",
                path.display()
            );
        }
        if let Some(a) = sweep.summary.after {
            ensure!(
                (0.0..1.0).contains(&a),
                "sweep file {}: summary.after = {a}: must be in [0, 1)",
                path.display()
            );
        }
        for c in &sweep.summary.columns {
            ensure!(
                c.split_once(':')
                    .is_some_and(|(f, col)| !f.is_empty() && !col.is_empty()),
                "sweep file {}: summary column {c:?}: write FILE:COLUMN, e.g. \"probes.csv:dp_pa\"",
                path.display()
            );
        }
        let base = path.parent().unwrap_or(Path::new(".")).join(&sweep.base);
        ensure!(
            base.is_file(),
            "sweep file {}: base = {:?}: no case file at {}",
            path.display(),
            sweep.base,
            base.display()
        );
        Ok((sweep, base))
    }

    /// The runs, in their order: the table, or every combination of `vary`
    /// (keys in alphabetical order, the last changing fastest), each with
    /// `set` first.
    pub fn runs(&self) -> Vec<Run> {
        let common: Vec<(String, String)> = self
            .set
            .iter()
            .map(|(k, v)| (k.clone(), v.to_string()))
            .collect();
        let mut out = Vec::new();
        let mut push = |name: Option<String>, unsets: Vec<String>, own: Vec<(String, String)>| {
            let index = out.len();
            let name = name.unwrap_or_else(|| {
                let keys =
                    if own.is_empty() && unsets.is_empty() {
                        "base".into()
                    } else {
                        unsets
                            .iter()
                            .map(|k| format!("no-{k}"))
                            .chain(own.iter().map(|(k, v)| {
                                format!("{}-{}", k.rsplit('.').next().unwrap_or(k), v)
                            }))
                            .collect::<Vec<_>>()
                            .join("_")
                    };
                format!("{index:04}_{}", folder_name(&keys))
            });
            let mut sets = common.clone();
            sets.extend(own);
            out.push(Run {
                index,
                name,
                unsets,
                sets,
            });
        };
        if !self.runs.is_empty() {
            for r in &self.runs {
                let own = r
                    .set
                    .iter()
                    .map(|(k, v)| (k.clone(), v.to_string()))
                    .collect();
                push(r.name.clone(), r.unset.clone(), own);
            }
        } else {
            let keys: Vec<&String> = self.vary.keys().collect();
            let total: usize = self.vary.values().map(Vec::len).product();
            for mut k in 0..total {
                let mut own = vec![(String::new(), String::new()); keys.len()];
                for (slot, key) in keys.iter().enumerate().rev() {
                    let vals = &self.vary[*key];
                    own[slot] = ((*key).clone(), vals[k % vals.len()].to_string());
                    k /= vals.len();
                }
                push(None, vec![], own);
            }
        }
        out
    }
}

/// A folder name from run keys: letters, digits, '.', '-', '_' kept, the rest '_'.
fn folder_name(s: &str) -> String {
    let t: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    t.chars().take(120).collect()
}

/// The marker of a finished run, holding its keys.
const DONE: &str = "sweep-done";

/// What became of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Finished before this sweep started.
    Done,
    /// Run (or continued) now to its end.
    Ran { resumed: bool, seconds: f64 },
    /// Exited with this code (the log says why).
    Failed(i32),
}

/// Runs the sweep `path` (the shard of `opts`), then writes its summary.
/// Returns the summary's path and each run's status.
pub fn run(path: &Path, opts: &Options) -> Result<(PathBuf, Vec<(Run, Status)>)> {
    let (sweep, base) = Sweep::load(path)?;
    let out = sweep
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(path.file_stem().unwrap_or_default()));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let runs: Vec<Run> = sweep
        .runs()
        .into_iter()
        .filter(|r| opts.shard.is_none_or(|(i, n)| r.index % n == i))
        .collect();
    // each run's keys are validated before any starts: a typo fails at once
    for r in &runs {
        let sets: Vec<String> = r.sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
        crate::case::Case::load_with(&base, &sets, &r.unsets)
            .with_context(|| format!("sweep run {}", r.name))?;
    }
    let exe = std::env::current_exe().context("finding the psc-lbm binary")?;
    let slots: Vec<Option<usize>> = if opts.backend == "cpu" {
        vec![None; opts.jobs.max(1)]
    } else {
        opts.devices
            .iter()
            .flat_map(|&d| std::iter::repeat_n(Some(d), opts.per_device.max(1)))
            .collect()
    };
    let queue = Mutex::new(runs.iter().cloned().collect::<VecDeque<Run>>());
    let results = Mutex::new(Vec::new());
    let total = runs.len();
    std::thread::scope(|s| {
        for slot in &slots {
            let (queue, results, exe, base, out) = (&queue, &results, &exe, &base, &out);
            s.spawn(move || loop {
                let Some(r) = queue.lock().expect("queue").pop_front() else {
                    break;
                };
                let st = one(exe, base, out, &r, *slot, opts);
                if opts.progress {
                    println!("[{}/{total}] {}: {}", r.index + 1, r.name, describe(&st));
                }
                results.lock().expect("results").push((r, st));
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|(r, _)| r.index);
    let name = match opts.shard {
        Some((i, n)) => format!("summary_{i}_of_{n}.csv"),
        None => "summary.csv".into(),
    };
    let summary = out.join(name);
    write_summary(&summary, &out, &sweep, &results)?;
    Ok((summary, results))
}

fn describe(st: &Status) -> String {
    match st {
        Status::Done => "done before".into(),
        Status::Ran { resumed, seconds } => format!(
            "{} in {seconds:.1} s",
            if *resumed {
                "continued and finished"
            } else {
                "finished"
            }
        ),
        Status::Failed(c) => format!("failed (exit {c}; see its run.log)"),
    }
}

/// One run: skipped when marked done, continued from its checkpoint when there
/// is one, else started.
fn one(exe: &Path, base: &Path, out: &Path, r: &Run, device: Option<usize>, o: &Options) -> Status {
    let dir = out.join(&r.name);
    let keys: String = r
        .unsets
        .iter()
        .map(|k| format!("unset {k}\n"))
        .chain(r.sets.iter().map(|(k, v)| format!("{k}={v}\n")))
        .collect();
    if std::fs::read_to_string(dir.join(DONE)).is_ok_and(|t| t == keys) {
        return Status::Done;
    }
    let ck = dir.join("checkpoint.h5");
    let resumed = ck.is_file();
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg(base)
        .args(["--backend", &o.backend, "-q", "--out"])
        .arg(&dir);
    if let Some(d) = device {
        cmd.args(["--device", &d.to_string()]);
    }
    for k in &r.unsets {
        cmd.arg("--unset").arg(k);
    }
    for (k, v) in &r.sets {
        cmd.arg("--set").arg(format!("{k}={v}"));
    }
    if resumed {
        cmd.arg("--restart").arg(&ck);
    }
    let t0 = std::time::Instant::now();
    let code = std::fs::create_dir_all(&dir)
        .and_then(|_| std::fs::File::create(dir.join("run.log")))
        .and_then(|log| {
            let err = log.try_clone()?;
            cmd.stdout(log).stderr(err).status()
        })
        .map(|s| s.code().unwrap_or(-1))
        .unwrap_or(-1);
    if code != 0 {
        return Status::Failed(code);
    }
    if std::fs::write(dir.join(DONE), keys).is_err() {
        return Status::Failed(-1);
    }
    Status::Ran {
        resumed,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// The mean of `column` of a run's CSV `file` over the rows from `after` of
/// its last step (the last row without `after`); None without such a file,
/// column or row.
pub fn csv_mean(path: &Path, column: &str, after: Option<f64>) -> Option<f64> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let head: Vec<&str> = lines.next()?.split(',').collect();
    let c = head.iter().position(|h| *h == column)?;
    let s = head.iter().position(|h| *h == "step");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse().unwrap_or(f64::NAN))
                .collect()
        })
        .filter(|r: &Vec<f64>| r.len() == head.len())
        .collect();
    let last = rows.last()?;
    let Some(frac) = after else {
        return Some(last[c]);
    };
    let s = s?;
    let from = frac * last[s];
    let sel: Vec<f64> = rows.iter().filter(|r| r[s] >= from).map(|r| r[c]).collect();
    (!sel.is_empty()).then(|| sel.iter().sum::<f64>() / sel.len() as f64)
}

fn write_summary(path: &Path, out: &Path, sweep: &Sweep, results: &[(Run, Status)]) -> Result<()> {
    let mut keys: Vec<String> = Vec::new();
    for (r, _) in results {
        for (k, _) in &r.sets {
            if !sweep.set.contains_key(k) && !keys.contains(k) {
                keys.push(k.clone());
            }
        }
    }
    let mut s = String::from("index,run");
    for k in &keys {
        s.push(',');
        s.push_str(k);
    }
    s.push_str(",status");
    for c in &sweep.summary.columns {
        s.push(',');
        s.push_str(&c.replace(':', "/"));
    }
    s.push('\n');
    for (r, st) in results {
        s.push_str(&format!("{},{}", r.index, r.name));
        for k in &keys {
            let v = r
                .sets
                .iter()
                .rev()
                .find(|(kk, _)| kk == k)
                .map_or("", |(_, v)| v.as_str());
            // a TOML string without its quotes
            let v = v
                .strip_prefix('"')
                .and_then(|x| x.strip_suffix('"'))
                .unwrap_or(v);
            s.push(',');
            s.push_str(&csv_field(v));
        }
        s.push(',');
        s.push_str(match st {
            Status::Done | Status::Ran { .. } => "done",
            Status::Failed(_) => "failed",
        });
        for c in &sweep.summary.columns {
            let (file, col) = c.split_once(':').expect("checked in load");
            let v = csv_mean(&out.join(&r.name).join(file), col, sweep.summary.after);
            if v.is_none() && !matches!(st, Status::Failed(_)) {
                tracing::warn!(
                    "summary: run {} has no column {col:?} in {file} (or no such file, or no rows): left empty",
                    r.name
                );
            }
            s.push(',');
            if let Some(v) = v.filter(|_| !matches!(st, Status::Failed(_))) {
                s.push_str(&format!("{v:e}"));
            }
        }
        s.push('\n');
    }
    crate::output::write_atomic(path, s.as_bytes())
}

/// A CSV field: quoted when it holds a comma or a quote.
fn csv_field(v: &str) -> String {
    if v.contains(',') || v.contains('"') {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_string()
    }
}
