//! Time series a run writes as it goes, one CSV row per sample, kept in memory
//! and rewritten atomically; on a restart the rows of the earlier run up to the
//! restart step are kept. Column names carry their units.
//!
//! - probes.csv (`output.probes_every`): cross-section mean pressure next to the
//!   inlet (x = 1) and the outlet (x = nx - 2) and their difference (with an
//!   inlet and outlet only), the centre-line velocity at each
//!   `output.profiles_at`.
//! - budget.csv (`output.budget_every`): the x-momentum budget of fluid plus
//!   particles over the whole lattice. In 2D every term is an x force on the
//!   channel's cross-section (force per unit depth over the height H, so Pa,
//!   comparable with `dp_pa`), every momentum one per unit depth over H (Pa s):
//!   - `fluid_momentum_pa_s`: sum over the cells of j_x (post-collision);
//!     `particle_momentum_pa_s`: sum of m v_x over the free particles;
//!   - `inlet_pa`, `outlet_pa`: what the inlet and the outlet put into the fluid
//!     (cpu::fluid::boundary_momentum), relative to the reference pressure
//!     (rho = 1, as `dp_pa`) on each end; `walls_pa`: what the fluid gives the
//!     walls (cpu::fluid::wall_force), both in the next step's pull;
//!   - `layer_pa`: what the absorbing layer put into the fluid this step
//!     (cpu::fluid::layer_momentum);
//!   - `body_pa`: the body force on fluid and particles (F per cell, solid part
//!     included, plus gravity on the free particles);
//!   - `hydrodynamic_pa`: the fluid's force on all particles (the fluid loses
//!     it); `held_pa`: its part on the fixed, prescribed and rotating particles,
//!     whose supports take it; `contacts_pa`: the walls' and the held particles'
//!     contact force on the free particles, from the DEM step's velocity change
//!     (m dv - F_h - body; contacts between free particles cancel);
//!     `hydro_inlet_pa`, `hydro_outlet_pa`: the part of `hydrodynamic_pa` on the
//!     particles that cover a cell of the inlet or the outlet column;
//!   - `dp_pa` (as in probes.csv) and `flux_inlet_pa`, `flux_outlet_pa`: the
//!     cross-section mean of rho u_x^2 at x = 1 and x = nx - 2.
//!
//!   Exactly, from one step to the next (rows every step; tests/budget.rs):
//!   d(P_f + P_p)/dt = inlet + outlet - walls (this row) + layer + body - held +
//!   contacts (the next row). Settled, time-averaged, the left side vanishes,
//!   and inlet + outlet = dp + flux_inlet - flux_outlet up to the viscous normal
//!   stress of the two sections: the pressure drop is the wall friction, fluid
//!   and particle, less what the layer gives, less the gain of momentum flux
//!   along the channel. With one-way coupling the fluid does not feel the drag
//!   (`hydrodynamic_pa`), so the sum does not close.
//!
//!   On the 3D lattice (spheres, or its fluid alone) the same terms are
//!   totals over the duct's whole cross-section (ny nz cells), not per unit
//!   depth: forces in N (`Units::force3`, as forces.csv of spheres) and
//!   momenta in N s, the columns `fluid_momentum_n_s`,
//!   `particle_momentum_n_s` (free spheres' m v_x), `inlet_n`, `outlet_n`
//!   (cpu::fluid3::boundary_momentum3, relative to the reference pressure
//!   on each end's ny nz cells), `walls_n` (the y and z walls, moving or
//!   not: cpu::fluid3::wall_force3), `body_n`, `hydrodynamic_n`, `held_n`,
//!   `contacts_n`, `hydro_inlet_n`, `hydro_outlet_n`, then `dp_pa`,
//!   `flux_inlet_pa` and `flux_outlet_pa`, cross-section means as in 2D
//!   (times the section's area ny nz dx^2 they compare with the forces).
//!   There is no layer column (the 3D lattice has no absorbing layer), and
//!   the budget closes without it: d(P_f + P_p)/dt = inlet + outlet - walls
//!   (this row) + body - held + contacts (the next row). On the rim of
//!   each end (its cells next to a wall) a population Zou-He replaces counts
//!   at that end, not as a bounce on the wall (`wall_force3`), so that each
//!   end reads as the momentum flux through its section (docs/VALIDATION.md,
//!   5.1a).
//! - forces.csv (`output.forces_every`): the x force each wall exerts on the
//!   fluid (N per metre of depth, summed along the wall; `cpu::fluid::wall_force`
//!   with the sign turned), the fluid's total force (N/m) and torque (N m/m) on
//!   the particles, and the particles' kinetic energy, translation plus
//!   rotation (J/m). With `output.particle_history`, particles.csv: each
//!   particle's position, velocity, spin, force and torque at the same steps.
//!   With `output.average_after = STEP`, profiles_mean.csv: u_x(y) and u_y(y)
//!   averaged over x and over the forces rows after STEP (written at each
//!   save; the count of rows averaged in its header comment). Of spheres (the
//!   3D lattice), the duct's cross-section: u_x, u_y and u_z averaged over x
//!   and over the same rows for each (y, z) cell, a row each, y fastest (the
//!   lattice's order of its cells); the header comment adds ny and nz.
//! - across.csv (`output.budget_every`, with particles): the particles across
//!   the channel in bands one largest diameter wide: count of centres, their
//!   area fraction (sum of pi r^2 of the centres in the band over the band's
//!   area), mean particle u_x, and the fluid's u_x over the band weighted by the
//!   fluid fraction 1 - B; their difference is the slip. Of spheres the bands
//!   run across y through the duct's whole depth, and `volume_fraction`
//!   takes the place of `area_fraction` (sum of 4/3 pi r^3 of the centres in
//!   the band over the band's volume); B is the spheres' solid fraction
//!   (`Engine::solid_fraction`, both engines).
use crate::engine::Engine;
use crate::lattice::{CX, Q};
use crate::lattice3::{CX3, Q3};
use crate::output;
use crate::params::BOUNDARY_X_INLET_OUTLET;
use crate::particles::dem::Motion;
use crate::particles::dem3::Motion3;
use crate::units::Units;
use anyhow::Result;
use std::path::{Path, PathBuf};

