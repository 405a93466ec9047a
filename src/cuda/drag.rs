//! One-way drag stage of the CUDA engine: the launch of `drag_force`
//! (kernels/drag.cu) on the particle stream with the device DEM's particles, or,
//! with the DEM on the host, the CPU reference (`particles::drag`).
use super::dem::GpuDem;
use super::engine::CudaEngine;
use super::launch::{arg, Kernel, Lane, Launcher};
use super::Real;
use crate::params::{
    DragArgs, DRAG_CONSTANT, DRAG_SCHILLER_NAUMANN, DRAG_STOKES, KERNEL_DRAG_FORCE,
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

/// The drag kernel's arguments (kernels/params.h `DragArgs`), for both engines:
/// the addresses (device or host) of the fields u and rho of an `nx` x `ny`
/// lattice, and of the particles' x, v, rad and of the force and torque written;
/// `np` particles; the drag law of `m`.
pub(crate) fn drag_args(
    (u, rho): (u64, u64),
    [x, v, rad, force, torque]: [u64; 5],
    np: usize,
    (nx, ny, periodic): (usize, usize, bool),
    m: &ParticleModel,
) -> DragArgs {
    DragArgs {
        u,
        rho,
        x,
        v,
        rad,
        force,
        torque,
        cd: m.drag_coefficient,
        nu: m.nu_lb,
        nx: nx as i64,
        ny: ny as i64,
        np: np as i64,
        periodic: periodic as i32,
        law: drag_law_code(m.drag),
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
        let cfg = LaunchConfig {
            grid_dim: ((n as u32).div_ceil(128), 1, 1),
            block_dim: (128, 1, 1),
            shared_mem_bytes: 0,
        };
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
        let a = drag_args(fields, parts, n as usize, lattice, m);
        // SAFETY: (DragArgs), the addresses of the fields and of self.b
        unsafe { l.launch(Lane::Particles, k, cfg, &mut [arg(&a)]) }
    }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// One-way drag on the host (drag::drag at the interpolated frozen flow).
    pub(crate) fn drag_force_impl(&mut self) -> Result<()> {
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
