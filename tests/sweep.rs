//! `psc-lbm sweep`: every combination runs once into its own folder, with one
//! summary; a second call reruns nothing; a run stopped at a checkpoint is
//! continued and ends as an uninterrupted one (to the bit, in the summary);
//! shards split the runs without overlap; a bad key fails before any run.
use std::path::{Path, PathBuf};
use std::process::Command;

#[allow(dead_code)]
mod run_common;
use run_common::out_dir as tmp;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_psc-lbm")
}

fn base() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/poiseuille.toml")
}

/// A 2 x 2 sweep of a 80 x 20 Poiseuille channel, 400 steps, into `out`.
fn sweep_file(dir: &Path, out: &Path, extra_vary: &str) -> PathBuf {
    let text = format!(
        r#"base = {base:?}
out = {out:?}
[set]
"numerical.steps" = 400
"numerical.cells_across" = 20
"output.every" = 0
"output.probes_every" = 20
[vary]
"numerical.lattice_velocity" = [0.05, 0.025]
"physical.reynolds" = [20.0, 40.0]
{extra_vary}
[summary]
columns = ["probes.csv:dp_pa", "probes.csv:u_centre_1_m_per_s"]
after = 0.5
"#,
        base = base(),
        out = out
    );
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join("sweep.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn sweep(file: &Path, args: &[&str]) -> (bool, String) {
    let o = Command::new(exe())
        .arg("sweep")
        .arg(file)
        .args(["--backend", "cpu"])
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

fn rows(summary: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(summary)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn every_combination_runs_once_and_is_summarised() {
    let d = tmp("grid");
    let out = d.join("out");
    let f = sweep_file(&d, &out, "");
    let (ok, text) = sweep(&f, &["--jobs", "2"]);
    assert!(ok, "{text}");
    assert_eq!(text.matches(": finished in").count(), 4, "{text}");
    let r = rows(&out.join("summary.csv"));
    assert_eq!(r.len(), 4);
    // the last key changes fastest; each row names its values and is done
    let keys: Vec<(&str, &str)> = r.iter().map(|x| (x[2].as_str(), x[3].as_str())).collect();
    assert_eq!(
        keys,
        [
            ("0.05", "20.0"),
            ("0.05", "40.0"),
            ("0.025", "20.0"),
            ("0.025", "40.0")
        ]
    );
    for x in &r {
        assert_eq!(x[4], "done", "{x:?}");
        let dp: f64 = x[5].parse().unwrap();
        let uc: f64 = x[6].parse().unwrap();
        assert!(dp > 0.0 && uc > 1.0, "{x:?}");
    }
    // Re 40 halves the viscosity, so the Poiseuille pressure drop, at the same
    // velocity: to 10 % (the runs of 400 steps are still developing)
    let dp = |k: usize| r[k][5].parse::<f64>().unwrap();
    assert!((dp(0) / dp(1) - 2.0).abs() < 0.2, "{} {}", dp(0), dp(1));
    // a second call reruns nothing and writes the same summary
    let before = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let (ok, text) = sweep(&f, &[]);
    assert!(ok, "{text}");
    assert_eq!(text.matches(": done before").count(), 4, "{text}");
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        before
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_stopped_run_continues_from_its_checkpoint() {
    let d = tmp("resume");
    let (out_a, out_b) = (d.join("a"), d.join("b"));
    let fa = sweep_file(&d.join("fa"), &out_a, "");
    let fb = sweep_file(&d.join("fb"), &out_b, "");
    // run 2 of b stopped at step 200, as a job's time limit would stop it
    // (`run --steps` writes the checkpoint a Ctrl-C or SIGTERM writes)
    let run_dir = out_b.join("0002_lattice_velocity-0.025_reynolds-20.0");
    let st = Command::new(exe())
        .arg("run")
        .arg(base())
        .args(["--backend", "cpu", "-q", "--steps", "200", "--out"])
        .arg(&run_dir)
        .args([
            "--set",
            "numerical.steps=400",
            "--set",
            "numerical.cells_across=20",
            "--set",
            "output.every=0",
            "--set",
            "output.probes_every=20",
            "--set",
            "numerical.lattice_velocity=0.025",
            "--set",
            "physical.reynolds=20.0",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    assert!(run_dir.join("checkpoint.h5").is_file());
    let (ok, text) = sweep(&fb, &[]);
    assert!(ok, "{text}");
    assert_eq!(text.matches("continued and finished").count(), 1, "{text}");
    let (ok, text) = sweep(&fa, &[]);
    assert!(ok, "{text}");
    // the summaries agree to the last digit (restarts are bit-exact)
    let (ra, rb) = (
        rows(&out_a.join("summary.csv")),
        rows(&out_b.join("summary.csv")),
    );
    assert_eq!(ra, rb);
    // and the continued run's probes hold each step once
    let probes = std::fs::read_to_string(run_dir.join("probes.csv")).unwrap();
    let steps: Vec<&str> = probes
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    let want: Vec<String> = (1..=20).map(|k| (20 * k).to_string()).collect();
    assert_eq!(steps, want);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn shards_split_the_runs_and_bad_keys_fail_first() {
    let d = tmp("shard");
    let out = d.join("out");
    let f = sweep_file(&d, &out, "");
    let (ok0, t0) = sweep(&f, &["--shard", "0/3"]);
    let (ok1, t1) = sweep(&f, &["--shard", "1/3"]);
    let (ok2, t2) = sweep(&f, &["--shard", "2/3"]);
    assert!(ok0 && ok1 && ok2, "{t0}{t1}{t2}");
    let names = |i: usize| -> Vec<String> {
        rows(&out.join(format!("summary_{i}_of_3.csv")))
            .into_iter()
            .map(|r| r[0].clone())
            .collect()
    };
    assert_eq!(names(0), ["0", "3"]);
    assert_eq!(names(1), ["1"]);
    assert_eq!(names(2), ["2"]);
    let (ok, text) = sweep(&f, &["--shard", "3/3"]);
    assert!(
        !ok && text.contains("--shard \"3/3\": needs 0 <= i < N"),
        "{text}"
    );
    // a key the case does not have: refused, naming the run, before any runs
    let bad = tmp("bad");
    let fbad = sweep_file(&bad, &bad.join("out"), "\"numerical.cels_across\" = [10]");
    let (ok, text) = sweep(&fbad, &[]);
    assert!(
        !ok && text.contains("cels_across") && text.contains("sweep run 0000_"),
        "{text}"
    );
    assert!(!bad.join("out").join("summary.csv").exists());
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_dir_all(&bad);
}

/// Every sweep shipped in cases/sweeps loads, and each of its runs is a valid case.
#[test]
fn shipped_sweeps_load() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/sweeps");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        let path = e.path();
        if path.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        let (sweep, base) = psc_lbm::sweep::Sweep::load(&path).unwrap();
        let runs = sweep.runs();
        assert!(!runs.is_empty(), "{}", path.display());
        for r in runs {
            let sets: Vec<String> = r.sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
            psc_lbm::case::Case::load_with(&base, &sets, &r.unsets)
                .unwrap_or_else(|e| panic!("{} run {}: {e:#}", path.display(), r.name));
        }
        n += 1;
    }
    assert!(n >= 1);
}
