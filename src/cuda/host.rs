//! The kernels' own source (kernels/fluid.cu, psc.cu, dem.cu, drag.cu) compiled
//! for the CPU by the C++ compiler (kernels/host/host.cpp, build.rs) and launched
//! serially: a check of the kernel source against the CPU reference on machines
//! without a GPU (tests/host_kernels.rs). Every launch runs its blocks and threads one after the
//! other; the kernels that use __syncthreads get one thread per block, and the
//! DEM one block (`dem_step`, unstaged, or `dem_step_grid` as a grid of one).
//! What this does not check: launch configurations and several threads or blocks
//! at once, the index width, FMA contraction, the streams and events, the DEM's
//! shared-memory staging; the parity tests on a card (tests/cuda_parity.rs) do.
use super::dem::{history_of, particles_from, DemArgs, HostBuffers};
use super::drag::drag_args;
use super::psc::{kernel_method, PscBuffers, Store, OVERFLOW_CAP};
use crate::engine::ParticleInit;
use crate::params::{LbmParams, ParticleState, PscArgs};
use crate::particles::dem::{Domain, Particles};
use crate::particles::geometry::SolidFractionMethod;
use crate::particles::ParticleModel;
use anyhow::{ensure, Result};
use cudarc::driver::{DeviceRepr, ValidAsZeroBits};

/// Why the host kernels cannot run in a build without a C++ compiler.
pub const NOT_BUILT: &str =
    "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)";

/// Whether this build carries the host-compiled kernels.
pub fn available() -> bool {
    cfg!(psc_lbm_host_kernels)
}

mod ffi {
    use crate::params::{LbmParams, PscArgs};
    /// The C symbols of kernels/host/host.cpp, or stand-ins that panic in a
    /// build without them (never called: the wrappers check `available` first).
    macro_rules! import {
        ($(fn $name:ident($($a:ident: $t:ty),*) $(-> $r:ty)?;)*) => {
            #[cfg(psc_lbm_host_kernels)]
            extern "C" { $(pub fn $name($($a: $t),*) $(-> $r)?;)* }
            $(
                #[cfg(not(psc_lbm_host_kernels))]
                pub unsafe extern "C" fn $name($(_: $t),*) $(-> $r)? { panic!("{}", super::NOT_BUILT) }
            )*
        };
    }
    macro_rules! decl {
        ($t:ty, $sc:ident, $ab:ident, $fe:ident, $cs:ident, $mp:ident, $fi:ident, $pc:ident, $sp:ident, $rd:ident) => {
            import! {
                fn $sc(p: *const LbmParams, f: *const $t, g: *mut $t, rho: *mut $t, u: *mut $t);
                fn $ab(p: *const LbmParams, f: *mut $t);
                fn $fe(p: *const LbmParams, f: *mut $t);
                fn $cs(rho: *const $t, u: *const $t, n: u64, lo: f64, hi: f64) -> u64;
                fn $mp(a: *const PscArgs);
                fn $fi(a: *const PscArgs);
                fn $pc(p: *const LbmParams, f: *const $t, g: *mut $t, a: *const PscArgs);
                fn $sp(
                    p: *const LbmParams, f: *const $t, g: *mut $t, rho: *mut $t, u: *mut $t,
                    a: *const PscArgs
                );
                fn $rd(a: *const PscArgs);
            }
        };
    }
    decl!(
        f32,
        host_stream_collide_f32,
        host_absorb_f32,
        host_fill_equilibrium_f32,
        host_check_stability_f32,
        host_map_solid_fraction_f32,
        host_psc_finalize_f32,
        host_psc_collide_f32,
        host_stream_collide_psc_f32,
        host_reduce_particle_forces_f32
    );
    decl!(
        f64,
        host_stream_collide_f64,
        host_absorb_f64,
        host_fill_equilibrium_f64,
        host_check_stability_f64,
        host_map_solid_fraction_f64,
        host_psc_finalize_f64,
        host_psc_collide_f64,
        host_stream_collide_psc_f64,
        host_reduce_particle_forces_f64
    );
    import! {
        fn host_dem_step(a: *const super::DemArgs, grid: i32);
        fn host_drag_force_f64(a: *const crate::params::DragArgs);
        fn host_psc_clear(a: *const PscArgs);
    }
}

