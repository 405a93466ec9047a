//! The checkpoint format: [`Checkpoint`] (the engine's complete state), its HDF5
//! layout with [`write_checkpoint`], [`read_checkpoint`] and the checksum, and
//! the names of the particle arrays it holds.

use std::path::Path;

use anyhow::{ensure, Context, Result};
use ndarray::{ArrayView, IxDyn};

use super::atomic::write_h5_atomic;
use super::h5::{
    get_attr, get_f64_dataset, get_str_attr, put_attr, put_dataset, put_str_attr, to_varlen,
};
use crate::engine::{ParticleInit, SphereInit};
use crate::particles::dem::{Motion, Particles};
use crate::particles::dem3::{Motion3, Spheres};

const CHECKPOINT_FORMAT: &str = "psc-lbm-checkpoint";

/// 2: with the `checksum` attribute; 1 (read, not verified): without.
const CHECKPOINT_VERSION: u64 = 2;

/// The engine's complete state, enough to continue a run bit for bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub step: u64,
    pub nx: usize,
    pub ny: usize,
    /// 1 on the 2D lattice
    pub nz: usize,
    /// Q n (Q = 9, or 19 on the 3D lattice), post-collision, `f[i * n + cell]`,
    /// stored exactly as f64 (the caller converts from f32 when the engine runs
    /// in single precision)
    pub f: Vec<f64>,
    /// "f64" or "f32": what the engine ran with, so restart can refuse a mismatch
    pub precision: String,
    /// named flat f64 arrays (x, v, omega, ..., plus DEM history), datasets in group
    /// `particles`, read back in this order
    pub particles: Vec<(String, Vec<f64>)>,
    /// anything else (e.g. rng state parts as f64, time), scalar datasets in group
    /// `scalars`, read back in this order
    pub scalars: Vec<(String, f64)>,
    pub case_text: String,
}

impl Checkpoint {
    /// How many particles it holds (the length of `particles/x`), None without.
    pub(crate) fn particle_count(&self) -> Option<usize> {
        self.particles
            .iter()
            .find(|(n, _)| n == "x")
            .map(|(_, x)| x.len() / if self.nz > 1 { 3 } else { 2 })
    }

    /// Its sphere arrays (the 3D lattice) into `si`: the state and the DEM's
    /// tangential history.
    pub(crate) fn restore_spheres(&self, si: &mut SphereInit) -> Result<()> {
        if !self.particles.is_empty() {
            si.spheres = spheres_from_arrays(&self.particles)?;
        }
        if let Some((_, h)) = self.particles.iter().find(|(n, _)| n == "dem_history") {
            si.dem_history = h.clone();
        }
        for (n, v) in &self.particles {
            match n.as_str() {
                "frozen_u" => si.drag.frozen_u = Some(v.clone()),
                "frozen_rho" => si.drag.frozen_rho = Some(v.clone()),
                _ => {}
            }
        }
        Ok(())
    }

    /// Its particle arrays into `pi`: the particle state (when it holds one), the
    /// DEM's tangential history and the frozen fields of one-way coupling.
    pub(crate) fn restore_particles(&self, pi: &mut ParticleInit) -> Result<()> {
        if !self.particles.is_empty() {
            pi.particles = particles_from_arrays(&self.particles)?;
        }
        if let Some((_, h)) = self.particles.iter().find(|(n, _)| n == "dem_history") {
            pi.dem_history = h.clone();
        }
        let frozen: Vec<&(String, Vec<f64>)> = self
            .particles
            .iter()
            .filter(|(n, _)| n.starts_with("frozen_"))
            .collect();
        for (n, v) in frozen {
            match n.as_str() {
                "frozen_u" => pi.frozen_u = Some(v.clone()),
                "frozen_rho" => pi.frozen_rho = Some(v.clone()),
                _ => {}
            }
        }
        Ok(())
    }
}

