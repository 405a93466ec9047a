//! The PSC stage for spheres on the 3D lattice (kernels/psc3.cu; CPU twin
//! cpu::psc3): the mapping (`psc_clear`, `map_solid_fraction3`,
//! `psc_finalize`), the collision of the covered cells (`psc_collide3`) and the
//! reduction to force and torque vectors (`reduce_particle_forces3`), through a
//! launcher, on the PSC buffers of the 2D stage ([`PscBuffers`] with six values
//! a slot).
use super::launch::{arg, Kernel, Lane, Launcher};
use super::psc::{per_particle, PscBuffers, PscSlots, OVERFLOW_CAP};
use super::Real;
use crate::cpu::psc3::axes;
use crate::params::{
    LbmParams, PscArgs, SphereState, FRACTION_PLANE, FRACTION_SUPERSAMPLE,
    KERNEL_MAP_SOLID_FRACTION3, KERNEL_PSC_CLEAR, KERNEL_PSC_COLLIDE3, KERNEL_PSC_FINALIZE,
    KERNEL_REDUCE_PARTICLE_FORCES3,
};
use crate::particles::sphere::SphereFractionMethod;
use anyhow::{bail, Result};

/// Most threads per block of the per-sphere kernels (kernels/psc.cu REDUCE_THREADS).
const PART_THREADS: u32 = 256;

/// The kernels' (method, argument) of a sphere's solid-fraction method.
pub fn kernel_method3(method: SphereFractionMethod) -> (i32, u32) {
    match method {
        SphereFractionMethod::Plane => (FRACTION_PLANE, 0),
        SphereFractionMethod::Supersample { n } => (FRACTION_SUPERSAMPLE, n),
    }
}

/// Threads per block of the per-sphere kernels: the cells of the largest
/// sphere's box (side 2 r + 3 with the plane's reach), as a power of two from
/// 32 to PART_THREADS (larger boxes loop).
fn sphere_threads(rmax: f64) -> u32 {
    let side = (2.0 * rmax).ceil().min(1e3) as u32 + 3;
    side.saturating_mul(side)
        .saturating_mul(side)
        .next_power_of_two()
        .clamp(32, PART_THREADS)
}

/// Per sphere, the force and the torque vector.
pub type SphereForces = (Vec<[f64; 3]>, Vec<[f64; 3]>);

/// The PSC buffers and arguments of `np` spheres on the 3D lattice of `p`.
pub struct GpuSpheres<T: Real, L: Launcher> {
    pub b: PscBuffers<L, T>,
    args: PscArgs,
    threads: u32,
    np: usize,
    /// The raw slots are clear (a reduction since the last mapping, or none yet).
    raw_clean: bool,
}

impl<T: Real, L: Launcher> GpuSpheres<T, L> {
    /// Buffers for `np` spheres of radius at most `rmax` on the lattice of `p`.
    pub fn new(
        l: &L,
        p: &LbmParams,
        np: usize,
        rmax: f64,
        method: SphereFractionMethod,
    ) -> Result<Self> {
        let (dims, periodic) = axes(p);
        let n = dims.iter().product();
        let b = PscBuffers::new(l, n, np.max(1), true)?;
        let args = b.args(l, p, np, kernel_method3(method), periodic, None);
        Ok(Self {
            b,
            args,
            threads: sphere_threads(rmax),
            np,
            raw_clean: true,
        })
    }

    /// Uploads the spheres' states and maps them to cells.
    pub fn map(&mut self, l: &L, spheres: &[SphereState]) -> Result<()> {
        self.upload(l, spheres)?;
        self.map_uploaded(l)
    }

    /// Uploads the spheres' states (what the next mapping and collision read).
    pub fn upload(&mut self, l: &L, spheres: &[SphereState]) -> Result<()> {
        if spheres.len() != self.np {
            bail!("{} spheres for buffers of {}", spheres.len(), self.np);
        }
        if self.np == 0 {
            return Ok(());
        }
        l.write(
            Lane::Particles,
            spheres,
            &mut self.b.sphere,
            "sphere states",
        )
    }

