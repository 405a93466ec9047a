//! PSC stage of the CUDA engine and its particle side (`GpuParticles`): the PSC
//! mapping, collision and force reduction on the device (kernels/psc.cu; CPU twin
//! cpu::psc). The DEM (cuda::dem) and the one-way drag (cuda::drag) run on the
//! device too (default: the state stays there and the host copy is refreshed only
//! when asked for) or, with `CudaOptions::host_dem`, on the host with the CPU
//! reference code (`particles::dem::Dem`, `particles::drag`): then the device
//! reads the host particles as `ParticleState` before each mapping and the
//! reduced forces come back every step.
//!
//! The PSC kernels' arguments, `PscArgs` (kernels/params.h), are filled here for
//! both engines ([`PscBuffers::args`]): with device addresses for the engine, and
//! with host ones for the host-compiled kernels (cuda::host::HostPsc).
use super::dem::GpuDem;
use super::engine::{Ctx, CudaEngine, CudaOptions};
use super::Real;
use crate::cpu::particle_states;
use crate::engine::ParticleInit;
use crate::params::{
    LbmParams, ParticleState, PscArgs, BOUNDARY_X_PERIODIC, FRACTION_EXACT, FRACTION_POLYGON,
    FRACTION_POLYGON_SECTORS, FRACTION_SUPERSAMPLE, PSC_SLOTS,
};
use crate::particles::dem::{Dem, Domain, Particles};
use crate::particles::geometry::SolidFractionMethod;
use crate::particles::ParticleModel;
use anyhow::{bail, Result};
use cudarc::driver::{
    CudaSlice, CudaStream, DevicePtrMut, DeviceRepr, LaunchConfig, PushKernelArg, ValidAsZeroBits,
};
use std::sync::Arc;

const SLOTS: usize = PSC_SLOTS as usize;
/// Capacity of the list of third and further particles reaching a cell.
pub(crate) const OVERFLOW_CAP: usize = 1 << 16;
/// Largest polygon the kernels clip (kernels/psc.cu PSC_MAX_SIDES).
const MAX_SIDES: u32 = 128;
/// Most threads per block of the per-particle kernels (kernels/psc.cu REDUCE_THREADS).
const PART_THREADS: u32 = 256;

/// Threads per block of the per-particle kernels (one block per particle, one
/// thread per cell of its box): the box of the largest particle, as a power of
/// two from 32 to PART_THREADS (larger boxes loop). A 5-cell disk's box has at
/// most 7 x 7 cells: 64 threads, not 256 idle ones.
fn part_threads(p: &Particles) -> u32 {
    let rmax = p.radius.iter().copied().fold(0.0f64, f64::max);
    let side = (2.0 * rmax).ceil().min(1e4) as u32 + 2;
    (side * side).next_power_of_two().clamp(32, PART_THREADS)
}

/// The kernels' (method, argument) of a solid-fraction method. Polygons:
/// FRACTION_POLYGON_SECTORS, the Green form over the sectors a cell spans
/// (kernels/psc.cu), equal to the CPU's to round-off; FRACTION_POLYGON
/// (`polygon_mirror`) the CPU's own clipping.
pub(crate) fn kernel_method(
    method: SolidFractionMethod,
    polygon_mirror: bool,
) -> Result<(i32, u32)> {
    Ok(match method {
        SolidFractionMethod::Exact => (FRACTION_EXACT, 0),
        SolidFractionMethod::Polygon { sides } => {
            if sides > MAX_SIDES {
                bail!(
                    "particles.polygon_sides = {sides}: the CUDA engine clips polygons of at most {MAX_SIDES} sides"
                );
            }
            (
                if polygon_mirror {
                    FRACTION_POLYGON
                } else {
                    FRACTION_POLYGON_SECTORS
                },
                sides,
            )
        }
        SolidFractionMethod::Supersample { n } => (FRACTION_SUPERSAMPLE, n),
    })
}

