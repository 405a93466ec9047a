//! What the command line tells the user: `check` states the case's numbers in
//! words (both Reynolds numbers, the loading, the Stokes number; no Rust names),
//! `run` ends with the files it wrote, the wall time and MLUPS, writes no ANSI
//! colours into a pipe, `-q` keeps to the one line of what ran, and an
//! unreadable case file is reported once.
use std::path::Path;
use std::process::Command;

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_psc-lbm")
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(exe())
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const RUST_NAMES: [&str; 8] = [
    "Bgk",
    "Trt",
    "InletOutlet",
    "Walls",
    "FourWay",
    "TwoWay",
    "Max velocity",
    "Mean velocity",
];

/// Schaefer-Turek 2D-1: Re 20 on the mean velocity and the diameter (its header),
/// the channel's Re on both velocities.
#[test]
fn check_states_both_reynolds_numbers_in_words() {
    let (ok, out, err) = run(&["check", "cases/validation/cylinder_2d1.toml"]);
    assert!(ok, "{err}");
    // U_mean = 0.2 m/s, U_max = 0.3 m/s, W = 0.41 m, d = 0.1 m, nu = 1e-3 m^2/s
    assert!(
        out.contains("Re channel     82.0000 on the mean velocity and the width"),
        "{out}"
    );
    assert!(
        out.contains("123.0000 on the max (the case gives the max)"),
        "{out}"
    );
    assert!(
        out.contains("Re particle    20.0000 on the mean velocity and the diameter"),
        "{out}"
    );
    assert!(out.contains("TRT (two relaxation times)"), "{out}");
    for name in RUST_NAMES {
        assert!(!out.contains(name), "{name} in\n{out}");
    }
}

/// The paper's four-way case: 64 particles, 314 ppm, mass loading 0.274
/// (docs/paper/report.md), and a Stokes number.
#[test]
fn check_states_the_loading() {
    let (ok, out, err) = run(&["check", "cases/paper/fourway_64.toml"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("four-way (PSC and DEM contacts), 64 of diameter 5.000e-6 m = 5.000 cells"),
        "{out}"
    );
    assert!(out.contains("area fraction 314.2 ppm"), "{out}");
    assert!(out.contains("mass loading 0.2737"), "{out}");
    assert!(
        out.contains("Stokes number  0.1103 = tau_p U_mean / W"),
        "{out}"
    );
    for name in RUST_NAMES {
        assert!(!out.contains(name), "{name} in\n{out}");
    }
}

#[test]
fn run_lists_the_files_it_wrote_and_quiet_keeps_to_one_line() {
    let d = std::env::temp_dir().join(format!("psc-lbm-cli-output-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let dir = d.to_str().unwrap();
    let (ok, out, err) = run(&[
        "run",
        "cases/poiseuille.toml",
        "--backend",
        "cpu",
        "--out",
        dir,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("MLUPS"), "{out}");
    assert!(out.contains("wall time "), "{out}");
    for f in [
        "fields_000002000.h5, fields_000004000.h5  (2 frames, HDF5)",
        "fields.xdmf  (index of the frames: open it in ParaView)",
        "profiles.csv  (u(y) at output.profiles_at)",
    ] {
        assert!(out.contains(f), "{f} not listed in\n{out}");
    }
    // stderr is a pipe here: no colour codes in the log lines
    assert!(!err.contains('\u{1b}'), "ANSI escape in\n{err}");
    let header = std::fs::read_to_string(d.join("profiles.csv")).unwrap();
    assert!(header.starts_with("step,time_s,x_m,y_m,ux_m_per_s,uy_m_per_s\n"));

    let _ = std::fs::remove_dir_all(&d);
    let (ok, out, err) = run(&[
        "-q",
        "run",
        "cases/poiseuille.toml",
        "--backend",
        "cpu",
        "--out",
        dir,
    ]);
    assert!(ok, "{err}");
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(
        out.starts_with("ran 4000 steps (to step 4000) in "),
        "{out}"
    );
    assert!(!err.contains("INFO"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_unreadable_case_file_is_reported_once() {
    let (ok, _, err) = run(&["check", "/nonexistent/case.toml"]);
    assert!(!ok);
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(
        err.contains("cannot read case file /nonexistent/case.toml"),
        "{err}"
    );
}

/// `--set KEY=VALUE` changes a key of the case for `check` and `run`, is
/// validated like the file (an unknown key or a value out of range is refused,
/// named), and the effective case is what the output folder stores.
#[test]
fn set_overrides_a_key_and_is_validated_like_the_file() {
    let (ok, out, err) = run(&[
        "check",
        "cases/paper/fourway_64.toml",
        "--set",
        "numerical.cells_across=2000",
        "--set",
        "particles.count=163",
        "--set",
        "numerical.collision=trt",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("8000 x 2000 cells"), "{out}");
    assert!(out.contains("163 of diameter"), "{out}");
    assert!(out.contains("TRT"), "{out}");
    let (ok, _, err) = run(&[
        "check",
        "cases/poiseuille.toml",
        "--set",
        "numerical.bogus=1",
    ]);
    assert!(!ok && err.contains("unknown field `bogus`"), "{err}");
    let (ok, _, err) = run(&[
        "check",
        "cases/poiseuille.toml",
        "--set",
        "numerical.lattice_velocity=0.9",
    ]);
    assert!(
        !ok && err.contains("numerical.lattice_velocity = 0.9"),
        "{err}"
    );
    let (ok, _, err) = run(&["check", "cases/poiseuille.toml", "--set", "numerical.tau"]);
    assert!(!ok && err.contains("must be KEY=VALUE"), "{err}");
    let d = std::env::temp_dir().join(format!("psc-lbm-set-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let (ok, _, err) = run(&[
        "run",
        "cases/poiseuille.toml",
        "--backend",
        "cpu",
        "--out",
        d.to_str().unwrap(),
        "--set",
        "numerical.steps=20",
        "-q",
    ]);
    assert!(ok, "{err}");
    let stored = std::fs::read_to_string(d.join("case.toml")).unwrap();
    let case = psc_lbm::case::Case::parse(&stored).unwrap();
    assert_eq!(case.numerical.steps, Some(20));
    let _ = std::fs::remove_dir_all(d);
}
