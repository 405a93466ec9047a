//! Host side of the GPU DEM (kernels/dem.cu): the particle state and the pair
//! list on the device, `dem_step` (all sub-steps of one LBM step: one block, or a
//! cooperative grid for many particles) and `drag_force` (one-way). Mirrors
//! `particles::dem::Dem`; its checkpoint history has the same format as
//! `Dem::history`.
use super::engine::{Ctx, CudaOptions};
use crate::engine::ParticleInit;
use crate::params::ParticleState;
use crate::particles::dem::{dashpot_gamma, Domain, Motion, Particles};
use anyhow::{bail, Result};
use cudarc::driver::{
    CudaFunction, CudaSlice, CudaStream, DevicePtr, DeviceRepr, LaunchConfig, PushKernelArg,
};
use std::sync::Arc;

/// kernels/dem.cu DEM_STAGE_MAX.
const STAGE_MAX: i64 = 240;
/// kernels/dem.cu DEM_GRID_THREADS.
const GRID_THREADS: u32 = 256;
/// Most blocks of the cooperative grid (size of the scan's partial sums).
const GRID_MAX_BLOCKS: usize = 4096;
/// From this many particles the DEM runs on a cooperative grid (`dem_step_grid`)
/// instead of one block, unless `CudaOptions::dem_grid` says otherwise.
const GRID_MIN_PARTICLES: i64 = 1024;

/// Mirror of `struct DemArgs` in kernels/dem.cu: every field 8 bytes wide, in
/// declaration order, so `#[repr(C)]` has no padding on either side.
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct DemArgs {
    x: u64,
    v: u64,
    om: u64,
    rad: u64,
    dens: u64,
    motion: u64,
    presc: u64,
    hforce: u64,
    htorque: u64,
    cf: u64,
    ct: u64,
    wall_hist: u64,
    state: u64,
    pi: [u64; 2],
    pj: [u64; 2],
    hist: [u64; 2],
    pf: u64,
    cnt: u64,
    off: u64,
    jcnt: u64,
    joff: u64,
    jlist: u64,
    xb: u64,
    bin_of: u64,
    bcount: u64,
    bstart: u64,
    bitems: u64,
    ctl: u64,
    pending: u64,
    red: u64,
    part: u64,
    bar: u64,
    nx: f64,
    ny: f64,
    skin: f64,
    stiffness: f64,
    cg: f64,
    kt: f64,
    mu: f64,
    gx: f64,
    gy: f64,
    wbx: f64,
    wby: f64,
    n: i64,
    cap: i64,
    nbx: i64,
    nby: i64,
    substeps: i64,
    periodic: i64,
    walls: i64,
    contacts: i64,
    buoyancy: i64,
}
// SAFETY: plain old data, layout as the kernel's struct (see above).
unsafe impl DeviceRepr for DemArgs {}

pub(crate) struct GpuDem {
    pub x: CudaSlice<f64>,
    pub v: CudaSlice<f64>,
    pub om: CudaSlice<f64>,
    pub rad: CudaSlice<f64>,
    _dens: CudaSlice<f64>,
    _motion: CudaSlice<i64>,
    _presc: CudaSlice<f64>,
    /// Hydrodynamic force and torque (written by reduce_particle_forces / drag_force).
    pub hforce: CudaSlice<f64>,
    pub htorque: CudaSlice<f64>,
    _cf: CudaSlice<f64>,
    _ct: CudaSlice<f64>,
    wall_hist: CudaSlice<f64>,
    pi: [CudaSlice<u32>; 2],
    pj: [CudaSlice<u32>; 2],
    hist: [CudaSlice<f64>; 2],
    _pf: CudaSlice<f64>,
    _scratch: Vec<CudaSlice<u32>>,
    _xb: CudaSlice<f64>,
    ctl: CudaSlice<i64>,
    _pending: CudaSlice<f64>,
    _red: CudaSlice<u64>,
    _part: CudaSlice<u32>,
    _bar: CudaSlice<u32>,
    args: DemArgs,
    /// Run on the cooperative grid (`dem_step_grid`).
    pub grid: bool,
    /// Blocks of the cooperative grid (sized at the first step from the occupancy).
    grid_blocks: u32,
    threads: u32,
    /// Stage the per-particle arrays in shared memory (n <= STAGE_MAX).
    pub stage: bool,
    frozen: Option<(CudaSlice<f64>, CudaSlice<f64>)>,
}

