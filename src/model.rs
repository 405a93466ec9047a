//! Physics decisions above the engines: from a validated case and its units to
//! the lattice parameters, the initial state and the particles (lattice units).

use crate::case::{
    invalid, num, BoundaryX, BoundaryY, BoundaryZ, Case, CaseError, Collision, Coupling,
    FractionMethod, Initial, InletProfile, Placement, PscOperator, PscWeight, Spin, SpinFrom,
    WallKind,
};
use crate::engine::{EngineInit, ParticleInit};
use crate::lattice::{feq, trt_omega_minus, Q};
use crate::params::*;
use crate::particles::dem::{DemParams, Motion, Particles};
use crate::particles::geometry::SolidFractionMethod;
use crate::particles::{drag, seed, ParticleModel};
use crate::units::Units;
use anyhow::{Context, Result};

/// Lattice parameters of a case.
pub fn lbm_params(case: &Case, u: &Units) -> LbmParams {
    let nm = &case.numerical;
    let omega = 1.0 / u.tau;
    let (collision, omega_minus) = match nm.collision {
        Collision::Bgk => (COLLISION_BGK, omega),
        Collision::Trt => (COLLISION_TRT, trt_omega_minus(u.tau, nm.trt_magic)),
    };
    let mut p = LbmParams {
        nx: u.nx as i32,
        ny: u.ny as i32,
        collision,
        boundary_x: match nm.boundary_x {
            BoundaryX::Periodic => BOUNDARY_X_PERIODIC,
            BoundaryX::InletOutlet => BOUNDARY_X_INLET_OUTLET,
        },
        boundary_y: match nm.boundary_y {
            BoundaryY::Periodic => BOUNDARY_Y_PERIODIC,
            BoundaryY::Walls => BOUNDARY_Y_WALLS,
        },
        inlet_profile: match nm.inlet_profile {
            InletProfile::Parabolic => INLET_PARABOLIC,
            InletProfile::Uniform => INLET_UNIFORM,
        },
        psc_weight: match case.particles.as_ref().map(|p| p.psc_weight) {
            Some(PscWeight::Eps) => PSC_WEIGHT_EPS,
            _ => PSC_WEIGHT_NOBLE,
        },
        write_macro: 0,
        slip_bottom: (nm.walls[0] == WallKind::FreeSlip) as i32,
        slip_top: (nm.walls[1] == WallKind::FreeSlip) as i32,
        psc_operator: match case.particles.as_ref().map(|p| p.psc_operator) {
            Some(PscOperator::PaperPrinted) => PSC_OPERATOR_PRINTED,
            _ => PSC_OPERATOR_NOBLE,
        },
        absorb_cells: 0,
        omega_plus: omega,
        omega_minus,
        tau: u.tau,
        force_x: u.force_x,
        force_y: u.force_y,
        u_inlet: match nm.inlet_profile {
            InletProfile::Parabolic => u.u_max_lb,
            InletProfile::Uniform => u.u_mean_lb,
        },
        rho_outlet: 1.0,
        u_wall_bottom: u.velocity_lb(case.physical.wall_velocity[0]),
        u_wall_top: u.velocity_lb(case.physical.wall_velocity[1]),
        absorb_strength: nm.absorbing_strength,
        absorb_drho_dx: 0.0,
        nz: u.nz as i32,
        boundary_z: match (case.is_3d(), nm.boundary_z) {
            (true, BoundaryZ::Walls) => BOUNDARY_Z_WALLS,
            _ => BOUNDARY_Z_PERIODIC,
        },
        force_z: u.force_z,
    };
    if p.boundary_x == BOUNDARY_X_INLET_OUTLET && nm.absorbing_layer > 0 {
        p.absorb_cells = nm.absorbing_layer as i32;
        p.absorb_drho_dx = -developed_gradient(&p, u);
    }
    p
}

/// -d rho / dx of the developed flow between the walls of `p` (Poiseuille:
/// dp/dx = -12 mu U / W^2, so d rho / dx = -3 * 8 nu u_max / h^2). With one
/// free-slip wall, the half of a channel twice as wide (d rho / dx = -3 * 2 nu
/// u_max / h^2); between two, or without walls, a plug without a gradient.
fn developed_gradient(p: &LbmParams, u: &Units) -> f64 {
    if crate::engine::is_3d(p) {
        // -dp/dx = rho F with u_max = F c / nu (c: the section's centre coefficient)
        return match u.section {
            crate::developed::Section::Open => 0.0,
            s => 3.0 * u.nu_lb * u.u_max_lb / s.centre_coefficient(),
        };
    }
    let h = p.ny as f64;
    let walls = p.boundary_y == BOUNDARY_Y_WALLS;
    let coef = match (walls, p.slip_bottom != 0, p.slip_top != 0) {
        (true, false, false) => 8.0,
        (true, true, true) | (false, _, _) => 0.0,
        _ => 2.0,
    };
    3.0 * coef * u.nu_lb * u.u_max_lb / (h * h)
}

/// Cell flags for output: inlet and outlet columns marked.
pub fn flags(p: &LbmParams) -> Vec<u8> {
    let (nx, ny) = (p.nx as usize, p.ny as usize * p.nz.max(1) as usize);
    let mut fl = vec![FLAG_FLUID as u8; nx * ny];
    if p.boundary_x == BOUNDARY_X_INLET_OUTLET {
        for y in 0..ny {
            fl[y * nx] = FLAG_INLET as u8;
            fl[y * nx + nx - 1] = FLAG_OUTLET as u8;
        }
    }
    fl
}

