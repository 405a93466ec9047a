//! Moving walls in the DEM: the tangential contact velocity is taken relative
//! to each wall, on both engines. Settling disks with friction on a bottom wall
//! moving at +0.01 and a top wall at -0.005 (lattice units). The DEM kernels
//! (kernels/dem.cu) compiled for the CPU, as in tests/host_kernels.rs, follow
//! particles::dem::Dem to round-off (1e-9 cells, as for walls at rest); on a
//! card, as in tests/cuda_parity.rs, to 1e-6 cells (FMA). The moving walls move
//! the disks (the test would pass trivially if they did not).
use psc_lbm::cpu::CpuEngine;
use psc_lbm::cuda::host::{self, HostDem};
use psc_lbm::cuda::{self, CudaEngine, CudaOptions};
use psc_lbm::engine::{Engine, EngineInit};
use psc_lbm::lattice::Q;
use psc_lbm::params::*;
use psc_lbm::particles::dem::Dem;
use psc_lbm::particles::particle_domain;

#[path = "kernel_common/mod.rs"]
mod kernel_common;
use kernel_common::*;

#[test]
fn dem_kernels_take_the_wall_velocity_as_the_cpu_does() {
    if !host::available() {
        eprintln!("skipped: {}", host::NOT_BUILT);
        return;
    }
    let p = params(
        64,
        48,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        false,
    );
    let mut pi = settling_disks(p);
    let d = particle_domain(&p, Some(&pi.model));
    let at_rest = {
        let mut cpu = pi.particles.clone();
        let mut dem = Dem::new(pi.dem);
        for _ in 0..200 {
            dem.step_with(&mut cpu, &d, true);
        }
        cpu
    };
    pi.dem.wall_velocity = [0.01, -0.005];
    for grid in [false, true] {
        let mut cpu = pi.particles.clone();
        let mut dem = Dem::new(pi.dem);
        let mut k = HostDem::new(&pi, &d, grid).unwrap();
        for _ in 0..200 {
            dem.step_with(&mut cpu, &d, true);
            k.dem_step(true).unwrap();
        }
        let mut kp = pi.particles.clone();
        k.particles_into(&mut kp);
        let worst = max_dist(&kp.x, &cpu.x);
        let moved = max_dist(&cpu.x, &at_rest.x);
        eprintln!(
            "moving walls, grid {grid}: kernels to the CPU {worst:.1e} cells; the walls moved the disks by up to {moved:.2e} cells"
        );
        assert!(worst < 1e-9, "{worst:e}");
        assert!(moved > 1e-3, "the wall velocity changed nothing: {moved:e}");
    }
}

/// The same on the card: the CUDA engine's DEM (f64) against the CPU engine's.
#[test]
fn gpu_dem_takes_the_wall_velocity_as_the_cpu_does() {
    let why = if !cuda::built_with_kernels() {
        Some(cuda::NOT_BUILT.to_string())
    } else {
        match cuda::devices() {
            Ok(d) if !d.is_empty() => None,
            Ok(_) => Some("the driver reports no device".into()),
            Err(e) => Some(format!("{e:#}")),
        }
    };
    if let Some(w) = why {
        assert!(
            std::env::var("PSC_LBM_REQUIRE_GPU").map_or(true, |v| v != "1"),
            "PSC_LBM_REQUIRE_GPU=1 but no GPU: {w}"
        );
        eprintln!("skipped: {w}");
        return;
    }
    let p = params(
        64,
        48,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        false,
    );
    let mut pi = settling_disks(p);
    pi.dem.wall_velocity = [0.01, -0.005];
    let init = || EngineInit {
        params: p,
        f: vec![0.0; Q * (p.nx * p.ny) as usize],
        particles: Some(pi.clone()),
    };
    let opts = CudaOptions {
        host_dem: false,
        ..CudaOptions::from_env()
    };
    let mut cpu = CpuEngine::new(init()).unwrap();
    let mut g = CudaEngine::<f64>::new_with(init(), 0, opts).unwrap();
    for _ in 0..200 {
        cpu.dem_step(true).unwrap();
        g.dem_step(true).unwrap();
    }
    let (a, b) = (
        cpu.particles().unwrap().unwrap(),
        g.particles().unwrap().unwrap(),
    );
    let worst = max_dist(&a.x, &b.x);
    eprintln!("gpu dem, moving walls: 200 steps, max position difference {worst:.2e} cells");
    assert!(worst < 1e-6, "{worst:e}");
}
