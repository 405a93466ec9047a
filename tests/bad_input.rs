//! Bad input: every file in tests/cases/bad/ is refused with the message its
//! first line names (`#^ <expected text>`, lumol's convention), by the library and
//! by the command line (non-zero exit, no panic). Every case shipped in cases/ is
//! accepted.
use std::path::{Path, PathBuf};
use std::process::Command;

fn files(dir: &str) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn expected(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let first = text.lines().next().unwrap_or_default();
    first
        .strip_prefix("#^ ")
        .unwrap_or_else(|| {
            panic!(
                "{}: first line must be `#^ <expected error>`",
                path.display()
            )
        })
        .to_string()
}

/// The whole path from file to engine start, as `run` does it.
fn load(path: &Path) -> anyhow::Result<()> {
    let (case, text) = psc_lbm::case::Case::load(path)?;
    let prep = psc_lbm::sim::Prepared::new(case, text, path, Some(std::env::temp_dir()))?;
    psc_lbm::sim::start(&prep, None)?;
    Ok(())
}

#[test]
fn bad_cases_are_refused_with_their_message() {
    let bad = files("tests/cases/bad");
    assert!(bad.len() >= 10);
    for path in bad {
        let want = expected(&path);
        let err = load(&path).expect_err(&format!("{} was accepted", path.display()));
        let msg = format!("{err:#}");
        assert!(
            msg.contains(&want),
            "{}:\n  expected: {want}\n  got:      {msg}",
            path.display()
        );
    }
}

#[test]
fn unreadable_file_names_its_path() {
    let err = load(Path::new("/nonexistent/case.toml")).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("cannot read case file /nonexistent/case.toml"),
        "{msg}"
    );
}

/// The binary exits non-zero with the message on stderr and never panics.
#[test]
fn command_line_refuses_bad_cases_without_panic() {
    let exe = env!("CARGO_BIN_EXE_psc-lbm");
    let out_dir = std::env::temp_dir().join(format!("psc-lbm-bad-{}", std::process::id()));
    for path in files("tests/cases/bad")
        .into_iter()
        .chain([PathBuf::from("/nonexistent.toml")])
    {
        for sub in ["check", "run"] {
            let mut cmd = Command::new(exe);
            cmd.arg(sub).arg(&path);
            if sub == "run" {
                cmd.args(["--backend", "cpu", "--out"]).arg(&out_dir);
            }
            let out = cmd.output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(1),
                "{sub} {}: {stderr}",
                path.display()
            );
            assert!(stderr.contains("error: "), "{stderr}");
            assert!(
                !stderr.contains("panicked"),
                "{sub} {}: {stderr}",
                path.display()
            );
            if path.exists() {
                assert!(stderr.contains(&expected(&path)), "{stderr}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(out_dir);
}

/// Every case we ship parses, converts and starts.
#[test]
fn shipped_cases_are_valid() {
    let mut all = files("cases");
    if Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("cases/validation")
        .exists()
    {
        all.extend(files("cases/validation"));
    }
    assert!(!all.is_empty());
    for path in all {
        let (case, text) =
            psc_lbm::case::Case::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let prep = psc_lbm::sim::Prepared::new(case, text, &path, None)
            .unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        // check only: building the 1000 x 4000 initial state is not needed here
        assert!(prep.units.tau > 0.5);
        let table = psc_lbm::report::check_table(&prep, None);
        assert!(table.contains("tau"));
    }
}
