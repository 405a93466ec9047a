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
//!     `radius` `[np]`, `force` `[np, 2]`, `torque` `[np]` (f64, SI, per unit depth),
//!     plus `v3` and `force3` `[np, 3]` (zero z) for ParaView;
//!   - file attributes `step` (u64), `time` (s), `nx`, `ny` (u64), `dx` (m), every derived
//!     unit number given to [`Output::create`] (f64), and `case` (the TOML text).
//! * `fields.xdmf`: rewritten after every frame; a temporal collection with, per frame, a
//!   spatial collection (its `Time` repeated in each child grid) of the fluid grid
//!   (`3DCoRectMesh` of 1 x ny x nx points, one at each cell centre: origin (dx/2, dx/2,
//!   0), spacing dx; node-centred `rho`, `u` (from `u3`), `flags`, `solid_fraction`, each
//!   seen as `[1, ny, nx, ..]` through a `Function` item) and, when the frame
//!   has at least one particle, a `Polyvertex` grid of the particle centres with node
//!   attributes `radius`, `v`, `force`, `omega`, `torque`. Paths in it are relative to the
//!   output folder. [`Output::create`] indexes frames already in the folder (e.g. written
//!   before a restart); writing step `s` drops index entries with step >= `s` first, so
//!   the index always shows one consistent history. Grid, vectors and particles lie in
//!   the x-y plane (z = 0) as VTK's `vtkXdmfReader` (ParaView's XDMF reader) reads them:
//!   tests/xdmf_vtk.rs reads the file back with it.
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

use std::fmt::Write as _;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use hdf5::types::VarLenUnicode;
use ndarray::ArrayView;

/// One output frame, all arrays in SI units except flags; n = nx*ny, cell = y*nx + x.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    pub step: u64,
    /// s
    pub time: f64,
    /// kg/m^3, n
    pub rho: &'a [f64],
    /// m/s, 2n interleaved (ux, uy)
    pub u: &'a [f64],
    /// n, `FLUID = 0`, `SOLID = 1`
    pub flags: &'a [u8],
    /// n, 0..1
    pub solid_fraction: Option<&'a [f64]>,
    pub particles: Option<ParticleFrame<'a>>,
}

/// Particle state of a frame, SI units; x in m, v in m/s, omega rad/s, force N/m,
/// torque N (per unit depth). All slices have the same length np.
#[derive(Debug, Clone, Copy)]
pub struct ParticleFrame<'a> {
    pub x: &'a [[f64; 2]],
    pub v: &'a [[f64; 2]],
    pub omega: &'a [f64],
    pub radius: &'a [f64],
    pub force: &'a [[f64; 2]],
    pub torque: &'a [f64],
}

/// The lattice: `nx` cells along x, `ny` across, cell size `dx` in m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    /// m
    pub dx: f64,
}

/// Frame attribute names written by this module itself; `attrs` may not reuse them
/// (except `dx`, which is accepted when it equals the grid's dx and then written once).
const RESERVED_ATTRS: [&str; 5] = ["step", "time", "nx", "ny", "case"];
const XDMF_NAME: &str = "fields.xdmf";
const PROFILES_NAME: &str = "profiles.csv";
/// Column names with their units (`_s` seconds, `_m` metres, `_m_per_s`).
const PROFILES_HEADER: &str = "step,time_s,x_m,y_m,ux_m_per_s,uy_m_per_s";
/// The header of earlier versions (same columns, same units), still read on restart.
const PROFILES_HEADER_UNITLESS: &str = "step,time,x,y,ux,uy";
const CHECKPOINT_FORMAT: &str = "psc-lbm-checkpoint";
/// 2: with the `checksum` attribute; 1 (read, not verified): without.
const CHECKPOINT_VERSION: u64 = 2;

/// What the XDMF index needs to know about a frame file.
#[derive(Debug, Clone, PartialEq)]
struct FrameEntry {
    step: u64,
    time: f64,
    /// file name relative to the output folder
    file: String,
    /// the fluid datasets of the XDMF grid the file holds (`rho`, `u3`, `flags`)
    fields: Vec<&'static str>,
    solid_fraction: bool,
    /// `Some(np)` when the file has a `particles` group
    particles: Option<usize>,
}

/// The datasets a frame may hold; `u3` is the viewer's copy of `u` (see the module
/// doc) and `particles` the particle group.
pub const FRAME_FIELDS: [&str; 6] = ["rho", "u", "u3", "flags", "solid_fraction", "particles"];

/// What goes into each frame file: which of [`FRAME_FIELDS`] and how compressed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameOptions {
    /// names from [`FRAME_FIELDS`]; a field the frame does not have is skipped
    pub fields: Vec<String>,
    /// gzip level 0 (none) to 9 of the field datasets (chunked by rows)
    pub compression: u8,
}

impl Default for FrameOptions {
    /// Every field, uncompressed: a 1000 x 4000 frame writes in well under a second.
    fn default() -> Self {
        FrameOptions {
            fields: FRAME_FIELDS.iter().map(|s| s.to_string()).collect(),
            compression: 0,
        }
    }
}

impl FrameOptions {
    /// Refuses unknown field names and levels above 9, naming the key.
    pub fn check(&self) -> Result<()> {
        for f in &self.fields {
            ensure!(
                FRAME_FIELDS.contains(&f.as_str()),
                "output.fields: unknown field {f:?}; allowed: {}",
                FRAME_FIELDS.join(", ")
            );
        }
        ensure!(
            self.compression <= 9,
            "output.compression = {}: must be 0 (none) to 9 (gzip level)",
            self.compression
        );
        Ok(())
    }

    fn has(&self, name: &str) -> bool {
        self.fields.iter().any(|f| f == name)
    }
}

/// Units of the datasets of a frame file (the `units` attribute of each).
fn units_of(name: &str) -> &'static str {
    match name {
        "rho" => "kg/m^3",
        "u" | "u3" | "v" | "v3" => "m/s",
        "flags" => "1 (0 fluid, 1 solid wall)",
        "solid_fraction" => "1",
        "x" | "radius" => "m",
        "omega" => "rad/s",
        "force" | "force3" => "N/m (per unit depth)",
        "torque" => "N (N m per unit depth)",
        _ => "",
    }
}

/// The writer of one run's output folder.
#[derive(Debug)]
pub struct Output {
    dir: PathBuf,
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
        fs::create_dir_all(dir)
            .with_context(|| format!("creating output folder {}", dir.display()))?;
        let frames = scan_frames(dir, grid)?;
        let profiles_path = dir.join(PROFILES_NAME);
        let (profiles, profiles_last_step) = if profiles_path.exists() {
            load_profiles(&profiles_path)?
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

    /// Sets the fields and the compression of the frames written from now on.
    pub fn set_frame_options(&mut self, options: FrameOptions) -> Result<()> {
        options.check()?;
        self.options = options;
        Ok(())
    }

    /// Writes dir/fields_{step:09}.h5 (see the module doc for its content), then rewrites
    /// dir/fields.xdmf listing every frame written so far. Returns the path of the HDF5 file.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<PathBuf> {
        let file = format!("fields_{:09}.h5", frame.step);
        let path = self.dir.join(&file);
        self.check_frame(frame)
            .with_context(|| format!("frame for {}", path.display()))?;
        let grid = self.grid;
        let opts = &self.options;
        write_h5_atomic(&path, |h5| {
            write_frame_content(h5, grid, frame, &self.attrs, &self.case_text, opts)
        })?;
        let entry = FrameEntry {
            step: frame.step,
            time: frame.time,
            file,
            fields: ["rho", "u3", "flags"]
                .into_iter()
                .filter(|f| opts.has(f))
                .collect(),
            solid_fraction: frame.solid_fraction.is_some() && opts.has("solid_fraction"),
            particles: frame
                .particles
                .filter(|_| opts.has("particles"))
                .map(|p| p.x.len()),
        };
        self.frames.retain(|e| e.step < frame.step);
        self.frames.push(entry);
        let xdmf = xdmf_text(self.grid, &self.frames);
        write_atomic(&self.dir.join(XDMF_NAME), xdmf.as_bytes())?;
        Ok(path)
    }