/// The kernels of one precision, as function pointers.
pub struct Kernels<T: 'static> {
    stream_collide: unsafe extern "C" fn(*const LbmParams, *const T, *mut T, *mut T, *mut T),
    absorb: unsafe extern "C" fn(*const LbmParams, *mut T),
    fill_equilibrium: unsafe extern "C" fn(*const LbmParams, *mut T),
    check_stability: unsafe extern "C" fn(*const T, *const T, u64, f64, f64) -> u64,
    map_solid_fraction: unsafe extern "C" fn(*const PscArgs),
    psc_finalize: unsafe extern "C" fn(*const PscArgs),
    psc_collide: unsafe extern "C" fn(*const LbmParams, *const T, *mut T, *const PscArgs),
    stream_collide_psc:
        unsafe extern "C" fn(*const LbmParams, *const T, *mut T, *mut T, *mut T, *const PscArgs),
    reduce_particle_forces: unsafe extern "C" fn(*const PscArgs),
}

/// A precision the host-compiled kernels exist in.
pub trait HostReal: super::Real {
    const KERNELS: Kernels<Self>;
}

impl HostReal for f32 {
    const KERNELS: Kernels<f32> = Kernels {
        stream_collide: ffi::host_stream_collide_f32,
        absorb: ffi::host_absorb_f32,
        fill_equilibrium: ffi::host_fill_equilibrium_f32,
        check_stability: ffi::host_check_stability_f32,
        map_solid_fraction: ffi::host_map_solid_fraction_f32,
        psc_finalize: ffi::host_psc_finalize_f32,
        psc_collide: ffi::host_psc_collide_f32,
        stream_collide_psc: ffi::host_stream_collide_psc_f32,
        reduce_particle_forces: ffi::host_reduce_particle_forces_f32,
    };
}

impl HostReal for f64 {
    const KERNELS: Kernels<f64> = Kernels {
        stream_collide: ffi::host_stream_collide_f64,
        absorb: ffi::host_absorb_f64,
        fill_equilibrium: ffi::host_fill_equilibrium_f64,
        check_stability: ffi::host_check_stability_f64,
        map_solid_fraction: ffi::host_map_solid_fraction_f64,
        psc_finalize: ffi::host_psc_finalize_f64,
        psc_collide: ffi::host_psc_collide_f64,
        stream_collide_psc: ffi::host_stream_collide_psc_f64,
        reduce_particle_forces: ffi::host_reduce_particle_forces_f64,
    };
}

fn cells(p: &LbmParams) -> usize {
    p.nx.max(0) as usize * p.ny.max(0) as usize
}

/// The kernel `stream_collide`: `f` (Q n, the layout of docs/DESIGN.md) to `g`,
/// and rho (n) and u (2 n, interleaved) when `p.write_macro` is set.
pub fn stream_collide<T: HostReal>(
    p: &LbmParams,
    f: &[T],
    g: &mut [T],
    rho: &mut [T],
    u: &mut [T],
) -> Result<()> {
    ensure!(available(), NOT_BUILT);
    let n = cells(p);
    ensure!(
        f.len() == 9 * n && g.len() == 9 * n && rho.len() == n && u.len() == 2 * n,
        "stream_collide: buffers of the wrong length for a {} x {} lattice",
        p.nx,
        p.ny
    );
    // SAFETY: lengths checked above; the kernel touches f, g, rho and u of n cells
    unsafe {
        (T::KERNELS.stream_collide)(
            p,
            f.as_ptr(),
            g.as_mut_ptr(),
            rho.as_mut_ptr(),
            u.as_mut_ptr(),
        )
    };
    Ok(())
}

