//! The frame files `fields_{step:09}.h5`: which datasets go in
//! ([`FrameOptions`]) and their units, [`Output::write_frame`], and
//! [`read_fields`], which reads the fluid back.

use std::path::{Path, PathBuf};

use anyhow::{ensure, Context, Result};
use ndarray::ArrayView;

use super::atomic::{write_atomic, write_h5_atomic};
use super::h5::{get_attr, get_f64_dataset, put_attr, put_str_attr};
use super::xdmf::{xdmf_text, FrameEntry, XDMF_NAME};
use super::{Frame, Grid, Output};

/// The datasets a frame may hold; `u3` is the viewer's copy of `u` (see the module
/// doc) and `particles` the particle group.
pub const FRAME_FIELDS: [&str; 6] = ["rho", "u", "u3", "flags", "solid_fraction", "particles"];

/// What goes into each frame file: which of [`FRAME_FIELDS`], how compressed,
/// and which points of the lattice.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameOptions {
    /// names from [`FRAME_FIELDS`]; a field the frame does not have is skipped
    pub fields: Vec<String>,
    /// gzip level 0 (none) to 9 of the field datasets (chunked by rows)
    pub compression: u8,
    /// every `stride`-th cell along each axis, from the first (1: all)
    pub stride: usize,
    /// only the x-y plane of this z cell (the 3D lattice)
    pub slice_z: Option<usize>,
}

impl Default for FrameOptions {
    /// Every field of every cell, uncompressed: a 1000 x 4000 frame writes in
    /// well under a second.
    fn default() -> Self {
        FrameOptions {
            fields: FRAME_FIELDS.iter().map(|s| s.to_string()).collect(),
            compression: 0,
            stride: 1,
            slice_z: None,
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
        ensure!(self.stride >= 1, "output.stride = 0: must be >= 1");
        Ok(())
    }

    fn has(&self, name: &str) -> bool {
        self.fields.iter().any(|f| f == name)
    }
}

/// Units of the datasets of a frame file (the `units` attribute of each).
fn units_of(name: &str) -> &'static str {
    match name {
        "rho" | "density" => "kg/m^3",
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

/// Units of the datasets of the sphere group: those of [`units_of`], with force
/// and torque whole, not per unit depth.
fn sphere_units_of(name: &str) -> &'static str {
    match name {
        "force" | "force3" => "N",
        "torque" => "N m",
        _ => units_of(name),
    }
}

/// The points of a frame kept by the options' stride and slice, owned.
struct Reduced {
    rho: Vec<f64>,
    u: Vec<f64>,
    flags: Vec<u8>,
    solid_fraction: Option<Vec<f64>>,
}

impl Reduced {
    /// The values of `frame` (on `lattice`) at the points of `grid`.
    fn of(frame: &Frame, lattice: Grid, grid: Grid, opts: &FrameOptions) -> Reduced {
        let s = opts.stride;
        let z0 = opts.slice_z.unwrap_or(0);
        let d = frame.u.len() / lattice.points();
        let mut cells = Vec::with_capacity(grid.points());
        for z in 0..grid.nz {
            for y in 0..grid.ny {
                for x in 0..grid.nx {
                    let zl = if opts.slice_z.is_some() { z0 } else { z * s };
                    cells.push((zl * lattice.ny + y * s) * lattice.nx + x * s);
                }
            }
        }
        let pick = |v: &[f64]| cells.iter().map(|&c| v[c]).collect::<Vec<_>>();
        Reduced {
            rho: pick(frame.rho),
            u: cells
                .iter()
                .flat_map(|&c| frame.u[d * c..d * c + d].iter().copied())
                .collect(),
            flags: cells.iter().map(|&c| frame.flags[c]).collect(),
            solid_fraction: frame.solid_fraction.map(pick),
        }
    }
}

impl Output {
    /// Sets the fields, the compression and the points of the frames written
    /// from now on (frames of other points already in the folder drop out of
    /// the index).
    pub fn set_frame_options(&mut self, options: FrameOptions) -> Result<()> {
        options.check()?;
        if let Some(z) = options.slice_z {
            ensure!(
                z < self.grid.nz,
                "output.slice_z: cell {z} lies beyond the lattice's {} cells along z",
                self.grid.nz
            );
        }
        let before = self.frame_grid();
        self.options = options;
        if self.frame_grid() != before {
            self.frames = super::xdmf::scan_frames(&self.dir, self.frame_grid())?;
        }
        Ok(())
    }

