//! The CPU reference engine (f64). The functions in `fluid` and `psc` are the
//! reference twins of the CUDA kernels, with the same names (and the same file
//! names: kernels/fluid.cu, kernels/psc.cu; the DEM's and the drag's twins are
//! `particles::dem` and `particles::drag`); `CpuEngine` strings them together
//! behind the `Engine` trait exactly as `cuda::CudaEngine` does.
pub mod fluid;
pub mod fluid3;
pub mod psc;
pub mod psc3;

use crate::engine::{Engine, EngineInit, SphereDrag, Unstable};
use crate::params::{
    LbmParams, ParticleState, SphereState, BOUNDARY_X_INLET_OUTLET, BOUNDARY_X_PERIODIC,
};
use crate::particles::dem::{Dem, Domain, Particles};
use crate::particles::dem3::{Dem3, Domain3, Spheres};
use crate::particles::sphere::SphereFractionMethod;
use crate::particles::{drag, ParticleModel};
use anyhow::Result;
use fluid::Macro;
use psc::PscMap;

/// Particle side of the CPU engine.
struct CpuParticles {
    particles: Particles,
    model: ParticleModel,
    dem: Dem,
    map: PscMap,
    mapped: bool,
    state: Vec<ParticleState>,
    frozen_u: Option<Vec<f64>>,
    frozen_rho: Option<Vec<f64>>,
}

/// Sphere side of the CPU engine (the 3D lattice).
struct CpuSpheres {
    spheres: Spheres,
    method: SphereFractionMethod,
    dem: Dem3,
    domain: Domain3,
    map: psc3::PscMap3,
    mapped: bool,
    states: Vec<SphereState>,
    /// The one-way drag and its frozen fields.
    drag: SphereDrag,
}

pub struct CpuEngine {
    params: LbmParams,
    f: Vec<f64>,
    f_next: Vec<f64>,
    rho: Vec<f64>,
    u: Vec<f64>,
    parts: Option<CpuParticles>,
    spheres: Option<CpuSpheres>,
    /// The 3D inlet's u_x(y, z) (`developed::inlet_profile`); empty otherwise.
    inlet3: Vec<f64>,
}

impl CpuEngine {
    pub fn new(init: EngineInit) -> Result<Self> {
        crate::engine::check_3d(&init)?;
        let p = init.params;
        let n = fluid3::cells3(&p);
        let (q, dims) = crate::engine::lattice_of(&p);
        anyhow::ensure!(
            init.f.len() == q * n,
            "initial f has {} values, expected {}",
            init.f.len(),
            q * n
        );
        let parts = init.particles.map(|pi| {
            let mut dem = Dem::new(pi.dem);
            if !pi.dem_history.is_empty() {
                dem.set_history(&pi.dem_history);
            }
            CpuParticles {
                state: Vec::with_capacity(pi.particles.len()),
                particles: pi.particles,
                model: pi.model,
                dem,
                map: PscMap::new(n),
                mapped: false,
                frozen_u: pi.frozen_u,
                frozen_rho: pi.frozen_rho,
            }
        });
        let spheres = init.spheres.map(|si| {
            let mut dem = Dem3::new(si.dem);
            if !si.dem_history.is_empty() {
                dem.set_history(&si.dem_history);
            }
            CpuSpheres {
                states: si.spheres.states(),
                spheres: si.spheres,
                method: si.method,
                dem,
                domain: crate::engine::sphere_domain(&p, si.recycle),
                map: psc3::PscMap3::new(n),
                mapped: false,
                drag: si.drag,
            }
        });
        Ok(Self {
            params: p,
            spheres,
            f_next: init.f.clone(),
            f: init.f,
            rho: vec![1.0; n],
            u: vec![0.0; dims * n],
            parts,
            inlet3: if crate::engine::is_3d(&p) && p.boundary_x == BOUNDARY_X_INLET_OUTLET {
                crate::developed::inlet_profile(&p)
            } else {
                Vec::new()
            },
        })
    }

