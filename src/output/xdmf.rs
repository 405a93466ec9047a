//! The XDMF index `fields.xdmf` of the frame files, for ParaView: what it needs
//! to know of each frame ([`FrameEntry`], read back from the files already in the
//! folder by [`scan_frames`]) and its text ([`xdmf_text`]).

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};

use super::h5::get_attr;
use super::Grid;

pub(super) const XDMF_NAME: &str = "fields.xdmf";

/// What the XDMF index needs to know about a frame file.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct FrameEntry {
    pub(super) step: u64,
    pub(super) time: f64,
    /// file name relative to the output folder
    pub(super) file: String,
    /// the fluid datasets of the XDMF grid the file holds (`rho`, `u3`, `flags`)
    pub(super) fields: Vec<&'static str>,
    pub(super) solid_fraction: bool,
    /// `Some(np)` when the file has a `particles` group
    pub(super) particles: Option<usize>,
    /// the particles are spheres (the 3D lattice: `x` `[np, 3]`), not disks
    pub(super) spheres: bool,
}

/// Indexes the `fields_*.h5` frames already in `dir` that match `grid`, sorted by step.
pub(super) fn scan_frames(dir: &Path, grid: Grid) -> Result<Vec<FrameEntry>> {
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
    let h5 = super::h5::open(path)?;
    let nx: u64 = get_attr(&h5, "nx")?;
    let ny: u64 = get_attr(&h5, "ny")?;
    let dx: f64 = get_attr(&h5, "dx")?;
    let mut found = Grid::plane(nx as usize, ny as usize, dx);
    if h5.attr("nz").is_ok() {
        found.nz = get_attr::<u64>(&h5, "nz")? as usize;
        found.origin = get_attr(&h5, "origin")?;
    }
    if found != grid {
        return Ok(None);
    }
    let fields: Vec<&'static str> = ["rho", "u3", "flags"]
        .into_iter()
        .filter(|ds| h5.link_exists(ds))
        .collect();
    // disks have `x` [np, 2], spheres [np, 3]
    let x_shape = if h5.link_exists("particles") {
        Some(h5.dataset("particles/x")?.shape())
    } else {
        None
    };
    let particles = x_shape.as_ref().map(|s| s.first().copied().unwrap_or(0));
    let spheres = x_shape.is_some_and(|s| s.get(1) == Some(&3));
    Ok(Some(FrameEntry {
        step: get_attr(&h5, "step")?,
        time: get_attr(&h5, "time")?,
        file: name.to_string(),
        fields,
        solid_fraction: h5.link_exists("solid_fraction"),
        particles,
        spheres,
    }))
}

