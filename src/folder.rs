//! The output folder of a run, taken before the first step:
//!
//! * one run at a time: `psc-lbm.lock` holds the pid of the run that writes
//!   there; a second run into the folder is refused while that process lives,
//!   and the lock of a process that is gone (killed) is taken over;
//! * writing it is tried at once (the lock file), so an unwritable folder fails
//!   before any step is computed;
//! * `*.tmp` files left by a run that was killed while writing are removed;
//! * `case.toml` is the case text of the run that wrote the folder; a run of a
//!   case with another identity (`identity`) is refused there unless asked:
//!   `--overwrite` removes the earlier run's output files first,
//!   `--restart-into-changed-case` continues them.

use crate::case::Case;
use anyhow::{bail, Context, Result};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The lock file's name in the output folder.
pub const LOCK_NAME: &str = "psc-lbm.lock";
/// The case text of the run that writes the folder.
pub const CASE_NAME: &str = "case.toml";

/// What to do with a folder that holds the output of another case.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum OtherCase {
    /// Refuse the run (the default: nothing written earlier is touched).
    #[default]
    Refuse,
    /// Keep that output and go on writing (a restart into a changed case).
    Continue,
    /// Remove that output first (`--overwrite`).
    Overwrite,
}

/// The folder held by this run; the lock is removed when it is dropped.
#[derive(Debug)]
pub struct FolderLock {
    lock: PathBuf,
    /// `*.tmp` files of an earlier, killed run that were removed.
    pub removed: Vec<PathBuf>,
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.lock);
    }
}

/// Whether process `pid` is running: /proc on Linux; elsewhere it is assumed
/// to run (the lock must then be removed by hand).
fn alive(pid: u32) -> bool {
    let proc_root = Path::new("/proc/self");
    if !proc_root.exists() {
        return true;
    }
    // a zombie (state Z) has exited
    match fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// Takes `dir` for a run of `case` (`case_text` as the user wrote it); the
/// output of another case found there is treated as `other` says.
pub fn take(dir: &Path, case: &Case, case_text: &str, other: OtherCase) -> Result<FolderLock> {
    fs::create_dir_all(dir).with_context(|| format!("creating output folder {}", dir.display()))?;
    let lock = dir.join(LOCK_NAME);
    let me = std::process::id();
    let mut took_over = None;
    let file = loop {
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&lock)
        {
            Ok(f) => break f,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let text = fs::read_to_string(&lock).unwrap_or_default();
                let pid: Option<u32> = text
                    .lines()
                    .next()
                    .and_then(|l| l.strip_prefix("pid "))
                    .and_then(|p| p.trim().parse().ok());
                match pid {
                    Some(p) if p != me && !alive(p) && took_over.is_none() => {
                        tracing::warn!(
                            "output folder {}: taking over the lock of process {p}, which is no longer running",
                            dir.display()
                        );
                        fs::remove_file(&lock).with_context(|| {
                            format!("removing the stale lock {}", lock.display())
                        })?;
                        took_over = Some(p);
                    }
                    Some(p) => bail!(
                        "output folder {} is in use by the run of process {p} ({}); wait for it to end or give another --out. \
                         If no such run is going on, remove {}",
                        dir.display(),
                        if p == me { "this process" } else { "running" },
                        lock.display()
                    ),
                    None => bail!(
                        "output folder {} holds a lock file {} that names no process; if no run is writing there, remove it",
                        dir.display(),
                        lock.display()
                    ),
                }
            }
            Err(e) => {
                return Err(e).with_context(|| {
                    format!(
                        "output folder {} is not writable (creating {})",
                        dir.display(),
                        lock.display()
                    )
                })
            }
        }
    };
    // from here on the lock is ours, and removed again if anything below fails
    let mut held = FolderLock {
        lock: lock.clone(),
        removed: Vec::new(),
    };
    (|| -> std::io::Result<()> {
        let mut f = file;
        writeln!(f, "pid {me}")?;
        writeln!(f, "case {}", crate::identity::hash(case))?;
        f.sync_all()
    })()
    .with_context(|| format!("output folder {} is not writable", dir.display()))?;
    check_case(dir, case, case_text, other)?;
    for entry in
        fs::read_dir(dir).with_context(|| format!("listing output folder {}", dir.display()))?
    {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "tmp") && path.is_file() {
            fs::remove_file(&path).with_context(|| {
                format!("removing {}, left by an interrupted run", path.display())
            })?;
            tracing::info!("removed {}, left by an interrupted run", path.display());
            held.removed.push(path);
        }
    }
    Ok(held)
}

/// The files a run writes into its folder (removed by `--overwrite`).
fn is_output(name: &str) -> bool {
    (name.starts_with("fields_") && name.ends_with(".h5"))
        || matches!(
            name,
            "fields.xdmf" | "profiles.csv" | "probes.csv" | "checkpoint.h5"
        )
}

/// Treats a folder written by another case as `other` says, then records this
/// case in `case.toml`.
fn check_case(dir: &Path, case: &Case, case_text: &str, other: OtherCase) -> Result<()> {
    let path = dir.join(CASE_NAME);
    if let Ok(old_text) = fs::read_to_string(&path) {
        let differs = match Case::parse(&old_text) {
            Ok(old) => {
                let d = crate::identity::diff(&old, case);
                (!d.is_empty()).then(|| d.join("; "))
            }
            Err(e) => (old_text != case_text).then(|| format!("its case does not parse ({e})")),
        };
        if let Some(what) = differs {
            match other {
                OtherCase::Refuse => bail!(
                    "output folder {} holds the output of another case ({what}); give another --out, \
                     or --overwrite to replace that output",
                    dir.display()
                ),
                OtherCase::Continue => {
                    tracing::warn!(
                        "output folder {}: continuing the output of a changed case ({what})",
                        dir.display()
                    );
                    return crate::output::write_atomic(&path, case_text.as_bytes());
                }
                OtherCase::Overwrite => {}
            }
            for entry in fs::read_dir(dir)? {
                let p = entry?.path();
                let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
                if is_output(name) {
                    fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
                }
            }
            tracing::warn!(
                "--overwrite: removed the output of another case in {} ({what})",
                dir.display()
            );
        }
    }
    crate::output::write_atomic(&path, case_text.as_bytes())
}