/// Initial density and velocity (lattice units, u interleaved: two components
/// a cell, three on the 3D lattice).
pub fn initial_fields(case: &Case, u: &Units, p: &LbmParams) -> Result<(Vec<f64>, Vec<f64>)> {
    if u.nz > 1 {
        return initial_fields_3d(case, u, p);
    }
    let (nx, ny) = (u.nx, u.ny);
    let n = nx * ny;
    let mut rho = vec![1.0; n];
    let mut vel = vec![0.0; 2 * n];
    let h = ny as f64;
    match &case.numerical.initial {
        Initial::Rest => {}
        Initial::Poiseuille => {
            // u(y) = u_max 4 y (h - y) / h^2 and, with an outlet, the matching linear
            // pressure (developed_gradient). With one free-slip wall, the half of a
            // channel twice as wide (its maximum at the free-slip wall); between
            // two, a plug.
            let walls = p.boundary_y == BOUNDARY_Y_WALLS;
            let slip = [p.slip_bottom != 0, p.slip_top != 0];
            let grad = developed_gradient(p, u);
            let io = p.boundary_x == BOUNDARY_X_INLET_OUTLET;
            for y in 0..ny {
                let yc = y as f64 + 0.5;
                let ux = match (walls, slip) {
                    (true, [false, false]) => u.u_max_lb * 4.0 * yc * (h - yc) / (h * h),
                    (true, [false, true]) => u.u_max_lb * yc * (2.0 * h - yc) / (h * h),
                    (true, [true, false]) => u.u_max_lb * (h - yc) * (h + yc) / (h * h),
                    _ => u.u_mean_lb,
                };
                for x in 0..nx {
                    let c = y * nx + x;
                    vel[2 * c] = ux;
                    if io {
                        rho[c] = 1.0 + grad * (nx as f64 - 1.0 - x as f64);
                    }
                }
            }
        }
        Initial::TaylorGreen => {
            // u = U (-cos kx sin ky, sin kx cos ky) scaled to the box; p from the exact solution.
            let (kx, ky) = (
                2.0 * std::f64::consts::PI / nx as f64,
                2.0 * std::f64::consts::PI / ny as f64,
            );
            let u0 = u.u_mean_lb;
            for y in 0..ny {
                for x in 0..nx {
                    let (xc, yc) = (x as f64 + 0.5, y as f64 + 0.5);
                    let c = y * nx + x;
                    vel[2 * c] = -u0 * (ky / kx).sqrt() * (kx * xc).cos() * (ky * yc).sin();
                    vel[2 * c + 1] = u0 * (kx / ky).sqrt() * (kx * xc).sin() * (ky * yc).cos();
                    let pr = -0.25
                        * u0
                        * u0
                        * ((ky / kx) * (2.0 * kx * xc).cos() + (kx / ky) * (2.0 * ky * yc).cos());
                    rho[c] = 1.0 + 3.0 * pr;
                }
            }
        }
        Initial::Shear => {
            let (ub, ut) = (p.u_wall_bottom, p.u_wall_top);
            for y in 0..ny {
                let s = (y as f64 + 0.5) / h;
                for x in 0..nx {
                    vel[2 * (y * nx + x)] = ub + (ut - ub) * s;
                }
            }
        }
        Initial::From(path) => {
            let (fnx, fny, r, v) = crate::output::read_fields(path)
                .with_context(|| format!("numerical.initial: reading {}", path.display()))?;
            if (fnx, fny) != (nx, ny) {
                return Err(invalid(
                    "numerical.initial",
                    path.display(),
                    format!("holds a {fnx} x {fny} lattice; this case needs {nx} x {ny}"),
                )
                .into());
            }
            for c in 0..n {
                rho[c] = r[c] / u.rho;
                vel[2 * c] = u.velocity_lb(v[2 * c]);
                vel[2 * c + 1] = u.velocity_lb(v[2 * c + 1]);
            }
        }
    }
    Ok((rho, vel))
}

/// [`initial_fields`] on the 3D lattice: rest, the developed profile of the
/// section (plane channel or duct, `crate::developed`), the linear shear between
/// moving y walls, the 3D Taylor-Green vortex, or an earlier 3D run's fields.
fn initial_fields_3d(case: &Case, u: &Units, p: &LbmParams) -> Result<(Vec<f64>, Vec<f64>)> {
    let (nx, ny, nz) = (u.nx, u.ny, u.nz);
    let n = nx * ny * nz;
    let mut rho = vec![1.0; n];
    let mut vel = vec![0.0; 3 * n];
    // u_x(y, z), the same in every column along x
    let mut column = |ux: &dyn Fn(f64, f64) -> f64| {
        for z in 0..nz {
            for y in 0..ny {
                let v = ux(y as f64 + 0.5, z as f64 + 0.5);
                for x in 0..nx {
                    vel[3 * ((z * ny + y) * nx + x)] = v;
                }
            }
        }
    };
    match &case.numerical.initial {
        Initial::Rest => {}
        Initial::Poiseuille => {
            match u.section {
                crate::developed::Section::Open => column(&|_, _| u.u_mean_lb),
                s => column(&|y, z| u.u_max_lb * s.shape(y, z)),
            }
            // with an outlet, the developed flow's linear pressure
            if p.boundary_x == BOUNDARY_X_INLET_OUTLET {
                let grad = developed_gradient(p, u);
                for (c, r) in rho.iter_mut().enumerate() {
                    *r = 1.0 + grad * (nx as f64 - 1.0 - (c % nx) as f64);
                }
            }
        }
        Initial::Shear => {
            let (ub, ut) = (p.u_wall_bottom, p.u_wall_top);
            column(&|y, _| ub + (ut - ub) * y / ny as f64);
        }
        Initial::TaylorGreen => {
            // the classic 3D vortex u = U (sin kx cos ky cos kz, -(kx/ky) cos kx
            // sin ky cos kz, 0) (divergence free on any box), with the initial
            // pressure p = U^2/16 (cos 2kx + (kx/ky)^2 cos 2ky)(cos 2kz + 2), exact on a cube
            let k = |m: usize| 2.0 * std::f64::consts::PI / m as f64;
            let (kx, ky, kz) = (k(nx), k(ny), k(nz));
            let u0 = u.u_mean_lb;
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let (a, b, c) = (
                            kx * (x as f64 + 0.5),
                            ky * (y as f64 + 0.5),
                            kz * (z as f64 + 0.5),
                        );
                        let i = (z * ny + y) * nx + x;
                        vel[3 * i] = u0 * a.sin() * b.cos() * c.cos();
                        vel[3 * i + 1] = -u0 * (kx / ky) * a.cos() * b.sin() * c.cos();
                        let pr = u0 * u0 / 16.0
                            * ((2.0 * a).cos() + (kx / ky).powi(2) * (2.0 * b).cos())
                            * ((2.0 * c).cos() + 2.0);
                        rho[i] = 1.0 + 3.0 * pr;
                    }
                }
            }
        }
        Initial::From(path) => {
            let fr = crate::output::read_fields3(path)
                .with_context(|| format!("numerical.initial: reading {}", path.display()))?;
            if fr.dims != [nx, ny, nz] {
                return Err(invalid(
                    "numerical.initial",
                    path.display(),
                    format!(
                        "holds a {} x {} x {} lattice; this case needs {nx} x {ny} x {nz}",
                        fr.dims[0], fr.dims[1], fr.dims[2]
                    ),
                )
                .into());
            }
            for c in 0..n {
                rho[c] = fr.rho[c] / u.rho;
                for k in 0..3 {
                    vel[3 * c + k] = u.velocity_lb(fr.u[3 * c + k]);
                }
            }
        }
    }
    Ok((rho, vel))
}

