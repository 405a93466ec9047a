//! fields.xdmf as ParaView sees it: a run with particles (and a 3D run, whole
//! and sliced, and a 3D frame with spheres) is read back with VTK's
//! own XDMF reader (vtkXdmfReader, PyPI `vtk`, installed by scripts/vtk-venv into
//! target/vtk-venv; scripts/xdmf_read.py prints what it read). The fluid grid, its
//! vectors and the particles must share the x-y plane: one grid point per lattice
//! cell at its centre, bounds [dx/2, L - dx/2] x [dx/2, W - dx/2] x [0, 0],
//! 3-component `u` with the values of the frame in the frame's cell order, and the
//! particle centres at their (x, y, 0), inside the grid; spheres at their (x, y, z).
//!
//! Where VTK cannot be installed (no network, no wheel for this platform) the test
//! is reported as ignored with the reason (tests/harness), unless
//! PSC_LBM_REQUIRE_VTK=1 (set by .ci/run), which makes it fail.
use std::path::{Path, PathBuf};
use std::process::Command;

#[macro_use]
#[path = "harness/mod.rs"]
mod harness;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The python of target/vtk-venv (installed on first use), or why there is none.
fn vtk_python() -> Result<PathBuf, String> {
    let out = Command::new(root().join("scripts/vtk-venv"))
        .output()
        .map_err(|e| format!("scripts/vtk-venv: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        return Err(format!("scripts/vtk-venv could not install vtk: {last}"));
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

/// The quick section of the paper's four-way channel (800 x 200 cells, dx = 1 um,
/// 5-cell particles), 3 particles inserted after 60 steps, frames at 100 and 200.
const CASE: &str = r#"title = "XDMF read-back"
[physical]
width = 0.2e-3
length = 0.8e-3
velocity = 1.377
velocity_kind = "mean"
reynolds = 91.1
density = 1.205
[numerical]
cells_across = 200
collision = "bgk"
lattice_velocity = 0.05
boundary_x = "inlet-outlet"
boundary_y = "walls"
inlet_profile = "parabolic"
initial = "poiseuille"
steps = 200
[particles]
coupling = "four-way"
diameter = 5.0e-6
density = 1050.0
count = 3
seed = 2024
substeps = 10
stiffness_lattice = 500.0
insert_after = 60
[output]
every = 100
"#;

/// Runs `case` (CPU) into a fresh folder named after `name` and reads its
/// fields.xdmf with VTK: (the folder, the output folder, what VTK read).
fn run_and_read(name: &str, case: &str) -> (PathBuf, PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("psc-lbm-xdmf-vtk-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let case_path = dir.join("case.toml");
    std::fs::write(&case_path, case).unwrap();
    let out_dir = dir.join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_psc-lbm"))
        .args(["run", "--backend", "cpu", "-q"])
        .arg(&case_path)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = vtk_read(name, &out_dir.join("fields.xdmf"));
    (dir, out_dir, text)
}

/// What VTK read of the XDMF file `xdmf` (scripts/xdmf_read.py's records).
fn vtk_read(name: &str, xdmf: &Path) -> String {
    let py = vtk_python().expect("checked by main");
    let read = Command::new(&py)
        .arg(root().join("scripts/xdmf_read.py"))
        .arg(xdmf)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&read.stdout).to_string();
    assert!(
        read.status.success(),
        "{name}: xdmf_read.py failed:\n{text}\n{}",
        String::from_utf8_lossy(&read.stderr)
    );
    text
}

fn xdmf_read_back() {
    let (dir, out_dir, text) = run_and_read("2d", CASE);
    // what VTK read, in the test's output
    for l in text
        .lines()
        .filter(|l| l.starts_with("block ") || l.starts_with("time "))
    {
        println!("  vtkXdmfReader: {l}");
    }

    let (nx, ny, dx) = (800usize, 200usize, 1.0e-6);
    let n = nx * ny;
    let recs: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect())
        .collect();
    let num = |s: &str| -> f64 { s.parse().unwrap_or_else(|_| panic!("not a number: {s}")) };
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol;

    // the last time step: 200 steps of dt
    let time = recs
        .iter()
        .find(|r| r[0] == "time")
        .expect("no time steps read");
    let frame = out_dir.join("fields_000000200.h5");
    // read and closed before read_fields opens the frame (HDF5 refuses a second
    // open of a file in one process with other file-locking settings)
    let (t200, x): (f64, Vec<f64>) = {
        let h5 = hdf5::File::open(&frame).unwrap();
        let t = h5.attr("time").unwrap().read_scalar().unwrap();
        let x = h5
            .dataset("particles/x")
            .unwrap()
            .read_raw::<f64>()
            .unwrap();
        (t, x)
    };
    assert!(
        close(num(time[1]), t200, 1e-12 * t200),
        "time {} vs {t200}",
        time[1]
    );

    let blocks: Vec<&Vec<&str>> = recs.iter().filter(|r| r[0] == "block").collect();
    assert_eq!(
        blocks.len(),
        2,
        "expected the fluid grid and the particles: {blocks:?}"
    );
    let fluid = blocks
        .iter()
        .find(|b| b[1] == "fluid")
        .expect("no block fluid");
    let parts = blocks
        .iter()
        .find(|b| b[1] == "particles")
        .expect("no block particles");
    // fluid: one VTK point per lattice cell, at its centre, in the x-y plane (z = 0)
    assert_eq!(fluid[3].parse::<usize>().unwrap(), n, "fluid points");
    let b: Vec<f64> = fluid[5..11].iter().map(|s| num(s)).collect();
    let h = 0.5 * dx;
    let want = [h, nx as f64 * dx - h, h, ny as f64 * dx - h, 0.0, 0.0];
    for k in 0..6 {
        assert!(
            close(b[k], want[k], 1e-9 * dx),
            "fluid bounds {b:?}, expected {want:?}"
        );
    }
    // point data: rho, u (3 components), flags, solid_fraction; one tuple per cell
    for (name, comps) in [("rho", 1), ("u", 3), ("flags", 1), ("solid_fraction", 1)] {
        let a = recs
            .iter()
            .find(|r| r[0] == "array" && r[1] == "fluid" && r[2] == "point" && r[3] == name)
            .unwrap_or_else(|| panic!("no point array {name}"));
        assert_eq!(a[4].parse::<usize>().unwrap(), comps, "{name} components");
        assert_eq!(a[5].parse::<usize>().unwrap(), n, "{name} tuples");
    }
    // the values: VTK's point k is the frame's cell k (x fastest), u in the plane
    let (_, _, rho, u) = psc_lbm::output::read_fields(&frame).unwrap();
    let mut seen = 0;
    for r in recs
        .iter()
        .filter(|r| r[0] == "value" && r[1] == "fluid" && r[2] == "point")
    {
        let k: usize = r[4].parse().unwrap();
        let v: Vec<f64> = r[5..].iter().map(|s| num(s)).collect();
        match r[3] {
            "u" => {
                assert_eq!(v.len(), 3);
                for (c, want) in [u[2 * k], u[2 * k + 1], 0.0].into_iter().enumerate() {
                    assert!(
                        close(v[c], want, 1e-6 * want.abs() + 1e-12),
                        "u[{k}] = {v:?}"
                    );
                }
                seen += 1;
            }
            "rho" => assert!(close(v[0], rho[k], 1e-12 * rho[k]), "rho[{k}] = {v:?}"),
            _ => {}
        }
    }
    assert!(seen >= 3, "u values read back: {seen}");
    // particles: 3 vertices at the frame's centres, z = 0, inside the fluid grid
    assert_eq!(parts[3].parse::<usize>().unwrap(), 3, "particle points");
    let points: Vec<&Vec<&str>> = recs
        .iter()
        .filter(|r| r[0] == "point" && r[1] == "particles")
        .collect();
    assert_eq!(points.len(), 3);
    for p in points {
        let i: usize = p[2].parse().unwrap();
        let (px, py, pz) = (num(p[3]), num(p[4]), num(p[5]));
        assert!(
            close(px, x[2 * i], 1e-12) && close(py, x[2 * i + 1], 1e-12),
            "particle {i}: ({px}, {py}) vs {:?}",
            &x[2 * i..2 * i + 2]
        );
        assert_eq!(pz, 0.0, "particle {i} out of the plane");
        assert!(
            (b[0]..=b[1]).contains(&px) && (b[2]..=b[3]).contains(&py),
            "particle {i} outside the grid"
        );
    }
    for name in ["radius", "v", "force"] {
        assert!(
            recs.iter()
                .any(|r| r[0] == "array" && r[1] == "particles" && r[2] == "point" && r[3] == name),
            "no particle array {name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A small duct on the 3D lattice (12 x 8 x 6 cells, dx = 0.125 mm).
const CASE_3D: &str = r#"title = "XDMF read-back, 3D"
[physical]
width = 1.0e-3
depth = 0.75e-3
length = 1.5e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 20.0
[numerical]
cells_across = 8
lattice_velocity = 0.05
collision = "trt"
boundary_x = "periodic"
boundary_z = "walls"
initial = "poiseuille"
steps = 20
[output]
every = 20
"#;

/// What VTK reads of a 3D run's frames: the whole lattice as nx x ny x nz
/// points at the cell centres (bounds [dx/2, L - dx/2] in each axis), `u` with
/// three components equal to the frame's; and with `output.slice_z`, the one
/// x-y plane at the slice's z.
fn xdmf_3d_read_back() {
    let (nx, ny, nz, dx) = (12usize, 8usize, 6usize, 0.125e-3);
    let h = 0.5 * dx;
    for (name, extra, points, zs) in [
        ("whole", "", nx * ny * nz, [h, nz as f64 * dx - h]),
        // z = 0.3 mm lies in cell 2 (centre 0.3125 mm)
        ("slice", "slice_z = 0.3e-3\n", nx * ny, [2.5 * dx, 2.5 * dx]),
    ] {
        let (dir, out_dir, text) = run_and_read(name, &format!("{CASE_3D}{extra}"));
        let recs: Vec<Vec<&str>> = text
            .lines()
            .map(|l| l.split_whitespace().collect())
            .collect();
        let num = |s: &str| -> f64 { s.parse().unwrap_or_else(|_| panic!("not a number: {s}")) };
        let fluid = recs
            .iter()
            .find(|r| r[0] == "block" && r[1] == "fluid")
            .unwrap_or_else(|| panic!("{name}: no block fluid:\n{text}"));
        println!("  vtkXdmfReader ({name}): {}", fluid.join(" "));
        assert_eq!(
            fluid[3].parse::<usize>().unwrap(),
            points,
            "{name}: fluid points"
        );
        let b: Vec<f64> = fluid[5..11].iter().map(|s| num(s)).collect();
        let want = [h, nx as f64 * dx - h, h, ny as f64 * dx - h, zs[0], zs[1]];
        for k in 0..6 {
            assert!(
                (b[k] - want[k]).abs() <= 1e-9 * dx,
                "{name}: bounds {b:?}, expected {want:?}"
            );
        }
        let a = recs
            .iter()
            .find(|r| r[0] == "array" && r[1] == "fluid" && r[2] == "point" && r[3] == "u")
            .unwrap_or_else(|| panic!("{name}: no point array u"));
        assert_eq!(
            (a[4], a[5].parse::<usize>().unwrap()),
            ("3", points),
            "{name}: u"
        );
        let fr = psc_lbm::output::read_fields3(&out_dir.join("fields_000000020.h5")).unwrap();
        let mut seen = 0;
        for r in recs
            .iter()
            .filter(|r| r[0] == "value" && r[1] == "fluid" && r[3] == "u")
        {
            let k: usize = r[4].parse().unwrap();
            for c in 0..3 {
                let (v, w) = (num(r[5 + c]), fr.u[3 * k + c]);
                assert!(
                    (v - w).abs() <= 1e-6 * w.abs() + 1e-12,
                    "{name}: u[{k}] = {:?}, frame {w}",
                    &r[5..]
                );
            }
            seen += 1;
        }
        assert!(seen >= 3, "{name}: u values read back: {seen}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Two spheres on a small 3D lattice (6 x 5 x 4 cells, dx = 0.1 mm), written
/// through `Output` (cases do not run spheres yet): VTK reads the particle grid
/// as two points at the spheres' (x, y, z), with `omega`, `torque`, `v` and
/// `force` three-component vectors equal to the frame's.
fn xdmf_spheres_read_back() {
    use psc_lbm::output::{Frame, Grid, Output, SphereFrame};
    let (nx, ny, nz, dx) = (6usize, 5usize, 4usize, 0.1e-3);
    let grid = Grid::lattice(nx, ny, nz, dx);
    let n = grid.points();
    let rho = vec![1.2; n];
    let u: Vec<f64> = (0..3 * n).map(|k| k as f64 * 1e-3).collect();
    let flags = vec![0u8; n];
    let x = [[0.15e-3, 0.25e-3, 0.35e-3], [0.45e-3, 0.3e-3, 0.12e-3]];
    let v = [[0.1, 0.2, 0.3], [-0.1, -0.2, -0.3]];
    let omega = [[1.0, -2.0, 3.0], [-4.0, 5.0, -6.0]];
    let force = [[1e-9, 2e-9, 3e-9], [-1e-9, -2e-9, -3e-9]];
    let torque = [[1e-15, -2e-15, 3e-15], [4e-15, 5e-15, -6e-15]];
    let dir = std::env::temp_dir().join(format!("psc-lbm-xdmf-vtk-spheres-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut out = Output::create(&dir, grid, "title = \"spheres\"\n", &[]).unwrap();
    out.write_frame(&Frame {
        step: 10,
        time: 1e-3,
        rho: &rho,
        u: &u,
        flags: &flags,
        solid_fraction: None,
        particles: None,
        spheres: Some(SphereFrame {
            x: &x,
            v: &v,
            omega: &omega,
            radius: &[0.05e-3, 0.04e-3],
            density: &[1050.0, 2500.0],
            force: &force,
            torque: &torque,
        }),
    })
    .unwrap();
    let text = vtk_read("spheres", &dir.join("fields.xdmf"));
    let recs: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect())
        .collect();
    let num = |s: &str| -> f64 { s.parse().unwrap_or_else(|_| panic!("not a number: {s}")) };
    let block = |b: &str| {
        recs.iter()
            .find(|r| r[0] == "block" && r[1] == b)
            .unwrap_or_else(|| panic!("no block {b}:\n{text}"))
    };
    let parts = block("particles");
    println!("  vtkXdmfReader: {}", parts.join(" "));
    assert_eq!(
        block("fluid")[3].parse::<usize>().unwrap(),
        n,
        "fluid points"
    );
    assert_eq!(parts[3].parse::<usize>().unwrap(), 2, "sphere points");
    let points: Vec<&Vec<&str>> = recs
        .iter()
        .filter(|r| r[0] == "point" && r[1] == "particles")
        .collect();
    assert_eq!(points.len(), 2);
    for p in points {
        let i: usize = p[2].parse().unwrap();
        for c in 0..3 {
            assert!(
                (num(p[3 + c]) - x[i][c]).abs() <= 1e-12 * dx,
                "sphere {i}: {:?} vs {:?}",
                &p[3..],
                x[i]
            );
        }
    }
    for (name, want) in [
        ("omega", omega),
        ("torque", torque),
        ("v", v),
        ("force", force),
    ] {
        let a = recs
            .iter()
            .find(|r| r[0] == "array" && r[1] == "particles" && r[2] == "point" && r[3] == name)
            .unwrap_or_else(|| panic!("no particle array {name}:\n{text}"));
        assert_eq!((a[4], a[5]), ("3", "2"), "{name}: components, tuples");
        let values: Vec<&Vec<&str>> = recs
            .iter()
            .filter(|r| r[0] == "value" && r[1] == "particles" && r[3] == name)
            .collect();
        assert_eq!(values.len(), 2, "{name} values");
        for r in values {
            let i: usize = r[4].parse().unwrap();
            let got: Vec<f64> = r[5..].iter().map(|s| num(s)).collect();
            assert_eq!(got, want[i], "{name} of sphere {i}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn main() {
    harness::run(
        tests!["VTK" => [xdmf_read_back, xdmf_3d_read_back, xdmf_spheres_read_back]],
        |_| vtk_python().err(),
        &[("VTK", "PSC_LBM_REQUIRE_VTK")],
    )
}
