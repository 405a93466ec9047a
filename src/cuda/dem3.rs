//! The DEM of spheres through a launcher (kernels/dem3.cu `dem3_step`; CPU twin
//! `particles::dem3::Dem3`): the spheres' state and the pair list in the
//! launcher's buffers, one LBM step of sub-steps per launch (one block), the
//! states the sphere PSC kernels read written at its end.
use super::launch::{arg, Kernel, Lane, Launcher};
use crate::params::{
    Dem3Args, SphereState, KERNEL_DEM3_STEP, MOTION_FIXED, MOTION_FREE, MOTION_PRESCRIBED,
    MOTION_ROTATING,
};
use crate::particles::dem::dashpot_gamma;
use crate::particles::dem3::{pair_list_bins3, Dem3Params, Domain3, Motion3, Spheres};
use anyhow::{bail, Result};
use cudarc::driver::LaunchConfig;

/// kernels/dem.cu DEM_THREADS (the one block of `dem3_step`).
const THREADS: u32 = 512;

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
    hforce: L::Buf<f64>,
    htorque: L::Buf<f64>,
    cf: L::Buf<f64>,
    ct: L::Buf<f64>,
    ctl: L::Buf<i64>,
    /// The states the sphere PSC kernels read (written by each step).
    pub state: L::Buf<SphereState>,
    /// The rest (radii, densities, motions, the pair list), held for the addresses.
    _held: Vec<L::Buf<f64>>,
    _held_u: Vec<L::Buf<u32>>,
    _held_i: Vec<L::Buf<i64>>,
    args: Dem3Args,
    n: usize,
}

impl<L: Launcher> GpuDem3<L> {
    /// The launcher's copies of `s` and an empty pair list, for the box `d`.
    pub fn new(l: &L, s: &Spheres, d: &Domain3, prm: &Dem3Params) -> Result<Self> {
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
        let skin = prm.skin.max(0.0);
        let nb = pair_list_bins3(s, d, skin);
        let nbins = nb.iter().product::<usize>();
        let cap = 64 * m + 1024;
        let f = |v: Vec<f64>| l.upload(up, &v, "sphere DEM");
        let zf = |len: usize| l.zeros::<f64>(len.max(1), "sphere DEM");
        let zu = |len: usize| l.zeros::<u32>(len.max(1), "sphere DEM");
        let x = f(flat(&s.x))?;
        let v = f(flat(&s.v))?;
        let om = f(flat(&s.omega))?;
        let hforce = f(flat(&s.force))?;
        let htorque = f(flat(&s.torque))?;
        let cf = zf(3 * m)?;
        let ct = zf(3 * m)?;
        let ctl = l.upload(up, &[0i64, 0, 0, 0, 0, -1, 0, 0], "sphere DEM")?;
        let state = l.zeros::<SphereState>(m, "sphere states")?;
        let held = vec![
            f(pad(&s.radius, 1.0))?,
            f(pad(&s.density, 1.0))?,
            f(presc)?,
            zf(12 * m)?,
            zf(3 * cap)?,
            zf(3 * cap)?,
            zf(10 * cap)?,
            zf(3 * m)?,
        ];
        let held_u = vec![
            zu(cap)?,
            zu(cap)?,
            zu(cap)?,
            zu(cap)?,
            zu(m)?,
            zu(m + 1)?,
            zu(m)?,
            zu(m + 1)?,
            zu(cap)?,
            zu(m)?,
            zu(nbins)?,
            zu(nbins + 1)?,
            zu(m)?,
        ];
        let held_i = vec![l.upload(up, &motion, "sphere DEM")?];
        let a = |b: &L::Buf<f64>| l.addr(b);
        let u = |k: usize| l.addr(&held_u[k]);
        let args = Dem3Args {
            x: a(&x),
            v: a(&v),
            om: a(&om),
            rad: a(&held[0]),
            dens: a(&held[1]),
            motion: l.addr(&held_i[0]),
            presc: a(&held[2]),
            hforce: a(&hforce),
            htorque: a(&htorque),
            cf: a(&cf),
            ct: a(&ct),
            wall_hist: a(&held[3]),
            state: l.addr(&state),
            pi: [u(0), u(1)],
            pj: [u(2), u(3)],
            hist: [a(&held[4]), a(&held[5])],
            pf: a(&held[6]),
            cnt: u(4),
            off: u(5),
            jcnt: u(6),
            joff: u(7),
            jlist: u(8),
            xb: a(&held[7]),
            bin_of: u(9),
            bcount: u(10),
            bstart: u(11),
            bitems: u(12),
            ctl: l.addr(&ctl),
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
            nb: nb.map(|v| v as i64),
            periodic: d.periodic.map(i64::from),
        };
        Ok(Self {
            x,
            v,
            om,
            hforce,
            htorque,
            cf,
            ct,
            ctl,
            state,
            _held: held,
            _held_u: held_u,
            _held_i: held_i,
            args,
            n,
        })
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