/// The XDMF index of `frames` (see the module doc).
pub(super) fn xdmf_text(grid: Grid, frames: &[FrameEntry]) -> String {
    let Grid {
        nx,
        ny,
        nz,
        dx,
        origin: [ox, oy, oz],
    } = grid;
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
        // A 3D mesh (one point thick in z on the 2D lattice) with a point at each
        // cell centre, sizes and origin in XDMF's order (z, y, x). VTK's XDMF reader
        // puts a `2DCoRectMesh` in the y-z plane, away from the particles (`XY`
        // geometry, z = 0) and across the in-plane vectors; and it reads no cell
        // data on a grid one point thick, so the values are the points'
        // (node-centred), as the lattice's sites are.
        let _ = writeln!(
            w,
            "          <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"{nz} {ny} {nx}\"/>"
        );
        let _ = writeln!(w, "          <Geometry GeometryType=\"ORIGIN_DXDYDZ\">");
        let _ = writeln!(
            w,
            "            <DataItem Name=\"origin\" Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">{} {} {}</DataItem>",
            coordinate(oz),
            coordinate(oy),
            coordinate(ox)
        );
        let _ = writeln!(
            w,
            "            <DataItem Name=\"spacing\" Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" Format=\"XML\">{dx:e} {dx:e} {dx:e}</DataItem>"
        );
        let _ = writeln!(w, "          </Geometry>");
        // the datasets' shape: [ny, nx] (seen as [1, ny, nx]) or [nz, ny, nx]
        let cell_dims = if nz > 1 {
            format!("{nz} {ny} {nx}")
        } else {
            format!("{ny} {nx}")
        };
        let fluid_attr =
            |w: &mut String,
             name: &str,
             kind: &str,
             dims: &str,
             ty: &str,
             prec: usize,
             ds: &str| { xdmf_grid_attr(w, name, kind, dims, nz, ty, prec, f, ds) };
        let has = |name: &str| e.fields.contains(&name);
        if has("rho") {
            fluid_attr(w, "rho", "Scalar", &cell_dims, "Float", 8, "rho");
        }
        if has("u3") {
            fluid_attr(
                w,
                "u",
                "Vector",
                &format!("{cell_dims} 3"),
                "Float",
                4,
                "u3",
            );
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
            // disks in the plane z = 0, spheres at their x, y, z
            let (geometry, d) = if e.spheres { ("XYZ", 3) } else { ("XY", 2) };
            let _ = writeln!(w, "          <Geometry GeometryType=\"{geometry}\">");
            xdmf_data_item(
                w,
                "            ",
                &format!("{np} {d}"),
                "Float",
                8,
                f,
                "particles/x",
            );
            let _ = writeln!(w, "          </Geometry>");
            let np_dims = np.to_string();
            let np3 = format!("{np} 3");
            // omega and torque: scalars of disks, vectors of spheres
            let (spin_kind, spin_dims) = if e.spheres {
                ("Vector", &np3)
            } else {
                ("Scalar", &np_dims)
            };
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
                "density",
                "Scalar",
                "Node",
                &np_dims,
                "Float",
                8,
                f,
                "particles/density",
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
                spin_kind,
                "Node",
                spin_dims,
                "Float",
                8,
                f,
                "particles/omega",
            );
            xdmf_attr(
                w,
                "torque",
                spin_kind,
                "Node",
                spin_dims,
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

/// A coordinate of the XDMF text: 0 as "0", else in exponent form.
fn coordinate(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else {
        format!("{v:e}")
    }
}

/// A node-centred attribute of the fluid grid: on the 2D lattice the HDF5
/// dataset `[ny, nx, ..]` seen as `[1, ny, nx, ..]` (a `Function` item), the
/// rank of the 3D mesh, which VTK's reader needs; on the 3D one `[nz, ny, nx, ..]`
/// as it is.
#[allow(clippy::too_many_arguments)]
fn xdmf_grid_attr(
    w: &mut String,
    name: &str,
    kind: &str,
    dims: &str,
    nz: usize,
    number_type: &str,
    precision: usize,
    file: &str,
    dataset: &str,
) {
    if nz > 1 {
        return xdmf_attr(
            w,
            name,
            kind,
            "Node",
            dims,
            number_type,
            precision,
            file,
            dataset,
        );
    }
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

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::output::testing::{
        attrs, fields, particles, pframe, scratch, sframe, spheres, CASE, GRID,
    };
    use crate::output::{Frame, Output};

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
    pub(in crate::output) fn check_xdmf(dir: &Path) -> Vec<(String, f64)> {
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
            let h5 = crate::output::h5::open(dir.join(file)).unwrap();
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
            spheres: None,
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

    /// Spheres: an `XYZ` geometry of the `[np, 3]` centres, `omega` and `torque`
    /// vectors from their `[np, 3]` datasets (`v`, `force` from `v3`, `force3`
    /// as for disks); a restart reads them back from the files, same text.
    #[test]
    fn xdmf_of_spheres_has_xyz_geometry_and_vector_spin() {
        let dir = scratch("xdmf-spheres");
        let lattice = Grid::lattice(4, 3, 2, 1e-3);
        let n = lattice.points();
        let (rho, u, flags) = (vec![1000.0; n], vec![0.0; 3 * n], vec![0u8; n]);
        let (s2, s0) = (spheres(2), spheres(0));
        let frame = Frame {
            step: 5,
            time: 0.5,
            rho: &rho,
            u: &u,
            flags: &flags,
            solid_fraction: None,
            particles: None,
            spheres: Some(sframe(&s2)),
        };
        let mut out = Output::create(&dir, lattice, CASE, &[]).unwrap();
        out.write_frame(&frame).unwrap();
        out.write_frame(&Frame {
            step: 6,
            spheres: Some(sframe(&s0)),
            ..frame
        })
        .unwrap();
        assert_eq!(check_xdmf(&dir).len(), 2);
        let xml = fs::read_to_string(dir.join(XDMF_NAME)).unwrap();
        assert_eq!(xml.matches("TopologyType=\"Polyvertex\"").count(), 1);
        assert_eq!(xml.matches("<Geometry GeometryType=\"XYZ\">").count(), 1);
        assert!(!xml.contains("GeometryType=\"XY\""));
        let item = |dims: &str, ds: &str| {
            format!(
                "<DataItem Dimensions=\"{dims}\" NumberType=\"Float\" Precision=\"8\" \
                 Format=\"HDF\">fields_000000005.h5:/particles/{ds}</DataItem>"
            )
        };
        assert!(xml.contains(&item("2 3", "x")), "{xml}");
        for (name, kind, dims, ds) in [
            ("radius", "Scalar", "2", "radius"),
            ("density", "Scalar", "2", "density"),
            ("v", "Vector", "2 3", "v3"),
            ("force", "Vector", "2 3", "force3"),
            ("omega", "Vector", "2 3", "omega"),
            ("torque", "Vector", "2 3", "torque"),
        ] {
            let want = format!(
                "<Attribute Name=\"{name}\" AttributeType=\"{kind}\" Center=\"Node\">\n            {}",
                item(dims, ds)
            );
            assert!(xml.contains(&want), "{name}:\n{xml}");
        }

        let again = Output::create(&dir, lattice, CASE, &[]).unwrap();
        assert_eq!(again.frames, out.frames);
        assert!(again.frames[0].spheres && again.frames[0].particles == Some(2));
        assert_eq!(xdmf_text(lattice, &again.frames), xml);
    }
}
