//! Fluid stage of the CUDA engine: the launches of the kernels of kernels/fluid.cu
//! (`stream_collide`, `absorb`, `check_stability`) on the fluid stream; CPU twins
//! in cpu::fluid and cpu::first_unstable.
use super::engine::{Ctx, CudaEngine};
use super::Real;
use anyhow::Result;
use cudarc::driver::{LaunchConfig, PushKernelArg};

impl<T: Real> CudaEngine<T> {
    /// The launch grid of the fluid kernels (`stream_collide`, `stream_collide_psc`):
    /// `block` threads along x, a row of blocks per lattice row or `grid_rows`
    /// rows of blocks that loop over the rows.
    pub(crate) fn fluid_grid(&self) -> LaunchConfig {
        let (nx, ny) = (self.params.nx as u32, self.params.ny as u32);
        let rows = if self.grid_rows == 0 {
            ny
        } else {
            self.grid_rows.min(ny)
        };
        LaunchConfig {
            grid_dim: (nx.div_ceil(self.block), rows.min(65535), 1),
            block_dim: (self.block, 1, 1),
            shared_mem_bytes: 0,
        }
    }

    /// `stream_collide` kernel over the whole lattice, `f` -> `f_next`, without
    /// the PSC pass or the swap (the engine's `stream_collide` does both).
    pub fn launch_stream_collide(&mut self, write_macro: bool) -> Result<()> {
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        let cfg = self.fluid_grid();
        if self.drag_pending {
            self.fluid_wait_particles()?;
            self.drag_pending = false;
        }
        let func = match (self.wide, self.streaming) {
            (false, false) => &self.k.stream_collide,
            (true, false) => &self.k.stream_collide_wide,
            (false, true) => &self.k.stream_collide_cs,
            (true, true) => &self.k.stream_collide_wide_cs,
        };
        unsafe {
            self.stream
                .launch_builder(func)
                .arg(&p)
                .arg(&self.f)
                .arg(&mut self.f_next)
                .arg(&mut self.rho)
                .arg(&mut self.u)
                .launch(cfg)
        }
        .cx("launching stream_collide")?;
        self.launched("stream_collide")
    }

    /// The absorbing layer on `f_next` (kernels/fluid.cu `absorb`), if the case has one.
    pub(crate) fn absorb(&mut self) -> Result<()> {
        let w = self.params.absorb_cells as u32;
        if w == 0 {
            return Ok(());
        }
        let cfg = LaunchConfig {
            grid_dim: (w.div_ceil(128), (self.params.ny as u32).min(65535), 1),
            block_dim: (128, 1, 1),
            shared_mem_bytes: 0,
        };
        unsafe {
            self.stream
                .launch_builder(&self.k.absorb)
                .arg(&self.params)
                .arg(&mut self.f_next)
                .launch(cfg)
        }
        .cx("launching absorb")?;
        self.launched("absorb")
    }

    /// `check_stability` kernel: the first bad cell, or None.
    pub fn check_stability_cell(&mut self, range: [f64; 2]) -> Result<Option<usize>> {
        self.stream
            .memcpy_htod(&[u64::MAX], &mut self.bad)
            .cx("check_stability")?;
        let n = self.n as u64;
        let cfg = LaunchConfig {
            grid_dim: (n.div_ceil(256).min(1 << 16) as u32, 1, 1),
            block_dim: (256, 1, 1),
            shared_mem_bytes: 0,
        };
        unsafe {
            self.stream
                .launch_builder(&self.k.check_stability)
                .arg(&self.rho)
                .arg(&self.u)
                .arg(&n)
                .arg(&range[0])
                .arg(&range[1])
                .arg(&mut self.bad)
                .launch(cfg)
        }
        .cx("launching check_stability")?;
        let r: Vec<u64> = self.stream.clone_dtoh(&self.bad).cx("check_stability")?;
        self.stream.synchronize().cx("check_stability")?;
        Ok((r[0] != u64::MAX).then_some(r[0] as usize))
    }
}
