//! Human-readable summaries: the derived lattice numbers of a case (`check`) and
//! the files a run wrote (the end of `run`).
use crate::case::{
    BoundaryX, BoundaryY, BoundaryZ, Collision, Coupling, Drive, VelocityKind, WallKind,
};
use crate::particles::dem3::Spheres;
use crate::sim::{Preflight, Prepared};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Derived numbers of a case's particles.
struct ParticleNumbers {
    /// Seeded plus placed particles.
    count: usize,
    /// Diameter in cells.
    d: f64,
    /// Area fraction of the channel.
    phi: f64,
    /// Particle / fluid density (of `particles.density`).
    ratio: f64,
    /// Particle mass over the channel's fluid mass.
    mass_loading: f64,
    /// Smallest and largest diameter, in cells.
    d_range: (f64, f64),
    /// Drawn particles, and their area fraction of the region they are drawn in.
    drawn: (usize, f64),
    /// Stokes relaxation time of a sphere rho_p d^2 / (18 mu) (s), the drag law's.
    tau_p: f64,
}

/// The numbers of the case's particles; on the 3D lattice of the `spheres`
/// already placed (the preflight's), or placed here without them.
fn particle_numbers(prep: &Prepared, spheres: Option<&Spheres>) -> Option<ParticleNumbers> {
    let (u, c) = (&prep.units, &prep.case);
    let p = c.particles.as_ref()?;
    if c.is_3d() {
        return match spheres {
            Some(s) => sphere_numbers(prep, s),
            None => sphere_numbers(
                prep,
                &crate::model::spheres(c, u, None).ok().flatten()?.spheres,
            ),
        };
    }
    // (radius in cells, density / fluid density) of every particle, the drawn first
    let mut sizes = crate::model::drawn_sizes(p, c, u).unwrap_or_default();
    let drawn = sizes.len();
    let disk = |r: f64| std::f64::consts::PI * r * r;
    let drawn_area: f64 = sizes.iter().map(|s| disk(s.0)).sum();
    for pp in &p.placed {
        sizes.push((
            0.5 * pp.diameter.unwrap_or(p.diameter) / u.dx,
            pp.density.unwrap_or(p.density) / c.physical.density,
        ));
    }
    let area = c.physical.length * u.ny as f64 / u.dx;
    let mu = c.physical.density * u.nu;
    let d_range = sizes.iter().fold((f64::INFINITY, 0.0f64), |(a, b), s| {
        (a.min(2.0 * s.0), b.max(2.0 * s.0))
    });
    Some(ParticleNumbers {
        count: sizes.len(),
        d: p.diameter / u.dx,
        phi: sizes.iter().map(|s| disk(s.0)).sum::<f64>() / area,
        ratio: p.density / c.physical.density,
        mass_loading: sizes.iter().map(|s| s.1 * disk(s.0)).sum::<f64>() / area,
        d_range,
        drawn: (drawn, drawn_area / crate::model::region_area(p, c, u)),
        tau_p: p.density * p.diameter * p.diameter / (18.0 * mu),
    })
}

/// [`particle_numbers`] of the spheres `s` (the 3D lattice): fractions of the
/// volume.
fn sphere_numbers(prep: &Prepared, s: &Spheres) -> Option<ParticleNumbers> {
    let (u, c) = (&prep.units, &prep.case);
    let p = c.particles.as_ref()?;
    let ball = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let volume = (u.nx * u.ny * u.nz) as f64;
    let drawn = s.len() - p.placed.len();
    let region = p.region_x.unwrap_or([0.0, c.physical.length]);
    let region_y = p.region_y.unwrap_or([0.0, u.ny as f64 * u.dx]);
    let region_volume =
        (region[1] - region[0]) * (region_y[1] - region_y[0]) / (u.dx * u.dx) * u.nz as f64;
    let mu = c.physical.density * u.nu;
    let d_range = s.radius.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(2.0 * r), b.max(2.0 * r))
    });
    Some(ParticleNumbers {
        count: s.len(),
        d: p.diameter / u.dx,
        phi: s.radius.iter().map(|&r| ball(r)).sum::<f64>() / volume,
        ratio: p.density / c.physical.density,
        mass_loading: (0..s.len()).map(|k| s.mass(k)).sum::<f64>() / volume,
        d_range,
        drawn: (
            drawn,
            s.radius[..drawn].iter().map(|&r| ball(r)).sum::<f64>() / region_volume,
        ),
        tau_p: p.density * p.diameter * p.diameter / (18.0 * mu),
    })
}

