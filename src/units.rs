//! The one place where SI units become lattice units (docs/DESIGN.md, "Units").
//! Lattice units: dx = dt = 1, fluid density 1. From the case: dx = W / ny,
//! nu = U W / Re, and either the lattice velocity u_lb (then dt = u_lb dx / U) or
//! tau (then dt = (tau - 1/2)/3 dx^2 / nu). Forces are per unit depth (2D).
//! With `physical.depth` the lattice is 3D: nz = depth / dx.

use crate::case::{
    invalid, num, BoundaryY, BoundaryZ, Case, CaseError, Drive, InletProfile, VelocityKind,
    WallKind, MAX_CELLS_PER_AXIS, MAX_STEPS, MAX_TAU,
};
use crate::developed::Section;

/// The derived numbers of a case.
#[derive(Debug, Clone, Copy)]
pub struct Units {
    /// Lattice spacing (m).
    pub dx: f64,
    /// Time step (s).
    pub dt: f64,
    /// Fluid density (kg/m^3): the density unit.
    pub rho: f64,
    /// Cells along x, across y and along z (1 on the 2D lattice).
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
    /// Kinematic viscosity (m^2/s) and in lattice units.
    pub nu: f64,
    pub nu_lb: f64,
    /// Relaxation time.
    pub tau: f64,
    /// Centre-line maximum and cross-section mean velocity of the Poiseuille profile, lattice units.
    pub u_max_lb: f64,
    pub u_mean_lb: f64,
    /// Mach number of the maximum velocity, u_max / c_s.
    pub mach: f64,
    /// Reynolds number as the case defines it (U W / nu), recomputed in lattice units.
    pub reynolds: f64,
    /// Steps to run.
    pub steps: u64,
    /// Body force density in x, y and z, lattice units (drive = body-force), else 0.
    pub force_x: f64,
    pub force_y: f64,
    pub force_z: f64,
    /// The developed flow's cross-section, lattice units (crate::developed).
    pub section: Section,
}

/// Cells of `length` m at spacing `dx`: a whole number, at least `min`.
fn cells_of(key: &str, length: f64, dx: f64, min: usize, axis: &str) -> Result<usize, CaseError> {
    let n_f = length / dx;
    if !(n_f.is_finite() && n_f <= MAX_CELLS_PER_AXIS as f64) {
        return Err(invalid(
            key,
            num(length),
            format!(
                "gives {n_f:e} cells along {axis} (dx = width / cells_across = {dx:e} m); at most {MAX_CELLS_PER_AXIS} are possible"
            ),
        ));
    }
    let n = n_f.round() as usize;
    if (n_f - n as f64).abs() > 1e-6 * n_f.max(1.0) {
        return Err(invalid(
            key,
            num(length),
            format!(
                "must be a whole number of cells dx = width / cells_across = {dx:e} m (got {n_f:.4} cells)"
            ),
        ));
    }
    if n < min {
        return Err(invalid(
            key,
            num(length),
            format!("gives {n} cells along {axis}; at least {min} are needed"),
        ));
    }
    Ok(n)
}

