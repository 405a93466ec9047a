//! Output of a run: per-frame HDF5 field files with an XDMF index for ParaView,
//! velocity profiles as CSV, and exact checkpoints for restart.
//!
//! This module owns every file a run writes into its output folder:
//!
//! * `fields_{step:09}.h5` (one per [`Output::write_frame`]), all arrays in SI units
//!   except `flags`, each with a `units` string attribute, shapes in C order with
//!   `cell = y * nx + x`; [`FrameOptions`] (the case's `output.fields` and
//!   `output.compression`) picks the datasets and their gzip level:
//!   - `rho` `[ny, nx]` f64 (kg/m^3), `u` `[ny, nx, 2]` f64 (m/s), `flags` `[ny, nx]` u8,
//!     `solid_fraction` `[ny, nx]` f64 (only when given);
//!   - `u3` `[ny, nx, 3]` f32: the velocity again with a zero z component, for
//!     visualisation only. ParaView needs 3-component vectors (glyphs, stream
//!     tracers); a plain dataset needs no XDMF `Function`/`JOIN` support from the
//!     reader, and as f32 the copy takes 3/4 of the bytes of `u`.
//!     `u` stays the exact f64 data (what [`read_fields`] reads);
//!   - group `particles` (only when given): `x` `[np, 2]`, `v` `[np, 2]`, `omega` `[np]`,
//!     `radius` `[np]`, `density` `[np]`, `force` `[np, 2]`, `torque` `[np]` (f64, SI,
//!     per unit depth), plus `v3` and `force3` `[np, 3]` (zero z) for ParaView;
//!     of spheres (the 3D lattice, [`SphereFrame`]) the same group with the group
//!     attribute `dims` = 3 (u64; absent for disks): `x`, `v`, `omega`, `force`,
//!     `torque` `[np, 3]`, `radius`, `density` `[np]` (f64, SI: N and N m), and `v3`,
//!     `force3` equal to `v`, `force`, so that readers of `v3` serve both;
//!   - file attributes `step` (u64), `time` (s), `nx`, `ny` (u64), `dx` (m), every derived
//!     unit number given to [`Output::create`] (f64), and `case` (the TOML text).
//! * `fields.xdmf`: rewritten after every frame; a temporal collection with, per frame, a
//!   spatial collection (its `Time` repeated in each child grid) of the fluid grid
//!   (`3DCoRectMesh` of 1 x ny x nx points, one at each cell centre: origin (dx/2, dx/2,
//!   0), spacing dx; node-centred `rho`, `u` (from `u3`), `flags`, `solid_fraction`, each
//!   seen as `[1, ny, nx, ..]` through a `Function` item) and, when the frame
//!   has at least one particle, a `Polyvertex` grid of the particle centres with node
//!   attributes `radius`, `density`, `v`, `force`, `omega`, `torque` (disks: geometry
//!   `XY`, `omega` and `torque` scalars; spheres: `XYZ`, all four vectors). Paths in
//!   it are relative to the output folder. [`Output::create`] indexes frames already
//!   in the folder (e.g. written before a restart); writing step `s` drops index
//!   entries with step >= `s` first, so the index always shows one consistent
//!   history. Grid, vectors and particles of the 2D lattice lie in the x-y plane
//!   (z = 0), spheres at their x, y, z, as VTK's `vtkXdmfReader` (ParaView's XDMF
//!   reader) reads them: tests/xdmf_vtk.rs reads the file back with it.
//! * `profiles.csv`: header `step,time_s,x_m,y_m,ux_m_per_s,uy_m_per_s`, then per call of
//!   [`Output::write_profiles`] one row per y cell for every requested x. The whole file
//!   is kept in memory and rewritten atomically on each call (loaded back by
//!   [`Output::create`] if present; rows with step >= the new step are dropped first).
//!   `x` is the centre of the cell column actually used, `y` the cell centre, both in m.
//! * checkpoints ([`write_checkpoint`] / [`read_checkpoint`]) at a path the caller picks.
//!
//! Every file is written atomically: to `<name>.tmp` in the same folder, closed, fsynced,
//! renamed over `<name>`, then the folder is fsynced. An interrupted or failed write leaves
//! the previous `<name>` (if any) untouched and never a truncated file under `<name>`.
//!
//! One file per product: `frames` (the frame files, [`FrameOptions`],
//! [`read_fields`]), `xdmf` (the index), `profiles` (profiles.csv), `checkpoint`
//! (the checkpoint format), `atomic` (the atomic write every file goes through)
//! and `h5` (the HDF5 attribute and dataset helpers they share).

