//! One-way drag stage of the CUDA engine: the launch of `drag_force`
//! (kernels/drag.cu) on the particle stream with the device DEM's particles, or,
//! with the DEM on the host, the CPU reference (`particles::drag`).
use super::dem::GpuDem;
use super::engine::{Ctx, CudaEngine};
use super::Real;
use crate::params::{DRAG_CONSTANT, DRAG_SCHILLER_NAUMANN, DRAG_STOKES};
use crate::particles::drag;
use anyhow::Result;
use cudarc::driver::{CudaFunction, CudaSlice, CudaStream, LaunchConfig, PushKernelArg};
use std::sync::Arc;

/// The `law` argument of the drag_force kernels (kernels/drag.cu).
pub(crate) fn drag_law_code(law: crate::case::DragLaw) -> i32 {
    match law {
        crate::case::DragLaw::Constant => DRAG_CONSTANT,
        crate::case::DragLaw::Stokes => DRAG_STOKES,
        crate::case::DragLaw::SchillerNaumann => DRAG_SCHILLER_NAUMANN,
    }
}

impl GpuDem {
    /// `drag_force` kernel with the frozen (f64) fields, or the live ones given.
    #[allow(clippy::too_many_arguments)]
    pub fn drag_force<T: super::Real>(
        &mut self,
        stream: &Arc<CudaStream>,
        f64_func: &CudaFunction,
        t_func: &CudaFunction,
        live: (&CudaSlice<T>, &CudaSlice<T>),
        nx: usize,
        ny: usize,
        periodic: bool,
        law: i32,
        cd: f64,
        nu: f64,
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
        let (nxl, nyl, per) = (nx as i64, ny as i64, periodic as i32);
        let mut b = match &self.frozen {
            Some((u, rho)) => {
                let mut b = stream.launch_builder(f64_func);
                b.arg(u).arg(rho);
                b
            }
            None => {
                let mut b = stream.launch_builder(t_func);
                b.arg(live.1).arg(live.0);
                b
            }
        };
        b.arg(&nxl)
            .arg(&nyl)
            .arg(&per)
            .arg(&law)
            .arg(&cd)
            .arg(&nu)
            .arg(&n)
            .arg(&self.b.x)
            .arg(&self.b.v)
            .arg(&self.b.rad)
            .arg(&mut self.b.hforce)
            .arg(&mut self.b.htorque);
        unsafe { b.launch(cfg) }.cx("launching drag_force")?;
        Ok(())
    }
}

impl<T: Real> CudaEngine<T> {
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
            let law = drag_law_code(m.drag);
            let g = cp.gpu.as_mut().expect("gpu dem");
            g.drag_force::<T>(
                &self.pstream,
                &self.k.drag_force_f64,
                &self.k.drag_force,
                (&self.rho, &self.u),
                nx,
                ny,
                periodic,
                law,
                m.drag_coefficient,
                m.nu_lb,
            )?;
            cp.host_stale = true;
            // it read the live rho and u (unless frozen): the next stream_collide,
            // which rewrites them, waits for it
            self.drag_pending = true;
            return self.launched("drag_force");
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