/// Equilibrium populations of the fields, SoA. The Guo velocity shift is undone
/// so that the first step's moments reproduce `vel`.
pub fn equilibrium(p: &LbmParams, rho: &[f64], vel: &[f64]) -> Vec<f64> {
    if crate::engine::is_3d(p) {
        let n = rho.len();
        let force = [p.force_x, p.force_y, p.force_z];
        let mut f = vec![0.0; crate::lattice3::Q3 * n];
        for c in 0..n {
            let v = [0, 1, 2].map(|k| vel[3 * c + k] - 0.5 * force[k] / rho[c]);
            for i in 0..crate::lattice3::Q3 {
                f[i * n + c] = crate::lattice3::feq3(i, rho[c], v);
            }
        }
        return f;
    }
    let n = rho.len();
    let mut f = vec![0.0; Q * n];
    for c in 0..n {
        let ux = vel[2 * c] - 0.5 * p.force_x / rho[c];
        let uy = vel[2 * c + 1] - 0.5 * p.force_y / rho[c];
        for i in 0..Q {
            f[i * n + c] = feq(i, rho[c], ux, uy);
        }
    }
    f
}

/// The solid-fraction method of a case.
pub fn fraction_method(spec: &crate::case::ParticlesSpec) -> SolidFractionMethod {
    match spec.fraction_method {
        FractionMethod::Polygon => SolidFractionMethod::Polygon {
            sides: spec.polygon_sides,
        },
        FractionMethod::Exact => SolidFractionMethod::Exact,
        FractionMethod::Supersample => SolidFractionMethod::Supersample { n: spec.subsamples },
    }
}

/// Radius (lattice units) and density (relative to the fluid's) of each drawn
/// particle, in the order they are placed: one size (`diameter`, `density`),
/// the `classes` in their shares (largest remainder) shuffled, or diameters
/// from the `size_distribution`. `count` fixes their number; `volume_fraction`
/// the solid area they fill of the region (for one size or classes, the count
/// whose expected area is nearest it; for a distribution, drawing until the
/// area is nearest it). A generator of its own (seed from `seed`) draws them,
/// so the positions of one size are those of before.
pub fn drawn_sizes(
    spec: &crate::case::ParticlesSpec,
    case: &Case,
    u: &Units,
) -> Result<Vec<(f64, f64)>, CaseError> {
    drawn_sizes_in(spec, case, u, region_area(spec, case, u), 2)
}

/// [`drawn_sizes`] of disks (`dims` 2) or spheres (3) in a region of `area`
/// cells (its volume for spheres): the fractions and the size measure are
/// the region's and the particles' areas or volumes.
pub fn drawn_sizes_in(
    spec: &crate::case::ParticlesSpec,
    case: &Case,
    u: &Units,
    area: f64,
    dims: usize,
) -> Result<Vec<(f64, f64)>, CaseError> {
    use std::f64::consts::PI;
    let rho_f = case.physical.density;
    let r_of = |d: f64| 0.5 * d / u.dx;
    // a particle's area (disks) or volume (spheres), cells
    let size = |r: f64| {
        if dims == 3 {
            4.0 / 3.0 * PI * r * r * r
        } else {
            PI * r * r
        }
    };
    let (things, measure) = if dims == 3 {
        ("spheres", "volume")
    } else {
        ("disks", "area")
    };
    let mut rng = seed::SplitMix64(spec.seed ^ SIZE_STREAM);
    // more disks than the region holds side by side is refused before anything
    // is allocated for them
    if let Some(c) = spec.count {
        let smallest = spec
            .size_distribution
            .as_ref()
            .map(|sd| sd.min)
            .or_else(|| spec.classes.iter().map(|k| k.diameter).reduce(f64::min))
            .unwrap_or(spec.diameter);
        let r = r_of(smallest);
        if c as f64 * size(r) > area {
            return Err(invalid(
                "particles.count",
                c,
                format!(
                    "{things} of diameter {} m (at the smallest) would fill more than the {measure} of the region they are drawn in ({area:.0} cells)",
                    num(smallest)
                ),
            ));
        }
    }
    if let Some(sd) = &spec.size_distribution {
        let (mu, sigma) = (sd.median.ln(), sd.gsd.ln());
        let mut draw = || -> Result<f64, CaseError> {
            for _ in 0..1_000_000 {
                // Box-Muller
                let (a, b) = (rng.uniform(), rng.uniform());
                let z = (-2.0 * (1.0 - a).ln()).sqrt() * (2.0 * PI * b).cos();
                let d = (mu + sigma * z).exp();
                if (sd.min..=sd.max).contains(&d) {
                    return Ok(d);
                }
            }
            Err(invalid(
                "particles.size_distribution",
                format!("min {}, max {}", num(sd.min), num(sd.max)),
                "hold almost none of the distribution (no diameter in 1e6 draws fell inside): widen them",
            ))
        };
        let rho = spec.density / rho_f;
        let mut out = Vec::new();
        match (spec.count, spec.volume_fraction) {
            (Some(c), _) => {
                for _ in 0..c {
                    out.push((r_of(draw()?), rho));
                }
            }
            (_, Some(phi)) => {
                let target = phi * area;
                let mut filled = 0.0;
                while filled < target {
                    let r = r_of(draw()?);
                    let a = size(r);
                    // the particle that would overshoot by more than it fills is left out
                    if filled + a - target > target - filled {
                        break;
                    }
                    out.push((r, rho));
                    filled += a;
                }
            }
            _ => {}
        }
        return Ok(out);
    }
    let classes: Vec<(f64, f64, f64)> = if spec.classes.is_empty() {
        vec![(r_of(spec.diameter), spec.density / rho_f, 1.0)]
    } else {
        spec.classes
            .iter()
            .map(|c| {
                (
                    r_of(c.diameter),
                    c.density.unwrap_or(spec.density) / rho_f,
                    c.fraction,
                )
            })
            .collect()
    };
    let total = match (spec.count, spec.volume_fraction) {
        (Some(c), _) => c,
        (_, Some(phi)) => {
            let mean: f64 = classes.iter().map(|&(r, _, f)| f * size(r)).sum();
            (phi * area / mean).round() as usize
        }
        _ => 0,
    };
    // shares by the largest remainder: the counts sum to `total`
    let ideal: Vec<f64> = classes.iter().map(|c| c.2 * total as f64).collect();
    let mut counts: Vec<usize> = ideal.iter().map(|x| x.floor() as usize).collect();
    let mut order: Vec<usize> = (0..classes.len()).collect();
    order.sort_by(|&a, &b| (ideal[b] - ideal[b].floor()).total_cmp(&(ideal[a] - ideal[a].floor())));
    let short = total.saturating_sub(counts.iter().sum::<usize>());
    for &k in order.iter().take(short) {
        counts[k] += 1;
    }
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (c, &n) in classes.iter().zip(&counts) {
        out.extend(std::iter::repeat_n((c.0, c.1), n));
    }
    if classes.len() > 1 {
        // Fisher-Yates: the classes mixed over the region
        for k in (1..out.len()).rev() {
            let j = (rng.next_u64() % (k as u64 + 1)) as usize;
            out.swap(k, j);
        }
    }
    Ok(out)
}