mod atomic;
mod checkpoint;
mod frames;
mod h5;
mod profiles;
#[cfg(test)]
mod testing;
mod xdmf;

pub use atomic::write_atomic;
pub(crate) use checkpoint::{checkpoint_particles, checkpoint_spheres};
pub use checkpoint::{read_checkpoint, write_checkpoint, Checkpoint};
pub use frames::{read_fields, read_fields3, FieldsRead, FrameOptions, FRAME_FIELDS};

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{ensure, Context, Result};

use h5::to_varlen;
use profiles::{load_profiles, PROFILES_NAME};
use xdmf::{scan_frames, FrameEntry};

/// One output frame of the whole lattice, all arrays in SI units except flags;
/// n = nx ny nz, cell = (z ny + y) nx + x (the output's [`FrameOptions`] pick
/// the points a file holds).
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    pub step: u64,
    /// s
    pub time: f64,
    /// kg/m^3, n
    pub rho: &'a [f64],
    /// m/s, interleaved: 2n (ux, uy), or 3n (ux, uy, uz) on the 3D lattice
    pub u: &'a [f64],
    /// n, `FLUID = 0`, `SOLID = 1`
    pub flags: &'a [u8],
    /// n, 0..1
    pub solid_fraction: Option<&'a [f64]>,
    /// disks (the 2D lattice)
    pub particles: Option<ParticleFrame<'a>>,
    /// spheres (the 3D lattice); a frame holds disks or spheres, not both
    pub spheres: Option<SphereFrame<'a>>,
}

/// Particle (disk) state of a frame (the 2D lattice), SI units; x in m, v in m/s,
/// omega rad/s, force N/m, torque N (per unit depth). All slices have the same length np.
#[derive(Debug, Clone, Copy)]
pub struct ParticleFrame<'a> {
    pub x: &'a [[f64; 2]],
    pub v: &'a [[f64; 2]],
    pub omega: &'a [f64],
    pub radius: &'a [f64],
    /// kg/m^3
    pub density: &'a [f64],
    pub force: &'a [[f64; 2]],
    pub torque: &'a [f64],
}

/// Sphere state of a frame (the 3D lattice), SI units: x m, v m/s, omega rad/s,
/// force N, torque N m. All slices have the same length np.
#[derive(Debug, Clone, Copy)]
pub struct SphereFrame<'a> {
    pub x: &'a [[f64; 3]],
    pub v: &'a [[f64; 3]],
    pub omega: &'a [[f64; 3]],
    pub radius: &'a [f64],
    /// kg/m^3
    pub density: &'a [f64],
    pub force: &'a [[f64; 3]],
    pub torque: &'a [[f64; 3]],
}

/// Points of a frame, one at each cell centre it holds: `nx` along x, `ny`
/// across, `nz` along z (1 on the 2D lattice and in a slice of the 3D one),
/// `dx` apart (m), the first at `origin` (m, x y z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
    /// m
    pub dx: f64,
    /// m
    pub origin: [f64; 3],
}

impl Grid {
    /// The 2D lattice of `nx` x `ny` cells of side `dx`, in the plane z = 0.
    pub const fn plane(nx: usize, ny: usize, dx: f64) -> Grid {
        Grid {
            nx,
            ny,
            nz: 1,
            dx,
            origin: [0.5 * dx, 0.5 * dx, 0.0],
        }
    }

    /// The lattice of `nx` x `ny` x `nz` cells (the 2D one when `nz` is 1).
    pub fn lattice(nx: usize, ny: usize, nz: usize, dx: f64) -> Grid {
        let mut g = Grid::plane(nx, ny, dx);
        if nz > 1 {
            g.nz = nz;
            g.origin[2] = 0.5 * dx;
        }
        g
    }

    /// Points of the grid.
    pub fn points(&self) -> usize {
        self.nx * self.ny * self.nz
    }

    /// Whether this is the plane 2D lattice (no `nz` or `origin` attribute).
    fn is_plane(&self) -> bool {
        *self == Grid::plane(self.nx, self.ny, self.dx)
    }

    /// The array shape of one value a point, C order: [ny, nx] or [nz, ny, nx].
    fn shape(&self) -> Vec<usize> {
        if self.nz > 1 {
            vec![self.nz, self.ny, self.nx]
        } else {
            vec![self.ny, self.nx]
        }
    }
}

/// Frame attribute names written by this module itself; `attrs` may not reuse them
/// (except `dx`, which is accepted when it equals the grid's dx and then written once).
const RESERVED_ATTRS: [&str; 7] = ["step", "time", "nx", "ny", "nz", "origin", "case"];