/// One CSV time series: header, rows in memory, written atomically.
struct CsvLog {
    path: PathBuf,
    text: String,
    unsaved: usize,
}

impl CsvLog {
    /// Opens `dir/name` with `header`; the rows of an existing file whose header
    /// is `header` or one of `older` (same columns) up to `start_step` are kept.
    fn open(dir: &Path, name: &str, header: &str, older: &[&str], start_step: u64) -> Self {
        let path = dir.join(name);
        let mut text = format!("{header}\n");
        if let Ok(old) = std::fs::read_to_string(&path) {
            let first = old.lines().next();
            if first.is_some_and(|f| f == header || older.contains(&f)) {
                for line in old.lines().skip(1) {
                    let s: Option<u64> = line.split(',').next().and_then(|v| v.parse().ok());
                    if s.is_some_and(|s| s <= start_step) {
                        text.push_str(line);
                        text.push('\n');
                    }
                }
            }
        }
        Self {
            path,
            text,
            unsaved: 0,
        }
    }

    fn push(&mut self, row: &str) {
        self.text.push_str(row);
        self.text.push('\n');
        self.unsaved += 1;
    }

    fn save(&mut self) -> Result<()> {
        if self.unsaved > 0 {
            output::write_atomic(&self.path, self.text.as_bytes())?;
            self.unsaved = 0;
        }
        Ok(())
    }
}

/// probes.csv (module doc).
pub struct Probes {
    log: CsvLog,
    /// With an inlet and outlet: the pressure columns.
    pressures: bool,
    /// The cells a row reads (see `Probes::cells`).
    pub cells: Vec<u64>,
}

impl Probes {
    /// `pressures`: the case has an inlet and an outlet (else the pressure
    /// columns would mean nothing and are left out).
    pub fn open(
        dir: &Path,
        start_step: u64,
        u: &Units,
        xs: &[f64],
        pressures: bool,
    ) -> Result<Self> {
        // `unitless` is the header of earlier versions (same columns)
        let (mut header, mut unitless) = if pressures {
            (
                "step,time_s,p_inlet_pa,p_outlet_pa,dp_pa".to_string(),
                "step,time,p_inlet,p_outlet,dp".to_string(),
            )
        } else {
            ("step,time_s".to_string(), "step,time".to_string())
        };
        for k in 0..xs.len() {
            header.push_str(&format!(",u_centre_{k}_m_per_s"));
            unitless.push_str(&format!(",u_centre_{k}"));
        }
        Ok(Self {
            log: CsvLog::open(dir, "probes.csv", &header, &[&unitless], start_step),
            pressures,
            cells: Self::cells(u, xs),
        })
    }

