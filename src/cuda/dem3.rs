//! The DEM of spheres through a launcher (kernels/dem3.cu `dem3_step`; CPU twin
//! `particles::dem3::Dem3`): the spheres' state and the pair list in the
//! launcher's buffers, one LBM step of sub-steps per launch (one block), the
//! states the sphere PSC kernels read written at its end.
use super::launch::{arg, Kernel, Lane, Launcher};
use crate::params::{
    Dem3Args, SphereState, KERNEL_DEM3_STEP, KERNEL_DEM3_STEP_GRID, MOTION_FIXED, MOTION_FREE,
    MOTION_PRESCRIBED, MOTION_ROTATING,
};
use crate::particles::dem::dashpot_gamma;
use crate::particles::dem3::{pair_list_bins3, Dem3Params, Domain3, Motion3, Spheres};
use anyhow::{bail, Result};
use cudarc::driver::LaunchConfig;

/// The one block of `dem3_step` (kernels/params.h).
const THREADS: u32 = crate::params::DEM_THREADS as u32;
/// A block of `dem3_step_grid` (kernels/params.h).
const GRID_THREADS: u32 = crate::params::DEM_GRID_THREADS as u32;
/// Most blocks of the cooperative grid (size of the scan's partial sums).
const GRID_MAX_BLOCKS: usize = 4096;
/// From this many spheres the DEM runs on a cooperative grid, unless
/// `CudaOptions::dem_grid` says otherwise (as for disks).
pub const GRID_MIN_SPHERES: usize = 1024;

fn motion_code(m: &Motion3) -> i64 {
    i64::from(match m {
        Motion3::Free => MOTION_FREE,
        Motion3::Fixed => MOTION_FIXED,
        Motion3::Prescribed { .. } => MOTION_PRESCRIBED,
        Motion3::Rotating => MOTION_ROTATING,
    })
}

/// The sphere DEM's buffers (kernels/params.h `Dem3Args`) of launcher `L`.
pub struct GpuDem3<L: Launcher> {
    x: L::Buf<f64>,
    v: L::Buf<f64>,
    om: L::Buf<f64>,
    /// The state a force pass writes (kernels/dem3.cu force_pass3).
    xn: L::Buf<f64>,
    vn: L::Buf<f64>,
    omn: L::Buf<f64>,
    rad: L::Buf<f64>,
    dens: L::Buf<f64>,
    motion: L::Buf<i64>,
    presc: L::Buf<f64>,
    hforce: L::Buf<f64>,
    htorque: L::Buf<f64>,
    cf: L::Buf<f64>,
    ct: L::Buf<f64>,
    wall_hist: L::Buf<f64>,
    /// The states the sphere PSC kernels read (written by each step).
    pub state: L::Buf<SphereState>,
    /// The pair list: two generations of (i, j, history), and its build arrays.
    pi: [L::Buf<u32>; 2],
    pj: [L::Buf<u32>; 2],
    hist: [L::Buf<f64>; 2],
    /// The pairs' history as their second sphere keeps it.
    histj: L::Buf<f64>,
    cnt: L::Buf<u32>,
    off: L::Buf<u32>,
    jcnt: L::Buf<u32>,
    joff: L::Buf<u32>,
    jlist: L::Buf<u32>,
    xb: L::Buf<f64>,
    bin_of: L::Buf<u32>,
    bcount: L::Buf<u32>,
    bstart: L::Buf<u32>,
    bitems: L::Buf<u32>,
    ctl: L::Buf<i64>,
    pending: L::Buf<f64>,
    /// The grid team's reductions, scan partial sums and barrier.
    red: L::Buf<u64>,
    part: L::Buf<u32>,
    bar: L::Buf<u32>,
    args: Dem3Args,
    n: usize,
    /// Blocks of `dem3_step_grid`; 0: one block (`dem3_step`).
    grid_blocks: u32,
}

impl<L: Launcher> GpuDem3<L> {
    /// The addresses of the spheres' x, v and radius (what `drag_force3` reads).
    pub fn drag_addrs(&self, l: &L) -> [u64; 3] {
        [l.addr(&self.x), l.addr(&self.v), l.addr(&self.rad)]
    }

    /// The launcher's copies of `s` and an empty pair list, for the box `d`.
    pub fn new(l: &L, s: &Spheres, d: &Domain3, prm: &Dem3Params) -> Result<Self> {
        Self::with_history(l, s, d, prm, &[])
    }