/// Mixed into `particles.seed` for the generator of the drawn sizes.
const SIZE_STREAM: u64 = 0x5123_D15C_0000_0001;

/// The area (lattice units) of the region particles are drawn in:
/// `region_x` times `region_y`, by default the whole channel.
pub fn region_area(spec: &crate::case::ParticlesSpec, case: &Case, u: &Units) -> f64 {
    let rx = spec.region_x.unwrap_or([0.0, case.physical.length]);
    let ry = spec.region_y.unwrap_or([0.0, u.ny as f64 * u.dx]);
    (rx[1] - rx[0]) * (ry[1] - ry[0]) / (u.dx * u.dx)
}

/// A drawn region (m), `given` or else [0, `bound`]: refused under `key`
/// unless 0 <= lo < hi <= `bound` (`what` names the bound in the message).
fn checked_region(
    given: Option<[f64; 2]>,
    bound: f64,
    key: &str,
    what: &str,
) -> Result<[f64; 2], CaseError> {
    let r = given.unwrap_or([0.0, bound]);
    if !(r[0] >= 0.0 && r[1] <= bound && r[0] < r[1]) {
        return Err(invalid(
            key,
            format!("{r:?}"),
            format!("must satisfy {what} = {}", num(bound)),
        ));
    }
    Ok(r)
}

/// `particles.region_x` (m), by default the channel's length.
fn drawn_region_x(spec: &crate::case::ParticlesSpec, case: &Case) -> Result<[f64; 2], CaseError> {
    checked_region(
        spec.region_x,
        case.physical.length,
        "particles.region_x",
        "0 <= x0 < x1 <= physical.length",
    )
}

/// `particles.region_y` (m), by default the channel's width.
fn drawn_region_y(spec: &crate::case::ParticlesSpec, u: &Units) -> Result<[f64; 2], CaseError> {
    checked_region(
        spec.region_y,
        u.ny as f64 * u.dx,
        "particles.region_y",
        "0 <= y0 < y1 <= the channel's width",
    )
}

/// The centres (lattice units) of the drawn particles of radii `radii`: the
/// region of `region_x`, `region_y` and `wall_margin`, placed by `placement`.
fn drawn_centres(
    spec: &crate::case::ParticlesSpec,
    case: &Case,
    u: &Units,
    radii: &[f64],
) -> Result<Vec<[f64; 2]>, CaseError> {
    let count = radii.len();
    let r = radii.iter().copied().fold(0.0, f64::max);
    let (nx, ny) = (u.nx as f64, u.ny as f64);
    let rx = spec.region_x.unwrap_or([0.0, case.physical.length]);
    let ry = drawn_region_y(spec, u)?;
    let margin = spec.wall_margin.map_or(0.5, |m| m / u.dx);
    let (y0, y1) = (ry[0] / u.dx, ry[1] / u.dx);
    let (y0, y1) = (y0.max(margin), y1.min(ny - margin));
    let (x0, x1) = (rx[0] / u.dx, rx[1] / u.dx);
    let key = if spec.count.is_some() {
        "particles.count"
    } else {
        "particles.volume_fraction"
    };
    let value = spec.count.map_or_else(
        || num(spec.volume_fraction.unwrap_or(0.0)),
        |c| c.to_string(),
    );
    if y1 - y0 < 2.0 * r || x1 - x0 < 2.0 * r {
        return Err(invalid(
            "particles.wall_margin",
            num(spec.wall_margin.unwrap_or(0.5 * u.dx)),
            format!(
                "leaves a region of {:.2} x {:.2} cells, narrower than a disk ({:.2} cells)",
                x1 - x0,
                y1 - y0,
                2.0 * r
            ),
        ));
    }
    match spec.placement {
        Placement::Lattice => {
            let gap = spec.gap.map_or(1.0, |g| g / u.dx);
            seed::jittered_lattice(radii, [x0, x1, y0, y1], gap, spec.randomness, spec.seed)
                .map_err(|m| invalid(key, value, m))
        }
        Placement::Random => {
            let periodic_x = case.numerical.boundary_x == BoundaryX::Periodic;
            // the region spans the periodic length: x wraps
            let wrap = (periodic_x && x0 <= 0.0 && x1 >= nx).then_some(nx);
            let reg = seed::Region {
                x0,
                x1,
                y0,
                y1,
                gap: spec.gap.map_or(0.0, |g| g / u.dx),
                wrap,
            };
            seed::random_sequential(radii, reg, spec.seed).map_err(|(placed, attempts)| {
                let area = region_area(spec, case, u);
                let disk = |k: &[f64]| k.iter().map(|r| std::f64::consts::PI * r * r).sum::<f64>();
                invalid(
                    key,
                    value,
                    format!(
                        "random sequential addition placed {placed} of {count} disks (area fraction {:.3} of the region, \
                         target {:.3}) in {attempts} attempts: random packings of equal disks jam near {} \
                         (Hinrichsen, Feder & Jossang 1986), less with a gap or a margin; lower the fraction, \
                         or use particles.placement = \"lattice\"",
                        disk(&radii[..placed]) / area,
                        disk(radii) / area,
                        seed::RSA_JAMMING
                    ),
                )
            })
        }
    }
}

/// Refuses size classes or a distribution without drawn particles to size.
fn sizes_drawn_ones(spec: &crate::case::ParticlesSpec) -> Result<(), CaseError> {
    if (!spec.classes.is_empty() || spec.size_distribution.is_some())
        && spec.count.is_none()
        && spec.volume_fraction.is_none()
    {
        return Err(invalid(
            if spec.classes.is_empty() {
                "particles.size_distribution"
            } else {
                "particles.classes"
            },
            "given without drawn particles",
            "sizes the drawn particles: give particles.count or particles.volume_fraction",
        ));
    }
    Ok(())
}