    /// Appends rows to dir/profiles.csv: header [`PROFILES_HEADER`] once, then for every
    /// requested x position (m; the nearest cell column, written as that column's centre)
    /// one row per y cell (y = cell centre in m), velocities in m/s. The file content is
    /// kept in memory and the whole file rewritten atomically; rows already there with a
    /// step >= `step` (left from before a restart) are dropped first.
    pub fn write_profiles(
        &mut self,
        step: u64,
        time: f64,
        u: &[f64],
        xs: &[f64],
    ) -> Result<PathBuf> {
        let path = self.dir.join(PROFILES_NAME);
        let Grid { nx, ny, dx } = self.grid;
        let n = nx * ny;
        ensure!(
            u.len() == 2 * n,
            "profiles for {}: u has {} values, expected 2 * {nx} * {ny} = {}",
            path.display(),
            u.len(),
            2 * n
        );
        let length = nx as f64 * dx;
        let mut columns = Vec::with_capacity(xs.len());
        for &x in xs {
            ensure!(
                x.is_finite() && (0.0..=length).contains(&x),
                "profiles for {}: x = {x} m outside the domain [0, {length}] m",
                path.display()
            );
            columns.push(((x / dx - 0.5).round().max(0.0) as usize).min(nx - 1));
        }
        let mut content = if self.profiles_last_step.is_some_and(|last| last >= step) {
            drop_rows_from(&self.profiles, step)
        } else {
            self.profiles.clone()
        };
        if content.is_empty() {
            content.push_str(PROFILES_HEADER);
            content.push('\n');
        }
        for &col in &columns {
            let xc = (col as f64 + 0.5) * dx;
            for y in 0..ny {
                let cell = y * nx + col;
                let yc = (y as f64 + 0.5) * dx;
                writeln!(
                    content,
                    "{step},{time:e},{xc:e},{yc:e},{:e},{:e}",
                    u[2 * cell],
                    u[2 * cell + 1]
                )
                .expect("writing to a String cannot fail");
            }
        }
        write_atomic(&path, content.as_bytes())?;
        self.profiles = content;
        self.profiles_last_step = Some(step);
        Ok(path)
    }

    /// The output folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn check_frame(&self, frame: &Frame) -> Result<()> {
        let Grid { nx, ny, .. } = self.grid;
        let n = nx * ny;
        ensure!(
            frame.rho.len() == n,
            "rho has {} values, expected {nx} * {ny} = {n}",
            frame.rho.len()
        );
        ensure!(
            frame.u.len() == 2 * n,
            "u has {} values, expected 2 * {n}",
            frame.u.len()
        );
        ensure!(
            frame.flags.len() == n,
            "flags has {} values, expected {n}",
            frame.flags.len()
        );
        if let Some(sf) = frame.solid_fraction {
            ensure!(
                sf.len() == n,
                "solid_fraction has {} values, expected {n}",
                sf.len()
            );
        }
        if let Some(p) = frame.particles {
            let np = p.x.len();
            for (name, len) in [
                ("v", p.v.len()),
                ("omega", p.omega.len()),
                ("radius", p.radius.len()),
                ("force", p.force.len()),
                ("torque", p.torque.len()),
            ] {
                ensure!(
                    len == np,
                    "particles: {name} has {len} entries but x has {np}"
                );
            }
        }
        Ok(())
    }
}

fn write_frame_content(
    h5: &hdf5::File,
    grid: Grid,
    frame: &Frame,
    attrs: &[(String, f64)],
    case_text: &str,
    opts: &FrameOptions,
) -> Result<()> {
    let Grid { nx, ny, dx } = grid;
    put_attr(h5, "step", &frame.step)?;
    put_attr(h5, "time", &frame.time)?;
    put_attr(h5, "nx", &(nx as u64))?;
    put_attr(h5, "ny", &(ny as u64))?;
    put_attr(h5, "dx", &dx)?;
    for (name, value) in attrs {
        put_attr(h5, name, value)?;
    }
    put_str_attr(h5, "case", case_text)?;

    // Fields: chunked by rows and gzip-compressed at `opts.compression` (0: stored
    // raw, so that a 1000 x 4000 frame stays far below a second to write). flags
    // compress to almost nothing for little cost and always are.
    let level = opts.compression;
    let rows = ny.min(64);
    if opts.has("rho") {
        put_field(
            h5,
            "rho",
            ArrayView::from_shape((ny, nx), frame.rho)?,
            level,
            &[rows, nx],
        )?;
    }
    if opts.has("u") {
        put_field(
            h5,
            "u",
            ArrayView::from_shape((ny, nx, 2), frame.u)?,
            level,
            &[rows, nx, 2],
        )?;
    }
    if opts.has("u3") {
        let u3 = pad_to_3(frame.u.chunks_exact(2).map(|c| [c[0], c[1]]), |v| v as f32);
        put_field(
            h5,
            "u3",
            ArrayView::from_shape((ny, nx, 3), &u3[..])?,
            level,
            &[rows, nx, 3],
        )?;
    }
    if opts.has("flags") {
        put_field(
            h5,
            "flags",
            ArrayView::from_shape((ny, nx), frame.flags)?,
            level.max(1),
            &[rows, nx],
        )?;
    }
    if let Some(sf) = frame.solid_fraction.filter(|_| opts.has("solid_fraction")) {
        put_field(
            h5,
            "solid_fraction",
            ArrayView::from_shape((ny, nx), sf)?,
            level,
            &[rows, nx],
        )?;
    }
    if let Some(p) = frame.particles.filter(|_| opts.has("particles")) {
        let np = p.x.len();
        let g = h5.create_group("particles").context("group particles")?;
        put_field(
            &g,
            "x",
            ArrayView::from_shape((np, 2), p.x.as_flattened())?,
            0,
            &[],
        )?;
        put_field(
            &g,
            "v",
            ArrayView::from_shape((np, 2), p.v.as_flattened())?,
            0,
            &[],
        )?;
        put_field(&g, "omega", ArrayView::from_shape(np, p.omega)?, 0, &[])?;
        put_field(&g, "radius", ArrayView::from_shape(np, p.radius)?, 0, &[])?;
        put_field(
            &g,
            "force",
            ArrayView::from_shape((np, 2), p.force.as_flattened())?,
            0,
            &[],
        )?;
        put_field(&g, "torque", ArrayView::from_shape(np, p.torque)?, 0, &[])?;
        let v3 = pad_to_3(p.v.iter().copied(), |v| v);
        put_field(&g, "v3", ArrayView::from_shape((np, 3), &v3[..])?, 0, &[])?;
        let f3 = pad_to_3(p.force.iter().copied(), |v| v);
        put_field(
            &g,
            "force3",
            ArrayView::from_shape((np, 3), &f3[..])?,
            0,
            &[],
        )?;
    }
    Ok(())
}