/// The writer of one run's output folder.
#[derive(Debug)]
pub struct Output {
    dir: PathBuf,
    /// the whole lattice (the frames' points: [`Output::frame_grid`])
    grid: Grid,
    case_text: String,
    attrs: Vec<(String, f64)>,
    frames: Vec<FrameEntry>,
    /// complete content of profiles.csv (header included once anything was written)
    profiles: String,
    profiles_last_step: Option<u64>,
    options: FrameOptions,
}

impl Output {
    /// Creates `dir` (and parents). `case_text` is the TOML case as the user wrote it,
    /// `attrs` the derived unit numbers (name, value), e.g. ("dx", 1e-6), ("dt", ..), ("tau", ..).
    ///
    /// Frames already in `dir` with the same nx, ny, dx are indexed for `fields.xdmf`, and an
    /// existing `profiles.csv` is kept and appended to, so a restarted run continues them.
    pub fn create(
        dir: &Path,
        grid: Grid,
        case_text: &str,
        attrs: &[(String, f64)],
    ) -> Result<Output> {
        Self::create_inner(dir, grid, case_text, attrs)
            .with_context(|| format!("output folder {}", dir.display()))
    }

    fn create_inner(
        dir: &Path,
        grid: Grid,
        case_text: &str,
        attrs: &[(String, f64)],
    ) -> Result<Output> {
        ensure!(
            grid.nx > 0 && grid.ny > 0,
            "grid must have nx, ny > 0 (got {} x {})",
            grid.nx,
            grid.ny
        );
        ensure!(
            grid.dx.is_finite() && grid.dx > 0.0,
            "grid dx must be positive (got {})",
            grid.dx
        );
        to_varlen(case_text).context("case text")?;
        let mut kept: Vec<(String, f64)> = Vec::with_capacity(attrs.len());
        for (i, (name, value)) in attrs.iter().enumerate() {
            ensure!(
                !name.is_empty() && !name.contains('/') && !name.contains('\0'),
                "invalid attribute name {name:?}"
            );
            ensure!(
                !RESERVED_ATTRS.contains(&name.as_str()),
                "attribute name {name:?} is reserved for the frame's own attributes"
            );
            ensure!(
                attrs[..i].iter().all(|(n, _)| n != name),
                "attribute {name:?} given twice"
            );
            if name == "dx" {
                ensure!(
                    (value - grid.dx).abs() <= 1e-12 * grid.dx.abs(),
                    "attribute dx = {value} differs from the grid's dx = {}",
                    grid.dx
                );
                continue;
            }
            kept.push((name.clone(), *value));
        }
        ensure!(grid.nz > 0, "grid must have nz > 0");
        fs::create_dir_all(dir)
            .with_context(|| format!("creating output folder {}", dir.display()))?;
        let frames = scan_frames(dir, grid)?;
        let profiles_path = dir.join(PROFILES_NAME);
        let (profiles, profiles_last_step) = if profiles_path.exists() {
            load_profiles(&profiles_path, grid)?
        } else {
            (String::new(), None)
        };
        Ok(Output {
            dir: dir.to_path_buf(),
            grid,
            case_text: case_text.to_string(),
            attrs: kept,
            frames,
            profiles,
            profiles_last_step,
            options: FrameOptions::default(),
        })
    }

    /// The output folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testing::{attrs, scratch, CASE, GRID};

    #[test]
    fn create_checks_grid_and_attrs() {
        let dir = scratch("create");
        let bad_dx = [("dx".to_string(), 3e-6)];
        assert!(Output::create(&dir, GRID, CASE, &bad_dx).is_err());
        for name in ["step", "time", "nx", "ny", "case", "", "a/b"] {
            let a = [(name.to_string(), 1.0)];
            assert!(
                Output::create(&dir, GRID, CASE, &a).is_err(),
                "{name:?} accepted"
            );
        }
        let twice = [("tau".to_string(), 1.0), ("tau".to_string(), 2.0)];
        assert!(Output::create(&dir, GRID, CASE, &twice).is_err());
        assert!(Output::create(&dir, Grid { nx: 0, ..GRID }, CASE, &[]).is_err());
        assert!(Output::create(&dir, Grid { dx: -1.0, ..GRID }, CASE, &[]).is_err());
        assert!(Output::create(&dir, GRID, "a\0b", &[]).is_err());
        let err = format!(
            "{:#}",
            Output::create(&dir, GRID, CASE, &bad_dx).unwrap_err()
        );
        assert!(err.contains(&dir.display().to_string()), "{err}");
        assert!(Output::create(&dir, GRID, CASE, &attrs()).is_ok());
    }
}