    /// [`GpuDem3::new`] continuing from a checkpoint's tangential history
    /// (`Dem3::history`'s form; empty: none): the walls' at once, the pairs'
    /// after the first build, as the CPU does.
    pub fn with_history(
        l: &L,
        s: &Spheres,
        d: &Domain3,
        prm: &Dem3Params,
        history: &[f64],
    ) -> Result<Self> {
        let n = s.len();
        let m = n.max(1);
        let up = Lane::Fluid;
        let flat = |v: &[[f64; 3]]| -> Vec<f64> {
            let mut o: Vec<f64> = v.iter().flatten().copied().collect();
            o.resize(3 * m, 0.0);
            o
        };
        let pad = |v: &[f64], fill: f64| -> Vec<f64> {
            let mut o = v.to_vec();
            o.resize(m, fill);
            o
        };
        let motion: Vec<i64> = (0..m)
            .map(|k| s.motion.get(k).map_or(i64::from(MOTION_FIXED), motion_code))
            .collect();
        let presc: Vec<f64> = (0..m)
            .flat_map(|k| match s.motion.get(k) {
                Some(Motion3::Prescribed { v, omega }) => {
                    [v[0], v[1], v[2], omega[0], omega[1], omega[2]]
                }
                _ => [0.0; 6],
            })
            .collect();
        let (pending, npending, wall) = split_history(history, m)?;
        let skin = prm.skin.max(0.0);
        let nb = pair_list_bins3(s, d, skin);
        let nbins = nb.iter().product::<usize>();
        let cap = 64 * m + 1024;
        let what = "sphere DEM";
        let f = |v: &[f64]| l.upload(up, v, what);
        let zf = |len: usize| l.zeros::<f64>(len.max(1), what);
        let zu = |len: usize| l.zeros::<u32>(len.max(1), what);
        let states = s.states();
        let mut state = l.zeros::<SphereState>(m, "sphere states")?;
        if n > 0 {
            l.write(up, &states, &mut state, "sphere states")?;
        }
        let mut g = Self {
            x: f(&flat(&s.x))?,
            v: f(&flat(&s.v))?,
            om: f(&flat(&s.omega))?,
            xn: zf(3 * m)?,
            vn: zf(3 * m)?,
            omn: zf(3 * m)?,
            rad: f(&pad(&s.radius, 1.0))?,
            dens: f(&pad(&s.density, 1.0))?,
            motion: l.upload(up, &motion, what)?,
            presc: f(&presc)?,
            hforce: f(&flat(&s.force))?,
            htorque: f(&flat(&s.torque))?,
            cf: zf(3 * m)?,
            ct: zf(3 * m)?,
            wall_hist: f(&wall)?,
            state,
            pi: [zu(cap)?, zu(cap)?],
            pj: [zu(cap)?, zu(cap)?],
            hist: [zf(3 * cap)?, zf(3 * cap)?],
            histj: zf(3 * cap)?,
            cnt: zu(m)?,
            off: zu(m + 1)?,
            jcnt: zu(m)?,
            joff: zu(m + 1)?,
            jlist: zu(cap)?,
            xb: zf(3 * m)?,
            bin_of: zu(m)?,
            bcount: zu(nbins)?,
            bstart: zu(nbins + 1)?,
            bitems: zu(m)?,
            ctl: l.upload(up, &[0i64, 0, 0, 0, 0, npending, 0, 0], what)?,
            pending: f(&pending)?,
            red: l.zeros::<u64>(3, what)?,
            part: zu(GRID_MAX_BLOCKS + 1)?,
            bar: zu(2)?,
            args: Dem3Args::default(),
            n,
            grid_blocks: 0,
        };
        let a = |b: &L::Buf<f64>| l.addr(b);
        let u = |b: &L::Buf<u32>| l.addr(b);
        g.args = Dem3Args {
            x: a(&g.x),
            v: a(&g.v),
            om: a(&g.om),
            xn: a(&g.xn),
            vn: a(&g.vn),
            omn: a(&g.omn),
            rad: a(&g.rad),
            dens: a(&g.dens),
            motion: l.addr(&g.motion),
            presc: a(&g.presc),
            hforce: a(&g.hforce),
            htorque: a(&g.htorque),
            cf: a(&g.cf),
            ct: a(&g.ct),
            wall_hist: a(&g.wall_hist),
            state: l.addr(&g.state),
            pi: [u(&g.pi[0]), u(&g.pi[1])],
            pj: [u(&g.pj[0]), u(&g.pj[1])],
            hist: [a(&g.hist[0]), a(&g.hist[1])],
            histj: a(&g.histj),
            cnt: u(&g.cnt),
            off: u(&g.off),
            jcnt: u(&g.jcnt),
            joff: u(&g.joff),
            jlist: u(&g.jlist),
            xb: a(&g.xb),
            bin_of: u(&g.bin_of),
            bcount: u(&g.bcount),
            bstart: u(&g.bstart),
            bitems: u(&g.bitems),
            ctl: l.addr(&g.ctl),
            pending: a(&g.pending),
            red: 0,
            part: 0,
            bar: 0,
            len: d.n,
            skin,
            stiffness: prm.stiffness,
            cg: prm.restitution.map_or(0.0, |e| dashpot_gamma(e, 1.0, 1.0)),
            kt: prm.tangential_stiffness,
            mu: prm.friction,
            g: prm.gravity,
            uw0: prm.wall_velocity[0],
            uw1: prm.wall_velocity[1],
            n: n as i64,
            cap: cap as i64,
            substeps: prm.substeps.max(1) as i64,
            contacts: 1,
            buoyancy: prm.buoyancy as i64,
            walls: prm.walls as i64,
            nb: nb.map(|v| v as i64),
            periodic: d.periodic.map(i64::from),
        };
        Ok(g)
    }