/// Writes `ck` to `path` atomically. Layout: attributes `format` ("psc-lbm-checkpoint"),
/// `version` (2), `step`, `nx`, `ny` (and `nz` on the 3D lattice) (u64), `precision`,
/// `case`, `checksum` (u64, [`checkpoint_checksum`]); dataset `f` `[9, ny, nx]`
/// (`[19, nz, ny, nx]` in 3D)
/// f64; groups `particles` (1-D f64 datasets) and `scalars` (scalar f64 datasets), each
/// with a string attribute `order` (the names, one per line).
pub fn write_checkpoint(path: &Path, ck: &Checkpoint) -> Result<()> {
    let n = ck.nx * ck.ny * ck.nz;
    let q = populations(ck.nz);
    let what = || format!("checkpoint {}", path.display());
    ensure!(
        ck.nx > 0 && ck.ny > 0 && ck.nz > 0,
        "{}: nx, ny, nz must be > 0",
        what()
    );
    ensure!(
        ck.f.len() == q * n,
        "{}: f has {} values, expected {q} * {} * {} * {} = {}",
        what(),
        ck.f.len(),
        ck.nx,
        ck.ny,
        ck.nz,
        q * n
    );
    ensure!(
        ck.precision == "f64" || ck.precision == "f32",
        "{}: precision must be \"f64\" or \"f32\", got {:?}",
        what(),
        ck.precision
    );
    check_names(ck.particles.iter().map(|(n, _)| n.as_str()))
        .with_context(|| format!("{}: particles", what()))?;
    check_names(ck.scalars.iter().map(|(n, _)| n.as_str()))
        .with_context(|| format!("{}: scalars", what()))?;
    to_varlen(&ck.case_text).with_context(|| format!("{}: case text", what()))?;
    write_h5_atomic(path, |h5| {
        put_str_attr(h5, "format", CHECKPOINT_FORMAT)?;
        put_attr(h5, "version", &CHECKPOINT_VERSION)?;
        put_attr(h5, "step", &ck.step)?;
        put_attr(h5, "nx", &(ck.nx as u64))?;
        put_attr(h5, "ny", &(ck.ny as u64))?;
        if ck.nz > 1 {
            put_attr(h5, "nz", &(ck.nz as u64))?;
        }
        put_str_attr(h5, "precision", &ck.precision)?;
        put_str_attr(h5, "case", &ck.case_text)?;
        put_attr(h5, "checksum", &checkpoint_checksum(ck))?;
        let shape = f_shape(ck.nx, ck.ny, ck.nz);
        put_dataset(h5, "f", ArrayView::from_shape(IxDyn(&shape), &ck.f[..])?)?;
        let g = h5.create_group("particles").context("group particles")?;
        put_str_attr(
            &g,
            "order",
            &join_names(ck.particles.iter().map(|(n, _)| n.as_str())),
        )?;
        for (name, values) in &ck.particles {
            put_dataset(&g, name, ArrayView::from_shape(values.len(), &values[..])?)?;
        }
        let g = h5.create_group("scalars").context("group scalars")?;
        put_str_attr(
            &g,
            "order",
            &join_names(ck.scalars.iter().map(|(n, _)| n.as_str())),
        )?;
        for (name, value) in &ck.scalars {
            g.new_dataset::<f64>()
                .create(name.as_str())
                .and_then(|ds| ds.write_scalar(value))
                .with_context(|| format!("dataset scalars/{name}"))?;
        }
        Ok(())
    })
}

/// Reads a checkpoint written by [`write_checkpoint`]; every f64 comes back bit for bit.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint> {
    read_checkpoint_inner(path).with_context(|| format!("reading checkpoint {}", path.display()))
}

fn read_checkpoint_inner(path: &Path) -> Result<Checkpoint> {
    let h5 = super::h5::open(path)?;
    let format = get_str_attr(&h5, "format")?;
    ensure!(
        format == CHECKPOINT_FORMAT,
        "not a checkpoint (format {format:?})"
    );
    let version: u64 = get_attr(&h5, "version")?;
    ensure!(
        version == CHECKPOINT_VERSION || version == 1,
        "checkpoint version {version}, this build reads 1 and {CHECKPOINT_VERSION}"
    );
    let nx = usize::try_from(get_attr::<u64>(&h5, "nx")?)?;
    let ny = usize::try_from(get_attr::<u64>(&h5, "ny")?)?;
    let nz = match h5.attr("nz") {
        Ok(_) => usize::try_from(get_attr::<u64>(&h5, "nz")?)?,
        Err(_) => 1,
    };
    let f = get_f64_dataset(&h5, "f", &f_shape(nx, ny, nz))?;
    let g = h5.group("particles").context("group particles")?;
    let mut particles = Vec::new();
    for name in split_names(&get_str_attr(&g, "order")?) {
        let ds = g
            .dataset(&name)
            .with_context(|| format!("dataset particles/{name}"))?;
        ensure!(ds.ndim() == 1, "particles/{name} is not 1-D");
        let values = get_f64_dataset(&g, &name, &ds.shape())?;
        particles.push((name, values));
    }
    let g = h5.group("scalars").context("group scalars")?;
    let mut scalars = Vec::new();
    for name in split_names(&get_str_attr(&g, "order")?) {
        let ds = g
            .dataset(&name)
            .with_context(|| format!("dataset scalars/{name}"))?;
        ensure!(ds.dtype()?.is::<f64>(), "scalars/{name} is not f64");
        let value: f64 = ds
            .read_scalar()
            .with_context(|| format!("dataset scalars/{name}"))?;
        scalars.push((name, value));
    }
    let ck = Checkpoint {
        step: get_attr(&h5, "step")?,
        nx,
        ny,
        nz,
        f,
        precision: get_str_attr(&h5, "precision")?,
        particles,
        scalars,
        case_text: get_str_attr(&h5, "case")?,
    };
    if version >= 2 {
        let stored: u64 = get_attr(&h5, "checksum")?;
        let computed = checkpoint_checksum(&ck);
        ensure!(
            stored == computed,
            "the checkpoint is corrupt: its data's checksum is {computed:016x}, {stored:016x} was written"
        );
    } else {
        tracing::warn!("checkpoint version 1 carries no checksum: its data cannot be verified");
    }
    Ok(ck)
}