/// The derived numbers of `check` as one JSON object (`psc-lbm check --json`),
/// SI units unless the key says `_lb` (lattice units): what scripts read instead
/// of computing them again (the time step, the steps of a time, the lattice).
pub fn check_json(prep: &Prepared) -> String {
    let (u, c) = (&prep.units, &prep.case);
    let width = u.ny as f64 * u.dx;
    let (mean, max) = (u.velocity(u.u_mean_lb), u.velocity(u.u_max_lb));
    let mut kv: Vec<(&str, String)> = vec![
        ("nx", u.nx.to_string()),
        ("ny", u.ny.to_string()),
        ("nz", u.nz.to_string()),
        ("cells", (u.nx * u.ny * u.nz).to_string()),
        ("dx", json_num(u.dx)),
        ("dt", json_num(u.dt)),
        ("tau", json_num(u.tau)),
        ("nu", json_num(u.nu)),
        ("nu_lb", json_num(u.nu_lb)),
        ("u_max_lb", json_num(u.u_max_lb)),
        ("u_mean_lb", json_num(u.u_mean_lb)),
        ("u_max", json_num(max)),
        ("u_mean", json_num(mean)),
        ("mach", json_num(u.mach)),
        ("reynolds_mean", json_num(mean * width / u.nu)),
        ("reynolds_max", json_num(max * width / u.nu)),
        ("steps", u.steps.to_string()),
        ("time", json_num(u.steps as f64 * u.dt)),
        ("force_x_lb", json_num(u.force_x)),
        ("force_y_lb", json_num(u.force_y)),
        ("force_z_lb", json_num(u.force_z)),
    ];
    if let Some(n) = particle_numbers(prep, None) {
        let p = c.particles.as_ref().expect("particles");
        kv.extend([
            ("particles", n.count.to_string()),
            ("particle_diameter", json_num(p.diameter)),
            ("particle_diameter_cells", json_num(n.d)),
            ("area_fraction", json_num(n.phi)),
            ("mass_loading", json_num(n.mass_loading)),
            ("density_ratio", json_num(n.ratio)),
            ("stokes_width", json_num(n.tau_p * mean / width)),
            ("reynolds_particle_mean", json_num(mean * p.diameter / u.nu)),
        ]);
    }
    let body: Vec<String> = kv.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
    format!("{{{}}}", body.join(", "))
}

/// A finite number as JSON (shortest round-trip form), `null` otherwise.
fn json_num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        "null".into()
    }
}