/// Refuses a particle size PSC cannot resolve (a radius below 1 cell) and
/// warns below 2 cells.
fn resolved(spec: &crate::case::ParticlesSpec, u: &Units) -> Result<(), CaseError> {
    let mut sizes: Vec<(String, f64)> = vec![("particles.diameter".into(), spec.diameter)];
    for (k, c) in spec.classes.iter().enumerate() {
        sizes.push((format!("particles.classes[{k}].diameter"), c.diameter));
    }
    if let Some(sd) = &spec.size_distribution {
        sizes.push(("particles.size_distribution.min".into(), sd.min));
    }
    for (k, pp) in spec.placed.iter().enumerate() {
        if let Some(d) = pp.diameter {
            sizes.push((format!("particles.placed[{k}].diameter"), d));
        }
    }
    for (key, d) in sizes {
        let cells = d / u.dx;
        if cells < 2.0 {
            return Err(invalid(
                &key,
                d,
                format!(
                    "is {cells:.2} cells; PSC resolves nothing below a radius of 1 cell (2 or more recommended): raise numerical.cells_across",
                ),
            ));
        }
        if cells < 4.0 {
            tracing::warn!(
                "{key} = {d} m is {cells:.2} cells: below a radius of 2 cells PSC forces are inaccurate"
            );
        }
    }
    Ok(())
}

/// Particles of a case, in lattice units, with velocities a fraction of the local
/// fluid velocity. `vel` is the fluid velocity they are inserted into.
/// Without `vel` (`check`, before anything large is allocated) the particles
/// start at rest; everything else, the validation included, is the same.
pub fn particles(
    case: &Case,
    u: &Units,
    vel: Option<&[f64]>,
) -> Result<Option<ParticleInit>, CaseError> {
    let Some(spec) = case.particles.as_ref().filter(|_| !case.is_3d()) else {
        return Ok(None);
    };
    let (nx, ny) = (u.nx, u.ny);
    let r = 0.5 * spec.diameter / u.dx;
    resolved(spec, u)?;
    sizes_drawn_ones(spec)?;
    let density = spec.density / case.physical.density;
    let periodic_x = case.numerical.boundary_x == BoundaryX::Periodic;
    let mut p = Particles::default();
    drawn_region_x(spec, case)?;
    let drawn = drawn_sizes(spec, case, u)?;
    let count = drawn.len();
    if count > 0 {
        let radii: Vec<f64> = drawn.iter().map(|s| s.0).collect();
        for (c, (r, rho)) in drawn_centres(spec, case, u, &radii)?.into_iter().zip(drawn) {
            p.push(c, [0.0; 2], 0.0, r, rho, Motion::Free);
        }
    }
    for (k, pp) in spec.placed.iter().enumerate() {
        let r = 0.5 * pp.diameter.unwrap_or(spec.diameter) / u.dx;
        let density = pp.density.map_or(density, |d| d / case.physical.density);
        let x = [pp.x[0] / u.dx, pp.x[1] / u.dx];
        let key = format!("particles.placed[{k}].x");
        if !(x[1] - r >= 0.0 && x[1] + r <= ny as f64) {
            return Err(invalid(
                &key,
                format!("{:?}", pp.x),
                format!(
                    "the disk (radius {} m) must lie inside the channel, y in [r, width - r]",
                    r * u.dx
                ),
            ));
        }
        if !(periodic_x || x[0] - r >= 0.0 && x[0] + r <= nx as f64) {
            return Err(invalid(
                &key,
                format!("{:?}", pp.x),
                "the disk must lie inside the domain, x in [r, length - r]",
            ));
        }
        if periodic_x && !(x[0] >= 0.0 && x[0] < nx as f64) {
            return Err(invalid(
                &key,
                format!("{:?}", pp.x),
                "x must lie in [0, length)",
            ));
        }
        let v = [u.velocity_lb(pp.v_at(0)), u.velocity_lb(pp.v_at(1))];
        let omega = pp.omega.z() * u.dt;
        let motion = match pp.motion.as_str() {
            "fixed" => Motion::Fixed,
            "prescribed" => Motion::Prescribed { v, omega },
            "rotating" => Motion::Rotating,
            _ => Motion::Free,
        };
        // a held centre has no velocity, even in the first PSC step
        let v = if motion == Motion::Rotating {
            [0.0; 2]
        } else {
            v
        };
        p.push(x, v, omega, r, density, motion);
    }
    // no overlaps at insertion: the placed particles against every other (the
    // drawn ones keep their gap by construction, tested in particles::seed)
    for i in count..p.len() {
        for j in 0..i {
            let mut dx = p.x[i][0] - p.x[j][0];
            if periodic_x {
                dx -= nx as f64 * (dx / nx as f64).round();
            }
            let dy = p.x[i][1] - p.x[j][1];
            if (dx * dx + dy * dy).sqrt() < p.radius[i] + p.radius[j] {
                return Err(invalid(
                    "particles.placed",
                    format!(
                        "particles {j} and {i} at {:?} and {:?} (lattice units)",
                        p.x[j], p.x[i]
                    ),
                    "must not overlap at insertion",
                ));
            }
        }
    }
    // the drawn particles' velocity and spin where given
    if let Some(v) = &spec.initial_velocity {
        for k in 0..count {
            p.v[k] = [u.velocity_lb(v[0]), u.velocity_lb(v[1])];
        }
    }
    match spec.spin {
        Spin::Rate(w) => p.omega[..count].iter_mut().for_each(|o| *o = w * u.dt),
        Spin::Named(SpinFrom::Flow) => {
            if let Some(vel) = vel {
                let w = vorticity(vel, nx, ny, periodic_x);
                for k in 0..count {
                    let mut wk = [0.0];
                    drag::interpolate(&w, 1, nx, ny, periodic_x, p.x[k][0], p.x[k][1], &mut wk);
                    p.omega[k] = 0.5 * wk[0];
                }
            }
        }
        Spin::Named(SpinFrom::None) => {}
    }
    // initial velocity: a fraction of the local fluid velocity (the paper: 90 %)
    for k in 0..p.len() {
        let Some(vel) = vel else { break };
        if k < count && spec.initial_velocity.is_some() {
            continue;
        }
        if p.motion[k] == Motion::Free
            && spec
                .placed
                .get(k.wrapping_sub(count))
                .is_none_or(|pp| pp.v.is_empty())
        {
            let mut uf = [0.0; 2];
            drag::interpolate(vel, 2, nx, ny, periodic_x, p.x[k][0], p.x[k][1], &mut uf);
            p.v[k] = [
                spec.velocity_fraction * uf[0],
                spec.velocity_fraction * uf[1],
            ];
        }
    }
    let k = match (spec.stiffness, spec.stiffness_lattice) {
        (Some(k), _) => u.stiffness_lb(k),
        (_, Some(k)) => k,
        _ => 0.1,
    };
    contact_resolved(
        spec,
        (0..p.len()).map(|i| p.mass(i)),
        3.0,
        k,
        spec.coupling == Coupling::FourWay,
    )?;
    let dem = DemParams {
        stiffness: k,
        restitution: spec.restitution,
        tangential_stiffness: spec.tangential_ratio * k,
        friction: spec.friction,
        walls: spec.wall_contacts && case.numerical.boundary_y == BoundaryY::Walls,
        wall_velocity: [
            u.velocity_lb(case.physical.wall_velocity[0]),
            u.velocity_lb(case.physical.wall_velocity[1]),
        ],
        gravity: case.physical.gravity2().map(|g| u.acceleration_lb(g)),
        buoyancy: spec.buoyancy,
        skin: spec.skin * 2.0 * r,
        substeps: spec.substeps,
    };
    let model = ParticleModel {
        coupling: spec.coupling,
        method: fraction_method(spec),
        drag: spec.drag,
        drag_coefficient: spec.drag_coefficient,
        nu_lb: u.nu_lb,
        wrap_x: periodic_x || spec.recycle,
    };
    Ok(Some(ParticleInit {
        particles: p,
        model,
        dem,
        frozen_u: None,
        frozen_rho: None,
        dem_history: vec![],
    }))
}