/// Where the PSC kernels' buffers live: on the device (the engine's stream, cudarc
/// slices) or in host memory (cuda::host::Host, vectors for the host-compiled
/// kernels).
pub trait Store {
    type Buf<E>;
    /// `len` zeros.
    fn zeros<E: DeviceRepr + ValidAsZeroBits + Clone + Default>(
        &self,
        len: usize,
        what: &str,
    ) -> Result<Self::Buf<E>>;
    /// The address the kernels get.
    fn addr<E>(&self, b: &mut Self::Buf<E>) -> u64;
}

impl Store for Arc<CudaStream> {
    type Buf<E> = CudaSlice<E>;
    fn zeros<E: DeviceRepr + ValidAsZeroBits + Clone + Default>(
        &self,
        len: usize,
        what: &str,
    ) -> Result<CudaSlice<E>> {
        self.alloc_zeros::<E>(len).cx(what)
    }
    fn addr<E>(&self, b: &mut CudaSlice<E>) -> u64 {
        let (p, _sync) = b.device_ptr_mut(self);
        p
    }
}

/// The buffers of the PSC kernels (kernels/params.h `PscArgs`) in store `S`, with
/// T the lattice precision.
pub struct PscBuffers<S: Store, T> {
    /// Particle states the mapping and the collision read (np).
    pub state: S::Buf<ParticleState>,
    /// Each particle's box (x0, y0, width, height), written by the mapping.
    pub bbox: S::Buf<[i32; 4]>,
    pub raw_count: S::Buf<u32>,
    pub raw_pid: S::Buf<u32>,
    pub raw_eps: S::Buf<T>,
    /// [0]: entries of the mapping being built; [1]: of the last finished one.
    pub ovf_n: S::Buf<u32>,
    pub ovf_cell: S::Buf<u32>,
    pub ovf_pid: S::Buf<u32>,
    pub ovf_eps: S::Buf<T>,
    /// Final slots (the CPU's `PscMap::count`, `pid`, `eps`).
    pub count: S::Buf<u8>,
    pub pid: S::Buf<u32>,
    pub eps: S::Buf<T>,
    pub slot_force: S::Buf<T>,
    /// Per-particle force (2 np) and torque (np) after `reduce_particle_forces`.
    pub force: S::Buf<f64>,
    pub torque: S::Buf<f64>,
}

impl<S: Store, T: Real> PscBuffers<S, T> {
    /// Zeros for `np` particles on a lattice of `n` cells.
    pub fn new(s: &S, n: usize, np: usize) -> Result<Self> {
        let m = "PSC map";
        Ok(Self {
            state: s.zeros(np, "particles")?,
            bbox: s.zeros(np, "particles")?,
            raw_count: s.zeros(n, m)?,
            raw_pid: s.zeros(SLOTS * n, m)?,
            raw_eps: s.zeros(SLOTS * n, m)?,
            ovf_n: s.zeros(2, m)?,
            ovf_cell: s.zeros(OVERFLOW_CAP, m)?,
            ovf_pid: s.zeros(OVERFLOW_CAP, m)?,
            ovf_eps: s.zeros(OVERFLOW_CAP, m)?,
            count: s.zeros(n, m)?,
            pid: s.zeros(SLOTS * n, m)?,
            eps: s.zeros(SLOTS * n, m)?,
            slot_force: s.zeros(3 * SLOTS * n, "PSC forces")?,
            force: s.zeros(2 * np, "particle forces")?,
            torque: s.zeros(np, "particle forces")?,
        })
    }