/// The table `psc-lbm check` prints and `run` prints at start, after the
/// preflight `pf` (its spheres are reported; without it they are placed here).
pub fn check_table(prep: &Prepared, pf: Option<&Preflight>) -> String {
    let u = &prep.units;
    let c = &prep.case;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "case: {}",
        if c.title.is_empty() {
            "(untitled)"
        } else {
            &c.title
        }
    );
    let _ = writeln!(
        s,
        "  lattice        {} cells ({} cells, {})",
        crate::sim::lattice_text(u.nx, u.ny, u.nz),
        u.nx * u.ny * u.nz,
        if u.nz > 1 { "D3Q19" } else { "D2Q9" }
    );
    let _ = writeln!(s, "  dx             {:.6e} m", u.dx);
    let _ = writeln!(s, "  dt             {:.6e} s", u.dt);
    let _ = writeln!(s, "  tau            {:.6}", u.tau);
    let _ = writeln!(
        s,
        "  nu             {:.6e} m^2/s ({:.6} lattice)",
        u.nu, u.nu_lb
    );
    let _ = writeln!(
        s,
        "  u_max          {:.6} lattice = {:.6} m/s",
        u.u_max_lb,
        u.velocity(u.u_max_lb)
    );
    let _ = writeln!(
        s,
        "  u_mean         {:.6} lattice = {:.6} m/s",
        u.u_mean_lb,
        u.velocity(u.u_mean_lb)
    );
    let _ = writeln!(
        s,
        "  Mach           {:.4} (limit {})",
        u.mach, c.numerical.mach_limit
    );
    // Reynolds numbers on both velocities, whatever the case gave (velocity_kind)
    let width = u.ny as f64 * u.dx;
    let (mean, max) = (u.velocity(u.u_mean_lb), u.velocity(u.u_max_lb));
    let given = match c.physical.velocity_kind {
        VelocityKind::Mean => "mean",
        VelocityKind::Max => "max",
    };
    let _ = writeln!(
        s,
        "  Re channel     {:.4} on the mean velocity and the width (U_mean W / nu); {:.4} on the max (the case gives the {given})",
        mean * width / u.nu,
        max * width / u.nu
    );
    let _ = writeln!(
        s,
        "  collision      {}",
        collision_name(c.numerical.collision)
    );
    let _ = writeln!(
        s,
        "  boundaries     x: {}; y: {}{}; driven by {}",
        match c.numerical.boundary_x {
            BoundaryX::Periodic => "periodic",
            BoundaryX::InletOutlet => "velocity inlet and pressure outlet",
        },
        match (c.numerical.boundary_y, c.numerical.walls) {
            (BoundaryY::Walls, [WallKind::NoSlip, WallKind::NoSlip]) => {
                "walls (no-slip, half-way bounce-back)"
            }
            (BoundaryY::Walls, [WallKind::FreeSlip, WallKind::FreeSlip]) => {
                "walls (free-slip, specular reflection)"
            }
            (BoundaryY::Walls, [WallKind::NoSlip, WallKind::FreeSlip]) => {
                "walls (no-slip at y = 0, free-slip at y = W)"
            }
            (BoundaryY::Walls, [WallKind::FreeSlip, WallKind::NoSlip]) => {
                "walls (free-slip at y = 0, no-slip at y = W)"
            }
            (BoundaryY::Periodic, _) => "periodic",
        },
        match (c.is_3d(), c.numerical.boundary_z) {
            (false, _) => "",
            (true, BoundaryZ::Periodic) => "; z: periodic",
            (true, BoundaryZ::Walls) => "; z: walls (no-slip, half-way bounce-back)",
        },
        match c.drive() {
            Drive::Inlet => "the inlet",
            Drive::BodyForce => "a body force",
            Drive::None => "nothing (initial state only)",
        }
    );
    let w = c.numerical.absorbing_layer;
    if w > 0 {
        let _ = writeln!(
            s,
            "  absorbing      layer of {w} cells before the outlet (x > {:.6e} m), strength {}; probes and profiles there see its reference flow",
            (u.nx - w) as f64 * u.dx,
            c.numerical.absorbing_strength
        );
    }
    let _ = writeln!(
        s,
        "  steps          {} ({:.6e} s)",
        u.steps,
        u.steps as f64 * u.dt
    );
    if u.nz > 1 {
        let a = |f: f64| f * u.dx / (u.dt * u.dt);
        let section = match u.section {
            crate::developed::Section::Duct { .. } => "rectangular duct (series solution)",
            crate::developed::Section::Channel { .. } => "plane channel",
            crate::developed::Section::Open => "no walls across the flow",
        };
        let _ = writeln!(
            s,
            "  section        {section}; mean / max velocity {:.6}",
            u.u_mean_lb / u.u_max_lb
        );
        if u.force_x != 0.0 || u.force_y != 0.0 || u.force_z != 0.0 {
            let _ = writeln!(
                s,
                "  body force     ({:.6e}, {:.6e}, {:.6e}) lattice = ({:.6e}, {:.6e}, {:.6e}) m/s^2",
                u.force_x,
                u.force_y,
                u.force_z,
                a(u.force_x),
                a(u.force_y),
                a(u.force_z)
            );
        }
    } else if u.force_x != 0.0 || u.force_y != 0.0 {
        let _ = writeln!(
            s,
            "  body force     ({:.6e}, {:.6e}) lattice = ({:.6e}, {:.6e}) m/s^2",
            u.force_x,
            u.force_y,
            u.force_x * u.dx / (u.dt * u.dt),
            u.force_y * u.dx / (u.dt * u.dt)
        );
    }
    if let Some(p) = &c.particles {
        let ParticleNumbers {
            count,
            d,
            phi,
            ratio,
            mass_loading,
            d_range,
            drawn: (drawn, achieved),
            tau_p,
        } = particle_numbers(prep, pf.and_then(|pf| pf.spheres.as_ref())).expect("particles");
        let _ = writeln!(
            s,
            "  particles      {}, {count} of diameter {:.3e} m = {:.3} cells, density ratio {ratio:.1}",
            coupling_name(p.coupling),
            p.diameter,
            d
        );
        if d_range.0 < d_range.1 {
            let _ = writeln!(
                s,
                "  sizes          diameters {:.3} to {:.3} cells ({:.3e} to {:.3e} m); Re and Stokes below are of particles.diameter",
                d_range.0,
                d_range.1,
                d_range.0 * u.dx,
                d_range.1 * u.dx
            );
        }
        let _ = writeln!(
            s,
            "  Re particle    {:.4} on the mean velocity and the diameter (U_mean d / nu); {:.4} on the max",
            mean * p.diameter / u.nu,
            max * p.diameter / u.nu
        );
        let _ = writeln!(
            s,
            "  loading        {} fraction {:.1} ppm ({phi:.3e}), mass loading {:.4} (particle / fluid mass)",
            if c.is_3d() { "volume" } else { "area" },
            phi * 1e6,
            mass_loading
        );
        if drawn > 0 {
            let rx = p.region_x.unwrap_or([0.0, c.physical.length]);
            let ry = p.region_y.unwrap_or([0.0, width]);
            let _ = writeln!(
                s,
                "  placement      {drawn} drawn by {} in x [{:.4}, {:.4}] mm, y [{:.4}, {:.4}] mm: {} fraction {achieved:.4} of that region{}",
                match p.placement {
                    _ if c.is_3d() => "random sequential addition",
                    crate::case::Placement::Lattice => "a jittered lattice",
                    crate::case::Placement::Random => "random sequential addition",
                },
                rx[0] * 1e3,
                rx[1] * 1e3,
                ry[0] * 1e3,
                ry[1] * 1e3,
                if c.is_3d() { "volume" } else { "area" },
                p.volume_fraction.map_or(String::new(), |t| format!(" (target {t})"))
            );
        }
        let _ = writeln!(
            s,
            "  Stokes number  {:.4} = tau_p U_mean / W, tau_p = rho_p d^2 / (18 mu) = {tau_p:.3e} s ({:.4} on d)",
            tau_p * mean / width,
            tau_p * mean / p.diameter
        );
    }
    let _ = writeln!(s, "  output         {}", prep.out_dir.display());
    s
}

