//! DEM stage of the CUDA engine (kernels/dem.cu): the particle state and the pair
//! list on the device, `dem_step` (all sub-steps of one LBM step: one block, or a
//! cooperative grid for many particles), and the engine's `dem_step` on the device
//! or, with `CudaOptions::host_dem`, on the host. Mirrors `particles::dem::Dem`;
//! its checkpoint history has the same format as `Dem::history`.
use super::engine::{CudaEngine, CudaOptions};
use super::launch::{arg, Kernel, Lane, Launcher};
use super::Real;
use crate::engine::ParticleInit;
use crate::params::{KERNEL_DEM_STEP, KERNEL_DEM_STEP_GRID, MOTION_FIXED};
use crate::particles::dem::{dashpot_gamma, Domain, Motion, Particles};
use anyhow::{bail, Result};
use cudarc::driver::LaunchConfig;

/// kernels/dem.cu DEM_STAGE_MAX.
const STAGE_MAX: i64 = 200;
/// A block of `dem_step_grid` (kernels/params.h).
const GRID_THREADS: u32 = crate::params::DEM_GRID_THREADS as u32;
/// Most blocks of the cooperative grid (size of the scan's partial sums).
const GRID_MAX_BLOCKS: usize = 4096;
/// From this many particles the DEM runs on a cooperative grid (`dem_step_grid`)
/// instead of one block, unless `CudaOptions::dem_grid` says otherwise.
const GRID_MIN_PARTICLES: i64 = 1024;

/// The DEM kernels' arguments, declared once in kernels/params.h (device
/// addresses as u64 on this side).
pub(crate) use crate::params::DemArgs;

/// Every array of the DEM state and pair list (kernels/dem.cu `DemArgs`), with U
/// the u32 arrays, F the f64, I the i64 and L the u64 ones: host vectors from
/// [`HostBuffers::prepare`], uploaded by [`GpuDem`].
pub(crate) struct DemBuffers<U, F, I, L> {
    pub x: F,
    pub v: F,
    pub om: F,
    /// The state a force pass writes (kernels/dem.cu force_pass).
    pub xn: F,
    pub vn: F,
    pub omn: F,
    pub rad: F,
    pub dens: F,
    pub motion: I,
    pub presc: F,
    /// Hydrodynamic force and torque (written by reduce_particle_forces / drag_force).
    pub hforce: F,
    pub htorque: F,
    pub cf: F,
    pub ct: F,
    pub wall_hist: F,
    pub pi: [U; 2],
    pub pj: [U; 2],
    pub hist: [F; 2],
    /// The pairs' history as their second particle keeps it.
    pub histj: F,
    /// The pairs' forces of a force pass in one block (4 a pair).
    pub pf: F,
    pub cnt: U,
    pub off: U,
    pub jcnt: U,
    pub joff: U,
    pub jlist: U,
    pub xb: F,
    pub bin_of: U,
    pub bcount: U,
    pub bstart: U,
    pub bitems: U,
    pub ctl: I,
    pub pending: F,
    pub red: L,
    pub part: U,
    pub bar: U,
}

pub(crate) type HostBuffers = DemBuffers<Vec<u32>, Vec<f64>, Vec<i64>, Vec<u64>>;
type LaunchBuffers<L> = DemBuffers<
    <L as Launcher>::Buf<u32>,
    <L as Launcher>::Buf<f64>,
    <L as Launcher>::Buf<i64>,
    <L as Launcher>::Buf<u64>,
>;