/// Spheres of a case on the 3D lattice (`physical.depth`), in lattice units:
/// the 3D twin of [`particles`]. The drawn ones by random sequential addition
/// (`particles.placement` is the 2D lattice's) in `region_x` x `region_y` x
/// the depth, `wall_margin` from the walls of y and, when closed, z; their
/// velocity `velocity_fraction` of the fluid's at their centre (`vel`, 3 a
/// cell; at rest without it). The solid fraction by the tangent plane, or
/// `particles.fraction_method = "supersample"`.
pub fn spheres(
    case: &Case,
    u: &Units,
    vel: Option<&[f64]>,
) -> Result<Option<crate::engine::SphereInit>, CaseError> {
    use crate::particles::dem3::{Dem3Params, Motion3, Spheres};
    use crate::particles::sphere::SphereFractionMethod;
    use std::f64::consts::PI;
    let Some(spec) = case.particles.as_ref().filter(|_| case.is_3d()) else {
        return Ok(None);
    };
    resolved(spec, u)?;
    sizes_drawn_ones(spec)?;
    let n = [u.nx as f64, u.ny as f64, u.nz as f64];
    let walls_z = case.numerical.boundary_z == BoundaryZ::Walls;
    let closed = [
        false,
        case.numerical.boundary_y == BoundaryY::Walls,
        walls_z,
    ];
    let r = 0.5 * spec.diameter / u.dx;
    // the mapping lists a sphere's box once along a periodic axis only if the
    // box (2 r + 3 cells at most) fits in it; a walled axis holds it whole
    let fits = |key: &str, d: f64, rk: f64| -> Result<(), CaseError> {
        match (0..3).find(|&a| !closed[a] && 2.0 * rk + 3.0 > n[a]) {
            Some(a) => Err(invalid(
                key,
                num(d),
                format!(
                    "a sphere of {:.1} cells is too wide for the {} axis of {} cells: along an axis without walls a sphere's box (its diameter and 3 cells) must fit, a diameter of at most {} m",
                    2.0 * rk,
                    ["x", "y", "z"][a],
                    n[a],
                    num((n[a] - 3.0) * u.dx)
                ),
            )),
            None => Ok(()),
        }
    };
    if spec.count.is_some_and(|c| c > 0) || spec.volume_fraction.is_some_and(|v| v > 0.0) {
        match (&spec.size_distribution, spec.classes.is_empty()) {
            (Some(sd), _) => fits(
                "particles.size_distribution.max",
                sd.max,
                0.5 * sd.max / u.dx,
            )?,
            (None, false) => {
                for (k, c) in spec.classes.iter().enumerate() {
                    let key = format!("particles.classes[{k}].diameter");
                    fits(&key, c.diameter, 0.5 * c.diameter / u.dx)?;
                }
            }
            (None, true) => fits("particles.diameter", spec.diameter, r)?,
        }
    }
    let density = spec.density / case.physical.density;
    let rx = drawn_region_x(spec, case)?;
    let ry = drawn_region_y(spec, u)?;
    let margin = spec.wall_margin.map_or(0.5, |m| m / u.dx);
    let lo = [rx[0] / u.dx, ry[0] / u.dx, 0.0];
    let hi = [rx[1] / u.dx, ry[1] / u.dx, n[2]];
    let lo: [f64; 3] = std::array::from_fn(|a| if closed[a] { lo[a].max(margin) } else { lo[a] });
    let hi: [f64; 3] = std::array::from_fn(|a| {
        if closed[a] {
            hi[a].min(n[a] - margin)
        } else {
            hi[a]
        }
    });
    let volume = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
    // one size, the classes or the distribution (drawn_sizes_in)
    let drawn = drawn_sizes_in(spec, case, u, volume.max(0.0), 3)?;
    let count = drawn.len();
    let radii: Vec<f64> = drawn.iter().map(|d| d.0).collect();
    let rmax = radii.iter().copied().fold(0.0, f64::max);
    let filled: f64 = radii.iter().map(|r| 4.0 / 3.0 * PI * r.powi(3)).sum();
    let (key, value) = match spec.count {
        Some(c) => ("particles.count", c.to_string()),
        None => (
            "particles.volume_fraction",
            num(spec.volume_fraction.unwrap_or(0.0)),
        ),
    };
    if count > 0 && (0..3).any(|a| hi[a] - lo[a] < 2.0 * rmax) {
        return Err(invalid(
            key,
            value,
            format!(
                "the region is {:.2} x {:.2} x {:.2} cells (after particles.wall_margin), narrower than a sphere ({:.2} cells)",
                hi[0] - lo[0],
                hi[1] - lo[1],
                hi[2] - lo[2],
                2.0 * rmax
            ),
        ));
    }
    let periodic_x = rx[0] <= 0.0 && rx[1] >= case.physical.length;
    let reg = seed::Region3 {
        lo,
        hi,
        gap: spec.gap.map_or(0.0, |g| g / u.dx),
        periodic: [periodic_x, false, !walls_z],
    };
    let centres = seed::random_sequential3(&radii, reg, spec.seed).map_err(|(placed, attempts)| {
        let part: f64 = radii[..placed].iter().map(|r| 4.0 / 3.0 * PI * r.powi(3)).sum();
        invalid(
            key,
            value.clone(),
            format!(
                "random sequential addition placed {placed} of {count} spheres (volume fraction {:.3} of the region, \
                 target {:.3}) in {attempts} attempts: random packings of equal spheres jam near {} \
                 (Cooper 1988), less with a gap or a margin; lower the fraction",
                part / volume,
                filled / volume,
                seed::RSA_JAMMING_3D
            ),
        )
    })?;
    let mut s = Spheres::default();
    for (c, (rk, dk)) in centres.into_iter().zip(drawn) {
        s.push(c, [0.0; 3], rk, dk, Motion3::Free);
    }
    for (k, pp) in spec.placed.iter().enumerate() {
        let rk = 0.5 * pp.diameter.unwrap_or(spec.diameter) / u.dx;
        match pp.diameter {
            Some(d) => fits(&format!("particles.placed[{k}].diameter"), d, rk)?,
            None => fits("particles.diameter", spec.diameter, rk)?,
        }
        let dk = pp.density.map_or(density, |d| d / case.physical.density);
        let x: [f64; 3] = std::array::from_fn(|a| pp.x[a] / u.dx);
        let inside = (0..3).all(|a| {
            if closed[a] {
                x[a] - rk >= 0.0 && x[a] + rk <= n[a]
            } else {
                x[a] >= 0.0 && x[a] < n[a]
            }
        });
        if !inside {
            return Err(invalid(
                &format!("particles.placed[{k}].x"),
                format!("{:?}", pp.x),
                format!(
                    "the sphere (radius {} m) must lie inside the box: its centre in [0, length) along the periodic axes, \
                     at least a radius from the walls",
                    num(rk * u.dx)
                ),
            ));
        }
        let v: [f64; 3] = std::array::from_fn(|a| u.velocity_lb(pp.v_at(a)));
        let omega = pp.omega.vector().map(|w| w * u.dt);
        let motion = match pp.motion.as_str() {
            "fixed" => Motion3::Fixed,
            "prescribed" => Motion3::Prescribed { v, omega },
            "rotating" => Motion3::Rotating,
            _ => Motion3::Free,
        };
        let v = if motion == Motion3::Rotating {
            [0.0; 3]
        } else {
            v
        };
        s.push(x, v, rk, dk, motion);
        let last = s.len() - 1;
        s.omega[last] = omega;
    }
    let d = crate::engine::sphere_domain(&lbm_params(case, u), spec.recycle);
    for i in count..s.len() {
        for j in 0..i {
            let m = d.separation(s.x[j], s.x[i]);
            if (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() < s.radius[i] + s.radius[j] {
                return Err(invalid(
                    "particles.placed",
                    format!(
                        "spheres {j} and {i} at {:?} and {:?} (lattice units)",
                        s.x[j], s.x[i]
                    ),
                    "must not overlap at insertion",
                ));
            }
        }
    }
    // the drawn spheres at particles.initial_velocity where given; they and the
    // placed ones given no velocity move with the fluid otherwise
    if let Some(v) = &spec.initial_velocity {
        for k in 0..count {
            s.v[k] = [
                u.velocity_lb(v[0]),
                u.velocity_lb(v[1]),
                u.velocity_lb(v[2]),
            ];
        }
    }
    // the drawn spheres' spin: a rate about z (counter-clockwise in x-y, as a
    // disk's), or half the fluid's vorticity at the centre
    let periodic = [
        case.numerical.boundary_x == BoundaryX::Periodic,
        case.numerical.boundary_y == BoundaryY::Periodic,
        case.numerical.boundary_z == BoundaryZ::Periodic,
    ];
    match spec.spin {
        Spin::Rate(w) => s.omega[..count]
            .iter_mut()
            .for_each(|o| *o = [0.0, 0.0, w * u.dt]),
        Spin::Named(SpinFrom::Flow) => {
            if let Some(vel) = vel {
                for k in 0..count {
                    let c = curl3(vel, [u.nx, u.ny, u.nz], periodic, s.x[k]);
                    s.omega[k] = c.map(|w| 0.5 * w);
                }
            }
        }
        Spin::Named(SpinFrom::None) => {}
    }
    if let Some(vel) = vel {
        for k in 0..s.len() {
            let given = if k < count {
                spec.initial_velocity.is_some()
            } else {
                !spec.placed[k - count].v.is_empty()
            };
            if s.motion[k] == Motion3::Free && !given {
                let uf = interpolate3(vel, [u.nx, u.ny, u.nz], s.x[k]);
                s.v[k] = uf.map(|c| spec.velocity_fraction * c);
            }
        }
    }
    let k = match (spec.stiffness, spec.stiffness_lattice) {
        (Some(k), _) => u.stiffness3_lb(k),
        (_, Some(k)) => k,
        _ => 0.1,
    };
    contact_resolved(
        spec,
        (0..s.len()).map(|i| s.mass(i)),
        3.5,
        k,
        spec.coupling == Coupling::FourWay,
    )?;
    let g = case.physical.gravity3();
    Ok(Some(crate::engine::SphereInit {
        spheres: s,
        coupling: spec.coupling,
        method: match spec.fraction_method {
            FractionMethod::Supersample => SphereFractionMethod::Supersample { n: spec.subsamples },
            _ => SphereFractionMethod::Plane,
        },
        dem: Dem3Params {
            stiffness: k,
            restitution: spec.restitution,
            tangential_stiffness: spec.tangential_ratio * k,
            friction: spec.friction,
            wall_velocity: case.physical.wall_velocity.map(|w| u.velocity_lb(w)),
            gravity: g.map(|g| u.acceleration_lb(g)),
            buoyancy: spec.buoyancy,
            skin: spec.skin * 2.0 * r,
            substeps: spec.substeps,
            walls: spec.wall_contacts,
        },
        dem_history: vec![],
        drag: crate::engine::SphereDrag {
            law: spec.drag,
            cd: spec.drag_coefficient,
            nu: u.nu_lb,
            frozen_u: None,
            frozen_rho: None,
        },
        recycle: spec.recycle,
    }))
}

/// A cell-centred field of 3 components a cell (interleaved) at `x` (lattice
/// units), trilinear between the centres, clamped to the outermost ones.
fn interpolate3(vel: &[f64], dims: [usize; 3], x: [f64; 3]) -> [f64; 3] {
    let idx = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
    trilinear(dims, x, |c| std::array::from_fn(|k| vel[3 * idx(c) + k]))
}

/// The curl of a cell-centred velocity field (`vel`, 3 per cell interleaved,
/// z slowest) at the point `x` (lattice units): at each of the eight cells
/// around it by central differences, or on the first and last layer of an axis
/// that is not periodic one-sided second-order ones (exact for a quadratic
/// field), as `vorticity` in 2D; then interpolated as `interpolate3`.
fn curl3(vel: &[f64], dims: [usize; 3], periodic: [bool; 3], x: [f64; 3]) -> [f64; 3] {
    let idx = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
    // d u_comp / d x_a at cell c (unit spacing)
    let d = |c: [usize; 3], a: usize, comp: usize| -> f64 {
        let at = |k: usize| {
            let mut q = c;
            q[a] = k;
            vel[3 * idx(q) + comp]
        };
        line_derivative(dims[a], c[a], periodic[a], &at)
    };
    trilinear(dims, x, |c| {
        [
            d(c, 1, 2) - d(c, 2, 1),
            d(c, 2, 0) - d(c, 0, 2),
            d(c, 0, 1) - d(c, 1, 0),
        ]
    })
}

/// A cell-centred vector field `at(cell)` trilinearly interpolated at the
/// point `x` (lattice units), clamped to the cell centres of each axis.
fn trilinear(dims: [usize; 3], x: [f64; 3], at: impl Fn([usize; 3]) -> [f64; 3]) -> [f64; 3] {
    let mut lo = [0usize; 3];
    let mut t = [0.0; 3];
    for a in 0..3 {
        let s = (x[a] - 0.5).clamp(0.0, (dims[a] - 1) as f64);
        lo[a] = (s.floor() as usize).min(dims[a].saturating_sub(2));
        t[a] = if dims[a] > 1 { s - lo[a] as f64 } else { 0.0 };
    }
    let mut out = [0.0; 3];
    for corner in 0..8 {
        let mut c = lo;
        let mut w = 1.0;
        for a in 0..3 {
            let up = corner >> a & 1 == 1;
            if up {
                c[a] = (c[a] + 1).min(dims[a] - 1);
            }
            w *= if up { t[a] } else { 1.0 - t[a] };
        }
        let v = at(c);
        for (k, o) in out.iter_mut().enumerate() {
            *o += w * v[k];
        }
    }
    out
}

/// The vorticity du_y/dx - du_x/dy of a cell-centred velocity field (`vel`, 2
/// per cell interleaved) at every cell: central differences inside, one-sided
/// second-order ones on the first and last rows and, unless x is periodic,
/// columns (exact for a quadratic field: Poiseuille flow's parabola).
pub fn vorticity(vel: &[f64], nx: usize, ny: usize, periodic_x: bool) -> Vec<f64> {
    let at = |i: usize, j: usize, c: usize| vel[2 * (j * nx + i) + c];
    let d = |n, k, wrap, g: &dyn Fn(usize) -> f64| line_derivative(n, k, wrap, g);
    let mut w = vec![0.0; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            let dvx = d(nx, i, periodic_x, &|ii| at(ii, j, 1));
            let duy = d(ny, j, false, &|jj| at(i, jj, 0));
            w[j * nx + i] = dvx - duy;
        }
    }
    w
}