/// Bins of the cell-linked list, as `PairList::rebuild` sizes them (radii are fixed).
fn bins(p: &Particles, d: &Domain, skin: f64) -> (usize, usize) {
    crate::particles::dem::pair_list_bins(p, d, skin)
}

fn ptr<T>(s: &CudaSlice<T>, stream: &Arc<CudaStream>) -> u64 {
    let (p, _sync) = s.device_ptr(stream);
    p
}

impl GpuDem {
    /// Device copies of the particles and an empty pair list.
    pub fn new(
        stream: &Arc<CudaStream>,
        pi: &ParticleInit,
        d: &Domain,
        frozen: Option<(&[f64], &[f64])>,
        opts: CudaOptions,
    ) -> Result<Self> {
        let p = &pi.particles;
        let n = p.len().max(1);
        let flat2 = |v: &[[f64; 2]]| -> Vec<f64> {
            let mut o: Vec<f64> = v.iter().flatten().copied().collect();
            o.resize(2 * n, 0.0);
            o
        };
        let pad = |v: &[f64], fill: f64| -> Vec<f64> {
            let mut o = v.to_vec();
            o.resize(n, fill);
            o
        };
        let up = |v: &[f64]| stream.clone_htod(v).cx("DEM upload");
        let motion: Vec<i64> = p
            .motion
            .iter()
            .map(|m| match m {
                Motion::Free => 0,
                Motion::Fixed => 1,
                Motion::Prescribed { .. } => 2,
                Motion::Rotating => 3,
            })
            .chain(std::iter::repeat(1))
            .take(n)
            .collect();
        let presc: Vec<f64> = (0..n)
            .flat_map(|k| match p.motion.get(k) {
                Some(Motion::Prescribed { v, omega }) => [v[0], v[1], *omega],
                _ => [0.0; 3],
            })
            .collect();
        let dp = pi.dem;
        let (nbx, nby) = bins(p, d, dp.skin.max(0.0));
        let cap = 32 * n + 1024;
        let z32 = |len: usize| stream.alloc_zeros::<u32>(len.max(1)).cx("DEM pair list");
        let z64 = |len: usize| stream.alloc_zeros::<f64>(len.max(1)).cx("DEM pair list");
        // pending history (restart): triples, applied after the first build;
        // wall history set directly
        let mut pending = vec![0.0];
        let mut npending: i64 = -1;
        let mut wall = vec![0.0; 2 * n];
        if !pi.dem_history.is_empty() {
            let h = &pi.dem_history;
            let np = h[0] as usize;
            pending = h[1..1 + 3 * np].to_vec();
            if pending.is_empty() {
                pending.push(0.0);
            }
            npending = np as i64;
            let base = 1 + 3 * np;
            let nw = h[base] as usize;
            for i in 0..nw.min(n) {
                wall[2 * i] = h[base + 1 + 2 * i];
                wall[2 * i + 1] = h[base + 2 + 2 * i];
            }
        }
        let ctl = stream
            .clone_htod(&[0i64, 0, 0, 0, 0, npending, 0, 0])
            .cx("DEM")?;
        let scratch = vec![
            z32(n)?,             // cnt
            z32(n + 1)?,         // off
            z32(n)?,             // jcnt
            z32(n + 1)?,         // joff
            z32(cap)?,           // jlist
            z32(n)?,             // bin_of
            z32(nbx * nby)?,     // bcount
            z32(nbx * nby + 1)?, // bstart
            z32(n)?,             // bitems
        ];
        let g = Self {
            x: up(&flat2(&p.x))?,
            v: up(&flat2(&p.v))?,
            om: up(&pad(&p.omega, 0.0))?,
            rad: up(&pad(&p.radius, 1.0))?,
            _dens: up(&pad(&p.density, 1.0))?,
            _motion: stream.clone_htod(&motion).cx("DEM upload")?,
            _presc: up(&presc)?,
            hforce: up(&flat2(&p.force))?,
            htorque: up(&pad(&p.torque, 0.0))?,
            _cf: z64(2 * n)?,
            _ct: z64(n)?,
            wall_hist: up(&wall)?,
            pi: [z32(cap)?, z32(cap)?],
            pj: [z32(cap)?, z32(cap)?],
            hist: [z64(cap)?, z64(cap)?],
            _pf: z64(4 * cap)?,
            _scratch: scratch,
            _xb: z64(2 * n)?,
            ctl,
            _pending: up(&pending)?,
            _red: stream.alloc_zeros::<u64>(3).cx("DEM")?,
            _part: z32(GRID_MAX_BLOCKS + 1)?,
            _bar: z32(2)?,
            args: DemArgs::default(),
            grid: opts
                .dem_grid
                .unwrap_or(p.len() as i64 >= GRID_MIN_PARTICLES),
            grid_blocks: 0,
            threads: (p.len().max(64).next_power_of_two() as u32).min(512),
            stage: opts.dem_stage,
            frozen: match frozen {
                Some((u, rho)) => Some((up(u)?, up(rho)?)),
                None => None,
            },
        };
        let mut g = g;
        let s = stream;
        g.args = DemArgs {
            x: ptr(&g.x, s),
            v: ptr(&g.v, s),
            om: ptr(&g.om, s),
            rad: ptr(&g.rad, s),
            dens: ptr(&g._dens, s),
            motion: ptr(&g._motion, s),
            presc: ptr(&g._presc, s),
            hforce: ptr(&g.hforce, s),
            htorque: ptr(&g.htorque, s),
            cf: ptr(&g._cf, s),
            ct: ptr(&g._ct, s),
            wall_hist: ptr(&g.wall_hist, s),
            state: 0,
            pi: [ptr(&g.pi[0], s), ptr(&g.pi[1], s)],
            pj: [ptr(&g.pj[0], s), ptr(&g.pj[1], s)],
            hist: [ptr(&g.hist[0], s), ptr(&g.hist[1], s)],
            pf: ptr(&g._pf, s),
            cnt: ptr(&g._scratch[0], s),
            off: ptr(&g._scratch[1], s),
            jcnt: ptr(&g._scratch[2], s),
            joff: ptr(&g._scratch[3], s),
            jlist: ptr(&g._scratch[4], s),
            xb: ptr(&g._xb, s),
            bin_of: ptr(&g._scratch[5], s),
            bcount: ptr(&g._scratch[6], s),
            bstart: ptr(&g._scratch[7], s),
            bitems: ptr(&g._scratch[8], s),
            ctl: ptr(&g.ctl, s),
            pending: ptr(&g._pending, s),
            red: ptr(&g._red, s),
            part: ptr(&g._part, s),
            bar: ptr(&g._bar, s),
            nx: d.nx,
            ny: d.ny,
            skin: dp.skin.max(0.0),
            stiffness: dp.stiffness,
            cg: dp.restitution.map_or(0.0, |e| dashpot_gamma(e, 1.0, 1.0)),
            kt: dp.tangential_stiffness,
            mu: dp.friction,
            gx: dp.gravity[0],
            gy: dp.gravity[1],
            wbx: d.nx / nbx as f64,
            wby: d.ny / nby as f64,
            n: p.len() as i64,
            cap: cap as i64,
            nbx: nbx as i64,
            nby: nby as i64,
            substeps: dp.substeps.max(1) as i64,
            periodic: d.periodic_x as i64,
            walls: dp.walls as i64,
            contacts: 1,
            buoyancy: dp.buoyancy as i64,
        };
        Ok(g)
    }

