//! Moving walls in the DEM: the tangential contact velocity is taken relative
//! to each wall, on both engines. Settling disks with friction on a bottom wall
//! moving at +0.01 and a top wall at -0.005 (lattice units). The DEM kernels
//! (kernels/dem.cu) compiled for the CPU, as in tests/host_kernels.rs, follow
//! particles::dem::Dem to round-off (1e-9 cells, as for walls at rest); on a
//! card, tests/cuda_parity.rs `gpu_dem_with_moving_walls_matches_cpu_dem`, to
//! 1e-6 cells (FMA). The moving walls move the disks (the test would pass
//! trivially if they did not).
use psc_lbm::cuda::host::{self, HostDem};
use psc_lbm::params::*;
use psc_lbm::particles::dem::Dem;
use psc_lbm::particles::particle_domain;

#[path = "kernel_common/mod.rs"]
mod kernel_common;
use kernel_common::*;

#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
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