/// The kernel `absorb`: the absorbing layer on the post-collision `f`.
pub fn absorb<T: HostReal>(p: &LbmParams, f: &mut [T]) -> Result<()> {
    ensure!(available(), NOT_BUILT);
    ensure!(f.len() == 9 * cells(p), "absorb: f of the wrong length");
    ensure!(
        p.absorb_cells >= 0 && p.absorb_cells <= p.nx,
        "absorb: a layer of {} cells in {} columns",
        p.absorb_cells,
        p.nx
    );
    if p.absorb_cells > 0 {
        // SAFETY: length checked; the kernel touches the last absorb_cells columns
        unsafe { (T::KERNELS.absorb)(p, f.as_mut_ptr()) };
    }
    Ok(())
}

/// The kernel `fill_equilibrium`: f = feq(1, u_inlet(y), 0) in the stored form.
pub fn fill_equilibrium<T: HostReal>(p: &LbmParams, f: &mut [T]) -> Result<()> {
    ensure!(available(), NOT_BUILT);
    ensure!(
        f.len() == 9 * cells(p),
        "fill_equilibrium: f of the wrong length"
    );
    // SAFETY: length checked
    unsafe { (T::KERNELS.fill_equilibrium)(p, f.as_mut_ptr()) };
    Ok(())
}

/// The kernel `check_stability`: the first cell whose rho is outside `range` or
/// whose rho or u is not finite.
pub fn check_stability<T: HostReal>(rho: &[T], u: &[T], range: [f64; 2]) -> Result<Option<u64>> {
    ensure!(available(), NOT_BUILT);
    ensure!(
        u.len() == 2 * rho.len(),
        "check_stability: u must hold 2 values per cell"
    );
    // SAFETY: lengths checked
    let c = unsafe {
        (T::KERNELS.check_stability)(
            rho.as_ptr(),
            u.as_ptr(),
            rho.len() as u64,
            range[0],
            range[1],
        )
    };
    Ok((c != u64::MAX).then_some(c))
}

/// Host memory as the store of the PSC buffers: vectors, whose addresses the
/// host-compiled kernels get.
pub struct Host;

impl Store for Host {
    type Buf<E> = Vec<E>;
    fn zeros<E: DeviceRepr + ValidAsZeroBits + Clone + Default>(
        &self,
        len: usize,
        _what: &str,
    ) -> Result<Vec<E>> {
        Ok(vec![E::default(); len])
    }
    fn addr<E>(&self, b: &mut Vec<E>) -> u64 {
        b.as_mut_ptr() as u64
    }
}

/// The PSC buffers of the CUDA engine (src/cuda/psc.rs) in host memory, and
/// its launch sequence: psc_clear (when needed), map_solid_fraction,
/// psc_finalize; psc_collide after stream_collide; reduce_particle_forces. The
/// buffers are read through `Deref`: the final slots `count`, `pid` and `eps`
/// (the CPU's `PscMap`), `slot_force`, and after `reduce_particle_forces` the
/// per-particle `force` (2 np) and `torque` (np).
pub struct HostPsc<T> {
    b: PscBuffers<Host, T>,
    /// The lattice the buffers were made for.
    lattice: LbmParams,
    periodic: bool,
    method: (i32, u32),
    np: usize,
    raw_clean: bool,
}

impl<T> std::ops::Deref for HostPsc<T> {
    type Target = PscBuffers<Host, T>;
    fn deref(&self) -> &Self::Target {
        &self.b
    }
}

impl<T: HostReal> HostPsc<T> {
    /// Buffers for `np` particles on the lattice of `p`; `polygon_mirror` as
    /// `CudaOptions::polygon_mirror`.
    pub fn new(
        p: &LbmParams,
        np: usize,
        method: SolidFractionMethod,
        polygon_mirror: bool,
        periodic_x: bool,
    ) -> Result<Self> {
        ensure!(available(), NOT_BUILT);
        Ok(Self {
            b: PscBuffers::new(&Host, cells(p), np)?,
            lattice: *p,
            periodic: periodic_x,
            method: kernel_method(method, polygon_mirror)?,
            np,
            raw_clean: true,
        })
    }