impl HostBuffers {
    /// The initial arrays of the particles of `pi` (restart history included) and
    /// an empty pair list; with the scalars of `DemArgs` (pointers left 0).
    pub fn prepare(pi: &ParticleInit, d: &Domain) -> (Self, DemArgs) {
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
        let motion: Vec<i64> = p
            .motion
            .iter()
            .map(|m| i64::from(m.code()))
            .chain(std::iter::repeat(i64::from(MOTION_FIXED)))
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
        let z32 = |len: usize| vec![0u32; len.max(1)];
        let z64 = |len: usize| vec![0.0f64; len.max(1)];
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
        let b = Self {
            x: flat2(&p.x),
            v: flat2(&p.v),
            om: pad(&p.omega, 0.0),
            xn: z64(2 * n),
            vn: z64(2 * n),
            omn: z64(n),
            rad: pad(&p.radius, 1.0),
            dens: pad(&p.density, 1.0),
            motion,
            presc,
            hforce: flat2(&p.force),
            htorque: pad(&p.torque, 0.0),
            cf: z64(2 * n),
            ct: z64(n),
            wall_hist: wall,
            pi: [z32(cap), z32(cap)],
            pj: [z32(cap), z32(cap)],
            hist: [z64(cap), z64(cap)],
            histj: z64(cap),
            pf: z64(4 * cap),
            cnt: z32(n),
            off: z32(n + 1),
            jcnt: z32(n),
            joff: z32(n + 1),
            jlist: z32(cap),
            xb: z64(2 * n),
            bin_of: z32(n),
            bcount: z32(nbx * nby),
            bstart: z32(nbx * nby + 1),
            bitems: z32(n),
            ctl: vec![0i64, 0, 0, 0, 0, npending, 0, 0],
            pending,
            red: vec![0u64; 3],
            part: z32(GRID_MAX_BLOCKS + 1),
            bar: z32(2),
        };
        let args = DemArgs {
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
            uw0: dp.wall_velocity[0],
            uw1: dp.wall_velocity[1],
            n: p.len() as i64,
            cap: cap as i64,
            nbx: nbx as i64,
            nby: nby as i64,
            substeps: dp.substeps.max(1) as i64,
            periodic: d.periodic_x as i64,
            walls: dp.walls as i64,
            contacts: 1,
            buoyancy: dp.buoyancy as i64,
            ..DemArgs::default()
        };
        (b, args)
    }
}

impl<U, F, I, L> DemBuffers<U, F, I, L> {
    /// Every array converted (e.g. uploaded), field by field.
    pub fn map<U2, F2, I2, L2>(
        self,
        mut u: impl FnMut(U) -> Result<U2>,
        mut f: impl FnMut(F) -> Result<F2>,
        mut i: impl FnMut(I) -> Result<I2>,
        mut l: impl FnMut(L) -> Result<L2>,
    ) -> Result<DemBuffers<U2, F2, I2, L2>> {
        let [pi0, pi1] = self.pi;
        let [pj0, pj1] = self.pj;
        let [h0, h1] = self.hist;
        Ok(DemBuffers {
            x: f(self.x)?,
            v: f(self.v)?,
            om: f(self.om)?,
            xn: f(self.xn)?,
            vn: f(self.vn)?,
            omn: f(self.omn)?,
            rad: f(self.rad)?,
            dens: f(self.dens)?,
            motion: i(self.motion)?,
            presc: f(self.presc)?,
            hforce: f(self.hforce)?,
            htorque: f(self.htorque)?,
            cf: f(self.cf)?,
            ct: f(self.ct)?,
            wall_hist: f(self.wall_hist)?,
            pi: [u(pi0)?, u(pi1)?],
            pj: [u(pj0)?, u(pj1)?],
            hist: [f(h0)?, f(h1)?],
            histj: f(self.histj)?,
            pf: f(self.pf)?,
            cnt: u(self.cnt)?,
            off: u(self.off)?,
            jcnt: u(self.jcnt)?,
            joff: u(self.joff)?,
            jlist: u(self.jlist)?,
            xb: f(self.xb)?,
            bin_of: u(self.bin_of)?,
            bcount: u(self.bcount)?,
            bstart: u(self.bstart)?,
            bitems: u(self.bitems)?,
            ctl: i(self.ctl)?,
            pending: f(self.pending)?,
            red: l(self.red)?,
            part: u(self.part)?,
            bar: u(self.bar)?,
        })
    }

    /// `a` with every array pointer set (all but `state`, set per launch).
    pub fn pointers(
        &self,
        mut a: DemArgs,
        u: impl Fn(&U) -> u64,
        f: impl Fn(&F) -> u64,
        i: impl Fn(&I) -> u64,
        l: impl Fn(&L) -> u64,
    ) -> DemArgs {
        a.x = f(&self.x);
        a.v = f(&self.v);
        a.om = f(&self.om);
        a.xn = f(&self.xn);
        a.vn = f(&self.vn);
        a.omn = f(&self.omn);
        a.rad = f(&self.rad);
        a.dens = f(&self.dens);
        a.motion = i(&self.motion);
        a.presc = f(&self.presc);
        a.hforce = f(&self.hforce);
        a.htorque = f(&self.htorque);
        a.cf = f(&self.cf);
        a.ct = f(&self.ct);
        a.wall_hist = f(&self.wall_hist);
        a.pi = [u(&self.pi[0]), u(&self.pi[1])];
        a.pj = [u(&self.pj[0]), u(&self.pj[1])];
        a.hist = [f(&self.hist[0]), f(&self.hist[1])];
        a.histj = f(&self.histj);
        a.pf = f(&self.pf);
        a.cnt = u(&self.cnt);
        a.off = u(&self.off);
        a.jcnt = u(&self.jcnt);
        a.joff = u(&self.joff);
        a.jlist = u(&self.jlist);
        a.xb = f(&self.xb);
        a.bin_of = u(&self.bin_of);
        a.bcount = u(&self.bcount);
        a.bstart = u(&self.bstart);
        a.bitems = u(&self.bitems);
        a.ctl = i(&self.ctl);
        a.pending = f(&self.pending);
        a.red = l(&self.red);
        a.part = u(&self.part);
        a.bar = u(&self.bar);
        a
    }
}