/// Populations a cell: D2Q9 or, with `nz` > 1, D3Q19.
fn populations(nz: usize) -> usize {
    if nz > 1 {
        crate::lattice3::Q3
    } else {
        crate::lattice::Q
    }
}

/// The shape `f` is stored in: [9, ny, nx] or [19, nz, ny, nx].
fn f_shape(nx: usize, ny: usize, nz: usize) -> Vec<usize> {
    if nz > 1 {
        vec![populations(nz), nz, ny, nx]
    } else {
        vec![populations(nz), ny, nx]
    }
}

/// FNV-1a over everything a checkpoint restores: step, lattice, f, the named
/// particle arrays and scalars (names and values), the precision and the case.
fn checkpoint_checksum(ck: &Checkpoint) -> u64 {
    let mut h = crate::identity::Fnv::new();
    h.bytes(&ck.step.to_le_bytes());
    h.bytes(&(ck.nx as u64).to_le_bytes());
    h.bytes(&(ck.ny as u64).to_le_bytes());
    if ck.nz > 1 {
        h.bytes(&(ck.nz as u64).to_le_bytes());
    }
    h.f64s(&ck.f);
    for (name, v) in &ck.particles {
        h.bytes(name.as_bytes());
        h.f64s(v);
    }
    for (name, v) in &ck.scalars {
        h.bytes(name.as_bytes());
        h.f64s(&[*v]);
    }
    h.bytes(ck.precision.as_bytes());
    h.bytes(ck.case_text.as_bytes());
    h.0
}

/// The `particles` arrays of a checkpoint: the particle state
/// ([`particle_arrays`]), the DEM's tangential history `dem_history` and, with
/// one-way coupling, the frozen fields `frozen_rho` and `frozen_u`.
pub(crate) fn checkpoint_particles(
    p: &Particles,
    dem_history: Vec<f64>,
    frozen: Option<&(Vec<f64>, Vec<f64>)>,
) -> Vec<(String, Vec<f64>)> {
    let mut particles = particle_arrays(p);
    particles.push(("dem_history".into(), dem_history));
    if let Some((rho, u)) = frozen {
        particles.push(("frozen_rho".into(), rho.clone()));
        particles.push(("frozen_u".into(), u.clone()));
    }
    particles
}

/// The sphere arrays of a checkpoint: the state (3 values a vector), the
/// motions (7 a sphere: code, prescribed v and omega), the DEM's history and,
/// with one-way coupling, the frozen fields `frozen_rho` and `frozen_u`.
pub(crate) fn checkpoint_spheres(
    s: &Spheres,
    dem_history: Vec<f64>,
    frozen: Option<&(Vec<f64>, Vec<f64>)>,
) -> Vec<(String, Vec<f64>)> {
    let flat3 = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let motion: Vec<f64> = s
        .motion
        .iter()
        .flat_map(|m| {
            let (code, v, w) = match *m {
                Motion3::Free => (crate::params::MOTION_FREE, [0.0; 3], [0.0; 3]),
                Motion3::Fixed => (crate::params::MOTION_FIXED, [0.0; 3], [0.0; 3]),
                Motion3::Rotating => (crate::params::MOTION_ROTATING, [0.0; 3], [0.0; 3]),
                Motion3::Prescribed { v, omega } => (crate::params::MOTION_PRESCRIBED, v, omega),
            };
            [f64::from(code), v[0], v[1], v[2], w[0], w[1], w[2]]
        })
        .collect();
    vec![
        ("x".into(), flat3(&s.x)),
        ("v".into(), flat3(&s.v)),
        ("omega".into(), flat3(&s.omega)),
        ("radius".into(), s.radius.clone()),
        ("density".into(), s.density.clone()),
        ("force".into(), flat3(&s.force)),
        ("torque".into(), flat3(&s.torque)),
        ("motion".into(), motion),
        ("dem_history".into(), dem_history),
    ]
    .into_iter()
    .chain(frozen.into_iter().flat_map(|(rho, u)| {
        [
            ("frozen_rho".to_string(), rho.clone()),
            ("frozen_u".to_string(), u.clone()),
        ]
    }))
    .collect()
}