    /// The PSC kernels' arguments: the addresses of these buffers in `s`, `np`
    /// particles on the lattice of `p`, the kernels' solid-fraction `method`
    /// ([`kernel_method`]) and whether the particles' x wraps. The per-particle
    /// sums go to `sums` (force, torque addresses: the device DEM's held
    /// hydrodynamic force) where given, else to `force` and `torque`.
    pub fn args(
        &mut self,
        s: &S,
        p: &LbmParams,
        np: usize,
        method: (i32, u32),
        periodic: bool,
        sums: Option<(u64, u64)>,
    ) -> PscArgs {
        let (force, torque) =
            sums.unwrap_or_else(|| (s.addr(&mut self.force), s.addr(&mut self.torque)));
        PscArgs {
            state: s.addr(&mut self.state),
            bbox: s.addr(&mut self.bbox),
            raw_count: s.addr(&mut self.raw_count),
            raw_pid: s.addr(&mut self.raw_pid),
            raw_eps: s.addr(&mut self.raw_eps),
            ovf_n: s.addr(&mut self.ovf_n),
            ovf_cell: s.addr(&mut self.ovf_cell),
            ovf_pid: s.addr(&mut self.ovf_pid),
            ovf_eps: s.addr(&mut self.ovf_eps),
            count: s.addr(&mut self.count),
            pid: s.addr(&mut self.pid),
            eps: s.addr(&mut self.eps),
            slot_force: s.addr(&mut self.slot_force),
            force,
            torque,
            np: np as i32,
            nx: p.nx,
            ny: p.ny,
            periodic: periodic as i32,
            method: method.0,
            method_arg: method.1,
            ovf_cap: OVERFLOW_CAP as u32,
        }
    }
}

pub(crate) struct GpuParticles<T: Real> {
    pub particles: Particles,
    pub model: ParticleModel,
    pub dem: Dem,
    pub frozen_u: Option<Vec<f64>>,
    pub frozen_rho: Option<Vec<f64>>,
    states: Vec<ParticleState>,
    /// The PSC buffers on the device.
    pub(super) b: PscBuffers<Arc<CudaStream>, T>,
    /// The PSC kernels' arguments (device addresses of `b`, or of the GPU DEM's
    /// hydrodynamic force for the sums).
    args: PscArgs,
    /// Threads per block of the per-particle kernels (`part_threads`).
    threads: u32,
    mapped: bool,
    /// The raw slots are all clear (reduce_particle_forces cleared them after the
    /// last mapping, or none was done): the next mapping needs no psc_clear.
    raw_clean: bool,
    /// The DEM on the device (None: on the host).
    pub(super) gpu: Option<GpuDem>,
    /// The host copy of the particles is older than the device state.
    pub(super) host_stale: bool,
    /// CudaOptions::fused_psc.
    fused: bool,
}

impl<T: Real> GpuParticles<T> {
    pub fn bytes_needed(n: usize, np: usize) -> usize {
        let t = std::mem::size_of::<T>();
        n * (4 + 4 * SLOTS + t * SLOTS + 1 + 4 * SLOTS + t * SLOTS + 3 * t * SLOTS)
            + OVERFLOW_CAP * (8 + t)
            + np.max(1) * (48 + 16 + 24)
    }

    pub fn new(
        stream: &Arc<CudaStream>,
        pi: ParticleInit,
        n: usize,
        p: LbmParams,
        opts: CudaOptions,
    ) -> Result<Self> {
        let method = kernel_method(pi.model.method, opts.polygon_mirror)?;
        let np = pi.particles.len().max(1);
        let threads = part_threads(&pi.particles);
        let mut dem = Dem::new(pi.dem);
        if !pi.dem_history.is_empty() {
            dem.set_history(&pi.dem_history);
        }
        let mut gpu = if opts.host_dem {
            None
        } else {
            let d = Domain {
                nx: p.nx as f64,
                ny: p.ny as f64,
                periodic_x: pi.model.wrap_x,
            };
            let frozen = pi.frozen_u.as_deref().zip(pi.frozen_rho.as_deref());
            Some(GpuDem::new(stream, &pi, &d, frozen, opts)?)
        };
        let mut states = Vec::with_capacity(np);
        particle_states(&pi.particles, &mut states);
        states.resize(np, ParticleState::default());
        let mut b = PscBuffers::new(stream, n, np)?;
        stream.memcpy_htod(&states, &mut b.state).cx("particles")?;
        // the DEM on the device holds the hydrodynamic force the reduction writes
        let sums = gpu
            .as_mut()
            .map(|g| (stream.addr(&mut g.b.hforce), stream.addr(&mut g.b.htorque)));
        let periodic = p.boundary_x == BOUNDARY_X_PERIODIC;
        let args = b.args(stream, &p, pi.particles.len(), method, periodic, sums);
        Ok(Self {
            states,
            b,
            args,
            particles: pi.particles,
            model: pi.model,
            dem,
            frozen_u: pi.frozen_u,
            frozen_rho: pi.frozen_rho,
            threads,
            mapped: false,
            raw_clean: true,
            gpu,
            host_stale: false,
            fused: opts.fused_psc,
        })
    }