pub(crate) struct GpuDem<L: Launcher> {
    pub b: LaunchBuffers<L>,
    pub(super) args: DemArgs,
    /// Run on the cooperative grid (`dem_step_grid`).
    pub grid: bool,
    /// Blocks of the cooperative grid (sized at the first step from the occupancy).
    grid_blocks: u32,
    threads: u32,
    /// Stage the per-particle arrays in shared memory (n <= STAGE_MAX).
    pub stage: bool,
    /// The frozen fields of one-way coupling (u, rho), f64, when the case has them.
    pub(super) frozen: Option<(L::Buf<f64>, L::Buf<f64>)>,
}

/// Bins of the cell-linked list, as `PairList::rebuild` sizes them (radii are fixed).
fn bins(p: &Particles, d: &Domain, skin: f64) -> (usize, usize) {
    crate::particles::dem::pair_list_bins(p, d, skin)
}

impl<L: Launcher> GpuDem<L> {
    /// The launcher's copies of the particles and an empty pair list.
    pub fn new(
        l: &L,
        pi: &ParticleInit,
        d: &Domain,
        frozen: Option<(&[f64], &[f64])>,
        opts: CudaOptions,
    ) -> Result<Self> {
        let (host, scalars) = HostBuffers::prepare(pi, d);
        let up = Lane::Fluid;
        let b = host.map(
            |v| l.upload(up, &v, "DEM upload"),
            |v| l.upload(up, &v, "DEM upload"),
            |v| l.upload(up, &v, "DEM upload"),
            |v| l.upload(up, &v, "DEM upload"),
        )?;
        let args = b.pointers(
            scalars,
            |v| l.addr(v),
            |v| l.addr(v),
            |v| l.addr(v),
            |v| l.addr(v),
        );
        let n = pi.particles.len();
        Ok(Self {
            b,
            args,
            grid: opts.dem_grid.unwrap_or(n as i64 >= GRID_MIN_PARTICLES),
            grid_blocks: 0,
            threads: (n.max(64).next_power_of_two() as u32).min(crate::params::DEM_THREADS as u32),
            stage: opts.dem_stage,
            frozen: match frozen {
                Some((u, rho)) => Some((
                    l.upload(up, u, "DEM upload")?,
                    l.upload(up, rho, "DEM upload")?,
                )),
                None => None,
            },
        })
    }

    /// `dem_step` (one block) or `dem_step_grid` (cooperative grid) kernel: one
    /// LBM step of sub-steps; writes the PSC states at address `state`.
    pub fn dem_step(&mut self, l: &L, state: u64, contacts: bool) -> Result<()> {
        if self.args.n == 0 {
            return Ok(());
        }
        let mut a = self.args;
        a.state = state;
        a.contacts = contacts as i64;
        if self.grid {
            let k = Kernel::f64(KERNEL_DEM_STEP_GRID);
            if self.grid_blocks == 0 {
                let resident =
                    (l.resident_blocks(k, GRID_THREADS)? as usize).clamp(1, GRID_MAX_BLOCKS);
                let want = (a.n as usize).div_ceil(GRID_THREADS as usize);
                self.grid_blocks = want.clamp(1, resident) as u32;
            }
            let cfg = LaunchConfig {
                grid_dim: (self.grid_blocks, 1, 1),
                block_dim: (GRID_THREADS, 1, 1),
                shared_mem_bytes: 0,
            };
            // SAFETY: (DemArgs), the addresses of self.b; the grid is resident
            return unsafe { l.launch_cooperative(Lane::Particles, k, cfg, &mut [arg(&a)]) };
        }
        let stage = (self.stage && a.n <= STAGE_MAX) as i32;
        let cfg = LaunchConfig {
            grid_dim: (1, 1, 1),
            block_dim: (self.threads, 1, 1),
            shared_mem_bytes: if stage != 0 { 23 * 8 * a.n as u32 } else { 0 },
        };
        // SAFETY: (DemArgs, int stage), the staging buffer sized for n particles
        unsafe {
            l.launch(
                Lane::Particles,
                Kernel::f64(KERNEL_DEM_STEP),
                cfg,
                &mut [arg(&a), arg(&stage)],
            )
        }
    }

