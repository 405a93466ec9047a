//! One-way drag stage of the CUDA engine: the launch of `drag_force`
//! (kernels/drag.cu) on the particle stream with the device DEM's particles, or,
//! with the DEM on the host, the CPU reference (`particles::drag`).
use super::dem::GpuDem;
use super::engine::CudaEngine;
use super::launch::{arg, Kernel, Lane, Launcher};
use super::Real;
use crate::params::{
    DragArgs, DRAG_CONSTANT, DRAG_SCHILLER_NAUMANN, DRAG_STOKES, KERNEL_DRAG_FORCE,
    KERNEL_DRAG_FORCE3,
};
use crate::particles::{drag, ParticleModel};
use anyhow::Result;
use cudarc::driver::LaunchConfig;

/// The `law` argument of the drag_force kernels (kernels/drag.cu).
pub(crate) fn drag_law_code(law: crate::case::DragLaw) -> i32 {
    match law {
        crate::case::DragLaw::Constant => DRAG_CONSTANT,
        crate::case::DragLaw::Stokes => DRAG_STOKES,
        crate::case::DragLaw::SchillerNaumann => DRAG_SCHILLER_NAUMANN,
    }
}

/// The lattice a drag kernel interpolates on: the cells per axis (nz = 1 for
/// disks) and which axes wrap.
pub(crate) type DragLattice = ([usize; 3], [bool; 3]);

/// The drag kernels' arguments (kernels/params.h `DragArgs`), for both engines:
/// the addresses (device or host) of the fields u and rho of `lattice`, and of
/// the particles' x, v, rad and of the force and torque written; `np`
/// particles; the drag law `(law, C_D of the constant law, lattice viscosity)`.
pub(crate) fn drag_args(
    (u, rho): (u64, u64),
    [x, v, rad, force, torque]: [u64; 5],
    np: usize,
    (dims, periodic): DragLattice,
    (law, cd, nu): (crate::case::DragLaw, f64, f64),
) -> DragArgs {
    DragArgs {
        u,
        rho,
        x,
        v,
        rad,
        force,
        torque,
        cd,
        nu,
        nx: dims[0] as i64,
        ny: dims[1] as i64,
        nz: dims[2] as i64,
        np: np as i64,
        periodic: periodic[0] as i32,
        periodic_y: periodic[1] as i32,
        periodic_z: periodic[2] as i32,
        law: drag_law_code(law),
    }
}

/// One thread per particle, blocks of 128.
fn per_particle(n: usize) -> LaunchConfig {
    LaunchConfig {
        grid_dim: ((n as u32).div_ceil(128), 1, 1),
        block_dim: (128, 1, 1),
        shared_mem_bytes: 0,
    }
}

impl<L: Launcher> GpuDem<L> {
    /// `drag_force` kernel with the frozen (f64) fields, or the live ones at
    /// `live` (addresses of rho and u, of precision T) of lattice `(nx, ny, periodic)`.
    pub fn drag_force<T: Real>(
        &mut self,
        l: &L,
        live: (u64, u64),
        lattice: (usize, usize, bool),
        m: &ParticleModel,
    ) -> Result<()> {
        let n = self.args.n;
        if n == 0 {
            return Ok(());
        }
        let cfg = per_particle(n as usize);
        let (k, fields) = match &self.frozen {
            Some((u, rho)) => (Kernel::f64(KERNEL_DRAG_FORCE), (l.addr(u), l.addr(rho))),
            None => (Kernel::of::<T>(KERNEL_DRAG_FORCE), (live.1, live.0)),
        };
        let b = &self.b;
        let parts = [
            l.addr(&b.x),
            l.addr(&b.v),
            l.addr(&b.rad),
            l.addr(&b.hforce),
            l.addr(&b.htorque),
        ];
        let (nx, ny, periodic) = lattice;
        let a = drag_args(
            fields,
            parts,
            n as usize,
            ([nx, ny, 1], [periodic, false, false]),
            (m.drag, m.drag_coefficient, m.nu_lb),
        );
        // SAFETY: (DragArgs), the addresses of the fields and of self.b
        unsafe { l.launch(Lane::Particles, k, cfg, &mut [arg(&a)]) }
    }
}

/// `drag_force3` on the spheres whose x, v and radius lie at `parts` (the
/// sphere DEM's arrays), writing their force and torque vectors at `out`
/// (the arrays the DEM reads as hydrodynamic), with the fields at `fields`
/// (rho, u): f64 when `frozen`, else of the lattice precision T.
#[allow(clippy::too_many_arguments)]
pub(crate) fn drag_spheres<T: Real, L: Launcher>(
    l: &L,
    fields: (u64, u64),
    frozen: bool,
    [x, v, rad]: [u64; 3],
    (force, torque): (u64, u64),
    np: usize,
    lattice: DragLattice,
    law: (crate::case::DragLaw, f64, f64),
) -> Result<()> {
    if np == 0 {
        return Ok(());
    }
    let k = if frozen {
        Kernel::f64(KERNEL_DRAG_FORCE3)
    } else {
        Kernel::of::<T>(KERNEL_DRAG_FORCE3)
    };
    let a = drag_args(
        (fields.1, fields.0),
        [x, v, rad, force, torque],
        np,
        lattice,
        law,
    );
    // SAFETY: (DragArgs), addresses of the launcher's buffers of the sizes it states
    unsafe { l.launch(Lane::Particles, k, per_particle(np), &mut [arg(&a)]) }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// One-way drag on the host (drag::drag at the interpolated frozen flow).
    pub(crate) fn drag_force_impl(&mut self) -> Result<()> {
        if self.spheres.is_some() {
            return self.drag_spheres_impl();
        }
        let (nx, ny, periodic) = (
            self.params.nx as usize,
            self.params.ny as usize,
            self.periodic_x(),
        );
        if self.parts.is_none() {
            return Ok(());
        }
        // the live fields (when not frozen) of the fluid stream
        self.particles_wait_fluid()?;
        if let Some(cp) = self.parts.as_mut().filter(|cp| cp.gpu.is_some()) {
            let m = cp.model;
            let g = cp.gpu.as_mut().expect("gpu dem");
            let live = (self.l.addr(&self.rho), self.l.addr(&self.u));
            g.drag_force::<T>(&self.l, live, (nx, ny, periodic), &m)?;
            cp.host_stale = true;
            // it read the live rho and u (unless frozen): the next stream_collide,
            // which rewrites them, waits for it
            self.drag_pending = true;
            return Ok(());
        }
        let need_fields = self
            .parts
            .as_ref()
            .is_some_and(|cp| cp.frozen_u.is_none() || cp.frozen_rho.is_none());
        let fields = if need_fields {
            Some((self.download(&self.rho)?, self.download(&self.u)?))
        } else {
            None
        };
        let cp = self.parts.as_mut().expect("particles");
        let u = cp
            .frozen_u
            .as_deref()
            .unwrap_or_else(|| &fields.as_ref().expect("fields").1);
        let rho = cp
            .frozen_rho
            .as_deref()
            .unwrap_or_else(|| &fields.as_ref().expect("fields").0);
        drag::drag_forces(&cp.model, &mut cp.particles, u, rho, nx, ny, periodic);
        Ok(())
    }
}