    /// The kernels' arguments (the engine's filling, with host addresses), with
    /// the particle states `st` copied in where given.
    fn args(&mut self, st: Option<&[ParticleState]>) -> PscArgs {
        if let Some(st) = st {
            self.b.state.copy_from_slice(st);
        }
        self.b.args(
            &Host,
            &self.lattice,
            self.np,
            self.method,
            self.periodic,
            None,
        )
    }

    /// Entries of the last mapping in the overflow list (third and further
    /// particles reaching a cell).
    pub fn overflow_entries(&self) -> u32 {
        self.b.ovf_n[1]
    }

    pub fn map_solid_fraction(&mut self, st: &[ParticleState]) -> Result<()> {
        ensure!(
            st.len() == self.np,
            "map_solid_fraction: {} states for {} particles",
            st.len(),
            self.np
        );
        let a = self.args(Some(st));
        // SAFETY: every buffer was sized in `new` for this lattice and particle count
        unsafe {
            if !self.raw_clean {
                ffi::host_psc_clear(&a);
            }
            (T::KERNELS.map_solid_fraction)(&a);
            (T::KERNELS.psc_finalize)(&a);
        }
        self.raw_clean = false;
        ensure!(
            self.b.ovf_n[1] as usize <= OVERFLOW_CAP,
            "{} overflow entries, more than the list holds ({OVERFLOW_CAP})",
            self.b.ovf_n[1]
        );
        Ok(())
    }

    /// Whether `p` is the lattice of the buffers and `st` holds every particle.
    fn fits(&self, p: &LbmParams, st: &[ParticleState]) -> bool {
        st.len() == self.np && p.nx == self.lattice.nx && p.ny == self.lattice.ny
    }

    /// The kernel `psc_collide`: the covered cells of `g` redone from `f`.
    pub fn psc_collide(
        &mut self,
        p: &LbmParams,
        f: &[T],
        g: &mut [T],
        st: &[ParticleState],
    ) -> Result<()> {
        let n = cells(p);
        ensure!(
            f.len() == 9 * n && g.len() == 9 * n && self.fits(p, st),
            "psc_collide: buffers or particles of the wrong size"
        );
        let a = self.args(Some(st));
        // SAFETY: sizes checked
        unsafe { (T::KERNELS.psc_collide)(p, f.as_ptr(), g.as_mut_ptr(), &a) };
        Ok(())
    }

    /// The kernel `stream_collide_psc`: the fluid step with the PSC pass of the
    /// covered cells in one kernel (CudaOptions::fused_psc), `f` to `g`, rho and u
    /// when `p.write_macro` is set.
    pub fn stream_collide_psc(
        &mut self,
        p: &LbmParams,
        f: &[T],
        g: &mut [T],
        rho: &mut [T],
        u: &mut [T],
        st: &[ParticleState],
    ) -> Result<()> {
        let n = cells(p);
        ensure!(
            f.len() == 9 * n
                && g.len() == 9 * n
                && rho.len() == n
                && u.len() == 2 * n
                && self.fits(p, st),
            "stream_collide_psc: buffers or particles of the wrong size"
        );
        let a = self.args(Some(st));
        // SAFETY: sizes checked
        unsafe {
            (T::KERNELS.stream_collide_psc)(
                p,
                f.as_ptr(),
                g.as_mut_ptr(),
                rho.as_mut_ptr(),
                u.as_mut_ptr(),
                &a,
            )
        };
        Ok(())
    }

    /// The kernel `reduce_particle_forces` into `force` and `torque`.
    pub fn reduce_particle_forces(&mut self) {
        let a = self.args(None);
        // SAFETY: every buffer was sized in `new`
        unsafe { (T::KERNELS.reduce_particle_forces)(&a) };
        self.raw_clean = true;
    }
}

/// The DEM kernels (`dem_step`, `dem_step_grid`) on host copies of the arrays
/// that the CUDA engine's GpuDem keeps on the device (src/cuda/dem.rs
/// `HostBuffers`, the same preparation).
pub struct HostDem {
    b: HostBuffers,
    args: DemArgs,
    state: Vec<ParticleState>,
    grid: bool,
}

