//! `psc-lbm bench`: MLUPS of the engines on the 4000 x 1000 channel (the paper's
//! lattice, fluid only, inlet/outlet, BGK). Prints numbers; asserts nothing.
use crate::cpu::fluid::stream_collide;
use crate::lattice::{Q, W};
use crate::params::{LbmParams, BOUNDARY_X_INLET_OUTLET, BOUNDARY_Y_WALLS, INLET_PARABOLIC};
use anyhow::Result;
use std::time::Instant;

/// The paper's channel as lattice parameters (tau from Re 91.1 at u_max 0.05).
pub fn channel_params(nx: usize, ny: usize) -> LbmParams {
    let u = 0.05;
    let nu = u * ny as f64 / 91.1;
    let tau = 3.0 * nu + 0.5;
    LbmParams {
        nx: nx as i32,
        ny: ny as i32,
        boundary_x: BOUNDARY_X_INLET_OUTLET,
        boundary_y: BOUNDARY_Y_WALLS,
        inlet_profile: INLET_PARABOLIC,
        omega_plus: 1.0 / tau,
        omega_minus: 1.0 / tau,
        tau,
        u_inlet: u,
        rho_outlet: 1.0,
        ..Default::default()
    }
}

/// Median MLUPS of `reps` timed blocks of `steps` steps of the CPU fluid kernel.
pub fn cpu_fluid_mlups(nx: usize, ny: usize, steps: u64, reps: usize) -> f64 {
    let p = channel_params(nx, ny);
    let n = nx * ny;
    let mut f: Vec<f64> = (0..Q * n).map(|k| W[k / n]).collect();
    let mut g = f.clone();
    for _ in 0..2 {
        stream_collide(&p, &f, &mut g, None);
        std::mem::swap(&mut f, &mut g);
    }
    let mut v: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..steps {
                stream_collide(&p, &f, &mut g, None);
                std::mem::swap(&mut f, &mut g);
            }
            (n as u64 * steps) as f64 / t.elapsed().as_secs_f64() / 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[reps / 2]
}

/// Median MLUPS of the CPU's D3Q19 step (cpu::fluid3) on an `n`^3 periodic box.
pub fn cpu_fluid3_mlups(n: usize, steps: u64, reps: usize) -> f64 {
    cpu_fluid3_mlups_box([n; 3], steps, reps)
}

/// [`cpu_fluid3_mlups`] on an `nx` x `ny` x `nz` box.
pub fn cpu_fluid3_mlups_box(dims: [usize; 3], steps: u64, reps: usize) -> f64 {
    let [nx, ny, nz] = dims;
    use crate::cpu::fluid3::stream_collide3;
    use crate::lattice3::{Q3, W3};
    let p = LbmParams {
        nx: nx as i32,
        ny: ny as i32,
        nz: nz as i32,
        omega_plus: 1.0 / 0.8,
        omega_minus: 1.0 / 0.8,
        tau: 0.8,
        rho_outlet: 1.0,
        ..Default::default()
    };
    let cells = nx * ny * nz;
    let mut f: Vec<f64> = (0..Q3 * cells).map(|k| W3[k / cells]).collect();
    let mut g = f.clone();
    stream_collide3(&p, &f, &mut g, None, &[]);
    std::mem::swap(&mut f, &mut g);
    let mut v: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..steps {
                stream_collide3(&p, &f, &mut g, None, &[]);
                std::mem::swap(&mut f, &mut g);
            }
            (cells as u64 * steps) as f64 / t.elapsed().as_secs_f64() / 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[reps / 2]
}

/// A part of the CUDA bench (`psc-lbm bench --only`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    /// the fluid-only step: 2D lattices, f64, the 3D ducts
    Fluid,
    /// spheres on the 3D duct: each PSC phase and the DEM
    Spheres,
    /// disks on the paper's lattice: the paper case and the dense regime
    Disks,
}

pub fn run(cuda: bool, steps: u64, only: Option<Part>) -> Result<()> {
    if cuda {
        if !crate::cuda::built_with_kernels() {
            anyhow::bail!(crate::cuda::NOT_BUILT);
        }
        return crate::cuda::bench::run(steps, 0, only);
    }
    let (nx, ny) = (4000, 1000);
    let threads = rayon::current_num_threads();
    let m = cpu_fluid_mlups(nx, ny, steps, 5);
    println!("cpu fluid-only {nx}x{ny} f64 BGK, {threads} threads: {m:.1} MLUPS (median of 5 x {steps} steps)");
    let s3 = (steps / 10).max(3);
    let m3 = cpu_fluid3_mlups(128, s3, 3);
    println!("cpu fluid-only 3D 128^3 periodic f64 BGK (D3Q19), {threads} threads: {m3:.1} MLUPS (median of 3 x {s3} steps)");
    let (fluid, four) = cpu_paper_step_times(steps.min(20), 3)?;
    println!(
        "cpu paper channel (cases/paper/fourway_64.toml), time per step: fluid-only {:.2} ms, four-way 64 particles {:.2} ms, ratio {:.3}",
        fluid * 1e3,
        four * 1e3,
        four / fluid
    );
    Ok(())
}

/// Median seconds per step of the paper's four-way case (64 particles) and of the
/// same channel without particles, through the CPU engine and the time loop's order.
pub fn cpu_paper_step_times(steps: u64, reps: usize) -> Result<(f64, f64)> {
    use crate::engine::Engine;
    let text = include_str!("../cases/paper/fourway_64.toml")
        .replace("insert_after = 4000", "insert_after = 0");
    let case = crate::case::Case::parse(&text)?;
    let units = crate::units::Units::new(&case)?;
    let mut times = [0.0; 2];
    for (k, with_particles) in [false, true].into_iter().enumerate() {
        let mut init = crate::model::engine_init(&case, &units)?;
        if !with_particles {
            init.particles = None;
        }
        let mut e = crate::cpu::CpuEngine::new(init)?;
        let one = |e: &mut crate::cpu::CpuEngine| -> Result<()> {
            if with_particles {
                e.map_solid_fraction()?;
            }
            e.stream_collide(false)?;
            if with_particles {
                e.reduce_particle_forces()?;
                e.dem_step(true)?;
            }
            Ok(())
        };
        one(&mut e)?;
        let mut v: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                for _ in 0..steps {
                    one(&mut e)?;
                }
                Ok(t.elapsed().as_secs_f64() / steps as f64)
            })
            .collect::<Result<_>>()?;
        v.sort_by(f64::total_cmp);
        times[k] = v[reps / 2];
    }
    Ok((times[0], times[1]))
}