    /// Reports a GPU DEM failure (pair-list overflow) noticed on the device.
    pub fn check(&self, stream: &Arc<CudaStream>) -> Result<()> {
        match &self.gpu {
            Some(g) => g.check(stream),
            None => Ok(()),
        }
    }
}

fn per_particle(np: usize, threads: u32) -> LaunchConfig {
    LaunchConfig {
        grid_dim: (np as u32, 1, 1),
        block_dim: (threads, 1, 1),
        shared_mem_bytes: 0,
    }
}

impl<T: Real> CudaEngine<T> {
    /// `psc_clear`, `map_solid_fraction`, `psc_finalize` kernels.
    pub(crate) fn map_solid_fraction_impl(&mut self) -> Result<()> {
        if self.parts.is_none() {
            return Ok(());
        }
        // psc_collide (fluid stream) reads the mapping and the states this rewrites
        self.particles_wait_psc()?;
        let cp = self.parts.as_mut().expect("particles");
        let np = cp.particles.len();
        if np == 0 {
            cp.mapped = true;
            return Ok(());
        }
        if cp.gpu.is_none() {
            particle_states(&cp.particles, &mut cp.states);
            self.pstream
                .memcpy_htod(&cp.states, &mut cp.b.state)
                .cx("uploading particle states")?;
        }
        let cfg = per_particle(np, cp.threads);
        let a = &cp.args;
        if !cp.raw_clean {
            // no reduce_particle_forces since the last mapping cleared the raw slots
            unsafe {
                self.pstream
                    .launch_builder(&self.k.psc_clear)
                    .arg(a)
                    .launch(cfg)
            }
            .cx("launching psc_clear")?;
        }
        cp.raw_clean = false;
        unsafe {
            self.pstream
                .launch_builder(&self.k.map_solid_fraction)
                .arg(a)
                .launch(cfg)
        }
        .cx("launching map_solid_fraction")?;
        unsafe {
            self.pstream
                .launch_builder(&self.k.psc_finalize)
                .arg(a)
                .launch(cfg)
        }
        .cx("launching psc_finalize")?;
        cp.mapped = true;
        self.launched("map_solid_fraction")
    }

    /// `psc_collide` kernel (after `stream_collide`, before the swap).
    pub(crate) fn psc_collide(&mut self, write_macro: bool) -> Result<()> {
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        if !self
            .parts
            .as_ref()
            .is_some_and(|cp| cp.mapped && !cp.particles.is_empty())
        {
            return Ok(());
        }
        // the mapping of this step (particle stream)
        self.fluid_wait_particles()?;
        self.psc_unseen = true;
        let cp = self.parts.as_ref().expect("particles");
        unsafe {
            self.stream
                .launch_builder(&self.k.psc_collide)
                .arg(&p)
                .arg(&self.f)
                .arg(&mut self.f_next)
                .arg(&cp.args)
                .launch(per_particle(cp.particles.len(), cp.threads))
        }
        .cx("launching psc_collide")?;
        // rho and u of the covered cells: stream_collide wrote them from the same
        // pull, as the CPU engine rewrites them.
        self.launched("psc_collide")
    }