    fn periodic_x(&self) -> bool {
        self.params.boundary_x == BOUNDARY_X_PERIODIC
    }

    fn domain(&self) -> Domain {
        crate::particles::particle_domain(&self.params, self.parts.as_ref().map(|cp| &cp.model))
    }
}

/// The rigid-body state the PSC kernels read, from the particle arrays.
pub fn particle_states(p: &Particles, out: &mut Vec<ParticleState>) {
    out.clear();
    out.extend((0..p.len()).map(|k| ParticleState {
        x: p.x[k][0],
        y: p.x[k][1],
        vx: p.v[k][0],
        vy: p.v[k][1],
        omega: p.omega[k],
        radius: p.radius[k],
    }));
}

impl Engine for CpuEngine {
    fn describe(&self) -> String {
        format!("cpu (f64, {} threads)", rayon::current_num_threads())
    }

    fn params(&self) -> &LbmParams {
        &self.params
    }

    fn map_solid_fraction(&mut self) -> Result<()> {
        let (nx, ny, periodic) = (
            self.params.nx as usize,
            self.params.ny as usize,
            self.periodic_x(),
        );
        if let Some(cs) = self.spheres.as_mut() {
            cs.spheres.states_into(&mut cs.states);
            psc3::map_solid_fraction3(&mut cs.map, &self.params, &cs.states, cs.method);
            cs.mapped = true;
        }
        if let Some(cp) = self.parts.as_mut() {
            particle_states(&cp.particles, &mut cp.state);
            psc::map_solid_fraction(&mut cp.map, &cp.state, cp.model.method, nx, ny, periodic);
            cp.mapped = true;
        }
        Ok(())
    }

    fn stream_collide(&mut self, write_macro: bool) -> Result<()> {
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        if crate::engine::is_3d(&p) {
            let out = write_macro.then_some(fluid3::Macro3 {
                rho: &mut self.rho,
                u: &mut self.u,
            });
            fluid3::stream_collide3(&p, &self.f, &mut self.f_next, out, &self.inlet3);
            if let Some(cs) = self.spheres.as_mut().filter(|cs| cs.mapped) {
                psc3::psc_collide3(
                    &p,
                    &self.f,
                    &mut self.f_next,
                    &mut cs.map,
                    &cs.states,
                    &self.inlet3,
                );
            }
            std::mem::swap(&mut self.f, &mut self.f_next);
            return Ok(());
        }
        let out = write_macro.then_some(Macro {
            rho: &mut self.rho,
            u: &mut self.u,
        });
        fluid::stream_collide(&p, &self.f, &mut self.f_next, out);
        let periodic = self.periodic_x();
        if let Some(cp) = self
            .parts
            .as_mut()
            .filter(|cp| cp.mapped && !cp.map.cells.is_empty())
        {
            psc::psc_collide(
                &p,
                &self.f,
                &mut self.f_next,
                &mut cp.map,
                &cp.state,
                periodic,
            );
            if write_macro {
                // moments of the covered cells as the PSC pass saw them (same pull)
                let nx = p.nx as usize;
                for &c in &cp.map.cells {
                    let c = c as usize;
                    let fi = fluid::pull_node(&p, &self.f, c % nx, c / nx);
                    let (r, ux, uy) = fluid::macroscopic(&p, &fi);
                    self.rho[c] = r;
                    self.u[2 * c] = ux;
                    self.u[2 * c + 1] = uy;
                }
            }
        }
        fluid::absorb(&p, &mut self.f_next);
        std::mem::swap(&mut self.f, &mut self.f_next);
        Ok(())
    }

    fn reduce_particle_forces(&mut self) -> Result<()> {
        if let Some(cs) = self.spheres.as_mut().filter(|cs| cs.mapped) {
            let s = &mut cs.spheres;
            psc3::reduce_particle_forces3(&cs.map, &mut s.force, &mut s.torque);
        }
        if let Some(cp) = self.parts.as_mut().filter(|cp| cp.mapped) {
            psc::reduce_particle_forces(&cp.map, &mut cp.particles.force, &mut cp.particles.torque);
        }
        Ok(())
    }