    /// The cells a probe row reads: the cross-sections next to the inlet (x = 1)
    /// and the outlet (x = nx - 2), then the centre-line cell of each requested
    /// cross-section (on the 3D lattice, at mid-depth nz / 2).
    fn cells(u: &Units, xs: &[f64]) -> Vec<u64> {
        let (nx, ny, nz) = (u.nx, u.ny, u.nz);
        let plane = (nz / 2) * nx * ny;
        let column = move |x: usize| (0..ny * nz).map(move |r| (r * nx + x) as u64);
        let centre = xs.iter().map(|&x| {
            let col = ((x / u.dx - 0.5).round().max(0.0) as usize).min(nx - 1);
            (plane + (ny / 2) * nx + col) as u64
        });
        column(1.min(nx - 1))
            .chain(column(nx.saturating_sub(2)))
            .chain(centre)
            .collect()
    }

    /// Cross-section mean pressure (Pa, relative to the reference density) next to
    /// the inlet and the outlet, and u on the centre line, from the values of
    /// `self.cells` (rho, ux, uy).
    pub fn record(&mut self, step: u64, u: &Units, values: &[[f64; 3]]) {
        let m = u.ny * u.nz;
        let mean_p =
            |col: &[[f64; 3]]| col.iter().map(|v| u.pressure(v[0])).sum::<f64>() / m as f64;
        let (pi, po) = (mean_p(&values[..m]), mean_p(&values[m..2 * m]));
        let mut row = format!("{step},{:e}", step as f64 * u.dt);
        if self.pressures {
            row.push_str(&format!(",{pi:e},{po:e},{:e}", pi - po));
        }
        for v in &values[2 * m..] {
            row.push_str(&format!(",{:e}", u.velocity(v[1])));
        }
        self.log.push(&row);
    }

    pub fn unsaved(&self) -> usize {
        self.log.unsaved
    }

    pub fn save(&mut self) -> Result<()> {
        self.log.save()
    }
}

/// The body force on the free particles (lattice units): gravity times the
/// mass, or times the mass less the displaced fluid's (`particles.buoyancy`).
#[derive(Debug, Clone, Copy, Default)]
pub struct ParticleBody {
    pub gravity: [f64; 2],
    pub buoyancy: bool,
}

/// budget.csv and across.csv (module doc).
pub struct Budget {
    budget: CsvLog,
    across: CsvLog,
    body: ParticleBody,
    /// x velocity of each particle before this step's DEM step.
    before: Option<Vec<f64>>,
    /// Of the 3D lattice with an inlet: its u_x per row (y, z)
    /// (`developed::inlet_profile`, what the engines' pull reads), taken at
    /// the first row; empty otherwise.
    inlet3: Vec<f64>,
}

const BUDGET_HEADER: &str =
    "step,time_s,fluid_momentum_pa_s,particle_momentum_pa_s,inlet_pa,outlet_pa,\
walls_pa,layer_pa,body_pa,hydrodynamic_pa,held_pa,contacts_pa,hydro_inlet_pa,hydro_outlet_pa,dp_pa,\
flux_inlet_pa,flux_outlet_pa";
const ACROSS_HEADER: &str =
    "step,time_s,y_m,particles,area_fraction,particle_ux_m_per_s,fluid_ux_m_per_s";
/// The same logs of the 3D lattice: forces in N and momenta in N s over the
/// duct's whole cross-section, no layer (it has none), and the spheres'
/// volume fraction.
const BUDGET3_HEADER: &str =
    "step,time_s,fluid_momentum_n_s,particle_momentum_n_s,inlet_n,outlet_n,\
walls_n,body_n,hydrodynamic_n,held_n,contacts_n,hydro_inlet_n,hydro_outlet_n,dp_pa,\
flux_inlet_pa,flux_outlet_pa";
const ACROSS3_HEADER: &str =
    "step,time_s,y_m,particles,volume_fraction,particle_ux_m_per_s,fluid_ux_m_per_s";

/// What a budget row reads of one particle, disk or sphere (lattice units).
struct Share {
    /// The centre's x and y.
    x: f64,
    y: f64,
    radius: f64,
    /// pi r^2 of a disk, 4/3 pi r^3 of a sphere: what across.csv sums.
    size: f64,
    vx: f64,
    /// The hydrodynamic force's x component.
    fx: f64,
    /// Of a free one, its mass and what gravity pulls on (the mass, or the
    /// mass less the displaced fluid's); None: held.
    free: Option<(f64, f64)>,
}