/// A field dataset with its `units`, chunked by `chunk` and gzip level `level` (0: raw).
fn put_field<T: hdf5::H5Type, D: ndarray::Dimension>(
    group: &hdf5::Group,
    name: &str,
    data: ArrayView<T, D>,
    level: u8,
    chunk: &[usize],
) -> Result<()> {
    let b = group.new_dataset_builder();
    let ds = if level > 0 && !data.is_empty() {
        b.chunk(chunk.to_vec())
            .deflate(level)
            .with_data(data)
            .create(name)
    } else {
        b.with_data(data).create(name)
    }
    .with_context(|| format!("dataset {name}"))?;
    put_str_attr(&ds, "units", units_of(name))
}

/// `[a, b]` pairs to a flat `[a, b, 0]` array, converted by `conv`.
fn pad_to_3<T: Default + Copy>(
    pairs: impl Iterator<Item = [f64; 2]>,
    conv: impl Fn(f64) -> T,
) -> Vec<T> {
    let mut out = Vec::with_capacity(3 * pairs.size_hint().0);
    for [a, b] in pairs {
        out.extend_from_slice(&[conv(a), conv(b), T::default()]);
    }
    out
}

/// Indexes the `fields_*.h5` frames already in `dir` that match `grid`, sorted by step.
fn scan_frames(dir: &Path, grid: Grid) -> Result<Vec<FrameEntry>> {
    let mut frames = Vec::new();
    let listing = fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))?;
    for item in listing {
        let item = item.with_context(|| format!("listing {}", dir.display()))?;
        let name = item.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(digits) = name
            .strip_prefix("fields_")
            .and_then(|s| s.strip_suffix(".h5"))
        else {
            continue;
        };
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let path = item.path();
        match frame_entry(&path, name, grid) {
            Ok(Some(entry)) => frames.push(entry),
            Ok(None) => tracing::warn!("{}: other grid, not listed in {XDMF_NAME}", path.display()),
            Err(e) => tracing::warn!(
                "{}: unreadable, not listed in {XDMF_NAME}: {e:#}",
                path.display()
            ),
        }
    }
    frames.sort_by_key(|e| e.step);
    frames.dedup_by_key(|e| e.step);
    Ok(frames)
}

fn frame_entry(path: &Path, name: &str, grid: Grid) -> Result<Option<FrameEntry>> {
    let h5 = hdf5::File::open(path)?;
    let nx: u64 = get_attr(&h5, "nx")?;
    let ny: u64 = get_attr(&h5, "ny")?;
    let dx: f64 = get_attr(&h5, "dx")?;
    if nx != grid.nx as u64 || ny != grid.ny as u64 || dx != grid.dx {
        return Ok(None);
    }
    let fields: Vec<&'static str> = ["rho", "u3", "flags"]
        .into_iter()
        .filter(|ds| h5.link_exists(ds))
        .collect();
    let particles = if h5.link_exists("particles") {
        Some(
            h5.dataset("particles/x")?
                .shape()
                .first()
                .copied()
                .unwrap_or(0),
        )
    } else {
        None
    };
    Ok(Some(FrameEntry {
        step: get_attr(&h5, "step")?,
        time: get_attr(&h5, "time")?,
        file: name.to_string(),
        fields,
        solid_fraction: h5.link_exists("solid_fraction"),
        particles,
    }))
}

/// The XDMF index of `frames` (see the module doc).
fn xdmf_text(grid: Grid, frames: &[FrameEntry]) -> String {
    let Grid { nx, ny, dx } = grid;
    let h = 0.5 * dx;
    let mut s = String::new();
    let w = &mut s;
    // `writeln!` into a String cannot fail; the results are ignored below.
    let _ = writeln!(w, "<?xml version=\"1.0\" ?>");
    let _ = writeln!(w, "<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>");
    let _ = writeln!(w, "<Xdmf Version=\"3.0\">");
    let _ = writeln!(w, "  <Domain>");
    let _ = writeln!(
        w,
        "    <Grid Name=\"frames\" GridType=\"Collection\" CollectionType=\"Temporal\">"
    );
    for e in frames {
        let f = &e.file;
        let _ = writeln!(
            w,
            "      <Grid Name=\"step_{:09}\" GridType=\"Collection\" CollectionType=\"Spatial\">",
            e.step
        );
        let _ = writeln!(w, "        <Time Value=\"{:e}\"/>", e.time);
        let _ = writeln!(w, "        <Grid Name=\"fluid\" GridType=\"Uniform\">");
        let _ = writeln!(w, "          <Time Value=\"{:e}\"/>", e.time);
        // A 3D mesh one point thick in z with a point at each cell centre, sizes and
        // origin in XDMF's order (z, y, x). VTK's XDMF reader puts a `2DCoRectMesh`
        // in the y-z plane, away from the particles (`XY` geometry, z = 0) and across
        // the in-plane vectors; and it reads no cell data on a grid one point thick,
        // so the values are the points' (node-centred), as the lattice's sites are.
        let _ = writeln!(
            w,
            "          <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"1 {ny} {nx}\"/>"
        );
        let _ = writeln!(w, "          <Geometry GeometryType=\"ORIGIN_DXDYDZ\">");
        let _ = writeln!(
            w,
            "            <DataItem Name=\"origin\" Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">0 {h:e} {h:e}</DataItem>"
        );
        let _ = writeln!(
            w,
            "            <DataItem Name=\"spacing\" Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">{dx:e} {dx:e} {dx:e}</DataItem>"
        );
        let _ = writeln!(w, "          </Geometry>");
        let cell_dims = format!("{ny} {nx}");
        let fluid_attr =
            |w: &mut String,
             name: &str,
             kind: &str,
             dims: &str,
             ty: &str,
             prec: usize,
             ds: &str| { xdmf_grid_attr(w, name, kind, dims, ty, prec, f, ds) };
        let has = |name: &str| e.fields.contains(&name);
        if has("rho") {
            fluid_attr(w, "rho", "Scalar", &cell_dims, "Float", 8, "rho");
        }
        if has("u3") {
            fluid_attr(w, "u", "Vector", &format!("{ny} {nx} 3"), "Float", 4, "u3");
        }
        if has("flags") {
            fluid_attr(w, "flags", "Scalar", &cell_dims, "UChar", 1, "flags");
        }
        if e.solid_fraction {
            fluid_attr(
                w,
                "solid_fraction",
                "Scalar",
                &cell_dims,
                "Float",
                8,
                "solid_fraction",
            );
        }
        let _ = writeln!(w, "        </Grid>");
        if let Some(np) = e.particles.filter(|&np| np > 0) {
            let _ = writeln!(w, "        <Grid Name=\"particles\" GridType=\"Uniform\">");
            let _ = writeln!(w, "          <Time Value=\"{:e}\"/>", e.time);
            let _ = writeln!(
                w,
                "          <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{np}\" NodesPerElement=\"1\"/>"
            );
            let _ = writeln!(w, "          <Geometry GeometryType=\"XY\">");
            xdmf_data_item(
                w,
                "            ",
                &format!("{np} 2"),
                "Float",
                8,
                f,
                "particles/x",
            );
            let _ = writeln!(w, "          </Geometry>");
            let np_dims = np.to_string();
            let np3 = format!("{np} 3");
            xdmf_attr(
                w,
                "radius",
                "Scalar",
                "Node",
                &np_dims,
                "Float",
                8,
                f,
                "particles/radius",
            );
            xdmf_attr(
                w,
                "v",
                "Vector",
                "Node",
                &np3,
                "Float",
                8,
                f,
                "particles/v3",
            );
            xdmf_attr(
                w,
                "force",
                "Vector",
                "Node",
                &np3,
                "Float",
                8,
                f,
                "particles/force3",
            );
            xdmf_attr(
                w,
                "omega",
                "Scalar",
                "Node",
                &np_dims,
                "Float",
                8,
                f,
                "particles/omega",
            );
            xdmf_attr(
                w,
                "torque",
                "Scalar",
                "Node",
                &np_dims,
                "Float",
                8,
                f,
                "particles/torque",
            );
            let _ = writeln!(w, "        </Grid>");
        }
        let _ = writeln!(w, "      </Grid>");
    }
    let _ = writeln!(w, "    </Grid>");
    let _ = writeln!(w, "  </Domain>");
    let _ = writeln!(w, "</Xdmf>");
    s
}