    /// Steps on a cooperative grid (`dem3_step_grid`, as many blocks of
    /// GRID_THREADS as the spheres fill and the card keeps resident) or in one
    /// block (`dem3_step`); the same bits either way.
    pub fn set_grid(&mut self, l: &L, on: bool) -> Result<()> {
        if !on {
            self.grid_blocks = 0;
            self.args.red = 0;
            return Ok(());
        }
        let k = Kernel::f64(KERNEL_DEM3_STEP_GRID);
        let resident = (l.resident_blocks(k, GRID_THREADS)? as usize).clamp(1, GRID_MAX_BLOCKS);
        self.grid_blocks = self.n.div_ceil(GRID_THREADS as usize).clamp(1, resident) as u32;
        self.args.red = l.addr(&self.red);
        self.args.part = l.addr(&self.part);
        self.args.bar = l.addr(&self.bar);
        Ok(())
    }

    /// Sphere-sphere contacts on (four-way) or off (two-way: walls only) from
    /// the next step.
    pub fn set_contacts(&mut self, on: bool) {
        self.args.contacts = i64::from(on);
    }

    /// The steps read the hydrodynamic force and torque (3 per sphere, f64)
    /// from these addresses of the launcher (the PSC reduction's output)
    /// instead of the buffers [`GpuDem3::set_hydro`] fills.
    pub fn read_hydro_from(&mut self, force: u64, torque: u64) {
        self.args.hforce = force;
        self.args.htorque = torque;
    }

    /// The tangential history in `Dem3::history`'s form (waits for the
    /// particle lane).
    pub fn history(&self, l: &L) -> Result<Vec<f64>> {
        let what = "sphere DEM";
        let c: Vec<i64> = l.read(Lane::Particles, &self.ctl, what)?;
        let mut out = vec![0.0];
        if c[2] != 0 {
            let cur = c[0] as usize;
            let pi = l.read(Lane::Particles, &self.pi[cur], what)?;
            let pj = l.read(Lane::Particles, &self.pj[cur], what)?;
            let h = l.read(Lane::Particles, &self.hist[cur], what)?;
            for k in 0..c[1] as usize {
                let xi = &h[3 * k..3 * k + 3];
                if xi != [0.0; 3] {
                    out.extend([f64::from(pi[k]), f64::from(pj[k]), xi[0], xi[1], xi[2]]);
                }
            }
        }
        out[0] = ((out.len() - 1) / 5) as f64;
        if c[2] != 0 {
            let w = l.read(Lane::Particles, &self.wall_hist, what)?;
            out.push(self.n as f64);
            out.extend(&w[..12 * self.n]);
        } else {
            out.push(0.0);
        }
        Ok(out)
    }

    /// The hydrodynamic force and torque the next step holds.
    pub fn set_hydro(&mut self, l: &L, force: &[[f64; 3]], torque: &[[f64; 3]]) -> Result<()> {
        let flat = |v: &[[f64; 3]]| -> Vec<f64> { v.iter().flatten().copied().collect() };
        l.write(
            Lane::Particles,
            &flat(force),
            &mut self.hforce,
            "sphere forces",
        )?;
        l.write(
            Lane::Particles,
            &flat(torque),
            &mut self.htorque,
            "sphere torques",
        )
    }