impl Budget {
    /// `spheres`: the 3D lattice's logs (BUDGET3_HEADER, ACROSS3_HEADER), with
    /// spheres or of its fluid alone.
    pub fn open(dir: &Path, start_step: u64, body: ParticleBody, spheres: bool) -> Self {
        let (budget, across) = if spheres {
            (BUDGET3_HEADER, ACROSS3_HEADER)
        } else {
            (BUDGET_HEADER, ACROSS_HEADER)
        };
        Self {
            budget: CsvLog::open(dir, "budget.csv", budget, &[], start_step),
            across: CsvLog::open(dir, "across.csv", across, &[], start_step),
            body,
            before: None,
            inlet3: Vec::new(),
        }
    }

    /// Call before the DEM step of a step that ends in a row.
    pub fn before_dem(&mut self, engine: &mut dyn Engine) -> Result<()> {
        self.before = match engine.spheres()? {
            Some(s) => Some(s.v.iter().map(|v| v[0]).collect()),
            None => engine
                .particles()?
                .map(|p| p.v.iter().map(|v| v[0]).collect()),
        };
        Ok(())
    }

    /// What the rows read of the disks or the spheres as they are now.
    fn shares(&self, engine: &mut dyn Engine) -> Result<Option<Vec<Share>>> {
        use std::f64::consts::PI;
        let buoyancy = self.body.buoyancy;
        if let Some(s) = engine.spheres()? {
            return Ok(Some(
                (0..s.len())
                    .map(|k| {
                        let r = s.radius[k];
                        let size = 4.0 / 3.0 * PI * r.powi(3);
                        let m = s.mass(k);
                        let weight = if buoyancy {
                            (s.density[k] - 1.0) * size
                        } else {
                            m
                        };
                        Share {
                            x: s.x[k][0],
                            y: s.x[k][1],
                            radius: r,
                            size,
                            vx: s.v[k][0],
                            fx: s.force[k][0],
                            free: (s.motion[k] == Motion3::Free).then_some((m, weight)),
                        }
                    })
                    .collect(),
            ));
        }
        Ok(engine.particles()?.map(|p| {
            (0..p.len())
                .map(|k| {
                    let r = p.radius[k];
                    let m = p.mass(k);
                    let weight = if buoyancy {
                        (p.density[k] - 1.0) * PI * r * r
                    } else {
                        m
                    };
                    Share {
                        x: p.x[k][0],
                        y: p.x[k][1],
                        radius: r,
                        size: PI * r * r,
                        vx: p.v[k][0],
                        fx: p.force[k][0],
                        free: matches!(p.motion[k], Motion::Free).then_some((m, weight)),
                    }
                })
                .collect()
        }))
    }