    /// The points the frame files hold: the lattice, every `stride`-th cell of
    /// it, or its x-y plane at `slice_z`.
    pub fn frame_grid(&self) -> Grid {
        let (g, o) = (self.grid, &self.options);
        let s = o.stride;
        let dx0 = g.dx;
        let mut f = Grid {
            nx: g.nx.div_ceil(s),
            ny: g.ny.div_ceil(s),
            nz: g.nz.div_ceil(s),
            dx: dx0 * s as f64,
            origin: g.origin,
        };
        if let Some(z) = o.slice_z {
            f.nz = 1;
            f.origin[2] = (z as f64 + 0.5) * dx0;
        }
        f
    }

    /// Writes dir/fields_{step:09}.h5 (see the module doc for its content), then rewrites
    /// dir/fields.xdmf listing every frame written so far. Returns the path of the HDF5 file.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<PathBuf> {
        let file = format!("fields_{:09}.h5", frame.step);
        let path = self.dir.join(&file);
        self.check_frame(frame)
            .with_context(|| format!("frame for {}", path.display()))?;
        let grid = self.frame_grid();
        let opts = &self.options;
        let reduced = (grid != self.grid).then(|| Reduced::of(frame, self.grid, grid, opts));
        let frame = &match &reduced {
            Some(r) => Frame {
                rho: &r.rho,
                u: &r.u,
                flags: &r.flags,
                solid_fraction: r.solid_fraction.as_deref(),
                ..*frame
            },
            None => *frame,
        };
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
                .map(|p| p.x.len())
                .or(frame.spheres.map(|s| s.x.len()))
                .filter(|_| opts.has("particles")),
            spheres: frame.spheres.is_some() && opts.has("particles"),
        };
        self.frames.retain(|e| e.step < frame.step);
        self.frames.push(entry);
        let xdmf = xdmf_text(grid, &self.frames);
        write_atomic(&self.dir.join(XDMF_NAME), xdmf.as_bytes())?;
        Ok(path)
    }

    fn check_frame(&self, frame: &Frame) -> Result<()> {
        let Grid { nx, ny, nz, .. } = self.grid;
        let n = nx * ny * nz;
        ensure!(
            frame.rho.len() == n,
            "rho has {} values, expected {nx} * {ny} * {nz} = {n}",
            frame.rho.len()
        );
        let d = if nz > 1 { 3 } else { 2 };
        ensure!(
            frame.u.len() == d * n,
            "u has {} values, expected {d} * {n}",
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
                ("density", p.density.len()),
                ("force", p.force.len()),
                ("torque", p.torque.len()),
            ] {
                ensure!(
                    len == np,
                    "particles: {name} has {len} entries but x has {np}"
                );
            }
        }
        if let Some(s) = frame.spheres {
            ensure!(
                frame.particles.is_none(),
                "the frame has both disks (particles) and spheres; it may hold one of them only"
            );
            let np = s.x.len();
            for (name, len) in [
                ("v", s.v.len()),
                ("omega", s.omega.len()),
                ("radius", s.radius.len()),
                ("density", s.density.len()),
                ("force", s.force.len()),
                ("torque", s.torque.len()),
            ] {
                ensure!(
                    len == np,
                    "spheres: {name} has {len} entries but x has {np}"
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
    put_attr(h5, "step", &frame.step)?;
    put_attr(h5, "time", &frame.time)?;
    put_attr(h5, "nx", &(grid.nx as u64))?;
    put_attr(h5, "ny", &(grid.ny as u64))?;
    if !grid.is_plane() {
        put_attr(h5, "nz", &(grid.nz as u64))?;
        put_attr(h5, "origin", &grid.origin)?;
    }
    put_attr(h5, "dx", &grid.dx)?;
    for (name, value) in attrs {
        put_attr(h5, name, value)?;
    }
    put_str_attr(h5, "case", case_text)?;

    // Fields: chunked by rows and gzip-compressed at `opts.compression` (0: stored
    // raw, so that a 1000 x 4000 frame stays far below a second to write). flags
    // compress to almost nothing for little cost and always are.
    let level = opts.compression;
    let shape = grid.shape();
    // chunks of up to 64 rows along y (one z plane at a time in 3D)
    let mut chunk = shape.clone();
    let r = chunk.len() - 2;
    chunk[r] = chunk[r].min(64);
    if chunk.len() == 3 {
        chunk[0] = 1;
    }
    let with = |c: usize| {
        let mut v = shape.clone();
        v.push(c);
        v
    };
    let chunk_with = |c: usize| {
        let mut v = chunk.clone();
        v.push(c);
        v
    };
    let d = frame.u.len() / grid.points().max(1);
    let view = |s: Vec<usize>| ndarray::IxDyn(&s);
    if opts.has("rho") {
        put_field(
            h5,
            "rho",
            ArrayView::from_shape(view(shape.clone()), frame.rho)?,
            level,
            &chunk,
        )?;
    }
    if opts.has("u") {
        put_field(
            h5,
            "u",
            ArrayView::from_shape(view(with(d)), frame.u)?,
            level,
            &chunk_with(d),
        )?;
    }
    if opts.has("u3") {
        let u3: Vec<f32> = if d == 3 {
            frame.u.iter().map(|&v| v as f32).collect()
        } else {
            pad_to_3(frame.u.chunks_exact(2).map(|c| [c[0], c[1]]), |v| v as f32)
        };
        put_field(
            h5,
            "u3",
            ArrayView::from_shape(view(with(3)), &u3[..])?,
            level,
            &chunk_with(3),
        )?;
    }
    if opts.has("flags") {
        put_field(
            h5,
            "flags",
            ArrayView::from_shape(view(shape.clone()), frame.flags)?,
            level.max(1),
            &chunk,
        )?;
    }
    if let Some(sf) = frame.solid_fraction.filter(|_| opts.has("solid_fraction")) {
        put_field(
            h5,
            "solid_fraction",
            ArrayView::from_shape(view(shape.clone()), sf)?,
            level,
            &chunk,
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
        put_field(&g, "density", ArrayView::from_shape(np, p.density)?, 0, &[])?;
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
    if let Some(s) = frame.spheres.filter(|_| opts.has("particles")) {
        let np = s.x.len();
        let g = h5.create_group("particles").context("group particles")?;
        put_attr(&g, "dims", &3u64)?;
        let vectors = [
            ("x", s.x),
            ("v", s.v),
            ("omega", s.omega),
            ("force", s.force),
            ("torque", s.torque),
            ("v3", s.v),
            ("force3", s.force),
        ];
        for (name, data) in vectors {
            let view = ArrayView::from_shape((np, 3), data.as_flattened())?;
            put_field_with_units(&g, name, view, 0, &[], sphere_units_of(name))?;
        }
        for (name, data) in [("radius", s.radius), ("density", s.density)] {
            let view = ArrayView::from_shape(np, data)?;
            put_field_with_units(&g, name, view, 0, &[], sphere_units_of(name))?;
        }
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
    put_field_with_units(group, name, data, level, chunk, units_of(name))
}

/// [`put_field`] with the `units` given.
fn put_field_with_units<T: hdf5::H5Type, D: ndarray::Dimension>(
    group: &hdf5::Group,
    name: &str,
    data: ArrayView<T, D>,
    level: u8,
    chunk: &[usize],
    units: &str,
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
    put_str_attr(&ds, "units", units)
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

/// Reads rho (kg/m^3) and u (m/s, interleaved) and nx, ny back from a fields_*.h5 written
/// by [`Output::write_frame`], for starting a run from an earlier run's output.
/// Returns `(nx, ny, rho, u)`.
pub fn read_fields(path: &Path) -> Result<(usize, usize, Vec<f64>, Vec<f64>)> {
    (|| -> Result<_> {
        let h5 = super::h5::open(path)?;
        let nx = usize::try_from(get_attr::<u64>(&h5, "nx")?)?;
        let ny = usize::try_from(get_attr::<u64>(&h5, "ny")?)?;
        let rho = get_f64_dataset(&h5, "rho", &[ny, nx])?;
        let u = get_f64_dataset(&h5, "u", &[ny, nx, 2])?;
        Ok((nx, ny, rho, u))
    })()
    .with_context(|| format!("reading fields {}", path.display()))
}

/// The fluid of a frame file, read back by [`read_fields3`].
#[derive(Debug, Clone)]
pub struct FieldsRead {
    /// points along x, y and z
    pub dims: [usize; 3],
    /// kg/m^3, one a point
    pub rho: Vec<f64>,
    /// m/s, interleaved, two components a point (2D) or three (3D)
    pub u: Vec<f64>,
}

/// [`read_fields`] for either lattice: a 2D frame reads as nz = 1 with two
/// velocity components, a 3D one (or a slice of it) with three.
pub fn read_fields3(path: &Path) -> Result<FieldsRead> {
    (|| -> Result<_> {
        let h5 = super::h5::open(path)?;
        let nx = usize::try_from(get_attr::<u64>(&h5, "nx")?)?;
        let ny = usize::try_from(get_attr::<u64>(&h5, "ny")?)?;
        let nz = match h5.attr("nz") {
            Ok(_) => usize::try_from(get_attr::<u64>(&h5, "nz")?)?,
            Err(_) => 1,
        };
        let shape = if nz > 1 {
            vec![nz, ny, nx]
        } else {
            vec![ny, nx]
        };
        let rho = get_f64_dataset(&h5, "rho", &shape)?;
        let d = match h5.dataset("u")?.shape().last() {
            Some(3) => 3,
            _ => 2,
        };
        let mut su = shape.clone();
        su.push(d);
        let u = get_f64_dataset(&h5, "u", &su)?;
        Ok(FieldsRead {
            dims: [nx, ny, nz],
            rho,
            u,
        })
    })()
    .with_context(|| format!("reading fields {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::h5::get_str_attr;
    use crate::output::testing::{
        attrs, fields, names_in, particles, pframe, scratch, sframe, spheres, CASE, GRID,
    };
    use crate::output::xdmf::tests::check_xdmf;
    use std::fs;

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
            spheres: None,
        };
        let path = out.write_frame(&frame).unwrap();
        assert_eq!(path, dir.join("fields_000000007.h5"));
        assert_eq!(names_in(&dir), ["fields.xdmf", "fields_000000007.h5"]);

        let h5 = crate::output::h5::open(&path).unwrap();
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
        let h5 = crate::output::h5::open(&path).unwrap();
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
            spheres: None,
        };
        out.write_frame(&frame).unwrap();
        let h5 = crate::output::h5::open(dir.join("fields_000000001.h5")).unwrap();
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
            ("particles/density", "kg/m^3"),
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
            ..FrameOptions::default()
        })
        .unwrap();
        out.write_frame(&Frame { step: 2, ..frame }).unwrap();
        let h5 = crate::output::h5::open(dir.join("fields_000000002.h5")).unwrap();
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
                ..FrameOptions::default()
            },
            FrameOptions {
                stride: 0,
                ..FrameOptions::default()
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

    /// A 3D frame holds [nz, ny, nx] fields, three velocity components and the
    /// `nz` and `origin` attributes; a stride keeps every s-th cell (origin at
    /// the first cell's centre, spacing s dx), a slice the x-y plane of one z
    /// cell (origin z at its centre); read_fields3 reads each back.
    #[test]
    fn frames_of_the_3d_lattice_whole_strided_and_sliced() {
        let lattice = Grid::lattice(5, 3, 4, 1e-3);
        let n = lattice.points();
        let rho: Vec<f64> = (0..n).map(|c| c as f64).collect();
        let u: Vec<f64> = (0..3 * n).map(|k| k as f64 * 0.5).collect();
        let flags = vec![0u8; n];
        let frame = Frame {
            step: 7,
            time: 0.5,
            rho: &rho,
            u: &u,
            flags: &flags,
            solid_fraction: None,
            particles: None,
            spheres: None,
        };
        let cell = |x: usize, y: usize, z: usize| (z * 3 + y) * 5 + x;
        type Case = (usize, Option<usize>, [usize; 3], [f64; 3], Vec<usize>);
        let cases: [Case; 3] = [
            (1, None, [5, 3, 4], [0.5e-3; 3], (0..n).collect()),
            (
                2,
                None,
                [3, 2, 2],
                [0.5e-3; 3],
                (0..2)
                    .flat_map(|z| {
                        (0..2).flat_map(move |y| (0..3).map(move |x| cell(2 * x, 2 * y, 2 * z)))
                    })
                    .collect(),
            ),
            (
                1,
                Some(2),
                [5, 3, 1],
                [0.5e-3, 0.5e-3, 2.5e-3],
                (0..3)
                    .flat_map(|y| (0..5).map(move |x| cell(x, y, 2)))
                    .collect(),
            ),
        ];
        for (stride, slice_z, dims, origin, cells) in cases {
            let dir = scratch("frame3d");
            let mut out = Output::create(&dir, lattice, CASE, &[]).unwrap();
            out.set_frame_options(FrameOptions {
                stride,
                slice_z,
                ..FrameOptions::default()
            })
            .unwrap();
            let g = out.frame_grid();
            assert_eq!([g.nx, g.ny, g.nz], dims);
            assert_eq!(g.origin, origin);
            assert!((g.dx - stride as f64 * 1e-3).abs() < 1e-18);
            let path = out.write_frame(&frame).unwrap();
            let back = read_fields3(&path).unwrap();
            assert_eq!(back.dims, dims, "stride {stride} slice {slice_z:?}");
            let want: Vec<f64> = cells.iter().map(|&c| c as f64).collect();
            assert_eq!(back.rho, want);
            let want_u: Vec<f64> = cells
                .iter()
                .flat_map(|&c| [u[3 * c], u[3 * c + 1], u[3 * c + 2]])
                .collect();
            assert_eq!(back.u, want_u);
            let h5 = crate::output::h5::open(&path).unwrap();
            assert_eq!(get_attr::<u64>(&h5, "nz").unwrap(), dims[2] as u64);
            assert_eq!(get_attr::<[f64; 3]>(&h5, "origin").unwrap(), origin);
            let shape = h5.dataset("u3").unwrap().shape();
            let mut want_shape: Vec<usize> = if dims[2] > 1 {
                vec![dims[2], dims[1], dims[0]]
            } else {
                vec![dims[1], dims[0]]
            };
            want_shape.push(3);
            assert_eq!(shape, want_shape);
            let xml = fs::read_to_string(dir.join("fields.xdmf")).unwrap();
            assert!(xml.contains(&format!(
                "Dimensions=\"{} {} {}\"",
                dims[2], dims[1], dims[0]
            )));
            check_xdmf(&dir);
        }
        // a slice beyond the lattice is refused
        let dir = scratch("frame3d-bad");
        let mut out = Output::create(&dir, lattice, CASE, &[]).unwrap();
        let e = out
            .set_frame_options(FrameOptions {
                slice_z: Some(4),
                ..FrameOptions::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("slice_z"), "{e}");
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
            spheres: None,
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

    /// Spheres (the 3D lattice) go into the group `particles` marked `dims` = 3:
    /// `[np, 3]` vectors in units of whole forces and torques, `v3` and `force3`
    /// equal to `v` and `force`; the disks' group has no `dims`.
    #[test]
    fn sphere_frame_writes_vectors_with_units() {
        let lattice = Grid::lattice(4, 3, 2, 1e-3);
        let n = lattice.points();
        let (rho, u, flags) = (vec![1000.0; n], vec![0.0; 3 * n], vec![0u8; n]);
        let s = spheres(2);
        let frame = Frame {
            step: 3,
            time: 0.25,
            rho: &rho,
            u: &u,
            flags: &flags,
            solid_fraction: None,
            particles: None,
            spheres: Some(sframe(&s)),
        };
        let dir = scratch("spheres");
        let mut out = Output::create(&dir, lattice, CASE, &[]).unwrap();
        let path = out.write_frame(&frame).unwrap();
        let h5 = crate::output::h5::open(&path).unwrap();
        let g = h5.group("particles").unwrap();
        assert_eq!(get_attr::<u64>(&g, "dims").unwrap(), 3);
        for (name, want, unit) in [
            ("x", &s.x, "m"),
            ("v", &s.v, "m/s"),
            ("v3", &s.v, "m/s"),
            ("omega", &s.omega, "rad/s"),
            ("force", &s.force, "N"),
            ("force3", &s.force, "N"),
            ("torque", &s.torque, "N m"),
        ] {
            let want = (vec![2, 3], want.as_flattened().to_vec());
            assert_eq!(read_f64(&g, name), want, "{name}");
            let d = g.dataset(name).unwrap();
            assert_eq!(get_str_attr(&d, "units").unwrap(), unit, "{name}");
        }
        for (name, want, unit) in [
            ("radius", &s.radius, "m"),
            ("density", &s.density, "kg/m^3"),
        ] {
            assert_eq!(read_f64(&g, name), (vec![2], want.clone()), "{name}");
            let d = g.dataset(name).unwrap();
            assert_eq!(get_str_attr(&d, "units").unwrap(), unit, "{name}");
        }
        let mut names = g.member_names().unwrap();
        names.sort();
        assert_eq!(
            names,
            ["density", "force", "force3", "omega", "radius", "torque", "v", "v3", "x"]
        );
        check_xdmf(&dir);

        // the fields option "particles" selects the spheres as it does the disks
        out.set_frame_options(FrameOptions {
            fields: vec!["rho".into()],
            ..FrameOptions::default()
        })
        .unwrap();
        let path = out.write_frame(&Frame { step: 4, ..frame }).unwrap();
        assert!(!crate::output::h5::open(&path)
            .unwrap()
            .link_exists("particles"));

        let dir = scratch("disks-dims");
        let mut out = Output::create(&dir, GRID, CASE, &[]).unwrap();
        let (fl, p) = (fields(GRID, 0.0), particles(2));
        let path = out
            .write_frame(&Frame {
                step: 1,
                time: 0.0,
                rho: &fl.rho,
                u: &fl.u,
                flags: &fl.flags,
                solid_fraction: None,
                particles: Some(pframe(&p)),
                spheres: None,
            })
            .unwrap();
        let h5 = crate::output::h5::open(&path).unwrap();
        assert!(h5
            .group("particles")
            .unwrap()
            .attr_names()
            .unwrap()
            .is_empty());
    }

    /// A frame holds disks or spheres, not both; sphere arrays of another
    /// length than x are named. Nothing is written.
    #[test]
    fn frame_with_disks_and_spheres_is_refused() {
        let dir = scratch("both");
        let mut out = Output::create(&dir, GRID, CASE, &[]).unwrap();
        let fl = fields(GRID, 0.0);
        let (p, s) = (particles(1), spheres(1));
        let frame = Frame {
            step: 1,
            time: 0.0,
            rho: &fl.rho,
            u: &fl.u,
            flags: &fl.flags,
            solid_fraction: None,
            particles: Some(pframe(&p)),
            spheres: Some(sframe(&s)),
        };
        let err = format!("{:#}", out.write_frame(&frame).unwrap_err());
        assert!(
            err.contains("fields_000000001.h5")
                && err.contains("both disks (particles) and spheres"),
            "{err}"
        );
        let mut s2 = spheres(2);
        s2.omega.pop();
        let frame = Frame {
            particles: None,
            spheres: Some(sframe(&s2)),
            ..frame
        };
        let err = format!("{:#}", out.write_frame(&frame).unwrap_err());
        assert!(err.contains("spheres: omega has 1 entries"), "{err}");
        assert!(names_in(&dir).is_empty());
    }

    #[test]
    fn read_fields_round_trip() {
        let dir = scratch("read-fields");
        let grid = Grid::plane(7, 4, 1e-3);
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
            spheres: None,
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
}