    /// Fails when a pair-list build overflowed its capacity (checked where the
    /// host waits anyway).
    pub fn check(&self, l: &L) -> Result<()> {
        let c: Vec<i64> = l.read(Lane::Particles, &self.b.ctl, "DEM state")?;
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
    pub fn download(&self, l: &L, p: &mut Particles) -> Result<()> {
        self.check(l)?;
        let get = |b: &L::Buf<f64>| l.read(Lane::Particles, b, "DEM state");
        let (x, v, om) = (get(&self.b.x)?, get(&self.b.v)?, get(&self.b.om)?);
        let (f, t) = (get(&self.b.hforce)?, get(&self.b.htorque)?);
        particles_from(&x, &v, &om, &f, &t, p);
        Ok(())
    }

    /// Tangential history in `Dem::history`'s format.
    pub fn history(&self, l: &L) -> Result<Vec<f64>> {
        let what = "DEM state";
        let c: Vec<i64> = l.read(Lane::Particles, &self.b.ctl, what)?;
        let cur = c[0] as usize;
        let pi = l.read(Lane::Particles, &self.b.pi[cur], what)?;
        let pj = l.read(Lane::Particles, &self.b.pj[cur], what)?;
        let h = l.read(Lane::Particles, &self.b.hist[cur], what)?;
        let w = l.read(Lane::Particles, &self.b.wall_hist, what)?;
        Ok(history_of(self.args.n as usize, &c, &pi, &pj, &h, &w))
    }
}

/// The tangential history in `Dem::history`'s format from the DEM arrays: ctl,
/// the current pair buffers (pi, pj, hist) and the wall history.
pub(crate) fn history_of(
    n: usize,
    ctl: &[i64],
    pi: &[u32],
    pj: &[u32],
    h: &[f64],
    wall: &[f64],
) -> Vec<f64> {
    let mut out = vec![0.0];
    let built = ctl[2] != 0;
    if built {
        for k in 0..ctl[1] as usize {
            if h[k] != 0.0 {
                out.extend([f64::from(pi[k]), f64::from(pj[k]), h[k]]);
            }
        }
    }
    out[0] = ((out.len() - 1) / 3) as f64;
    if built {
        out.push(n as f64);
        out.extend(&wall[..2 * n]);
    } else {
        out.push(0.0);
    }
    out
}

/// Positions, velocities, angular velocities and hydrodynamic forces of the DEM
/// arrays into the host particles.
pub(crate) fn particles_from(
    x: &[f64],
    v: &[f64],
    om: &[f64],
    f: &[f64],
    t: &[f64],
    p: &mut Particles,
) {
    for k in 0..p.len() {
        p.x[k] = [x[2 * k], x[2 * k + 1]];
        p.v[k] = [v[2 * k], v[2 * k + 1]];
        p.omega[k] = om[k];
        p.force[k] = [f[2 * k], f[2 * k + 1]];
        p.torque[k] = t[k];
    }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// DEM sub-steps: the kernels' DEM, or the CPU's on the host copy of the particles.
    pub(crate) fn dem_step_impl(&mut self, contacts: bool) -> Result<()> {
        let d = self.domain();
        if self.parts.as_ref().is_some_and(|cp| cp.gpu.is_some()) {
            // the DEM rewrites the states psc_collide (fluid stream) reads
            self.particles_wait_psc()?;
        }
        let Some(cp) = self.parts.as_mut() else {
            return Ok(());
        };
        match cp.gpu.as_mut() {
            Some(g) => {
                g.dem_step(&self.l, self.l.addr(&cp.b.state), contacts)?;
                cp.host_stale = true;
                Ok(())
            }
            None => {
                cp.dem.step_with(&mut cp.particles, &d, contacts);
                Ok(())
            }
        }
    }

    pub(crate) fn dem_history_impl(&mut self) -> Result<Vec<f64>> {
        let Some(cp) = self.parts.as_ref() else {
            return Ok(Vec::new());
        };
        match &cp.gpu {
            Some(g) => g.history(&self.l),
            None => Ok(cp.dem.history()),
        }
    }
}