    /// The rows of the step just done (after `before_dem` when the particles
    /// moved). On the 3D lattice (`spheres` below) the cross-section is the
    /// duct's ny nz cells and the terms are totals over it.
    pub fn record(&mut self, step: u64, engine: &mut dyn Engine, u: &Units) -> Result<()> {
        use crate::cpu::fluid::{boundary_momentum, layer_momentum, wall_force};
        use crate::cpu::fluid3::{boundary_momentum3, nz, wall_force3};
        let prm = *engine.params();
        let spheres = crate::engine::is_3d(&prm);
        let (nx, ny, nz) = (prm.nx as usize, prm.ny as usize, nz(&prm));
        // the rows along x, (y, z), and the cells, r nx + x
        let rows = ny * nz;
        let n = nx * rows;
        let (q, cx): (usize, &[i32]) = if spheres { (Q3, &CX3) } else { (Q, &CX) };
        let f = engine.f()?;
        // (rho, j_x) of every cell, once
        let cells: Vec<(f64, f64)> = (0..n)
            .map(|c| {
                let rho: f64 = (0..q).map(|i| f[i * n + c]).sum();
                let jx: f64 = (0..q).map(|i| cx[i] as f64 * f[i * n + c]).sum();
                (rho, jx)
            })
            .collect();
        let moments = |c: usize| cells[c];
        let fluid: f64 = cells.iter().map(|m| m.1).sum();
        let ([inlet, outlet], walls, layer) = if spheres {
            if prm.boundary_x == BOUNDARY_X_INLET_OUTLET && self.inlet3.is_empty() {
                self.inlet3 = crate::developed::inlet_profile(&prm);
            }
            let walls: f64 = wall_force3(&prm, &f).iter().sum();
            (boundary_momentum3(&prm, &f, &self.inlet3), walls, 0.0)
        } else {
            let walls: f64 = wall_force(&prm, &f).iter().sum();
            (boundary_momentum(&prm, &f), walls, layer_momentum(&prm, &f))
        };
        // relative to the reference pressure (rho = 1) on the two ends, which
        // cancels between them
        let reference = rows as f64 / 3.0;
        let (inlet, outlet) = (inlet - reference, outlet + reference);
        let mut body = prm.force_x * n as f64;
        // the sections next to the ends: pressure and momentum flux
        let section = |x: usize| {
            let (mut p, mut flux) = (0.0, 0.0);
            for r in 0..rows {
                let (rho, jx) = moments(r * nx + x);
                p += u.pressure(rho);
                flux += jx * jx / rho;
            }
            (p / rows as f64, flux / rows as f64)
        };
        let (p_in, flux_in) = section(1.min(nx - 1));
        let (p_out, flux_out) = section(nx.saturating_sub(2));
        let (mut particle, mut hydro, mut held, mut contacts) = (0.0, 0.0, 0.0, 0.0);
        let (mut hydro_in, mut hydro_out) = (0.0, 0.0);
        let moved = self.before.take();
        let shares = match moved {
            Some(_) => self.shares(engine)?,
            None => None,
        };
        if let (Some(p), Some(v0)) = (&shares, &moved) {
            let g = self.body.gravity[0];
            for (s, &v0) in p.iter().zip(v0) {
                let fx = s.fx;
                hydro += fx;
                if s.x - s.radius < 1.0 {
                    hydro_in += fx;
                }
                if s.x + s.radius > nx as f64 - 1.0 {
                    hydro_out += fx;
                }
                if let Some((m, weight)) = s.free {
                    particle += m * s.vx;
                    body += weight * g;
                    contacts += m * (s.vx - v0) - fx - weight * g;
                } else {
                    held += fx;
                }
            }
        }
        // lattice force (momentum) -> N (N s) on the 3D lattice; per unit
        // depth over the height H in 2D: Pa (Pa s)
        let force = |f_lb: f64| {
            if spheres {
                u.force3(f_lb)
            } else {
                u.force(f_lb) / (ny as f64 * u.dx)
            }
        };
        let momentum = |p_lb: f64| force(p_lb) * u.dt;
        let stress = u.rho * u.dx * u.dx / (u.dt * u.dt);
        let t = step as f64 * u.dt;
        let mut row = vec![
            momentum(fluid),
            momentum(particle),
            force(inlet),
            force(outlet),
            force(walls),
        ];
        if !spheres {
            row.push(force(layer));
        }
        row.extend([
            force(body),
            force(hydro),
            force(held),
            force(contacts),
            force(hydro_in),
            force(hydro_out),
            p_in - p_out,
            flux_in * stress,
            flux_out * stress,
        ]);
        let row = row
            .iter()
            .fold(format!("{step},{t:e}"), |s, v| s + &format!(",{v:e}"));
        self.budget.push(&row);
        if let Some(p) = shares.filter(|p| !p.is_empty()) {
            let b = engine.solid_fraction()?;
            let d = 2.0 * p.iter().map(|s| s.radius).fold(0.0, f64::max);
            let bands = ((ny as f64 / d.max(1.0)).floor() as usize).clamp(1, ny);
            let band_of =
                |y: f64| ((y / ny as f64 * bands as f64).floor().max(0.0) as usize).min(bands - 1);
            let mut count = vec![0usize; bands];
            let mut size = vec![0.0; bands];
            let mut vx = vec![0.0; bands];
            for s in &p {
                let j = band_of(s.y);
                count[j] += 1;
                size[j] += s.size;
                vx[j] += s.vx;
            }
            let (mut wu, mut w) = (vec![0.0; bands], vec![0.0; bands]);
            for r in 0..rows {
                let j = band_of((r % ny) as f64 + 0.5);
                for x in 0..nx {
                    let c = r * nx + x;
                    let (rho, jx) = moments(c);
                    let fluid_fraction = 1.0 - b[c].min(1.0);
                    wu[j] += fluid_fraction * jx / rho;
                    w[j] += fluid_fraction;
                }
            }
            for j in 0..bands {
                let (lo, hi) = (
                    (j * ny) as f64 / bands as f64,
                    ((j + 1) * ny) as f64 / bands as f64,
                );
                // the band's area (2D) or volume (nz cells deep)
                let band_size = (hi - lo) * nx as f64 * nz as f64;
                let pu = if count[j] > 0 {
                    vx[j] / count[j] as f64
                } else {
                    f64::NAN
                };
                let fu = if w[j] > 0.0 { wu[j] / w[j] } else { f64::NAN };
                self.across.push(&format!(
                    "{step},{t:e},{:e},{},{:e},{:e},{:e}",
                    u.length(0.5 * (lo + hi)),
                    count[j],
                    size[j] / band_size,
                    u.velocity(pu),
                    u.velocity(fu)
                ));
            }
        }
        Ok(())
    }