    fn drag_force(&mut self) -> Result<()> {
        if let Some(cs) = self.spheres.as_mut() {
            let (dims, periodic) = psc3::axes(&self.params);
            let d = &cs.drag;
            let u = d.frozen_u.as_deref().unwrap_or(&self.u);
            let rho = d.frozen_rho.as_deref().unwrap_or(&self.rho);
            drag::drag_forces3(d.law, d.cd, d.nu, &mut cs.spheres, u, rho, dims, periodic);
        }
        let (nx, ny, periodic) = (
            self.params.nx as usize,
            self.params.ny as usize,
            self.periodic_x(),
        );
        let Some(cp) = self.parts.as_mut() else {
            return Ok(());
        };
        let u = cp.frozen_u.as_deref().unwrap_or(&self.u);
        let rho = cp.frozen_rho.as_deref().unwrap_or(&self.rho);
        drag::drag_forces(&cp.model, &mut cp.particles, u, rho, nx, ny, periodic);
        Ok(())
    }

    fn dem_step(&mut self, contacts: bool) -> Result<()> {
        let d = self.domain();
        if let Some(cp) = self.parts.as_mut() {
            cp.dem.step_with(&mut cp.particles, &d, contacts);
        }
        if let Some(cs) = self.spheres.as_mut() {
            cs.dem.step_with(&mut cs.spheres, &cs.domain, contacts);
        }
        Ok(())
    }

    fn macro_fields(&mut self) -> Result<(Vec<f64>, Vec<f64>)> {
        Ok((self.rho.clone(), self.u.clone()))
    }

    fn sample(&mut self, cells: &[u64]) -> Result<Vec<[f64; 3]>> {
        Ok(crate::engine::sample_fields(&self.rho, &self.u, cells))
    }

    fn check_stability(&mut self, range: [f64; 2]) -> Result<Option<Unstable>> {
        Ok(first_unstable(&self.rho, &self.u, range))
    }

    fn solid_fraction(&mut self) -> Result<Vec<f64>> {
        let n = self.rho.len();
        Ok(match (&self.parts, &self.spheres) {
            (Some(cp), _) => (0..n).map(|c| cp.map.solid_fraction(c)).collect(),
            (_, Some(cs)) => (0..n).map(|c| cs.map.solid_fraction(c)).collect(),
            _ => vec![0.0; n],
        })
    }

    fn particles(&mut self) -> Result<Option<Particles>> {
        Ok(self.parts.as_ref().map(|cp| cp.particles.clone()))
    }

    fn spheres(&mut self) -> Result<Option<Spheres>> {
        Ok(self.spheres.as_ref().map(|cs| cs.spheres.clone()))
    }

    fn dem_history(&mut self) -> Result<Vec<f64>> {
        Ok(match (&self.parts, &self.spheres) {
            (Some(cp), _) => cp.dem.history(),
            (_, Some(cs)) => cs.dem.history(),
            _ => Vec::new(),
        })
    }

    fn f(&mut self) -> Result<Vec<f64>> {
        Ok(self.f.clone())
    }
}

/// The first cell with a non-finite or out-of-range density or a non-finite
/// velocity (`u` interleaved, two components a cell or three in 3D).
pub fn first_unstable(rho: &[f64], u: &[f64], range: [f64; 2]) -> Option<Unstable> {
    let d = u.len() / rho.len().max(1);
    rho.iter().enumerate().find_map(|(c, &r)| {
        let (ux, uy) = (u[d * c], u[d * c + 1]);
        let bad = !(r.is_finite()
            && r >= range[0]
            && r <= range[1]
            && u[d * c..d * (c + 1)].iter().all(|v| v.is_finite()));
        bad.then_some(Unstable {
            cell: c,
            rho: r,
            ux,
            uy,
        })
    })
}