fn spheres_from_arrays(a: &[(String, Vec<f64>)]) -> Result<Spheres> {
    let get = |k: &str| {
        a.iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
            .with_context(|| format!("checkpoint lacks particles/{k}"))
    };
    let vec3 = |v: Vec<f64>| v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect::<Vec<_>>();
    let motion = get("motion")?
        .chunks(7)
        .map(|c| match c[0] as i32 {
            crate::params::MOTION_FIXED => Motion3::Fixed,
            crate::params::MOTION_ROTATING => Motion3::Rotating,
            crate::params::MOTION_PRESCRIBED => Motion3::Prescribed {
                v: [c[1], c[2], c[3]],
                omega: [c[4], c[5], c[6]],
            },
            _ => Motion3::Free,
        })
        .collect();
    Ok(Spheres {
        x: vec3(get("x")?),
        v: vec3(get("v")?),
        omega: vec3(get("omega")?),
        radius: get("radius")?,
        density: get("density")?,
        force: vec3(get("force")?),
        torque: vec3(get("torque")?),
        motion,
    })
}

/// Flattens the particle state for a checkpoint.
fn particle_arrays(p: &Particles) -> Vec<(String, Vec<f64>)> {
    let flat2 = |v: &[[f64; 2]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let motion: Vec<f64> = p
        .motion
        .iter()
        .flat_map(|m| {
            let (v, omega) = match *m {
                Motion::Prescribed { v, omega } => (v, omega),
                _ => ([0.0; 2], 0.0),
            };
            [f64::from(m.code()), v[0], v[1], omega]
        })
        .collect();
    vec![
        ("x".into(), flat2(&p.x)),
        ("v".into(), flat2(&p.v)),
        ("omega".into(), p.omega.clone()),
        ("radius".into(), p.radius.clone()),
        ("density".into(), p.density.clone()),
        ("force".into(), flat2(&p.force)),
        ("torque".into(), p.torque.clone()),
        ("motion".into(), motion),
    ]
}

fn particles_from_arrays(a: &[(String, Vec<f64>)]) -> Result<Particles> {
    let get = |k: &str| {
        a.iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
            .with_context(|| format!("checkpoint lacks particles/{k}"))
    };
    let pairs = |v: Vec<f64>| v.chunks(2).map(|c| [c[0], c[1]]).collect::<Vec<_>>();
    let motion = get("motion")?
        .chunks(4)
        .map(|c| Motion::from_code(c[0] as i32, [c[1], c[2]], c[3]))
        .collect();
    Ok(Particles {
        x: pairs(get("x")?),
        v: pairs(get("v")?),
        omega: get("omega")?,
        radius: get("radius")?,
        density: get("density")?,
        force: pairs(get("force")?),
        torque: get("torque")?,
        motion,
    })
}

/// Names of checkpoint datasets: non-empty, unique, usable as HDF5 link names and
/// joinable one per line.
fn check_names<'a>(names: impl Iterator<Item = &'a str>) -> Result<()> {
    let mut seen: Vec<&str> = Vec::new();
    for name in names {
        ensure!(
            !name.is_empty() && name != "." && !name.contains(['/', '\n', '\0']),
            "invalid name {name:?}"
        );
        ensure!(!seen.contains(&name), "name {name:?} given twice");
        seen.push(name);
    }
    Ok(())
}

fn join_names<'a>(names: impl Iterator<Item = &'a str>) -> String {
    names.collect::<Vec<_>>().join("\n")
}