    /// `stream_collide_psc` kernel (CudaOptions::fused_psc): the fluid step with
    /// the PSC pass, when the particles are mapped; false (nothing launched)
    /// otherwise, and the engine launches `stream_collide` and `psc_collide`.
    pub(crate) fn stream_collide_psc(&mut self, write_macro: bool) -> Result<bool> {
        // (32-bit indices: a lattice too large for them takes the two kernels)
        if self.wide
            || !self
                .parts
                .as_ref()
                .is_some_and(|cp| cp.fused && cp.mapped && !cp.particles.is_empty())
        {
            return Ok(false);
        }
        let mut p = self.params;
        p.write_macro = write_macro as i32;
        let cfg = self.fluid_grid();
        // the mapping of this step (particle stream)
        self.fluid_wait_particles()?;
        self.drag_pending = false;
        self.psc_unseen = true;
        let cp = self.parts.as_ref().expect("particles");
        unsafe {
            self.stream
                .launch_builder(&self.k.stream_collide_psc)
                .arg(&p)
                .arg(&self.f)
                .arg(&mut self.f_next)
                .arg(&mut self.rho)
                .arg(&mut self.u)
                .arg(&cp.args)
                .launch(cfg)
        }
        .cx("launching stream_collide_psc")?;
        self.launched("stream_collide_psc")?;
        Ok(true)
    }

    /// `reduce_particle_forces` kernel, then the forces to the host particles.
    pub(crate) fn reduce_particle_forces_impl(&mut self) -> Result<()> {
        if !self
            .parts
            .as_ref()
            .is_some_and(|cp| cp.mapped && !cp.particles.is_empty())
        {
            return Ok(());
        }
        // the slot forces of this step's psc_collide
        self.particles_wait_psc()?;
        let cp = self.parts.as_mut().expect("particles");
        let np = cp.particles.len();
        // into the GPU DEM's hydrodynamic force where there is one (PscArgs::force)
        unsafe {
            self.pstream
                .launch_builder(&self.k.reduce_particle_forces)
                .arg(&cp.args)
                .launch(per_particle(np, cp.threads))
        }
        .cx("launching reduce_particle_forces")?;
        cp.raw_clean = true;
        if cp.gpu.is_some() {
            cp.host_stale = true;
            return self.launched("reduce_particle_forces");
        }
        let f: Vec<f64> = self.pstream.clone_dtoh(&cp.b.force).cx("particle forces")?;
        let t: Vec<f64> = self
            .pstream
            .clone_dtoh(&cp.b.torque)
            .cx("particle forces")?;
        self.pstream.synchronize().cx("reduce_particle_forces")?;
        for k in 0..np {
            cp.particles.force[k] = [f[2 * k], f[2 * k + 1]];
            cp.particles.torque[k] = t[k];
        }
        Ok(())
    }

    pub(crate) fn solid_fraction_impl(&mut self) -> Result<Vec<f64>> {
        let n = self.n;
        let Some(cp) = self.parts.as_ref() else {
            return Ok(vec![0.0; n]);
        };
        if !cp.mapped || cp.particles.is_empty() {
            return Ok(vec![0.0; n]);
        }
        let count: Vec<u8> = self.pstream.clone_dtoh(&cp.b.count).cx("solid fraction")?;
        let eps: Vec<T> = self.pstream.clone_dtoh(&cp.b.eps).cx("solid fraction")?;
        let ovf: Vec<u32> = self.pstream.clone_dtoh(&cp.b.ovf_n).cx("solid fraction")?;
        self.pstream.synchronize().cx("solid fraction")?;
        // ovf_n[1]: the entries of the last mapping, published by psc_finalize
        let entries = ovf[1] as usize;
        if entries > OVERFLOW_CAP {
            bail!(
                "{entries} cells were reached by a third particle, more than the CUDA engine's list holds ({OVERFLOW_CAP}): \
                 the mapping may differ from the CPU's"
            );
        }
        Ok((0..n)
            .map(|c| {
                (0..count[c] as usize)
                    .map(|s| eps[c * SLOTS + s].into())
                    .sum::<f64>()
                    .min(1.0)
            })
            .collect())
    }

    pub(crate) fn particles_impl(&mut self) -> Result<Option<Particles>> {
        let Some(cp) = self.parts.as_mut() else {
            return Ok(None);
        };
        if cp.host_stale {
            if let Some(g) = &cp.gpu {
                g.download(&self.pstream, &mut cp.particles)?;
            }
            cp.host_stale = false;
        }
        Ok(Some(cp.particles.clone()))
    }
}