fn collision_name(c: Collision) -> &'static str {
    match c {
        Collision::Bgk => "BGK (single relaxation time)",
        Collision::Trt => "TRT (two relaxation times)",
    }
}

fn coupling_name(c: Coupling) -> &'static str {
    match c {
        Coupling::OneWay => "one-way (drag law in the frozen flow)",
        Coupling::TwoWay => "two-way (PSC, no contacts)",
        Coupling::FourWay => "four-way (PSC and DEM contacts)",
    }
}

/// The end of a run: every file of the output folder written since `since`, by kind.
pub fn written_files(dir: &Path, frames: &[PathBuf], since: std::time::SystemTime) -> Vec<String> {
    let mut lines = Vec::new();
    let name = |p: &Path| {
        p.file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned())
    };
    match frames {
        [] => {}
        [one] => lines.push(format!("{}  (fields, HDF5)", name(one))),
        [first, .., last] if frames.len() > 4 => lines.push(format!(
            "{} .. {}  ({} frames, HDF5)",
            name(first),
            name(last),
            frames.len()
        )),
        _ => lines.push(format!(
            "{}  ({} frames, HDF5)",
            frames
                .iter()
                .map(|f| name(f))
                .collect::<Vec<_>>()
                .join(", "),
            frames.len()
        )),
    }
    for (file, what) in [
        ("fields.xdmf", "index of the frames: open it in ParaView"),
        ("profiles.csv", "u(y) at output.profiles_at"),
        (
            "probes.csv",
            "pressure drop and centre velocity against time",
        ),
        (
            "budget.csv",
            "momentum budget of fluid and particles (output.budget_every)",
        ),
        (
            "across.csv",
            "particles and slip across the channel (output.budget_every)",
        ),
        (
            "forces.csv",
            "wall and particle forces (output.forces_every)",
        ),
        ("particles.csv", "each particle at the forces steps"),
        (
            "profiles_mean.csv",
            "u(y), of spheres u(y, z), averaged after output.average_after",
        ),
        ("checkpoint.h5", "restart with --restart"),
    ] {
        let fresh = std::fs::metadata(dir.join(file))
            .and_then(|m| m.modified())
            .is_ok_and(|t| t >= since);
        if fresh {
            lines.push(format!("{file}  ({what})"));
        }
    }
    lines
}
