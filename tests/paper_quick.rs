//! `scripts/paper.sh --quick` is a pipeline check: its report goes under
//! out/paper-quick/report/, stamped as such, without the machine's paths, and it
//! refuses to write into docs/paper. Runs the report part alone (no runs): needs
//! python with h5py and matplotlib (scripts/py-venv installs them from PyPI);
//! reported as ignored, with the reason, where they cannot be had.
use std::path::Path;
use std::process::Command;

#[macro_use]
#[path = "harness/mod.rs"]
mod harness;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn paper_sh(args: &[&str]) -> std::process::Output {
    Command::new("bash")
        .arg(root().join("scripts/paper.sh"))
        .args(["--bin", env!("CARGO_BIN_EXE_psc-lbm")])
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

fn quick_refuses_docs_paper() {
    let out = paper_sh(&["--quick", "--parts", "report", "--doc", "docs/paper"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--quick writes a pipeline check"), "{err}");
}

fn quick_report_goes_under_out_and_is_stamped() {
    let report = root().join("out/paper-quick/report/report.md");
    let _ = std::fs::remove_file(&report);
    let out = paper_sh(&["--quick", "--parts", "report"]);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&report).expect("no out/paper-quick/report/report.md");
    assert!(
        text.starts_with("# Pipeline check (`scripts/paper.sh --quick`): not the paper's study"),
        "{text}"
    );
    assert!(text.contains("`out/paper-quick`"), "{text}");
    let abs = root().to_string_lossy().into_owned();
    assert!(!text.contains(&abs), "the report names {abs}");
}

/// Why there is no python with h5py and matplotlib, or None.
fn no_python() -> Option<String> {
    match Command::new(root().join("scripts/py-venv")).output() {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "scripts/py-venv could not install numpy, h5py, matplotlib: {}",
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        )),
        Err(e) => Some(format!("scripts/py-venv: {e}")),
    }
}

fn main() {
    harness::run(
        tests![
            "nothing" => [quick_refuses_docs_paper],
            "python with h5py and matplotlib" => [quick_report_goes_under_out_and_is_stamped],
        ],
        |req| match req {
            "nothing" => None,
            _ => no_python(),
        },
        &[],
    )
}