    pub fn unsaved(&self) -> usize {
        self.budget.unsaved
    }

    pub fn save(&mut self) -> Result<()> {
        self.budget.save()?;
        self.across.save()
    }
}

/// forces.csv, particles.csv and profiles_mean.csv (module doc).
pub struct Forces {
    forces: CsvLog,
    history: Option<CsvLog>,
    average_after: Option<u64>,
    /// Components of u: 2, or 3 of spheres.
    dims: usize,
    /// Sums over the averaged rows of u per cell of the cross-section (y; of
    /// spheres (y, z), y fastest), `dims` components each, and their count.
    sum: Vec<f64>,
    rows: u64,
    /// The last step averaged.
    through: u64,
    mean_path: PathBuf,
}

/// The columns of profiles_mean.csv.
const MEAN_HEADER: &str = "y_m,ux_m_per_s,uy_m_per_s";
/// Of spheres: a row per (y, z) of the duct's cross-section, y fastest.
const MEAN3_HEADER: &str = "y_m,z_m,ux_m_per_s,uy_m_per_s,uz_m_per_s";

/// (rows, means of u per cell of the cross-section in lattice units, `dims`
/// components each, last step, cells along x) of a profiles_mean.csv written
/// by `Forces::save` on a lattice of `dims` components (a 2D file does not
/// continue a 3D run, nor the reverse).
fn parse_mean(text: &str, dims: usize) -> Option<(u64, Vec<f64>, u64, u64)> {
    let mut lines = text.lines();
    let head = lines.next()?.strip_prefix("# ")?;
    let num = |key: &str| -> Option<u64> {
        let at = head.find(key)? + key.len();
        head[at..]
            .split(|c: char| !c.is_ascii_digit())
            .find(|w| !w.is_empty())?
            .parse()
            .ok()
    };
    let (rows, through, nx) = (
        num("over x and over ")?,
        num("through step ")?,
        num("lattice nx ")?,
    );
    let lattice = |key: &str| -> Option<f64> {
        let at = head.find(key)? + key.len();
        head[at..]
            .split_whitespace()
            .next()?
            .trim_end_matches(',')
            .parse()
            .ok()
    };
    let unit = lattice("velocity unit ")?;
    let columns = if dims == 3 { MEAN3_HEADER } else { MEAN_HEADER };
    if lines.next()? != columns {
        return None;
    }
    // each row: the position (y, or y and z), then u
    let means = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
            (v.len() == 2 * dims - 1).then(|| v[dims - 1..].iter().map(|c| c / unit).collect())
        })
        .collect::<Option<Vec<Vec<f64>>>>()?
        .concat();
    if dims == 3 && means.len() as u64 != 3 * num(", ny ")? * num(", nz ")? {
        return None;
    }
    Some((rows, means, through, nx))
}

const FORCES_HEADER: &str =
    "step,time_s,wall_bottom_on_fluid_fx_n_per_m,wall_top_on_fluid_fx_n_per_m,\
hydro_fx_n_per_m,hydro_fy_n_per_m,hydro_torque_n,particle_kinetic_j_per_m";
const HISTORY_HEADER: &str = "step,time_s,id,x_m,y_m,vx_m_per_s,vy_m_per_s,omega_rad_per_s,\
fx_n_per_m,fy_n_per_m,torque_n";
/// The same logs of spheres (the 3D lattice): forces in N, torques in N m, no
/// wall columns.
const FORCES3_HEADER: &str = "step,time_s,hydro_fx_n,hydro_fy_n,hydro_fz_n,\
hydro_tx_n_m,hydro_ty_n_m,hydro_tz_n_m,particle_kinetic_j";
const HISTORY3_HEADER: &str = "step,time_s,id,x_m,y_m,z_m,vx_m_per_s,vy_m_per_s,vz_m_per_s,\
omega_x_rad_per_s,omega_y_rad_per_s,omega_z_rad_per_s,fx_n,fy_n,fz_n,tx_n_m,ty_n_m,tz_n_m";