fn split_names(s: &str) -> Vec<String> {
    s.split('\n')
        .filter(|n| !n.is_empty())
        .map(str::to_string)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testing::{fields, names_in, scratch, CASE, GRID};
    use crate::output::{Frame, Output};

    #[test]
    fn checkpoint_round_trip_is_bit_exact() {
        let dir = scratch("checkpoint");
        let (nx, ny) = (4, 3);
        let n = nx * ny;
        let special = [
            f64::NAN,
            -0.0,
            f64::MIN_POSITIVE / 3.0,
            f64::INFINITY,
            f64::MAX,
            1.0 / 3.0,
        ];
        let f: Vec<f64> = (0..9 * n)
            .map(|k| {
                if k < special.len() {
                    special[k]
                } else {
                    (k as f64 * 0.7).sin() / 9.0
                }
            })
            .collect();
        let ck = Checkpoint {
            step: 123_456_789_012,
            nx,
            ny,
            nz: 1,
            f,
            precision: "f32".into(),
            particles: vec![
                ("x".into(), vec![1e-6, 2e-6, 3.3e-6, 4.4e-6]),
                ("omega".into(), vec![0.1, -0.2]),
                ("contact_history".into(), vec![]),
                ("a_last".into(), vec![f64::from_bits(0x7ff8_0000_0000_1234)]),
            ],
            scalars: vec![
                ("time".into(), 1.0 / 7.0),
                ("rng_0".into(), f64::from_bits(0x0123_4567_89ab_cdef)),
                ("b".into(), -0.0),
            ],
            case_text: CASE.into(),
        };
        let path = dir.join("checkpoint_000000010.h5");
        write_checkpoint(&path, &ck).unwrap();
        assert_eq!(names_in(&dir), ["checkpoint_000000010.h5"]);
        let back = read_checkpoint(&path).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(back.step, ck.step);
        assert_eq!((back.nx, back.ny), (nx, ny));
        assert_eq!(bits(&back.f), bits(&ck.f));
        assert_eq!(back.precision, "f32");
        assert_eq!(back.case_text, CASE);
        assert_eq!(back.particles.len(), ck.particles.len());
        for ((name, v), (name0, v0)) in back.particles.iter().zip(&ck.particles) {
            assert_eq!(name, name0);
            assert_eq!(bits(v), bits(v0), "{name}");
        }
        assert_eq!(back.scalars.len(), ck.scalars.len());
        for ((name, v), (name0, v0)) in back.scalars.iter().zip(&ck.scalars) {
            assert_eq!(name, name0);
            assert_eq!(v.to_bits(), v0.to_bits(), "{name}");
        }
        // f is stored [9, ny, nx] so that f[i * n + cell] reads as f[i][y][x]
        let h5 = crate::output::h5::open(&path).unwrap();
        assert_eq!(h5.dataset("f").unwrap().shape(), [9, ny, nx]);
    }

    #[test]
    fn checkpoint_refuses_bad_input_and_foreign_files() {
        let dir = scratch("checkpoint-bad");
        let good = Checkpoint {
            step: 1,
            nx: 2,
            ny: 2,
            nz: 1,
            f: vec![0.5; 36],
            precision: "f64".into(),
            particles: vec![],
            scalars: vec![],
            case_text: String::new(),
        };
        let path = dir.join("ck.h5");
        for bad in [
            Checkpoint {
                f: vec![0.5; 35],
                ..good.clone()
            },
            Checkpoint {
                precision: "f16".into(),
                ..good.clone()
            },
            Checkpoint {
                scalars: vec![("t".into(), 1.0), ("t".into(), 2.0)],
                ..good.clone()
            },
            Checkpoint {
                particles: vec![("a/b".into(), vec![])],
                ..good.clone()
            },
        ] {
            let err = format!("{:#}", write_checkpoint(&path, &bad).unwrap_err());
            assert!(err.contains("ck.h5"), "{err}");
        }
        assert!(names_in(&dir).is_empty());
        write_checkpoint(&path, &good).unwrap();
        assert_eq!(read_checkpoint(&path).unwrap(), good);

        // a fields file is not a checkpoint, and a missing file names its path
        let mut out = Output::create(&dir, GRID, CASE, &[]).unwrap();
        let fl = fields(GRID, 0.0);
        let frame = Frame {
            step: 1,
            time: 0.0,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: None,
            spheres: None,
        };
        let fields_path = out.write_frame(&frame).unwrap();
        let err = format!("{:#}", read_checkpoint(&fields_path).unwrap_err());
        assert!(err.contains("fields_000000001.h5"), "{err}");
        let err = format!(
            "{:#}",
            read_checkpoint(&dir.join("missing.h5")).unwrap_err()
        );
        assert!(err.contains("missing.h5"), "{err}");
    }
}