/// A node-centred attribute of the fluid grid: the HDF5 dataset `[ny, nx, ..]`
/// seen as `[1, ny, nx, ..]` (a `Function` item), the rank of the 3D mesh, which
/// VTK's reader needs.
#[allow(clippy::too_many_arguments)]
fn xdmf_grid_attr(
    w: &mut String,
    name: &str,
    kind: &str,
    dims: &str,
    number_type: &str,
    precision: usize,
    file: &str,
    dataset: &str,
) {
    let _ = writeln!(
        w,
        "          <Attribute Name=\"{name}\" AttributeType=\"{kind}\" Center=\"Node\">"
    );
    let _ = writeln!(
        w,
        "            <DataItem ItemType=\"Function\" Function=\"$0\" Dimensions=\"1 {dims}\">"
    );
    xdmf_data_item(
        w,
        "              ",
        dims,
        number_type,
        precision,
        file,
        dataset,
    );
    let _ = writeln!(w, "            </DataItem>");
    let _ = writeln!(w, "          </Attribute>");
}

#[allow(clippy::too_many_arguments)]
fn xdmf_attr(
    w: &mut String,
    name: &str,
    kind: &str,
    center: &str,
    dims: &str,
    number_type: &str,
    precision: usize,
    file: &str,
    dataset: &str,
) {
    let _ = writeln!(
        w,
        "          <Attribute Name=\"{name}\" AttributeType=\"{kind}\" Center=\"{center}\">"
    );
    xdmf_data_item(
        w,
        "            ",
        dims,
        number_type,
        precision,
        file,
        dataset,
    );
    let _ = writeln!(w, "          </Attribute>");
}

fn xdmf_data_item(
    w: &mut String,
    indent: &str,
    dims: &str,
    number_type: &str,
    precision: usize,
    file: &str,
    dataset: &str,
) {
    let _ = writeln!(
        w,
        "{indent}<DataItem Dimensions=\"{dims}\" NumberType=\"{number_type}\" Precision=\"{precision}\" Format=\"HDF\">{file}:/{dataset}</DataItem>"
    );
}

/// Reads an existing profiles.csv back (content, last step in it).
fn load_profiles(path: &Path) -> Result<(String, Option<u64>)> {
    let content =
        fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    if content.is_empty() {
        return Ok((content, None));
    }
    let mut lines = content.lines();
    let header = lines.next();
    ensure!(
        header == Some(PROFILES_HEADER) || header == Some(PROFILES_HEADER_UNITLESS),
        "{} exists but does not start with the header {PROFILES_HEADER:?}; move it away",
        path.display()
    );
    let mut last = None;
    for (i, line) in lines.enumerate() {
        let step = line
            .split(',')
            .next()
            .and_then(|s| s.parse::<u64>().ok())
            .with_context(|| format!("{} line {}: no step in {line:?}", path.display(), i + 2))?;
        last = Some(last.map_or(step, |l: u64| l.max(step)));
    }
    let mut content = match content.split_once('\n') {
        Some((_, rows)) => format!("{PROFILES_HEADER}\n{rows}"),
        None => format!("{PROFILES_HEADER}\n"),
    };
    if !content.ends_with('\n') {
        content.push('\n');
    }
    Ok((content, last))
}