impl Units {
    pub fn new(case: &Case) -> Result<Units, CaseError> {
        let ph = &case.physical;
        let nm = &case.numerical;
        let ny = nm.cells_across;
        let dx = ph.width / ny as f64;
        let nx = cells_of("physical.length", ph.length, dx, 3, "x")?;
        let nz = match ph.depth {
            Some(d) => cells_of("physical.depth", d, dx, 2, "z")?,
            None => 1,
        };
        let walls_y = nm.boundary_y == BoundaryY::Walls;
        let walls_z = ph.depth.is_some() && nm.boundary_z == BoundaryZ::Walls;
        let section = Section::of(walls_y, walls_z, ny, nz);
        let nu = match (ph.reynolds, ph.viscosity) {
            (Some(re), _) => ph.velocity * ph.width / re,
            (_, Some(nu)) => nu,
            _ => unreachable!("validated"),
        };
        let (dt, tau) = match (nm.lattice_velocity, nm.tau) {
            (Some(u_lb), _) => {
                let dt = u_lb * dx / ph.velocity;
                let tau = 3.0 * nu * dt / (dx * dx) + 0.5;
                (dt, tau)
            }
            (_, Some(tau)) => ((tau - 0.5) / 3.0 * dx * dx / nu, tau),
            _ => unreachable!("validated"),
        };
        let nu_lb = (tau - 0.5) / 3.0;
        if tau <= 0.5 + 1e-9 || !tau.is_finite() {
            return Err(invalid(
                "numerical.lattice_velocity",
                nm.lattice_velocity.unwrap_or(f64::NAN),
                format!("gives tau = {tau}: must give tau > 0.5; raise lattice_velocity or cells_across"),
            ));
        }
        if tau > MAX_TAU {
            return Err(invalid(
                "numerical.lattice_velocity",
                nm.lattice_velocity.unwrap_or(f64::NAN),
                format!(
                    "gives tau = {tau:e}, above {MAX_TAU}: lower lattice_velocity or cells_across"
                ),
            ));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid(
                "physical.velocity",
                num(ph.velocity),
                format!("gives a time step dt = {dt:e} s: the case's scales are out of range"),
            ));
        }
        let u_lb = ph.velocity * dt / dx;
        // A uniform inlet profile has one velocity, its mean and its maximum:
        // the case's velocity is that, whatever velocity_kind says; the flow it
        // develops into downstream is the Poiseuille profile of that mean.
        let uniform_inlet =
            case.drive() == Drive::Inlet && nm.inlet_profile == InletProfile::Uniform;
        // between two free-slip walls the flow is a plug: one velocity
        let plug = nm.boundary_y == BoundaryY::Walls && nm.walls == [WallKind::FreeSlip; 2];
        // the developed profile's mean over its maximum: 2/3 in the channel, less in a duct
        let ratio = match section {
            Section::Open => 2.0 / 3.0,
            s => s.mean_over_max(),
        };
        let (u_max_lb, u_mean_lb) = match ph.velocity_kind {
            _ if plug => (u_lb, u_lb),
            _ if uniform_inlet => (u_lb / ratio, u_lb),
            VelocityKind::Max => (u_lb, u_lb * ratio),
            VelocityKind::Mean => (u_lb / ratio, u_lb),
        };
        let wall = ph.wall_velocity.iter().fold(0.0f64, |a, &w| a.max(w.abs())) * dt / dx;
        let mach = u_max_lb.max(wall) * 3f64.sqrt();
        if mach > nm.mach_limit {
            let key = if nm.lattice_velocity.is_some() {
                "numerical.lattice_velocity"
            } else {
                "numerical.tau"
            };
            let value = nm.lattice_velocity.or(nm.tau).unwrap();
            return Err(invalid(
                key,
                value,
                format!(
                    "gives Mach {mach:.3} (maximum velocity {:.4} in lattice units), above numerical.mach_limit = {}; lower the lattice velocity or raise the resolution",
                    u_max_lb.max(wall),
                    nm.mach_limit
                ),
            ));
        }
        let steps = match (nm.steps, nm.time) {
            (Some(s), _) => s,
            (_, Some(t)) => {
                let s = (t / dt).round().max(1.0);
                if !s.is_finite() || s > MAX_STEPS as f64 {
                    return Err(invalid(
                        "numerical.time",
                        num(t),
                        format!(
                            "gives {s:e} steps of dt = {dt:e} s; at most {MAX_STEPS:e} are allowed: shorten the time or coarsen the lattice"
                        ),
                    ));
                }
                s as u64
            }
            _ => unreachable!("validated"),
        };
        if let Some(p) = &case.particles {
            if p.insert_after > 0 && p.insert_after >= steps {
                return Err(invalid(
                    "particles.insert_after",
                    p.insert_after,
                    format!("must be below the run's {steps} steps: the particles would never be inserted"),
                ));
            }
        }
        // lattice force density = lattice acceleration (the lattice density is 1)
        let (force_x, force_y, force_z) = match (case.drive(), &nm.body_force) {
            (Drive::BodyForce, Some(a)) => {
                let lb = |k: usize| a.get(k).map_or(0.0, |&ak| ak * dt * dt / dx);
                (lb(0), lb(1), lb(2))
            }
            // the no-slip channel: u_max = F W^2 / (8 nu); with one free-slip wall it
            // is the half of a channel twice as wide: u_max = F W^2 / (2 nu); in
            // a duct, u_max = F c / nu with c the series' centre coefficient
            (Drive::BodyForce, None) => {
                let half = nm.walls.contains(&WallKind::FreeSlip);
                let f = if half {
                    2.0 * nu_lb * u_max_lb / (ny as f64 * ny as f64)
                } else {
                    nu_lb * u_max_lb / section.centre_coefficient()
                };
                (f, 0.0, 0.0)
            }
            _ => (0.0, 0.0, 0.0),
        };
        Ok(Units {
            dx,
            dt,
            rho: ph.density,
            nx,
            ny,
            nz,
            nu,
            nu_lb,
            tau,
            u_max_lb,
            u_mean_lb,
            mach,
            reynolds: u_lb * ny as f64 / nu_lb,
            steps,
            force_x,
            force_y,
            force_z,
            section,
        })
    }

    /// Velocity: lattice -> m/s.
    pub fn velocity(&self, u_lb: f64) -> f64 {
        u_lb * self.dx / self.dt
    }
    /// Velocity: m/s -> lattice.
    pub fn velocity_lb(&self, u: f64) -> f64 {
        u * self.dt / self.dx
    }
    /// Length: lattice -> m.
    pub fn length(&self, l_lb: f64) -> f64 {
        l_lb * self.dx
    }
    /// Density: lattice -> kg/m^3.
    pub fn density(&self, rho_lb: f64) -> f64 {
        rho_lb * self.rho
    }
    /// Pressure (relative to the reference): lattice density -> Pa, p = c_s^2 (rho - 1).
    pub fn pressure(&self, rho_lb: f64) -> f64 {
        (rho_lb - 1.0) / 3.0 * self.rho * self.dx * self.dx / (self.dt * self.dt)
    }
    /// Force per unit depth: lattice -> N/m. The lattice force per unit depth is
    /// (mass per depth, rho dx^2) times (acceleration, dx / dt^2).
    pub fn force(&self, f_lb: f64) -> f64 {
        f_lb * self.rho * self.dx * self.dx * self.dx / (self.dt * self.dt)
    }
    /// Torque per unit depth: lattice -> N (N m / m).
    pub fn torque(&self, t_lb: f64) -> f64 {
        self.force(t_lb) * self.dx
    }
    /// Force on the 3D lattice: lattice -> N (the mass unit rho dx^3 times dx / dt^2).
    pub fn force3(&self, f_lb: f64) -> f64 {
        self.force(f_lb) * self.dx
    }
    /// Torque on the 3D lattice: lattice -> N m.
    pub fn torque3(&self, t_lb: f64) -> f64 {
        self.force3(t_lb) * self.dx
    }
    /// Angular velocity: lattice -> rad/s.
    pub fn angular(&self, w_lb: f64) -> f64 {
        w_lb / self.dt
    }
    /// Acceleration: m/s^2 -> lattice.
    pub fn acceleration_lb(&self, a: f64) -> f64 {
        a * self.dt * self.dt / self.dx
    }
    /// Spring constant on the 3D lattice: N/m -> lattice (force per overlap:
    /// the force unit rho dx^4/dt^2 over the length unit dx).
    pub fn stiffness3_lb(&self, k: f64) -> f64 {
        k / (self.rho * self.dx.powi(3) / (self.dt * self.dt))
    }

    /// Spring constant per unit depth: N/m^2 -> lattice (force per unit depth per
    /// length: the force unit rho dx^3/dt^2 over the length unit dx).
    pub fn stiffness_lb(&self, k: f64) -> f64 {
        k / (self.rho * self.dx * self.dx / (self.dt * self.dt))
    }

    /// The numbers `check` prints and the output stores as attributes.
    pub fn table(&self) -> Vec<(String, f64)> {
        let mut t = vec![("nx", self.nx as f64), ("ny", self.ny as f64)];
        if self.nz > 1 {
            t.push(("nz", self.nz as f64));
        }
        t.extend([
            ("dx", self.dx),
            ("dt", self.dt),
            ("tau", self.tau),
            ("nu", self.nu),
            ("nu_lb", self.nu_lb),
            ("u_max_lb", self.u_max_lb),
            ("u_mean_lb", self.u_mean_lb),
            ("mach", self.mach),
            ("reynolds", self.reynolds),
            ("steps", self.steps as f64),
            ("force_x_lb", self.force_x),
            ("force_y_lb", self.force_y),
        ]);
        if self.nz > 1 {
            t.push(("force_z_lb", self.force_z));
        }
        t.push(("rho_ref", self.rho));
        t.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Conversions are consistent: a lattice force per unit depth is mass per
    /// depth times acceleration, and the spring constant is force over length.
    #[test]
    fn unit_conversions_are_consistent() {
        let text = "[physical]\nwidth = 1.0e-3\nlength = 4.0e-3\nvelocity = 1.377\nvelocity_kind = \"mean\"\nreynolds = 91.1\n[numerical]\ncells_across = 1000\nlattice_velocity = 0.05\nsteps = 1\n";
        let case = crate::case::Case::parse(text).unwrap();
        let u = Units::new(&case).unwrap();
        assert!((u.dx - 1e-6).abs() < 1e-18);
        assert!((u.velocity(0.05) - 1.377).abs() < 1e-12);
        assert!((u.tau - (3.0 * 1.377e-3 / 91.1 * u.dt / (u.dx * u.dx) + 0.5)).abs() < 1e-12);
        // F = m a: a disk of lattice mass m accelerated by a lattice acceleration
        let (m_lb, a_lb) = (3.0, 0.02);
        let m_si = m_lb * u.rho * u.dx * u.dx; // kg per metre of depth
        let a_si = a_lb * u.dx / (u.dt * u.dt);
        assert!((u.force(m_lb * a_lb) - m_si * a_si).abs() < 1e-12 * m_si * a_si);
        // k = F / delta
        let k_si = u.force(1.0) / u.length(1.0);
        assert!((u.stiffness_lb(k_si) - 1.0).abs() < 1e-12);
        assert!((u.acceleration_lb(a_si) - a_lb).abs() < 1e-15);
    }
}
