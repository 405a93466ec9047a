//! What the tests of the output files share: scratch folders, a small grid with
//! distinct values in every cell, and sample particles (disks and spheres).

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::{Grid, ParticleFrame, SphereFrame};

/// A fresh, empty folder under the system temp dir, unique per test and process,
/// removed again when the test ends.
pub(super) struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

pub(super) fn scratch(name: &str) -> Scratch {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "psc-lbm-output-{name}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    Scratch(dir)
}

pub(super) fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

pub(super) const CASE: &str = "[channel]\nwidth = 1e-4 # m\nname = \"caf\u{e9}\"\n";

pub(super) const GRID: Grid = Grid::plane(5, 3, 2e-6);

pub(super) fn attrs() -> Vec<(String, f64)> {
    vec![
        ("dx".into(), 2e-6),
        ("dt".into(), 3.5e-8),
        ("tau".into(), 0.8),
    ]
}

/// Distinct values per cell so that any transposition shows.
pub(super) struct Fields {
    pub(super) rho: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) flags: Vec<u8>,
    pub(super) sf: Vec<f64>,
}

pub(super) fn fields(grid: Grid, seed: f64) -> Fields {
    let n = grid.nx * grid.ny;
    Fields {
        rho: (0..n).map(|c| 1000.0 + seed + c as f64 * 0.25).collect(),
        u: (0..2 * n)
            .map(|k| seed * 1e-3 + k as f64 * 1e-4 - 0.5e-3)
            .collect(),
        flags: (0..n).map(|c| u8::from(c % 4 == 0)).collect(),
        sf: (0..n).map(|c| (c % 5) as f64 / 4.0).collect(),
    }
}

pub(super) struct Particles {
    pub(super) x: Vec<[f64; 2]>,
    pub(super) v: Vec<[f64; 2]>,
    pub(super) omega: Vec<f64>,
    pub(super) radius: Vec<f64>,
    pub(super) density: Vec<f64>,
    pub(super) force: Vec<[f64; 2]>,
    pub(super) torque: Vec<f64>,
}

pub(super) fn particles(np: usize) -> Particles {
    let k = |i: usize, a: f64| i as f64 + a;
    Particles {
        x: (0..np)
            .map(|i| [k(i, 1.5) * 1e-6, k(i, 2.25) * 1e-6])
            .collect(),
        v: (0..np).map(|i| [k(i, 0.1), -k(i, 0.2)]).collect(),
        omega: (0..np).map(|i| k(i, 10.0)).collect(),
        radius: (0..np).map(|i| k(i, 1.0) * 1e-7).collect(),
        density: (0..np).map(|i| k(i, 1000.0)).collect(),
        force: (0..np)
            .map(|i| [k(i, 3.0) * 1e-9, k(i, 4.0) * 1e-9])
            .collect(),
        torque: (0..np).map(|i| -k(i, 5.0) * 1e-15).collect(),
    }
}

pub(super) fn pframe(p: &Particles) -> ParticleFrame<'_> {
    ParticleFrame {
        x: &p.x,
        v: &p.v,
        omega: &p.omega,
        radius: &p.radius,
        density: &p.density,
        force: &p.force,
        torque: &p.torque,
    }
}

pub(super) struct Spheres {
    pub(super) x: Vec<[f64; 3]>,
    pub(super) v: Vec<[f64; 3]>,
    pub(super) omega: Vec<[f64; 3]>,
    pub(super) radius: Vec<f64>,
    pub(super) density: Vec<f64>,
    pub(super) force: Vec<[f64; 3]>,
    pub(super) torque: Vec<[f64; 3]>,
}

/// `np` spheres with distinct values in every component.
pub(super) fn spheres(np: usize) -> Spheres {
    let k = |i: usize, a: f64| i as f64 + a;
    let vec3 = |a: f64, b: f64, c: f64, scale: f64| -> Vec<[f64; 3]> {
        (0..np)
            .map(|i| [k(i, a) * scale, k(i, b) * scale, k(i, c) * scale])
            .collect()
    };
    Spheres {
        x: vec3(1.5, 2.25, 3.125, 1e-6),
        v: vec3(0.1, -0.2, 0.3, 1.0),
        omega: vec3(10.0, -11.0, 12.0, 1.0),
        radius: (0..np).map(|i| k(i, 1.0) * 1e-7).collect(),
        density: (0..np).map(|i| k(i, 1000.0)).collect(),
        force: vec3(3.0, 4.0, -5.0, 1e-9),
        torque: vec3(-5.0, 6.0, 7.0, 1e-15),
    }
}

pub(super) fn sframe(s: &Spheres) -> SphereFrame<'_> {
    SphereFrame {
        x: &s.x,
        v: &s.v,
        omega: &s.omega,
        radius: &s.radius,
        density: &s.density,
        force: &s.force,
        torque: &s.torque,
    }
}