impl Forces {
    /// On a restart the average of an earlier run is taken up again when it
    /// is of this lattice's form (2D or spheres') and ends at or before
    /// `start_step` (its header says through which step), else
    /// it starts afresh from the restart (said in the log).
    /// `spheres`: the 3D lattice's logs (FORCES3_HEADER, HISTORY3_HEADER,
    /// MEAN3_HEADER).
    pub fn open(
        dir: &Path,
        start_step: u64,
        history: bool,
        average_after: Option<u64>,
        spheres: bool,
    ) -> Self {
        let mean_path = dir.join("profiles_mean.csv");
        let dims = if spheres { 3 } else { 2 };
        let (mut sum, mut rows, mut through) = (Vec::new(), 0, 0);
        if let (Some(_), Ok(old), true) = (
            average_after,
            std::fs::read_to_string(&mean_path),
            start_step > 0,
        ) {
            match parse_mean(&old, dims) {
                Some((r, m, t, cells)) if t <= start_step => {
                    // sums from the means: mean * rows * nx per cell of the
                    // cross-section
                    let n = (r * cells) as f64;
                    sum = m.iter().map(|m| m * n).collect();
                    rows = r;
                    through = t;
                }
                _ => tracing::warn!(
                    "{}: not continued (not this lattice's profile, or it does not end at or before the restart step {start_step}); the average starts again",
                    mean_path.display()
                ),
            }
        }
        Self {
            forces: CsvLog::open(
                dir,
                "forces.csv",
                if spheres {
                    FORCES3_HEADER
                } else {
                    FORCES_HEADER
                },
                &[],
                start_step,
            ),
            history: history.then(|| {
                let header = if spheres {
                    HISTORY3_HEADER
                } else {
                    HISTORY_HEADER
                };
                CsvLog::open(dir, "particles.csv", header, &[], start_step)
            }),
            average_after,
            dims,
            sum,
            rows,
            through,
            mean_path,
        }
    }

    /// The rows of the step just done; `fields`: this step's rho and u (lattice
    /// units, u interleaved), for the averaged profiles.
    pub fn record(
        &mut self,
        step: u64,
        engine: &mut dyn Engine,
        u: &Units,
        fields: Option<&(Vec<f64>, Vec<f64>)>,
    ) -> Result<()> {
        match engine.spheres()? {
            Some(s) => self.record_spheres(step, &s, u)?,
            None => self.record_disks(step, engine, u)?,
        }
        if let (Some(after), Some((_, vel))) = (self.average_after, fields) {
            if step > after {
                self.through = step;
                self.add_to_mean(vel, u.nx);
                self.rows += 1;
            }
        }
        Ok(())
    }

    /// Adds u of `vel` (lattice units, interleaved), summed along x, to the
    /// sums: the cell r nx + x lies in the cross-section's cell r (y, or
    /// z ny + y on the 3D lattice).
    fn add_to_mean(&mut self, vel: &[f64], nx: usize) {
        let d = self.dims;
        self.sum.resize(vel.len() / nx, 0.0);
        for (r, s) in self.sum.chunks_mut(d).enumerate() {
            for x in 0..nx {
                let c = r * nx + x;
                for (a, s) in s.iter_mut().enumerate() {
                    *s += vel[d * c + a];
                }
            }
        }
    }

