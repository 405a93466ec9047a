//! The PSC stage for spheres on the 3D lattice (kernels/psc3.cu; CPU twin
//! cpu::psc3): the mapping (`psc_clear`, `map_solid_fraction3`,
//! `psc_finalize`), the collision of the covered cells (`psc_collide3`) and the
//! reduction to force and torque vectors (`reduce_particle_forces3`), through a
//! launcher, on the PSC buffers of the 2D stage ([`PscBuffers`] with six values
//! a slot).
use super::dem3::GpuDem3;
use super::engine::CudaEngine;
use super::launch::{arg, Kernel, Lane, Launcher};
use super::psc::{
    finalize_cells, per_covered_cell, per_particle, PscBuffers, PscSlots, OVERFLOW_CAP, SLOTS,
};
use super::Real;
use crate::cpu::psc3::axes;
use crate::engine::SphereInit;
use crate::params::{
    LbmParams, PscArgs, SphereState, FRACTION_PLANE, FRACTION_SUPERSAMPLE,
    KERNEL_MAP_SOLID_FRACTION3, KERNEL_PSC_CLEAR, KERNEL_PSC_COLLIDE3, KERNEL_PSC_FINALIZE,
    KERNEL_REDUCE_PARTICLE_FORCES3, KERNEL_STREAM_COLLIDE3_PSC,
};
use crate::particles::dem3::Spheres;
use crate::particles::sphere::SphereFractionMethod;
use anyhow::{bail, Result};