impl HostDem {
    /// The particles of `pi` in `d`; `grid`: run `dem_step_grid` (else `dem_step`).
    pub fn new(pi: &ParticleInit, d: &Domain, grid: bool) -> Result<Self> {
        ensure!(available(), NOT_BUILT);
        let (mut b, scalars) = HostBuffers::prepare(pi, d);
        // heap buffers: the pointers stay valid while `b` lives and is not resized
        let args = b.pointers(
            scalars,
            |v| v.as_mut_ptr() as u64,
            |v| v.as_mut_ptr() as u64,
            |v| v.as_mut_ptr() as u64,
            |v| v.as_mut_ptr() as u64,
        );
        let n = pi.particles.len().max(1);
        Ok(Self {
            b,
            args,
            state: vec![ParticleState::default(); n],
            grid,
        })
    }

    /// Sets the hydrodynamic force and torque the next steps hold (what
    /// reduce_particle_forces or drag_force write on the device).
    pub fn set_hydrodynamic(&mut self, force: &[[f64; 2]], torque: &[f64]) {
        for (k, f) in force.iter().enumerate() {
            self.b.hforce[2 * k] = f[0];
            self.b.hforce[2 * k + 1] = f[1];
        }
        self.b.htorque[..torque.len()].copy_from_slice(torque);
    }

    /// One LBM step of DEM sub-steps (`contacts`: four-way); fails when the pair
    /// list overflowed its capacity.
    pub fn dem_step(&mut self, contacts: bool) -> Result<()> {
        if self.args.n == 0 {
            return Ok(());
        }
        let mut a = self.args;
        a.state = self.state.as_mut_ptr() as u64;
        a.contacts = contacts as i64;
        // SAFETY: every pointer of `a` is a live buffer of `self.b` or `self.state`,
        // sized by HostBuffers::prepare as the kernel expects
        unsafe { ffi::host_dem_step(&a, self.grid as i32) };
        ensure!(
            self.b.ctl[4] == 0,
            "the DEM pair list needs {} pairs, more than its capacity {}",
            self.b.ctl[4],
            self.args.cap
        );
        Ok(())
    }

    /// Positions, velocities and hydrodynamic forces into `p`.
    pub fn particles_into(&self, p: &mut Particles) {
        let b = &self.b;
        particles_from(&b.x, &b.v, &b.om, &b.hforce, &b.htorque, p);
    }

    /// The particle states the kernel wrote for the PSC kernels.
    pub fn states(&self) -> &[ParticleState] {
        &self.state[..self.args.n as usize]
    }

    /// Tangential history in `Dem::history`'s format.
    pub fn history(&self) -> Vec<f64> {
        let b = &self.b;
        let cur = b.ctl[0] as usize;
        history_of(
            self.args.n as usize,
            &b.ctl,
            &b.pi[cur],
            &b.pj[cur],
            &b.hist[cur],
            &b.wall_hist,
        )
    }

    /// The kernel `drag_force_f64` with the drag law of `m` on fields u (2 per
    /// cell) and rho of an nx x ny lattice: the one-way force on each particle
    /// into the held hydrodynamic force (torque zero).
    pub fn drag_force(
        &mut self,
        m: &ParticleModel,
        u: &[f64],
        rho: &[f64],
        nx: usize,
        ny: usize,
        periodic: bool,
    ) -> Result<()> {
        ensure!(
            u.len() == 2 * nx * ny && rho.len() == nx * ny,
            "drag_force: fields of the wrong size"
        );
        let b = &mut self.b;
        let a = drag_args(
            (u.as_ptr() as u64, rho.as_ptr() as u64),
            [
                b.x.as_ptr() as u64,
                b.v.as_ptr() as u64,
                b.rad.as_ptr() as u64,
                b.hforce.as_mut_ptr() as u64,
                b.htorque.as_mut_ptr() as u64,
            ],
            self.args.n as usize,
            (nx, ny, periodic),
            m,
        );
        // SAFETY: sizes checked; x, v, rad, hforce and htorque hold n particles
        unsafe { ffi::host_drag_force_f64(&a) };
        Ok(())
    }
}