    /// The rows of disks (the 2D lattice): the walls' forces, the particles'
    /// summed force, torque and kinetic energy, and with the history each
    /// particle's state.
    fn record_disks(&mut self, step: u64, engine: &mut dyn Engine, u: &Units) -> Result<()> {
        let prm = *engine.params();
        let f = engine.f()?;
        let walls = crate::cpu::fluid::wall_force(&prm, &f);
        let t = step as f64 * u.dt;
        let (mut fx, mut fy, mut torque, mut kinetic) = (0.0, 0.0, 0.0, 0.0);
        if let Some(p) = engine.particles()? {
            for k in 0..p.len() {
                fx += p.force[k][0];
                fy += p.force[k][1];
                torque += p.torque[k];
                let (v, w) = (p.v[k], p.omega[k]);
                kinetic +=
                    0.5 * p.mass(k) * (v[0] * v[0] + v[1] * v[1]) + 0.5 * p.inertia(k) * w * w;
                if let Some(h) = self.history.as_mut() {
                    h.push(&format!(
                        "{step},{t:e},{k},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
                        u.length(p.x[k][0]),
                        u.length(p.x[k][1]),
                        u.velocity(v[0]),
                        u.velocity(v[1]),
                        u.angular(w),
                        u.force(p.force[k][0]),
                        u.force(p.force[k][1]),
                        u.torque(p.torque[k])
                    ));
                }
            }
        }
        // energy per unit depth: force per unit depth times length
        let energy = |e_lb: f64| u.force(e_lb) * u.dx;
        self.forces.push(&format!(
            "{step},{t:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            u.force(-walls[0]),
            u.force(-walls[1]),
            u.force(fx),
            u.force(fy),
            u.torque(torque),
            energy(kinetic)
        ));
        Ok(())
    }

    /// The rows of spheres: their summed force, torque and kinetic energy, and
    /// with the history each sphere's state.
    fn record_spheres(
        &mut self,
        step: u64,
        s: &crate::particles::dem3::Spheres,
        u: &Units,
    ) -> Result<()> {
        let t = step as f64 * u.dt;
        // a vector's three components in SI units, each after a comma
        let put = |row: &mut String, v: [f64; 3], si: &dyn Fn(f64) -> f64| {
            for c in v {
                row.push_str(&format!(",{:e}", si(c)));
            }
        };
        let (mut force, mut torque, mut kinetic) = ([0.0; 3], [0.0; 3], 0.0);
        for k in 0..s.len() {
            let (v, w) = (s.v[k], s.omega[k]);
            for d in 0..3 {
                force[d] += s.force[k][d];
                torque[d] += s.torque[k][d];
                kinetic += 0.5 * s.mass(k) * v[d] * v[d] + 0.5 * s.inertia(k) * w[d] * w[d];
            }
            if let Some(h) = self.history.as_mut() {
                let mut row = format!("{step},{t:e},{k}");
                put(&mut row, s.x[k], &|l| u.length(l));
                put(&mut row, v, &|c| u.velocity(c));
                put(&mut row, w, &|c| u.angular(c));
                put(&mut row, s.force[k], &|c| u.force3(c));
                put(&mut row, s.torque[k], &|c| u.torque3(c));
                h.push(&row);
            }
        }
        let mut row = format!("{step},{t:e}");
        put(&mut row, force, &|c| u.force3(c));
        put(&mut row, torque, &|c| u.torque3(c));
        // energy: force times length
        row.push_str(&format!(",{:e}", u.force3(kinetic) * u.dx));
        self.forces.push(&row);
        Ok(())
    }

    pub fn unsaved(&self) -> usize {
        self.forces.unsaved
    }

    pub fn save(&mut self, u: &Units) -> Result<()> {
        self.forces.save()?;
        if let Some(h) = self.history.as_mut() {
            h.save()?;
        }
        if self.rows > 0 {
            let n = (self.rows * u.nx as u64) as f64;
            let spheres = self.dims == 3;
            let (lattice, columns, order) = if spheres {
                (
                    format!("nx {}, ny {}, nz {}", u.nx, u.ny, u.nz),
                    MEAN3_HEADER,
                    "; a row per (y, z), y fastest",
                )
            } else {
                (format!("nx {}", u.nx), MEAN_HEADER, "")
            };
            let mut text = format!(
                "# averaged over x and over {} rows of forces.csv after step {}, through step {}; lattice {lattice}, velocity unit {:e} m/s{order}\n{columns}\n",
                self.rows,
                self.average_after.unwrap_or(0),
                self.through,
                u.velocity(1.0)
            );
            for (r, s) in self.sum.chunks(self.dims).enumerate() {
                let (y, z) = (r % u.ny, r / u.ny);
                text.push_str(&format!("{:e}", u.length(y as f64 + 0.5)));
                if spheres {
                    text.push_str(&format!(",{:e}", u.length(z as f64 + 0.5)));
                }
                for v in s {
                    text.push_str(&format!(",{:e}", u.velocity(v / n)));
                }
                text.push('\n');
            }
            output::write_atomic(&self.mean_path, text.as_bytes())?;
        }
        Ok(())
    }
}