/// `content` (a profiles CSV) without the rows whose step is >= `step`.
fn drop_rows_from(content: &str, step: u64) -> String {
    let mut out = String::with_capacity(content.len());
    for (i, line) in content.lines().enumerate() {
        let keep = i == 0
            || line
                .split(',')
                .next()
                .and_then(|s| s.parse::<u64>().ok())
                .is_some_and(|s| s < step);
        if keep {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The engine's complete state, enough to continue a run bit for bit.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub step: u64,
    pub nx: usize,
    pub ny: usize,
    /// 9*n, post-collision, `f[i * n + cell]`, stored exactly as f64 (the caller converts
    /// from f32 when the engine runs in single precision)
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

/// Writes `ck` to `path` atomically. Layout: attributes `format` ("psc-lbm-checkpoint"),
/// `version` (1), `step`, `nx`, `ny` (u64), `precision`, `case`; dataset `f` `[9, ny, nx]`
/// f64; groups `particles` (1-D f64 datasets) and `scalars` (scalar f64 datasets), each
/// with a string attribute `order` (the names, one per line).
pub fn write_checkpoint(path: &Path, ck: &Checkpoint) -> Result<()> {
    let n = ck.nx * ck.ny;
    let what = || format!("checkpoint {}", path.display());
    ensure!(ck.nx > 0 && ck.ny > 0, "{}: nx, ny must be > 0", what());
    ensure!(
        ck.f.len() == 9 * n,
        "{}: f has {} values, expected 9 * {} * {} = {}",
        what(),
        ck.f.len(),
        ck.nx,
        ck.ny,
        9 * n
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
        put_str_attr(h5, "precision", &ck.precision)?;
        put_str_attr(h5, "case", &ck.case_text)?;
        put_attr(h5, "checksum", &checkpoint_checksum(ck))?;
        put_dataset(
            h5,
            "f",
            ArrayView::from_shape((9, ck.ny, ck.nx), &ck.f[..])?,
        )?;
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
    let h5 = hdf5::File::open(path)?;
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
    let f = get_f64_dataset(&h5, "f", &[9, ny, nx])?;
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

/// FNV-1a over everything a checkpoint restores: step, lattice, f, the named
/// particle arrays and scalars (names and values), the precision and the case.
fn checkpoint_checksum(ck: &Checkpoint) -> u64 {
    let mut h = crate::identity::Fnv::new();
    h.bytes(&ck.step.to_le_bytes());
    h.bytes(&(ck.nx as u64).to_le_bytes());
    h.bytes(&(ck.ny as u64).to_le_bytes());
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

/// Reads rho (kg/m^3) and u (m/s, interleaved) and nx, ny back from a fields_*.h5 written
/// by [`Output::write_frame`], for starting a run from an earlier run's output.
/// Returns `(nx, ny, rho, u)`.
pub fn read_fields(path: &Path) -> Result<(usize, usize, Vec<f64>, Vec<f64>)> {
    (|| -> Result<_> {
        let h5 = hdf5::File::open(path)?;
        let nx = usize::try_from(get_attr::<u64>(&h5, "nx")?)?;
        let ny = usize::try_from(get_attr::<u64>(&h5, "ny")?)?;
        let rho = get_f64_dataset(&h5, "rho", &[ny, nx])?;
        let u = get_f64_dataset(&h5, "u", &[ny, nx, 2])?;
        Ok((nx, ny, rho, u))
    })()
    .with_context(|| format!("reading fields {}", path.display()))
}

/// Writes `bytes` to `path` atomically (temp file `<name>.tmp` in the same folder, fsync,
/// rename, fsync of the folder). On failure the temp file is removed and `path` untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path)?;
    let written = (|| -> Result<()> {
        let mut file =
            fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        file.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
        file.sync_all()
            .with_context(|| format!("syncing {}", tmp.display()))?;
        Ok(())
    })();
    finish_atomic(path, &tmp, written)
}

/// Creates the HDF5 file `<path>.tmp`, lets `fill` write its content, closes it, then
/// moves it into place like [`write_atomic`]. If anything fails, `path` is untouched.
fn write_h5_atomic(path: &Path, fill: impl FnOnce(&hdf5::File) -> Result<()>) -> Result<()> {
    let tmp = tmp_path(path)?;
    let written = (|| -> Result<()> {
        let h5 = hdf5::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        fill(&h5).with_context(|| format!("writing {}", tmp.display()))?;
        h5.close()
            .with_context(|| format!("closing {}", tmp.display()))?;
        fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .with_context(|| format!("syncing {}", tmp.display()))?;
        Ok(())
    })();
    finish_atomic(path, &tmp, written)
}

fn finish_atomic(path: &Path, tmp: &Path, written: Result<()>) -> Result<()> {
    let moved = written.and_then(|()| {
        fs::rename(tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
    });
    if let Err(e) = moved {
        let _ = fs::remove_file(tmp);
        return Err(e.context(format!("writing {}", path.display())));
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| {
            format!(
                "syncing folder {} after writing {}",
                dir.display(),
                path.display()
            )
        })
}

fn tmp_path(path: &Path) -> Result<PathBuf> {
    let Some(name) = path.file_name() else {
        bail!("{} has no file name", path.display());
    };
    let mut tmp = name.to_os_string();
    tmp.push(".tmp");
    Ok(path.with_file_name(tmp))
}

fn put_attr<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str, value: &T) -> Result<()> {
    loc.new_attr::<T>()
        .create(name)
        .and_then(|a| a.write_scalar(value))
        .with_context(|| format!("attribute {name}"))
}

fn put_str_attr(loc: &hdf5::Location, name: &str, value: &str) -> Result<()> {
    let value = to_varlen(value).with_context(|| format!("attribute {name}"))?;
    put_attr(loc, name, &value)
}

fn to_varlen(s: &str) -> Result<VarLenUnicode> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| anyhow::anyhow!("cannot store text as an HDF5 string: {e}"))
}

fn put_dataset<T: hdf5::H5Type, D: ndarray::Dimension>(
    group: &hdf5::Group,
    name: &str,
    data: ArrayView<T, D>,
) -> Result<()> {
    group
        .new_dataset_builder()
        .with_data(data)
        .create(name)
        .with_context(|| format!("dataset {name}"))?;
    Ok(())
}

fn get_attr<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str) -> Result<T> {
    loc.attr(name)
        .and_then(|a| a.read_scalar::<T>())
        .with_context(|| format!("attribute {name}"))
}

fn get_str_attr(loc: &hdf5::Location, name: &str) -> Result<String> {
    Ok(get_attr::<VarLenUnicode>(loc, name)?.as_str().to_string())
}

/// Reads an f64 dataset of exactly the shape `shape` as a flat C-order vector.
fn get_f64_dataset(group: &hdf5::Group, name: &str, shape: &[usize]) -> Result<Vec<f64>> {
    let ds = group
        .dataset(name)
        .with_context(|| format!("dataset {name}"))?;
    ensure!(
        ds.shape() == shape,
        "dataset {name} has shape {:?}, expected {shape:?}",
        ds.shape()
    );
    ensure!(ds.dtype()?.is::<f64>(), "dataset {name} is not f64");
    ds.read_raw::<f64>()
        .with_context(|| format!("dataset {name}"))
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
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A fresh, empty folder under the system temp dir, unique per test and process,
    /// removed again when the test ends.
    struct Scratch(PathBuf);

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

    fn scratch(name: &str) -> Scratch {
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

    fn names_in(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    const CASE: &str = "[channel]\nwidth = 1e-4 # m\nname = \"caf\u{e9}\"\n";
    const GRID: Grid = Grid {
        nx: 5,
        ny: 3,
        dx: 2e-6,
    };

    fn attrs() -> Vec<(String, f64)> {
        vec![
            ("dx".into(), 2e-6),
            ("dt".into(), 3.5e-8),
            ("tau".into(), 0.8),
        ]
    }

    /// Distinct values per cell so that any transposition shows.
    struct Fields {
        rho: Vec<f64>,
        u: Vec<f64>,
        flags: Vec<u8>,
        sf: Vec<f64>,
    }

    fn fields(grid: Grid, seed: f64) -> Fields {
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

    struct Particles {
        x: Vec<[f64; 2]>,
        v: Vec<[f64; 2]>,
        omega: Vec<f64>,
        radius: Vec<f64>,
        force: Vec<[f64; 2]>,
        torque: Vec<f64>,
    }

    fn particles(np: usize) -> Particles {
        let k = |i: usize, a: f64| i as f64 + a;
        Particles {
            x: (0..np)
                .map(|i| [k(i, 1.5) * 1e-6, k(i, 2.25) * 1e-6])
                .collect(),
            v: (0..np).map(|i| [k(i, 0.1), -k(i, 0.2)]).collect(),
            omega: (0..np).map(|i| k(i, 10.0)).collect(),
            radius: (0..np).map(|i| k(i, 1.0) * 1e-7).collect(),
            force: (0..np)
                .map(|i| [k(i, 3.0) * 1e-9, k(i, 4.0) * 1e-9])
                .collect(),
            torque: (0..np).map(|i| -k(i, 5.0) * 1e-15).collect(),
        }
    }

    fn pframe(p: &Particles) -> ParticleFrame<'_> {
        ParticleFrame {
            x: &p.x,
            v: &p.v,
            omega: &p.omega,
            radius: &p.radius,
            force: &p.force,
            torque: &p.torque,
        }
    }

    fn read_f64(h5: &hdf5::Group, name: &str) -> (Vec<usize>, Vec<f64>) {
        let ds = h5.dataset(name).unwrap();
        (ds.shape(), ds.read_raw::<f64>().unwrap())
    }

    #[test]
    fn frame_round_trip_values_shapes_attributes() {
        let root = scratch("frame");
        let dir = root.join("nested/out");
        let mut out = Output::create(&dir, GRID, CASE, &attrs()).unwrap();
        assert_eq!(out.dir(), dir);
        let fl = fields(GRID, 1.0);
        let p = particles(2);
        let frame = Frame {
            step: 7,
            time: 1.25e-5,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: Some(&fl.sf),
            particles: Some(pframe(&p)),
        };
        let path = out.write_frame(&frame).unwrap();
        assert_eq!(path, dir.join("fields_000000007.h5"));
        assert_eq!(names_in(&dir), ["fields.xdmf", "fields_000000007.h5"]);

        let h5 = hdf5::File::open(&path).unwrap();
        assert_eq!(read_f64(&h5, "rho"), (vec![3, 5], fl.rho.clone()));
        assert_eq!(read_f64(&h5, "u"), (vec![3, 5, 2], fl.u.clone()));
        assert_eq!(read_f64(&h5, "solid_fraction"), (vec![3, 5], fl.sf.clone()));
        let flags = h5.dataset("flags").unwrap();
        assert_eq!(flags.shape(), [3, 5]);
        assert!(flags.dtype().unwrap().is::<u8>());
        assert_eq!(flags.read_raw::<u8>().unwrap(), fl.flags);
        // rho[y][x] is cell y*nx + x: element (2, 1) is cell 11
        let rho2: ndarray::Array2<f64> = h5.dataset("rho").unwrap().read_2d().unwrap();
        assert_eq!(rho2[[2, 1]], fl.rho[11]);
        let u3 = h5.dataset("u3").unwrap();
        assert_eq!(u3.shape(), [3, 5, 3]);
        let u3 = u3.read_raw::<f32>().unwrap();
        for c in 0..15 {
            assert_eq!(u3[3 * c], fl.u[2 * c] as f32);
            assert_eq!(u3[3 * c + 1], fl.u[2 * c + 1] as f32);
            assert_eq!(u3[3 * c + 2], 0.0);
        }

        let g = h5.group("particles").unwrap();
        assert_eq!(read_f64(&g, "x"), (vec![2, 2], p.x.as_flattened().to_vec()));
        assert_eq!(read_f64(&g, "v"), (vec![2, 2], p.v.as_flattened().to_vec()));
        assert_eq!(
            read_f64(&g, "force"),
            (vec![2, 2], p.force.as_flattened().to_vec())
        );
        assert_eq!(read_f64(&g, "omega"), (vec![2], p.omega.clone()));
        assert_eq!(read_f64(&g, "radius"), (vec![2], p.radius.clone()));
        assert_eq!(read_f64(&g, "torque"), (vec![2], p.torque.clone()));
        let (shape, v3) = read_f64(&g, "v3");
        assert_eq!(shape, [2, 3]);
        assert_eq!(v3, [p.v[0][0], p.v[0][1], 0.0, p.v[1][0], p.v[1][1], 0.0]);
        let (shape, f3) = read_f64(&g, "force3");
        assert_eq!(shape, [2, 3]);
        assert_eq!(f3[3..], [p.force[1][0], p.force[1][1], 0.0]);

        assert_eq!(get_attr::<u64>(&h5, "step").unwrap(), 7);
        assert_eq!(get_attr::<f64>(&h5, "time").unwrap(), 1.25e-5);
        assert_eq!(get_attr::<u64>(&h5, "nx").unwrap(), 5);
        assert_eq!(get_attr::<u64>(&h5, "ny").unwrap(), 3);
        assert_eq!(get_attr::<f64>(&h5, "dx").unwrap(), 2e-6);
        assert_eq!(get_attr::<f64>(&h5, "dt").unwrap(), 3.5e-8);
        assert_eq!(get_attr::<f64>(&h5, "tau").unwrap(), 0.8);
        assert_eq!(get_str_attr(&h5, "case").unwrap(), CASE);
        let mut attr_names = h5.attr_names().unwrap();
        attr_names.sort();
        assert_eq!(
            attr_names,
            ["case", "dt", "dx", "nx", "ny", "step", "tau", "time"]
        );

        // a frame without the optional parts has none of their datasets
        let bare = Frame {
            step: 8,
            solid_fraction: None,
            particles: None,
            ..frame
        };
        let path = out.write_frame(&bare).unwrap();
        let h5 = hdf5::File::open(&path).unwrap();
        assert!(!h5.link_exists("solid_fraction"));
        assert!(!h5.link_exists("particles"));
        assert!(h5.link_exists("rho"));
    }

    /// Every dataset of a frame names its units; `FrameOptions` selects the
    /// datasets and compresses them, and the XDMF index lists only what is there.
    #[test]
    fn datasets_carry_units_and_frame_options_select_and_compress() {
        let dir = scratch("units");
        let mut out = Output::create(&dir, GRID, CASE, &attrs()).unwrap();
        let fl = fields(GRID, 0.0);
        let p = particles(2);
        let frame = Frame {
            step: 1,
            time: 1e-6,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: Some(&fl.sf),
            particles: Some(pframe(&p)),
        };
        out.write_frame(&frame).unwrap();
        let h5 = hdf5::File::open(dir.join("fields_000000001.h5")).unwrap();
        for (ds, unit) in [
            ("rho", "kg/m^3"),
            ("u", "m/s"),
            ("u3", "m/s"),
            ("flags", "1 (0 fluid, 1 solid wall)"),
            ("solid_fraction", "1"),
            ("particles/x", "m"),
            ("particles/v", "m/s"),
            ("particles/v3", "m/s"),
            ("particles/omega", "rad/s"),
            ("particles/radius", "m"),
            ("particles/force", "N/m (per unit depth)"),
            ("particles/force3", "N/m (per unit depth)"),
            ("particles/torque", "N (N m per unit depth)"),
        ] {
            let d = h5.dataset(ds).unwrap();
            assert_eq!(get_str_attr(&d, "units").unwrap(), unit, "{ds}");
        }
        assert!(h5.dataset("rho").unwrap().filters().is_empty());

        out.set_frame_options(FrameOptions {
            fields: vec!["u".into(), "particles".into()],
            compression: 4,
        })
        .unwrap();
        out.write_frame(&Frame { step: 2, ..frame }).unwrap();
        let h5 = hdf5::File::open(dir.join("fields_000000002.h5")).unwrap();
        for absent in ["rho", "u3", "flags", "solid_fraction"] {
            assert!(!h5.link_exists(absent), "{absent}");
        }
        let u = h5.dataset("u").unwrap();
        assert_eq!(u.filters(), [hdf5::filters::Filter::Deflate(4)]);
        assert_eq!(u.read_raw::<f64>().unwrap(), fl.u);
        assert!(h5.link_exists("particles/x"));
        check_xdmf(&dir);
        let xml = fs::read_to_string(dir.join("fields.xdmf")).unwrap();
        assert_eq!(
            xml.matches("Name=\"rho\"").count(),
            1,
            "rho listed for step 1 only"
        );
        assert_eq!(xml.matches("Name=\"radius\"").count(), 2);

        for bad in [
            FrameOptions {
                fields: vec!["velocity".into()],
                compression: 0,
            },
            FrameOptions {
                compression: 10,
                ..FrameOptions::default()
            },
        ] {
            let e = out.set_frame_options(bad).unwrap_err().to_string();
            assert!(e.starts_with("output."), "{e}");
        }
    }

    #[test]
    fn frame_with_wrong_lengths_is_refused_and_names_the_file() {
        let dir = scratch("badframe");
        let mut out = Output::create(&dir, GRID, CASE, &attrs()).unwrap();
        let fl = fields(GRID, 0.0);
        let frame = Frame {
            step: 3,
            time: 0.0,
            rho: &fl.rho[1..],
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: None,
        };
        let err = format!("{:#}", out.write_frame(&frame).unwrap_err());
        assert!(
            err.contains("fields_000000003.h5") && err.contains("rho"),
            "{err}"
        );
        let mut p = particles(3);
        p.torque.pop();
        let frame = Frame {
            rho: &fl.rho,
            particles: Some(pframe(&p)),
            ..frame
        };
        let err = format!("{:#}", out.write_frame(&frame).unwrap_err());
        assert!(err.contains("torque"), "{err}");
        assert!(names_in(&dir).is_empty());
    }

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

    /// One `<DataItem>` of an XDMF file: (Dimensions, Format, text).
    fn data_items(xml: &str) -> Vec<(Vec<usize>, String, String)> {
        let mut items = Vec::new();
        let mut rest = xml;
        while let Some(start) = rest.find("<DataItem ") {
            rest = &rest[start..];
            let open_end = rest.find('>').unwrap();
            let tag = &rest[..open_end];
            if tag.contains("ItemType=\"Function\"") {
                // `$0` of one HDF item: the same values with a leading 1 in the shape
                let inner = data_items(&rest[open_end + 1..]);
                let want: Vec<usize> = std::iter::once(1).chain(inner[0].0.clone()).collect();
                assert!(tag.contains(&format!(
                    "Dimensions=\"{}\"",
                    want.iter()
                        .map(|d| d.to_string())
                        .collect::<Vec<_>>()
                        .join(" ")
                )));
                rest = &rest[open_end..];
                continue;
            }
            let close = rest.find("</DataItem>").unwrap();
            let text = rest[open_end + 1..close].trim().to_string();
            let attr = |key: &str| {
                let k = format!("{key}=\"");
                let i = tag.find(&k).unwrap() + k.len();
                tag[i..i + tag[i..].find('"').unwrap()].to_string()
            };
            let dims = attr("Dimensions")
                .split_whitespace()
                .map(|d| d.parse().unwrap())
                .collect();
            items.push((dims, attr("Format"), text));
            rest = &rest[close..];
        }
        items
    }

    /// Checks every HDF reference of the XDMF in `dir` against the files; returns
    /// the (grid name, time) pairs of the temporal collection.
    fn check_xdmf(dir: &Path) -> Vec<(String, f64)> {
        let xml = fs::read_to_string(dir.join("fields.xdmf")).unwrap();
        assert!(xml.contains("CollectionType=\"Temporal\""));
        assert_eq!(xml.matches("<Grid").count(), xml.matches("</Grid>").count());
        let items = data_items(&xml);
        assert!(!items.is_empty());
        for (dims, format, text) in &items {
            if format == "XML" {
                assert_eq!(
                    text.split_whitespace().count(),
                    dims.iter().product::<usize>()
                );
                continue;
            }
            assert_eq!(format, "HDF");
            let (file, ds) = text.split_once(":/").unwrap();
            let h5 = hdf5::File::open(dir.join(file)).unwrap();
            let ds = h5.dataset(ds).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(&ds.shape(), dims, "{text}");
        }
        let mut frames = Vec::new();
        for part in xml.split("<Grid Name=\"step_").skip(1) {
            let name = part[..9].to_string();
            // one Time on the frame's collection and one in each of its grids, all equal
            let times: Vec<f64> = part
                .split("<Time Value=\"")
                .skip(1)
                .map(|t| t[..t.find('"').unwrap()].parse().unwrap())
                .collect();
            let grids = part.matches("GridType=\"Uniform\"").count();
            assert_eq!(times.len(), 1 + grids, "step {name}");
            assert!(times.iter().all(|&t| t == times[0]), "step {name}");
            frames.push((name, times[0]));
        }
        frames
    }

    #[test]
    fn xdmf_lists_every_frame_and_references_existing_datasets() {
        let dir = scratch("xdmf");
        let mut out = Output::create(&dir, GRID, CASE, &attrs()).unwrap();
        let fl = fields(GRID, 0.0);
        let p2 = particles(2);
        let p0 = particles(0);
        let base = Frame {
            step: 0,
            time: 0.0,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: None,
        };
        out.write_frame(&base).unwrap();
        let with_p = Frame {
            step: 100,
            time: 1e-6,
            solid_fraction: Some(&fl.sf),
            particles: Some(pframe(&p2)),
            ..base
        };
        out.write_frame(&with_p).unwrap();
        let no_p = Frame {
            step: 200,
            time: 2.5e-6,
            particles: Some(pframe(&p0)),
            ..base
        };
        out.write_frame(&no_p).unwrap();

        let frames = check_xdmf(&dir);
        let expect = |v: &[(u64, f64)]| -> Vec<(String, f64)> {
            v.iter().map(|&(s, t)| (format!("{s:09}"), t)).collect()
        };
        assert_eq!(frames, expect(&[(0, 0.0), (100, 1e-6), (200, 2.5e-6)]));
        let xml = fs::read_to_string(dir.join("fields.xdmf")).unwrap();
        // particle grid only where particles exist; solid fraction only where given
        assert_eq!(
            xml.matches("TopologyType=\"Polyvertex\" NumberOfElements=\"2\"")
                .count(),
            1
        );
        assert_eq!(xml.matches("TopologyType=\"Polyvertex\"").count(), 1);
        assert_eq!(xml.matches("Name=\"solid_fraction\"").count(), 1);
        assert_eq!(
            xml.matches("TopologyType=\"3DCoRectMesh\" Dimensions=\"1 3 5\"")
                .count(),
            3
        );
        assert!(xml.contains(">0 1e-6 1e-6</DataItem>"));
        assert!(xml.contains(">2e-6 2e-6 2e-6</DataItem>"));
        for name in ["rho", "u", "flags", "radius", "v", "force"] {
            assert!(
                xml.contains(&format!("<Attribute Name=\"{name}\"")),
                "{name}"
            );
        }
        assert!(xml.contains("fields_000000100.h5:/particles/v3"));
        assert!(xml.contains("fields_000000100.h5:/u3"));

        // a restart into the same folder keeps the earlier frames in the index;
        // writing step 100 again replaces it and drops the later one
        let mut out = Output::create(&dir, GRID, CASE, &attrs()).unwrap();
        assert_eq!(out.frames.len(), 3);
        assert_eq!(out.frames[1].particles, Some(2));
        assert!(out.frames[1].solid_fraction);
        out.write_frame(&Frame {
            step: 100,
            time: 1.5e-6,
            ..base
        })
        .unwrap();
        assert_eq!(check_xdmf(&dir), expect(&[(0, 0.0), (100, 1.5e-6)]));
        // frames of another grid in the folder are not indexed
        let out = Output::create(&dir, Grid { dx: 1e-6, ..GRID }, CASE, &[]).unwrap();
        assert!(out.frames.is_empty());
    }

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
        let h5 = hdf5::File::open(&path).unwrap();
        assert_eq!(h5.dataset("f").unwrap().shape(), [9, ny, nx]);
    }

    #[test]
    fn checkpoint_refuses_bad_input_and_foreign_files() {
        let dir = scratch("checkpoint-bad");
        let good = Checkpoint {
            step: 1,
            nx: 2,
            ny: 2,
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

    #[test]
    fn read_fields_round_trip() {
        let dir = scratch("read-fields");
        let grid = Grid {
            nx: 7,
            ny: 4,
            dx: 1e-3,
        };
        let mut out = Output::create(&dir, grid, CASE, &[]).unwrap();
        let fl = fields(grid, 2.0);
        let frame = Frame {
            step: 42,
            time: 0.5,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: None,
        };
        let path = out.write_frame(&frame).unwrap();
        let (nx, ny, rho, u) = read_fields(&path).unwrap();
        assert_eq!((nx, ny), (7, 4));
        assert_eq!(rho, fl.rho);
        assert_eq!(u, fl.u);
        let err = format!(
            "{:#}",
            read_fields(&dir.join("fields_000000043.h5")).unwrap_err()
        );
        assert!(err.contains("fields_000000043.h5"), "{err}");
    }

    #[test]
    fn write_atomic_replaces_whole_files_and_fails_cleanly() {
        let dir = scratch("atomic");
        let path = dir.join("a.txt");
        write_atomic(&path, b"first version, long").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second");
        assert_eq!(names_in(&dir), ["a.txt"]);
        // renaming over a non-empty folder fails: the folder stays, no temp file is left
        let blocked = dir.join("blocked");
        fs::create_dir(&blocked).unwrap();
        fs::write(blocked.join("keep"), b"k").unwrap();
        let err = format!("{:#}", write_atomic(&blocked, b"x").unwrap_err());
        assert!(err.contains("blocked"), "{err}");
        assert_eq!(fs::read(blocked.join("keep")).unwrap(), b"k");
        assert_eq!(names_in(&dir), ["a.txt", "blocked"]);
        // a folder that does not exist: error naming the path
        assert!(write_atomic(&dir.join("no/such/b.txt"), b"x").is_err());
    }

    #[test]
    fn failed_hdf5_write_leaves_previous_file_intact() {
        let dir = scratch("atomic-h5");
        let path = dir.join("x.h5");
        let ones = [1.0, 1.0, 1.0];
        write_h5_atomic(&path, |h5| {
            put_dataset(h5, "a", ArrayView::from_shape(3, &ones[..])?)
        })
        .unwrap();
        // fails midway, after one dataset is written into the temp file
        let err = write_h5_atomic(&path, |h5| {
            put_dataset(h5, "a", ArrayView::from_shape(3, &[2.0, 2.0, 2.0][..])?)?;
            assert!(dir.join("x.h5.tmp").exists());
            bail!("simulated failure")
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("x.h5"));
        assert_eq!(names_in(&dir), ["x.h5"]);
        let h5 = hdf5::File::open(&path).unwrap();
        assert_eq!(h5.dataset("a").unwrap().read_raw::<f64>().unwrap(), ones);
        drop(h5);
        // a failure before anything exists leaves no final file
        let fresh = dir.join("y.h5");
        assert!(write_h5_atomic(&fresh, |_| bail!("simulated failure")).is_err());
        assert_eq!(names_in(&dir), ["x.h5"]);

        // write_frame over an existing frame that cannot be written keeps the old one
        let mut out = Output::create(&dir, GRID, CASE, &[]).unwrap();
        let fl = fields(GRID, 0.0);
        let frame = Frame {
            step: 5,
            time: 0.1,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: None,
        };
        let frame_path = out.write_frame(&frame).unwrap();
        let xdmf_before = fs::read(dir.join("fields.xdmf")).unwrap();
        fs::create_dir(dir.join("fields_000000005.h5.tmp")).unwrap(); // the temp file cannot be created
        let fl2 = fields(GRID, 9.0);
        let err = out
            .write_frame(&Frame {
                rho: &fl2.rho,
                time: 0.2,
                ..frame
            })
            .unwrap_err();
        assert!(format!("{err:#}").contains("fields_000000005.h5"));
        assert_eq!(read_fields(&frame_path).unwrap().2, fl.rho);
        assert_eq!(fs::read(dir.join("fields.xdmf")).unwrap(), xdmf_before);
    }

    fn parse_csv(text: &str) -> Vec<Vec<f64>> {
        text.lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    }

    #[test]
    fn profiles_csv_content() {
        let dir = scratch("profiles");
        let grid = Grid {
            nx: 4,
            ny: 3,
            dx: 0.5,
        };
        let mut out = Output::create(&dir, grid, CASE, &[]).unwrap();
        let u: Vec<f64> = (0..24).map(|k| k as f64 * 0.125).collect();
        // x = 0.3 m is nearest column 0 (centre 0.25), x = 1.6 m column 3 (centre 1.75)
        let path = out.write_profiles(10, 0.5, &u, &[0.3, 1.6]).unwrap();
        assert_eq!(path, dir.join("profiles.csv"));
        out.write_profiles(20, 1.0, &u, &[1.0]).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("step,time_s,x_m,y_m,ux_m_per_s,uy_m_per_s\n"));
        assert_eq!(text.matches("step,time").count(), 1);
        let rows = parse_csv(&text);
        assert_eq!(rows.len(), 2 * 3 + 3);
        assert_eq!(rows[0], [10.0, 0.5, 0.25, 0.25, u[0], u[1]]);
        let cell = 2 * 4 + 3; // y = 2, x = 3
        assert_eq!(
            rows[5],
            [10.0, 0.5, 1.75, 1.25, u[2 * cell], u[2 * cell + 1]]
        );
        // x = 1.0 is between columns 1 and 2 (centres 0.75, 1.25): rounds to column 2
        let cell = 4 + 2;
        assert_eq!(
            rows[7],
            [20.0, 1.0, 1.25, 0.75, u[2 * cell], u[2 * cell + 1]]
        );
        assert_eq!(names_in(&dir), ["profiles.csv"]);

        assert!(out.write_profiles(30, 1.5, &u, &[2.5]).is_err());
        assert!(out.write_profiles(30, 1.5, &u[1..], &[0.5]).is_err());
        assert_eq!(fs::read_to_string(&path).unwrap(), text);

        // after a restart the file is continued; rows from step 20 on are replaced
        let mut out = Output::create(&dir, grid, CASE, &[]).unwrap();
        out.write_profiles(20, 1.1, &u, &[0.0]).unwrap();
        let rows = parse_csv(&fs::read_to_string(&path).unwrap());
        assert_eq!(rows.len(), 6 + 3);
        assert!(rows[6..]
            .iter()
            .all(|r| r[0] == 20.0 && r[1] == 1.1 && r[2] == 0.25));
        assert!(rows[..6].iter().all(|r| r[0] == 10.0));
    }
}
