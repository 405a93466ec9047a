//! Reliability under bad input and bad luck, end to end through the command
//! line (and the library where that is quicker): what cannot run is refused
//! before it runs (memory, sizes, an unwritable or busy output folder), a
//! particle that goes wrong stops the run like an unstable fluid, a restart
//! refuses a checkpoint of another case or a corrupt one, and nothing written
//! earlier is lost.
use psc_lbm::case::Case;
use psc_lbm::cpu::CpuEngine;
use psc_lbm::sim::{self, Prepared, RunOptions};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_psc-lbm")
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("psc-lbm-rel-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn psc(args: &[&str]) -> Output {
    Command::new(exe())
        .args(args)
        .current_dir(root())
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A failed command: exit code 1 (not a panic's 101 nor a signal) and every
/// part named.
fn assert_refused(o: &Output, parts: &[&str]) {
    let t = text(o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(!t.contains("panicked"), "{t}");
    for p in parts {
        assert!(t.contains(p), "lacks {p:?}:\n{t}");
    }
}

/// The shipped poiseuille case with `from` replaced by `to`, written to `dir`.
fn variant(dir: &Path, name: &str, base: &str, edits: &[(&str, &str)]) -> String {
    let mut t = std::fs::read_to_string(root().join(base)).unwrap();
    for (from, to) in edits {
        assert!(t.contains(from), "{base} lacks {from:?}");
        t = t.replace(from, to);
    }
    let p = dir.join(name);
    std::fs::write(&p, t).unwrap();
    p.to_str().unwrap().to_string()
}

/// Item 1: a lattice that does not fit is refused by `check` and `run` before
/// anything large is allocated, naming what it needs and what limits it
/// (here an address-space limit of 6 GB, `ulimit -v`).
#[test]
fn a_lattice_that_does_not_fit_is_refused_before_allocating() {
    let d = tmp("memory");
    let case = variant(
        &d,
        "big.toml",
        "cases/channel_fluid.toml",
        &[("cells_across = 1000", "cells_across = 5000")],
    );
    let out = d.join("out");
    for cmd in [
        format!("exec {} check {case} --backend cpu", exe()),
        format!(
            "exec {} run {case} --backend cpu --out {}",
            exe(),
            out.display()
        ),
    ] {
        let o = Command::new("sh")
            .args(["-c", &format!("ulimit -v 6000000 && {cmd}")])
            .current_dir(root())
            .output()
            .unwrap();
        assert_refused(
            &o,
            &[
                "20000 x 5000 lattice needs",
                "GiB",
                "ulimit -v",
                "free here",
            ],
        );
    }
    assert!(!out.exists(), "the refused run created its output folder");
    // the shipped case: check prints the memory of both engines
    let o = psc(&["check", "cases/channel_fluid.toml"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("memory: CPU engine") && t.contains("on the card"),
        "{t}"
    );
    let _ = std::fs::remove_dir_all(d);
}

/// Item 1: the host estimate bounds the measured peak of real CPU runs (VmHWM),
/// and is not far above it: fluid only, and with four-way particles.
#[test]
fn the_memory_estimate_bounds_the_measured_peak() {
    let d = tmp("peak");
    for (name, extra) in [
        ("fluid.toml", ""),
        (
            "particles.toml",
            "\n[particles]\ncoupling = \"four-way\"\ndiameter = 1.0e-4\ndensity = 2000.0\nvolume_fraction = 0.05\n",
        ),
    ] {
        let case = variant(
            &d,
            name,
            "cases/poiseuille.toml",
            &[
                ("cells_across = 50", "cells_across = 400"),
                ("steps = 4000", "steps = 4"),
                ("every = 2000", "every = 2"),
                ("profiles_at = [1.0e-3, 2.0e-3, 3.0e-3]", "profiles_at = [1.0e-3]"),
            ],
        );
        std::fs::write(
            &case,
            std::fs::read_to_string(&case).unwrap() + extra,
        )
        .unwrap();
        let out = d.join(name.replace(".toml", ""));
        let o = psc(&["run", &case, "--backend", "cpu", "--out", out.to_str().unwrap()]);
        let t = text(&o);
        assert!(o.status.success(), "{t}");
        let line = t
            .lines()
            .find(|l| l.starts_with("peak memory"))
            .unwrap_or_else(|| panic!("no peak memory line:\n{t}"));
        let gib = |s: &str| -> f64 {
            s.split_whitespace().next().unwrap().parse::<f64>().unwrap()
        };
        let peak = gib(&line["peak memory ".len()..]);
        let est = gib(line.split("estimated before the run: ").nth(1).unwrap());
        eprintln!("{name}: {line}");
        // 1600 x 400 cells: 0.16 GiB of f alone; the estimate must hold the peak,
        // and be within a factor of two of it (a loose estimate refuses runs
        // that would fit)
        assert!(peak <= est, "{name}: peak {peak} GiB above the estimate {est} GiB");
        assert!(peak >= 0.5 * est, "{name}: estimate {est} GiB, peak only {peak} GiB");
    }
    let _ = std::fs::remove_dir_all(d);
}

/// Item 2: a particle driven out through the wall (gravity 1000 m/s^2 across
/// the settling case, inserted after 5 steps; the wall spring is far too soft
/// for such a force) stops the run with the step,
/// the particle and its state, exit 1, the earlier frames kept.
#[test]
fn a_particle_leaving_the_channel_stops_the_run() {
    let d = tmp("escape");
    let case = variant(
        &d,
        "escape.toml",
        "cases/validation/settling_stokes.toml",
        &[
            ("gravity = [-5.0e-6, 0.0]", "gravity = [0.0, -1000.0]"),
            ("steps = 8000", "steps = 400"),
            (
                "fraction_method = \"exact\"",
                "fraction_method = \"exact\"\ninsert_after = 5",
            ),
        ],
    );
    std::fs::write(
        &case,
        std::fs::read_to_string(&case).unwrap() + "\n[output]\nevery = 1\n",
    )
    .unwrap();
    let out = d.join("out");
    let o = psc(&[
        "run",
        &case,
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &["particle 0", "at step", "m/s", "last good frame"]);
    let t = text(&o);
    assert!(
        t.contains("overlaps the wall") || t.contains("left the domain"),
        "{t}"
    );
    let step: u64 = t
        .split("at step ")
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(step < 400, "{t}");
    // the frames before the bad step are kept, none after it
    assert!(step > 5, "{t}");
    for k in 1..step {
        assert!(
            out.join(format!("fields_{k:09}.h5")).exists(),
            "frame {k} lost"
        );
    }
    assert!(!out.join(format!("fields_{step:09}.h5")).exists());
    let _ = std::fs::remove_dir_all(d);
}

/// Item 4: `check` refuses what `run` refuses (a placed particle outside the
/// channel), and an output folder that cannot be written stops `run` before
/// its first step.
#[test]
fn check_refuses_what_run_refuses_and_unwritable_folders_fail_first() {
    let d = tmp("check");
    let case = variant(
        &d,
        "outside.toml",
        "cases/validation/settling_stokes.toml",
        &[("x = [0.096, 0.016]", "x = [0.5, 0.016]")],
    );
    for args in [
        vec!["check", case.as_str()],
        vec![
            "run",
            case.as_str(),
            "--backend",
            "cpu",
            "--out",
            "/nonexistent-dir",
        ],
    ] {
        let o = psc(&args);
        assert_refused(&o, &["particles.placed[0].x", "inside the domain"]);
    }
    // a folder no one may write, not even root: /proc/1
    if Path::new("/proc/1").is_dir() {
        let o = psc(&[
            "run",
            "cases/poiseuille.toml",
            "--backend",
            "cpu",
            "--out",
            "/proc/1",
        ]);
        assert_refused(&o, &["/proc/1", "not writable"]);
        assert!(!text(&o).contains("ran "), "{}", text(&o));
    }
    let _ = std::fs::remove_dir_all(d);
}

/// A small fluid case for the restart tests, with TRT at Re 20.
const FLUID: &str = r#"
[physical]
width = 1.0e-3
length = 2.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 20.0
[numerical]
cells_across = 16
collision = "trt"
lattice_velocity = 0.05
steps = 60
"#;

fn run_lib(
    text: &str,
    out: &Path,
    steps: Option<u64>,
    restart: Option<&Path>,
) -> anyhow::Result<sim::RunReport> {
    let case = Case::parse(text)?;
    let prep = Prepared::new(
        case,
        text.to_string(),
        Path::new("t.toml"),
        Some(out.to_path_buf()),
    )?;
    let (init, start) = sim::start(&prep, restart)?;
    let mut e = CpuEngine::new(init)?;
    let opts = RunOptions {
        steps,
        restart: restart.map(Path::to_path_buf),
        ..Default::default()
    };
    sim::run(
        &prep,
        &mut e,
        start,
        &opts,
        None,
        Arc::new(AtomicBool::new(false)),
    )
}

/// Item 5: a checkpoint restarts only the case that wrote it: other physics or
/// numerics, particles where there were none (and the reverse) are refused with
/// what differs, unless asked; a corrupted checkpoint is refused.
#[test]
fn restart_refuses_another_case_and_a_corrupt_checkpoint() {
    let d = tmp("restart");
    let out = d.join("a");
    run_lib(FLUID, &out, Some(30), None).unwrap();
    let ck = out.join("checkpoint.h5");
    // the same case restarts (run length and output may change)
    let longer = FLUID.replace("steps = 60", "steps = 90");
    run_lib(&longer, &out, None, Some(&ck)).unwrap();
    // another Reynolds number and collision operator
    let other = FLUID
        .replace("reynolds = 20.0", "reynolds = 91.1")
        .replace("collision = \"trt\"", "collision = \"bgk\"");
    let p = d.join("other.toml");
    std::fs::write(&p, &other).unwrap();
    let o = psc(&[
        "run",
        p.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--restart",
        ck.to_str().unwrap(),
    ]);
    assert_refused(
        &o,
        &[
            "checkpoint is of another case",
            "physical.reynolds: 20.0 -> 91.1",
            "numerical.collision: \"trt\" -> \"bgk\"",
            "--restart-into-changed-case",
        ],
    );
    // asked explicitly: it goes on, into the same folder
    let o = psc(&[
        "run",
        p.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--restart",
        ck.to_str().unwrap(),
        "--restart-into-changed-case",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("physical.reynolds"), "{}", text(&o));
    // particles: a fluid checkpoint into a particle case
    let parts = format!(
        "{FLUID}\n[particles]\ncoupling = \"two-way\"\ndiameter = 2.5e-4\ndensity = 2000.0\n[[particles.placed]]\nx = [1.0e-3, 0.5e-3]\n"
    );
    let err = run_lib(&parts, &d.join("b"), None, Some(&ck)).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("holds no particles, the case inserts 1"),
        "{msg}"
    );
    // and a particle checkpoint into the fluid case
    run_lib(&parts, &d.join("c"), Some(20), None).unwrap();
    let err = run_lib(FLUID, &d.join("c2"), None, Some(&d.join("c/checkpoint.h5"))).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("holds 1 particles, the case has none"),
        "{msg}"
    );
    // 64 bytes flipped in the middle of the file (inside the populations)
    let bad = d.join("bad.h5");
    let mut bytes = std::fs::read(&ck).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5a;
    }
    std::fs::write(&bad, bytes).unwrap();
    let err = run_lib(FLUID, &d.join("e"), None, Some(&bad)).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("corrupt"), "{msg}");
    let _ = std::fs::remove_dir_all(d);
}

/// Item 6: a second run into a folder in use is refused; the lock of a killed
/// run is taken over and its leftover temporary files removed; another case's
/// output is refused unless --overwrite.
#[test]
fn the_output_folder_is_locked_and_cleaned() {
    let d = tmp("lock");
    let out = d.join("out");
    let case = variant(
        &d,
        "long.toml",
        "cases/poiseuille.toml",
        &[("steps = 4000", "steps = 400000")],
    );
    let mut first = Command::new(exe())
        .args([
            "run",
            &case,
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ])
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let lock = out.join("psc-lbm.lock");
    let t0 = std::time::Instant::now();
    while !lock.exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(lock.exists(), "the first run took no lock");
    let o = psc(&[
        "run",
        &case,
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(
        &o,
        &["is in use by the run of process", &first.id().to_string()],
    );
    // killed: its lock stays behind, and a temporary file of a write
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(lock.exists());
    std::fs::write(out.join("fields_000002000.h5.tmp"), b"half a frame").unwrap();
    let o = psc(&[
        "run",
        "cases/poiseuille.toml",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "10",
    ]);
    // the shipped case differs from the long one only in its length: same case
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("taking over the lock of process"), "{t}");
    assert!(t.contains("left by an interrupted run"), "{t}");
    assert!(!out.join("fields_000002000.h5.tmp").exists());
    assert!(!lock.exists(), "the lock outlived its run");
    // another case into that folder
    let other = variant(
        &d,
        "other.toml",
        "cases/poiseuille.toml",
        &[("reynolds = 91.1", "reynolds = 50.0")],
    );
    let o = psc(&[
        "run",
        &other,
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "10",
    ]);
    assert_refused(
        &o,
        &[
            "holds the output of another case",
            "physical.reynolds: 91.1 -> 50.0",
            "--overwrite",
        ],
    );
    assert!(
        out.join("checkpoint.h5").exists(),
        "the refused run touched the output"
    );
    let o = psc(&[
        "run",
        &other,
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "10",
        "--overwrite",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let _ = std::fs::remove_dir_all(d);
}

/// Item 7: `--steps 0`, and a step limit at or before the restart step, are
/// refused rather than running nothing.
#[test]
fn steps_that_run_nothing_are_refused() {
    let o = psc(&["run", "cases/poiseuille.toml", "--steps", "0"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--steps"), "{}", text(&o));
    let d = tmp("steps");
    let out = d.join("a");
    run_lib(FLUID, &out, Some(30), None).unwrap();
    let err = run_lib(FLUID, &out, Some(20), Some(&out.join("checkpoint.h5"))).unwrap_err();
    assert!(format!("{err:#}").contains("--steps 20: the run would stop before its first step"));
    let _ = std::fs::remove_dir_all(d);
}

/// Item 22.7 (noticed here): a closed stdout ends `info` quietly.
#[test]
fn a_closed_stdout_ends_quietly() {
    let o = Command::new("sh")
        .args([
            "-c",
            &format!("({}; sleep 0.3; exec {} info) | true", "true", exe()),
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
}