/// d/ds of `g` along a line of `n` points at point `k` (unit spacing):
/// central differences, wrapped when `wrap`, else one-sided second-order ones
/// at the two ends (exact for a quadratic); 0 on lines of fewer than 3 points.
fn line_derivative(n: usize, k: usize, wrap: bool, g: &dyn Fn(usize) -> f64) -> f64 {
    if n < 3 {
        return 0.0;
    }
    if wrap {
        return 0.5 * (g((k + 1) % n) - g((k + n - 1) % n));
    }
    match k {
        0 => 0.5 * (-3.0 * g(0) + 4.0 * g(1) - g(2)),
        k if k == n - 1 => 0.5 * (3.0 * g(n - 1) - 4.0 * g(n - 2) + g(n - 3)),
        k => 0.5 * (g(k + 1) - g(k - 1)),
    }
}

/// Fewest DEM sub-steps a contact may last. Velocity Verlet on a linear spring
/// is stable for omega dt < 2, i.e. a contact (half a period, pi / omega) of
/// more than pi / 2 sub-steps; 5 keeps a margin and the energy error of a
/// collision at a few percent.
pub const MIN_CONTACT_SUBSTEPS: f64 = 5.0;

/// Refuses a spring too stiff for the DEM sub-step: the shortest contact, of
/// the lightest particle with a wall or (four-way) with its like (m_eff = m/2),
/// normal or tangential (a disk's tangential spring acts on 3 k_t / m, a
/// sphere's on 7/2 k_t / m: `rolling`), must last `MIN_CONTACT_SUBSTEPS`
/// sub-steps of 1 / `particles.substeps`.
fn contact_resolved(
    spec: &crate::case::ParticlesSpec,
    masses: impl Iterator<Item = f64>,
    rolling: f64,
    k: f64,
    pairs: bool,
) -> Result<(), CaseError> {
    let Some(m) = masses.reduce(f64::min) else {
        return Ok(());
    };
    let m_eff = if pairs { 0.5 * m } else { m };
    let k_eff = k.max(rolling * spec.tangential_ratio * k);
    let substeps = std::f64::consts::PI * (m_eff / k_eff).sqrt() * f64::from(spec.substeps);
    if substeps >= MIN_CONTACT_SUBSTEPS {
        return Ok(());
    }
    let (key, value) = match (spec.stiffness, spec.stiffness_lattice) {
        (Some(k), _) => ("particles.stiffness", k),
        (_, Some(k)) => ("particles.stiffness_lattice", k),
        _ => ("particles.stiffness_lattice", k),
    };
    Err(invalid(
        key,
        crate::case::num(value),
        format!(
            "makes a contact last {} DEM sub-steps (lattice stiffness {k:e}, lightest particle mass {m:e}); \
             at least {MIN_CONTACT_SUBSTEPS} are needed for a stable integration: lower the stiffness or raise particles.substeps = {}",
            crate::case::num(substeps),
            spec.substeps
        ),
    ))
}

/// The engine's starting point for a fresh run.
pub fn engine_init(case: &Case, u: &Units) -> Result<EngineInit> {
    let p = lbm_params(case, u);
    let (rho, vel) = initial_fields(case, u, &p)?;
    let mut parts = particles(case, u, Some(&vel))?;
    let mut spheres = spheres(case, u, Some(&vel))?;
    if let Some(pi) = parts.as_mut() {
        if pi.model.coupling == Coupling::OneWay {
            pi.frozen_u = Some(vel.clone());
            pi.frozen_rho = Some(rho.clone());
        }
    }
    if let Some(si) = spheres.as_mut() {
        if si.coupling == Coupling::OneWay {
            si.drag.frozen_u = Some(vel.clone());
            si.drag.frozen_rho = Some(rho.clone());
        }
    }
    Ok(EngineInit {
        spheres,
        f: equilibrium(&p, &rho, &vel),
        params: p,
        particles: parts,
    })
}