    /// One LBM step of DEM sub-steps (particle lane), then the overflow check.
    pub fn step(&self, l: &L) -> Result<()> {
        self.launch(l)?;
        self.check(l)
    }

    /// The kernel of one step alone (particle lane).
    pub fn launch(&self, l: &L) -> Result<()> {
        if self.n == 0 {
            return Ok(());
        }
        if self.grid_blocks > 0 {
            let cfg = LaunchConfig {
                grid_dim: (self.grid_blocks, 1, 1),
                block_dim: (GRID_THREADS, 1, 1),
                shared_mem_bytes: 0,
            };
            // SAFETY: (Dem3Args), the addresses of self's buffers; the grid is resident
            return unsafe {
                l.launch_cooperative(
                    Lane::Particles,
                    Kernel::f64(KERNEL_DEM3_STEP_GRID),
                    cfg,
                    &mut [arg(&self.args)],
                )
            };
        }
        let cfg = LaunchConfig {
            grid_dim: (1, 1, 1),
            block_dim: (THREADS, 1, 1),
            shared_mem_bytes: 0,
        };
        // SAFETY: (Dem3Args), the addresses of self's buffers
        unsafe {
            l.launch(
                Lane::Particles,
                Kernel::f64(KERNEL_DEM3_STEP),
                cfg,
                &mut [arg(&self.args)],
            )
        }
    }

    /// Fails when a step's pair list overflowed (a read of the control words:
    /// waits for the particle lane).
    pub fn check(&self, l: &L) -> Result<()> {
        if self.n == 0 {
            return Ok(());
        }
        let ctl = l.read(Lane::Particles, &self.ctl, "sphere DEM")?;
        if ctl[4] != 0 {
            bail!(
                "the sphere pair list needs {} entries, more than its {} (spheres closer than the skin everywhere?)",
                ctl[4],
                self.args.cap
            );
        }
        Ok(())
    }

    /// The state into `s` (positions, velocities, spins, contact force and torque
    /// unchanged there), and the pair-list rebuilds so far.
    pub fn download(&self, l: &L, s: &mut Spheres) -> Result<u64> {
        let get = |b: &L::Buf<f64>| l.read(Lane::Particles, b, "sphere DEM");
        let (x, v, om) = (get(&self.x)?, get(&self.v)?, get(&self.om)?);
        for p in 0..self.n {
            s.x[p] = [x[3 * p], x[3 * p + 1], x[3 * p + 2]];
            s.v[p] = [v[3 * p], v[3 * p + 1], v[3 * p + 2]];
            s.omega[p] = [om[3 * p], om[3 * p + 1], om[3 * p + 2]];
        }
        let ctl = l.read(Lane::Particles, &self.ctl, "sphere DEM")?;
        Ok(ctl[3] as u64)
    }

    /// The contact force and torque of the last evaluation, per sphere.
    pub fn contact_force(&self, l: &L) -> Result<super::psc3::SphereForces> {
        let get = |b: &L::Buf<f64>| -> Result<Vec<[f64; 3]>> {
            Ok(l.read(Lane::Particles, b, "sphere DEM")?
                .chunks(3)
                .take(self.n)
                .map(|c| [c[0], c[1], c[2]])
                .collect())
        };
        Ok((get(&self.cf)?, get(&self.ct)?))
    }
}

/// A checkpoint's history (`Dem3::history`) as the kernel's pending pairs
/// (5 values each; one unread 0 when none), their count (-1: none) and the
/// wall history of `m` spheres (12 each).
fn split_history(h: &[f64], m: usize) -> Result<(Vec<f64>, i64, Vec<f64>)> {
    let mut wall = vec![0.0; 12 * m];
    if h.is_empty() {
        return Ok((vec![0.0], -1, wall));
    }
    let np = h[0] as usize;
    let base = 1 + 5 * np;
    if h.len() < base + 1 || h.len() < base + 1 + 12 * (h[base] as usize) {
        bail!(
            "the sphere DEM history has {} values, too few for its counts",
            h.len()
        );
    }
    let mut pending = h[1..base].to_vec();
    if pending.is_empty() {
        pending.push(0.0);
    }
    let nw = (h[base] as usize).min(m);
    wall[..12 * nw].copy_from_slice(&h[base + 1..base + 1 + 12 * nw]);
    Ok((pending, np as i64, wall))
}