    /// The mapping kernels on the uploaded states (particle lane).
    pub fn map_uploaded(&mut self, l: &L) -> Result<()> {
        if self.np == 0 {
            return Ok(());
        }
        let cfg = per_particle(self.np, self.threads);
        let a = self.args;
        let run = |id| {
            // SAFETY: (PscArgs), the addresses of self.b
            unsafe { l.launch(Lane::Particles, Kernel::of::<T>(id), cfg, &mut [arg(&a)]) }
        };
        if !self.raw_clean {
            run(KERNEL_PSC_CLEAR)?;
        }
        self.raw_clean = false;
        run(KERNEL_MAP_SOLID_FRACTION3)?;
        run(KERNEL_PSC_FINALIZE)
    }

    /// Redoes the covered cells from `f` into `g` (which `stream_collide3`
    /// filled) with the PSC operator, and stores the slot forces (fluid lane;
    /// the caller has ordered it after the mapping on the particle lane); `f`,
    /// `g` and `inlet` are addresses of this launcher's buffers (19 n, 19 n,
    /// ny nz).
    pub fn collide(&self, l: &L, p: &LbmParams, f: u64, g: u64, inlet: u64) -> Result<()> {
        if self.np == 0 {
            return Ok(());
        }
        // SAFETY: (LbmParams, f and g of 19 n, inlet of ny nz, PscArgs)
        unsafe {
            l.launch(
                Lane::Fluid,
                Kernel::of::<T>(KERNEL_PSC_COLLIDE3),
                per_particle(self.np, self.threads),
                &mut [arg(p), arg(&f), arg(&g), arg(&inlet), arg(&self.args)],
            )
        }
    }

    /// Sums the slot forces per sphere (after the collision: both lanes are
    /// synchronised first): force and torque vectors.
    pub fn reduce(&mut self, l: &L) -> Result<SphereForces> {
        l.synchronize()?;
        self.reduce_kernel(l)?;
        self.forces(l)
    }

    /// The reduction kernel (particle lane; the caller has ordered it after
    /// the collision on the fluid lane).
    pub fn reduce_kernel(&mut self, l: &L) -> Result<()> {
        if self.np == 0 {
            return Ok(());
        }
        // SAFETY: (PscArgs)
        unsafe {
            l.launch(
                Lane::Particles,
                Kernel::of::<T>(KERNEL_REDUCE_PARTICLE_FORCES3),
                per_particle(self.np, self.threads),
                &mut [arg(&self.args)],
            )
        }?;
        self.raw_clean = true;
        Ok(())
    }

    /// The force and torque vectors of the last reduction.
    pub fn forces(&self, l: &L) -> Result<SphereForces> {
        if self.np == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let f = l.read(Lane::Particles, &self.b.force, "sphere forces")?;
        let t = l.read(Lane::Particles, &self.b.torque, "sphere torques")?;
        let vec3 = |v: Vec<f64>| -> Vec<[f64; 3]> {
            v.chunks(3)
                .take(self.np)
                .map(|c| [c[0], c[1], c[2]])
                .collect()
        };
        Ok((vec3(f), vec3(t)))
    }

    /// The slots of the last mapping (the CPU's `PscMap` count, pid and eps).
    pub fn slots(&self, l: &L) -> Result<PscSlots> {
        let what = "PSC slots";
        let eps: Vec<T> = l.read(Lane::Particles, &self.b.eps, what)?;
        let ovf: Vec<u32> = l.read(Lane::Particles, &self.b.ovf_n, what)?;
        let entries = ovf[1] as usize;
        if entries > OVERFLOW_CAP {
            bail!("{entries} cells were reached by a third sphere, more than the list holds ({OVERFLOW_CAP})");
        }
        Ok(PscSlots {
            count: l.read(Lane::Particles, &self.b.count, what)?,
            pid: l.read(Lane::Particles, &self.b.pid, what)?,
            eps: eps.into_iter().map(Into::into).collect(),
            overflow_entries: entries,
        })
    }
}