/// Most threads per block of the per-sphere kernels (kernels/params.h).
const PART_THREADS: u32 = crate::params::PART_THREADS as u32;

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
    /// The most cells a mapping covers: every sphere's box, at most the lattice's.
    covered_max: usize,
    /// Cells of the lattice.
    cells: usize,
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
        let b = PscBuffers::new(l, n, np.max(1), true, kernel_method3(method))?;
        let mut args = b.args(l, p, np, kernel_method3(method), periodic, None);
        // finalized over the lattice, the covered cells in lattice order
        // (psc_finalize_cells)
        args.list_covered = 2;
        Ok(Self {
            b,
            args,
            threads: sphere_threads(rmax),
            covered_max: ((2.0 * rmax).ceil().clamp(0.0, 1e3) as usize + 3)
                .pow(3)
                .saturating_mul(np)
                .min(n),
            cells: n,
            np,
            raw_clean: true,
        })
    }

    /// `psc_collide3`'s list of covered cells in lattice order (`psc_finalize_cells`,
    /// the default) or box by box as `psc_finalize` finds them.
    pub fn set_lattice_order(&mut self, on: bool) {
        self.args.list_covered = if on { 2 } else { 1 };
    }

    /// Finalized over the lattice without the list (`psc_finalize_cells` with
    /// PscArgs::list_covered = 3), for the fused pass, which reads every
    /// cell's count; `psc_collide3` then has no cells to take.
    pub fn set_unlisted(&mut self) {
        self.args.list_covered = 3;
    }

    /// The mapping and the collision read the sphere states at this address of
    /// the launcher (`GpuDem3::state`, which each DEM step writes) instead of
    /// the buffer [`GpuSpheres::upload`] fills.
    pub fn read_states_from(&mut self, states: u64) {
        self.args.sphere = states;
    }

    /// The addresses of the reduction's force and torque vectors (3 f64 a sphere).
    pub fn force_addrs(&self, l: &L) -> (u64, u64) {
        (l.addr(&self.b.force), l.addr(&self.b.torque))
    }

    /// Sets the force and torque vectors (what [`GpuSpheres::forces`] reads
    /// before the first reduction: a checkpoint's).
    pub fn set_forces(&mut self, l: &L, force: &[[f64; 3]], torque: &[[f64; 3]]) -> Result<()> {
        if self.np == 0 {
            return Ok(());
        }
        let flat = |v: &[[f64; 3]]| -> Vec<f64> { v.iter().flatten().copied().collect() };
        l.write(
            Lane::Particles,
            &flat(force),
            &mut self.b.force,
            "sphere forces",
        )?;
        l.write(
            Lane::Particles,
            &flat(torque),
            &mut self.b.torque,
            "sphere torques",
        )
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
        if a.list_covered < 2 {
            return run(KERNEL_PSC_FINALIZE);
        }
        finalize_cells::<T, L>(l, &a, self.cells)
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
                per_covered_cell(self.covered_max),
                &mut [arg(p), arg(&f), arg(&g), arg(&inlet), arg(&self.args)],
            )
        }
    }

    /// `stream_collide3_psc`: the fluid step of the whole lattice with the PSC
    /// pass of the covered cells in one kernel, `f` -> `g`, writing `rho` and
    /// `u` when `p.write_macro` (fluid lane; the caller has ordered it after
    /// the mapping); the launch grid of `stream_collide3` with `block`
    /// threads along x. Addresses of this launcher's buffers.
    #[allow(clippy::too_many_arguments)]
    pub fn stream_collide_fused(
        &self,
        l: &L,
        p: &LbmParams,
        block: u32,
        [f, g, rho, u, inlet]: [u64; 5],
    ) -> Result<()> {
        let cfg = cudarc::driver::LaunchConfig {
            grid_dim: ((p.nx as u32).div_ceil(block), p.ny as u32, p.nz as u32),
            block_dim: (block, 1, 1),
            shared_mem_bytes: 0,
        };
        // SAFETY: (LbmParams, f and g of 19 n, rho of n, u of 3 n, inlet of
        // ny nz, PscArgs)
        unsafe {
            l.launch(
                Lane::Fluid,
                Kernel::of::<T>(KERNEL_STREAM_COLLIDE3_PSC),
                cfg,
                &mut [
                    arg(p),
                    arg(&f),
                    arg(&g),
                    arg(&rho),
                    arg(&u),
                    arg(&inlet),
                    arg(&self.args),
                ],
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

/// The sphere side of the CUDA engine: the PSC stage and the DEM on the
/// launcher, chained without the host (the mapping and the collision read the
/// states the DEM writes, the DEM the force the reduction writes); the host
/// copy is refreshed when asked for.
pub(crate) struct EngineSpheres<T: Real, L: Launcher> {
    pub psc: GpuSpheres<T, L>,
    pub dem: GpuDem3<L>,
    /// Radii, densities and motions, and the state of the last download.
    pub host: Spheres,
    pub mapped: bool,
    /// The one-way drag law (C_D, viscosity) and its frozen fields (u, rho), f64.
    pub drag: (crate::case::DragLaw, f64, f64),
    pub frozen: Option<(L::Buf<f64>, L::Buf<f64>)>,
    /// CudaOptions::fused_psc: `stream_collide3_psc` instead of
    /// `stream_collide3` and `psc_collide3`.
    pub fused: bool,
}

impl<T: Real, L: Launcher> EngineSpheres<T, L> {
    /// Device bytes of `np` spheres (PSC buffers as for disks, with the
    /// sphere DEM's per-sphere and per-pair arrays).
    pub fn bytes_needed(n: usize, np: usize) -> usize {
        let t = std::mem::size_of::<T>();
        let m = np.max(1);
        // per cell: raw and final slots (count, pid, eps), six forces a slot
        // and the covered-cell list of psc_collide3 (4 B); per sphere: the
        // PSC's state, box, force and torque (160 B) and the DEM's arrays
        // (464 B); per pair-list entry (64 m + 1024): 148 B
        n * (9 + 8 * SLOTS + 8 * t * SLOTS)
            + OVERFLOW_CAP * (8 + t)
            + m * 624
            + (64 * m + 1024) * 148
    }

    pub fn new(l: &L, si: SphereInit, p: &LbmParams, opts: super::CudaOptions) -> Result<Self> {
        let s = si.spheres;
        let d = crate::engine::sphere_domain(p, si.recycle);
        let rmax = s.radius.iter().copied().fold(0.0, f64::max);
        let mut psc = GpuSpheres::new(l, p, s.len(), rmax, si.method)?;
        let mut dem = GpuDem3::with_history(l, &s, &d, &si.dem, &si.dem_history)?;
        dem.set_grid(
            l,
            opts.dem_grid
                .unwrap_or(s.len() >= super::dem3::GRID_MIN_SPHERES),
        )?;
        psc.read_states_from(l.addr(&dem.state));
        psc.set_forces(l, &s.force, &s.torque)?;
        let (f, t) = psc.force_addrs(l);
        dem.read_hydro_from(f, t);
        let d = si.drag;
        let frozen = match (&d.frozen_u, &d.frozen_rho) {
            (Some(u), Some(rho)) => Some((
                l.upload(Lane::Fluid, u, "frozen velocity")?,
                l.upload(Lane::Fluid, rho, "frozen density")?,
            )),
            _ => None,
        };
        let fused = opts.fused_psc.unwrap_or(false);
        if fused {
            psc.set_unlisted();
        }
        Ok(Self {
            psc,
            dem,
            host: s,
            mapped: false,
            drag: (d.law, d.cd, d.nu),
            frozen,
            // (the fused pass wins at 10 % on the H100, loses on the H200)
            fused,
        })
    }
}

impl<T: Real, L: Launcher> CudaEngine<T, L> {
    /// `psc_clear`, `map_solid_fraction3`, `psc_finalize` on the DEM's states.
    pub(crate) fn map_spheres(&mut self) -> Result<()> {
        // psc_collide3 (fluid lane) reads the mapping this rewrites
        self.particles_wait_psc()?;
        let Some(cs) = self.spheres.as_mut() else {
            return Ok(());
        };
        cs.psc.map_uploaded(&self.l)?;
        cs.mapped = true;
        Ok(())
    }

    /// `psc_collide3` over the covered cells, after this step's mapping.
    pub(crate) fn collide_spheres(&mut self) -> Result<()> {
        if !self.spheres.as_ref().is_some_and(|cs| cs.mapped) {
            return Ok(());
        }
        self.fluid_wait_particles()?;
        let l = &self.l;
        let (f, g, inlet) = (l.addr(&self.f), l.addr(&self.f_next), l.addr(&self.inlet3));
        let cs = self.spheres.as_ref().expect("spheres");
        cs.psc.collide(l, &self.params, f, g, inlet)?;
        self.psc_unseen = true;
        Ok(())
    }

    /// `stream_collide3_psc` (CudaOptions::fused_psc) when the spheres are
    /// mapped and the lattice takes 32-bit indices; false (nothing launched)
    /// otherwise, and the engine launches `stream_collide3` and `psc_collide3`.
    pub(crate) fn stream_collide3_psc(&mut self, write_macro: bool) -> Result<bool> {
        let fits = (crate::lattice3::Q3 as u64) * (self.n as u64) <= u64::from(u32::MAX);
        if !fits
            || !self
                .spheres
                .as_ref()
                .is_some_and(|cs| cs.fused && cs.mapped && !cs.host.is_empty())
        {
            return Ok(false);
        }
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        // the mapping of this step (particle lane)
        self.fluid_wait_particles()?;
        self.drag_pending = false;
        let l = &self.l;
        let bufs = [
            l.addr(&self.f),
            l.addr(&self.f_next),
            l.addr(&self.rho),
            l.addr(&self.u),
            l.addr(&self.inlet3),
        ];
        let cs = self.spheres.as_ref().expect("spheres");
        cs.psc.stream_collide_fused(l, &p, self.block, bufs)?;
        self.psc_unseen = true;
        Ok(true)
    }

    /// `reduce_particle_forces3`, after this step's `psc_collide3`.
    pub(crate) fn reduce_spheres(&mut self) -> Result<()> {
        if !self.spheres.as_ref().is_some_and(|cs| cs.mapped) {
            return Ok(());
        }
        self.particles_wait_psc()?;
        let cs = self.spheres.as_mut().expect("spheres");
        cs.psc.reduce_kernel(&self.l)
    }

    /// `drag_force3` (one-way coupling) on the frozen fields, or on the last
    /// rho and u of the fluid lane, into the force the DEM reads.
    pub(crate) fn drag_spheres_impl(&mut self) -> Result<()> {
        // the live fields of the fluid lane
        self.particles_wait_fluid()?;
        let l = &self.l;
        let Some(cs) = self.spheres.as_ref() else {
            return Ok(());
        };
        let (fields, frozen) = match &cs.frozen {
            Some((u, rho)) => ((l.addr(rho), l.addr(u)), true),
            None => ((l.addr(&self.rho), l.addr(&self.u)), false),
        };
        super::drag::drag_spheres::<T, L>(
            l,
            fields,
            frozen,
            cs.dem.drag_addrs(l),
            cs.psc.force_addrs(l),
            cs.host.len(),
            axes(&self.params),
            cs.drag,
        )?;
        // it read rho and u (unless frozen): the next stream_collide, which
        // rewrites them, waits for it
        self.drag_pending = !frozen;
        Ok(())
    }

    /// `dem3_step`: one LBM step of sub-steps on the particle lane.
    pub(crate) fn dem_spheres(&mut self, contacts: bool) -> Result<()> {
        // the DEM rewrites the states psc_collide3 reads
        self.particles_wait_psc()?;
        let Some(cs) = self.spheres.as_mut() else {
            return Ok(());
        };
        cs.dem.set_contacts(contacts);
        cs.dem.launch(&self.l)
    }

    /// The spheres now: the DEM's state and the last reduction's force and torque.
    pub(crate) fn spheres_now(&mut self) -> Result<Option<Spheres>> {
        let Some(cs) = self.spheres.as_mut() else {
            return Ok(None);
        };
        let l = &self.l;
        cs.dem.download(l, &mut cs.host)?;
        let (f, t) = cs.psc.forces(l)?;
        cs.host.force = f;
        cs.host.torque = t;
        Ok(Some(cs.host.clone()))
    }

    /// Solid fraction per cell of the last sphere mapping.
    pub(crate) fn sphere_fraction(&self) -> Result<Vec<f64>> {
        let n = self.n;
        let Some(cs) = self
            .spheres
            .as_ref()
            .filter(|cs| cs.mapped && !cs.host.is_empty())
        else {
            return Ok(vec![0.0; n]);
        };
        solid_fraction_of(&cs.psc.slots(&self.l)?, n)
    }
}

/// Total solid fraction per cell of a mapping's slots, clamped to 1 (the
/// CPU's `PscMap::solid_fraction`).
pub(crate) fn solid_fraction_of(slots: &PscSlots, n: usize) -> Result<Vec<f64>> {
    let entries = slots.overflow_entries;
    if entries > OVERFLOW_CAP {
        bail!(
            "{entries} cells were reached by a third particle, more than the CUDA engine's list holds ({OVERFLOW_CAP}): \
             the mapping may differ from the CPU's"
        );
    }
    Ok((0..n)
        .map(|c| {
            (0..slots.count[c] as usize)
                .map(|s| slots.eps[c * SLOTS + s])
                .sum::<f64>()
                .min(1.0)
        })
        .collect())
}