    /// `dem_step` (one block) or `dem_step_grid` (cooperative grid) kernel: one
    /// LBM step of sub-steps; writes `state` for the PSC.
    pub fn dem_step(
        &mut self,
        stream: &Arc<CudaStream>,
        funcs: (&CudaFunction, &CudaFunction),
        state: &mut CudaSlice<ParticleState>,
        contacts: bool,
    ) -> Result<()> {
        if self.args.n == 0 {
            return Ok(());
        }
        let mut a = self.args;
        a.state = ptr(state, stream);
        a.contacts = contacts as i64;
        if self.grid {
            if self.grid_blocks == 0 {
                let per_sm = funcs
                    .1
                    .occupancy_max_active_blocks_per_multiprocessor(GRID_THREADS, 0, None)
                    .cx("DEM grid occupancy")?;
                let sms = stream
                    .context()
                    .attribute(
                        cudarc::driver::sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_MULTIPROCESSOR_COUNT,
                    )
                    .cx("DEM grid: multiprocessors")?;
                let resident = (per_sm as usize * sms.max(1) as usize).clamp(1, GRID_MAX_BLOCKS);
                let want = (a.n as usize).div_ceil(GRID_THREADS as usize);
                self.grid_blocks = want.clamp(1, resident) as u32;
            }
            let cfg = LaunchConfig {
                grid_dim: (self.grid_blocks, 1, 1),
                block_dim: (GRID_THREADS, 1, 1),
                shared_mem_bytes: 0,
            };
            unsafe {
                stream
                    .launch_builder(funcs.1)
                    .arg(&a)
                    .launch_cooperative(cfg)
            }
            .cx("launching dem_step_grid")?;
            return Ok(());
        }
        let stage = (self.stage && a.n <= STAGE_MAX) as i32;
        let cfg = LaunchConfig {
            grid_dim: (1, 1, 1),
            block_dim: (self.threads, 1, 1),
            shared_mem_bytes: if stage != 0 { 18 * 8 * a.n as u32 } else { 0 },
        };
        unsafe {
            stream
                .launch_builder(funcs.0)
                .arg(&a)
                .arg(&stage)
                .launch(cfg)
        }
        .cx("launching dem_step")?;
        Ok(())
    }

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
            .arg(&self.x)
            .arg(&self.v)
            .arg(&self.rad)
            .arg(&mut self.hforce)
            .arg(&mut self.htorque);
        unsafe { b.launch(cfg) }.cx("launching drag_force")?;
        Ok(())
    }

    /// Fails when a pair-list build overflowed its capacity (checked where the
    /// host waits anyway).
    pub fn check(&self, stream: &Arc<CudaStream>) -> Result<()> {
        let c: Vec<i64> = stream.clone_dtoh(&self.ctl).cx("DEM state")?;
        stream.synchronize().cx("DEM state")?;
        if c[4] != 0 {
            bail!(
                "the GPU DEM pair list needs {} pairs, more than its capacity {}",
                c[4],
                self.args.cap
            );
        }
        Ok(())
    }

    /// Positions, velocities and hydrodynamic forces into the host particles.
    pub fn download(&self, stream: &Arc<CudaStream>, p: &mut Particles) -> Result<()> {
        self.check(stream)?;
        let n = p.len();
        let x: Vec<f64> = stream.clone_dtoh(&self.x).cx("DEM state")?;
        let v: Vec<f64> = stream.clone_dtoh(&self.v).cx("DEM state")?;
        let om: Vec<f64> = stream.clone_dtoh(&self.om).cx("DEM state")?;
        let f: Vec<f64> = stream.clone_dtoh(&self.hforce).cx("DEM state")?;
        let t: Vec<f64> = stream.clone_dtoh(&self.htorque).cx("DEM state")?;
        stream.synchronize().cx("DEM state")?;
        for k in 0..n {
            p.x[k] = [x[2 * k], x[2 * k + 1]];
            p.v[k] = [v[2 * k], v[2 * k + 1]];
            p.omega[k] = om[k];
            p.force[k] = [f[2 * k], f[2 * k + 1]];
            p.torque[k] = t[k];
        }
        Ok(())
    }

    /// Tangential history in `Dem::history`'s format.
    pub fn history(&self, stream: &Arc<CudaStream>) -> Result<Vec<f64>> {
        let c: Vec<i64> = stream.clone_dtoh(&self.ctl).cx("DEM state")?;
        stream.synchronize().cx("DEM state")?;
        let n = self.args.n as usize;
        let mut out = vec![0.0];
        if c[2] != 0 {
            let cur = c[0] as usize;
            let np = c[1] as usize;
            let pi: Vec<u32> = stream.clone_dtoh(&self.pi[cur]).cx("DEM state")?;
            let pj: Vec<u32> = stream.clone_dtoh(&self.pj[cur]).cx("DEM state")?;
            let h: Vec<f64> = stream.clone_dtoh(&self.hist[cur]).cx("DEM state")?;
            stream.synchronize().cx("DEM state")?;
            for k in 0..np {
                if h[k] != 0.0 {
                    out.extend([f64::from(pi[k]), f64::from(pj[k]), h[k]]);
                }
            }
        }
        out[0] = ((out.len() - 1) / 3) as f64;
        if c[2] != 0 {
            let w: Vec<f64> = stream.clone_dtoh(&self.wall_hist).cx("DEM state")?;
            stream.synchronize().cx("DEM state")?;
            out.push(n as f64);
            out.extend(&w[..2 * n]);
        } else {
            out.push(0.0);
        }
        Ok(out)
    }
}
