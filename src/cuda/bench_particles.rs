//! Particle cases of `psc-lbm bench --backend cuda`: the paper's four-way case
//! (cases/paper/fourway_64.toml: 64 disks of 5 cells diameter on 4000 x 1000) and
//! dense four-way cases at area fractions of 1, 5, 10 and 20 %, step time against the
//! fluid-only step of the same engine (bars: <= 1.1x for the paper case; 1.5x, 2x and
//! 3x at 5, 10 and 20 %). The case text is embedded, so the bench needs no file.
//! In 3D ([`spheres3`]): the sphere PSC stage (mapping, psc_collide3, reduction)
//! and the sphere DEM on a duct at volume fractions of 1 and 10 %, against the
//! fluid-only step.
use super::engine::{CudaEngine, CudaOptions};
use crate::engine::{Engine, EngineInit};
use anyhow::Result;
use std::time::Instant;

/// The paper's four-way case (cases/paper/fourway_64.toml, particles inserted at
/// step 0) with `count` particles; its EngineInit.
pub fn paper_init(count: usize) -> Result<EngineInit> {
    paper_init_with(count, "")
}

/// [`paper_init`] with `method` in place of its `fraction_method = "polygon"`
/// line (another solid-fraction method; empty: the case's).
fn paper_init_with(count: usize, method: &str) -> Result<EngineInit> {
    let mut text = include_str!("../../cases/paper/fourway_64.toml")
        .replace("insert_after = 4000", "insert_after = 0")
        .replace("count = 64", &format!("count = {count}"));
    if !method.is_empty() {
        text = text.replace("fraction_method = \"polygon\"", method);
    }
    let case = crate::case::Case::parse(&text)?;
    let units = crate::units::Units::new(&case)?;
    crate::model::engine_init(&case, &units)
}

/// Wall-clock ms per step of `steps` steps of `f` (synchronised at the end).
fn ms_per_step(
    e: &mut CudaEngine<f32>,
    steps: u64,
    mut f: impl FnMut(&mut CudaEngine<f32>) -> Result<()>,
) -> Result<f64> {
    for _ in 0..3 {
        f(e)?;
    }
    e.synchronize()?;
    let t = Instant::now();
    for _ in 0..steps {
        f(e)?;
    }
    e.synchronize()?;
    Ok(t.elapsed().as_secs_f64() * 1e3 / steps as f64)
}

/// Device time of each phase of a four-way step alone (us): both streams idle
/// before it, CUDA events around it on its stream. Their sum is the step time
/// without the overlap of the two streams.
fn breakdown(e: &mut CudaEngine<f32>, steps: u64, fused: bool) -> Result<[f64; 5]> {
    let fluid = e.stream().clone();
    let parts = e.particle_stream().clone();
    let mut acc = [0.0; 5];
    let alone = |e: &mut CudaEngine<f32>,
                 stream: &std::sync::Arc<cudarc::driver::CudaStream>,
                 f: &mut dyn FnMut(&mut CudaEngine<f32>) -> Result<()>|
     -> Result<f64> {
        e.synchronize()?;
        super::bench::time_ms(stream, || f(e))
    };
    for _ in 0..steps {
        acc[0] += alone(e, &parts, &mut |e| e.map_solid_fraction())?;
        if fused {
            // the PSC pass is inside the fluid kernel
            acc[1] += alone(e, &fluid, &mut |e| e.stream_collide_psc(false).map(|_| ()))?;
        } else {
            acc[1] += alone(e, &fluid, &mut |e| e.launch_stream_collide(false))?;
            acc[2] += alone(e, &fluid, &mut |e| e.psc_collide(false))?;
        }
        e.swap();
        acc[3] += alone(e, &parts, &mut |e| e.reduce_particle_forces())?;
        acc[4] += alone(e, &parts, &mut |e| e.dem_step(true))?;
    }
    Ok(acc.map(|t| t * 1e3 / steps as f64))
}

/// Number of disks of diameter `d` covering the area fraction `phi` of `nx` x `ny`.
fn count_for(phi: f64, nx: usize, ny: usize, d: f64) -> usize {
    (phi * (nx * ny) as f64 / (std::f64::consts::PI * 0.25 * d * d)).round() as usize
}

pub fn run(steps: u64, ordinal: usize) -> Result<()> {
    let (nx, ny, d) = (4000usize, 1000usize, 5.0);
    let def = CudaOptions::default();
    let one_stream = CudaOptions {
        one_stream: true,
        ..def
    };
    let mut cases: Vec<(String, usize, CudaOptions, &str)> = vec![
        ("paper four-way".into(), 64usize, def, ""),
        (
            "paper four-way (one stream, no overlap)".into(),
            64,
            one_stream,
            "",
        ),
        (
            "paper four-way (grid DEM)".into(),
            64,
            CudaOptions {
                dem_grid: Some(true),
                ..def
            },
            "",
        ),
        (
            "paper four-way (host DEM)".into(),
            64,
            CudaOptions {
                host_dem: true,
                ..def
            },
            "",
        ),
    ];
    // the dense regime: area fractions of 1, 5, 10 and 20 % (bars 1.5x at 5 %,
    // 2x at 10 %, 3x at 20 %)
    for phi in [0.01, 0.05, 0.10, 0.20] {
        let label = format!("dense four-way {:.0} %", 100.0 * phi);
        cases.push((label, count_for(phi, nx, ny, d), def, ""));
    }
    let dense = count_for(0.10, nx, ny, d);
    cases.push((
        "dense four-way 10 % (one stream, no overlap)".into(),
        dense,
        one_stream,
        "",
    ));
    // each kernel scheduled while the one before it drains (CudaOptions::pdl),
    // on two streams and on one
    let pdl = CudaOptions { pdl: true, ..def };
    for (o, how) in [
        (pdl, "pdl"),
        (
            CudaOptions {
                pdl: true,
                ..one_stream
            },
            "pdl, one stream",
        ),
    ] {
        cases.push((format!("paper four-way ({how})"), 64, o, ""));
        for phi in [0.05, 0.10, 0.20] {
            let label = format!("dense four-way {:.0} % ({how})", 100.0 * phi);
            cases.push((label, count_for(phi, nx, ny, d), o, ""));
        }
    }
    // the mapping in blocks of the box's power of two (64 threads) at every count
    let box_blocks = CudaOptions {
        map_warps: Some(false),
        ..def
    };
    for phi in [0.10, 0.20] {
        let label = format!(
            "dense four-way {:.0} % (mapping in 64-thread blocks)",
            100.0 * phi
        );
        cases.push((label, count_for(phi, nx, ny, d), box_blocks, ""));
    }
    cases.push((
        "dense four-way 10 % (one-block DEM)".into(),
        dense,
        CudaOptions {
            dem_grid: Some(false),
            ..def
        },
        "",
    ));
    // the solid fraction by the exact circle-square area and by 4 x 4 points
    // per cell, against the default 32-sided polygon
    for (label, method) in [
        ("exact", "fraction_method = \"exact\""),
        (
            "4 x 4 supersampling",
            "fraction_method = \"supersample\"\nsubsamples = 4",
        ),
    ] {
        cases.push((
            format!("dense four-way 10 % ({label} solid fraction)"),
            dense,
            def,
            method,
        ));
    }
    // the mapping finalized box by box and psc_collide a block per disk over its
    // box, or finalized over the lattice and psc_collide over its list of
    // covered cells (the engine's choice from PSC_CELLS_FROM of the lattice)
    for (cells, how) in [
        (false, "finalized box by box"),
        (true, "finalized over the lattice"),
    ] {
        let o = CudaOptions {
            psc_cells: Some(cells),
            ..def
        };
        cases.push((format!("paper four-way ({how})"), 64, o, ""));
        for phi in [0.01, 0.05, 0.10, 0.20] {
            let label = format!("dense four-way {:.0} % ({how})", 100.0 * phi);
            cases.push((label, count_for(phi, nx, ny, d), o, ""));
        }
    }
    // the PSC pass fused into the fluid kernel below the engine's 7.5 %, and
    // the two kernels above it
    let fused = CudaOptions {
        fused_psc: Some(true),
        ..def
    };
    cases.push(("paper four-way (fused PSC)".into(), 64, fused, ""));
    cases.push((
        "dense four-way 5 % (fused PSC)".into(),
        count_for(0.05, nx, ny, d),
        fused,
        "",
    ));
    let two = CudaOptions {
        fused_psc: Some(false),
        ..def
    };
    for phi in [0.10, 0.20] {
        let label = format!("dense four-way {:.0} % (two PSC kernels)", 100.0 * phi);
        cases.push((label, count_for(phi, nx, ny, d), two, ""));
    }
    cases.push((
        "dense four-way 10 % (polygon by the CPU's clipping)".into(),
        dense,
        CudaOptions {
            polygon_mirror: true,
            ..def
        },
        "",
    ));
    for (label, count, opts, extra) in cases {
        // an option this card or driver refuses (CudaOptions::pdl) ends its row only
        if let Err(err) = particle_case(&label, count, opts, extra, steps, ordinal) {
            if !opts.pdl {
                return Err(err);
            }
            println!("{label}: not run: {err:#}");
        }
    }
    Ok(())
}

/// One row of [`run`]: the four-way step of `count` disks against the
/// fluid-only step, and each phase alone.
fn particle_case(
    label: &str,
    count: usize,
    opts: CudaOptions,
    extra: &str,
    steps: u64,
    ordinal: usize,
) -> Result<()> {
    let (nx, ny, d) = (4000usize, 1000usize, 5.0);
    let init = paper_init_with(count, extra)?;
    let mut e = CudaEngine::<f32>::new_with(init, ordinal, opts)?;
    let fluid = ms_per_step(&mut e, steps, |e| e.stream_collide(false))?;
    let four = ms_per_step(&mut e, steps, |e| {
        e.map_solid_fraction()?;
        e.stream_collide(false)?;
        e.reduce_particle_forces()?;
        e.dem_step(true)
    })?;
    let phi: f64 = e.solid_fraction()?.iter().sum::<f64>() / (nx * ny) as f64;
    println!(
        "{label} {nx}x{ny} f32: {count} particles of d = {d} (solid fraction {:.4}): {four:.3} ms/step vs fluid-only {fluid:.3} ms/step = {:.2}x",
        phi,
        four / fluid
    );
    if !opts.host_dem {
        let fused = e.psc_fused();
        let b = breakdown(&mut e, steps.min(20), fused)?;
        println!(
            "  each phase alone (events): map {:.1} us, stream_collide {:.1} us, psc_collide {:.1} us, reduce {:.1} us, dem_step {:.1} us (sum {:.1} us; the particle stream's map, reduce and DEM overlap the next stream_collide)",
            b[0], b[1], b[2], b[3], b[4], b.iter().sum::<f64>()
        );
    }
    Ok(())
}

/// The sphere PSC stage in 3D (kernels/psc3.cu through cuda::psc3), fixed
/// spheres of radius 2.5 (5 cells across, the paper's particle) placed by
/// random sequential addition in a 192^3 duct at volume fractions of 1 and
/// 10 %: each phase alone (events) and their sum against the fluid-only step
/// (stream_collide3), and the sphere DEM's step (dem3_step, one block) of the
/// same spheres; the phases serialised, without the overlap of the engine's two
/// streams (bars: 1.3x at 1 %, 2.5x at 10 % for the whole four-way step).
pub fn spheres3(steps: u64, ordinal: usize) -> Result<()> {
    use super::launch::Launcher;
    use super::psc3::GpuSpheres;
    use crate::particles::seed::{random_sequential3, Region3};
    use crate::particles::sphere::SphereFractionMethod;
    let n = 192usize;
    let mut e =
        CudaEngine::<f32>::new_with(super::bench::duct3(n), ordinal, CudaOptions::default())?;
    let p = *e.params();
    let fluid_stream = e.stream().clone();
    let part_stream = e.particle_stream().clone();
    let s3 = (steps / 4).max(10);
    let fluid = {
        for _ in 0..5 {
            e.launch_stream_collide3(false)?;
            e.swap();
        }
        e.synchronize()?;
        let ms = super::bench::time_ms(&fluid_stream, || {
            for _ in 0..s3 {
                e.launch_stream_collide3(false)?;
                e.swap();
            }
            Ok(())
        })?;
        ms * 1e3 / s3 as f64
    };
    let r = 2.5;
    let vol = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    for phi in [0.01, 0.10] {
        let count = (phi * (n * n * n) as f64 / vol).round() as usize;
        let reg = Region3 {
            lo: [0.0; 3],
            hi: [n as f64; 3],
            gap: 0.5,
            periodic: [true, false, false],
        };
        let centres = random_sequential3(&vec![r; count], reg, 2026)
            .map_err(|(k, a)| anyhow::anyhow!("placed {k} of {count} spheres in {a} attempts"))?;
        let spheres: Vec<crate::params::SphereState> = centres
            .iter()
            .map(|c| crate::params::SphereState {
                x: c[0],
                y: c[1],
                z: c[2],
                radius: r,
                ..Default::default()
            })
            .collect();
        let mut sp =
            GpuSpheres::<f32, super::Gpu>::new(&e.l, &p, count, r, SphereFractionMethod::Plane)?;
        sp.upload(&e.l, &spheres)?;
        sp.map_uploaded(&e.l)?;
        e.synchronize()?;
        let mut acc = [0.0; 3];
        let reps = s3.min(20);
        for _ in 0..reps {
            e.synchronize()?;
            acc[0] += super::bench::time_ms(&part_stream, || sp.map_uploaded(&e.l))?;
            e.synchronize()?;
            let (f, g) = (e.l.addr(&e.f), e.l.addr(&e.f_next));
            acc[1] += super::bench::time_ms(&fluid_stream, || sp.collide(&e.l, &p, f, g, f))?;
            e.synchronize()?;
            acc[2] += super::bench::time_ms(&part_stream, || sp.reduce_kernel(&e.l))?;
        }
        // psc_collide3 over the list box by box, as psc_finalize finds the cells
        // (and the mapping finalized box by box, psc_finalize)
        sp.set_lattice_order(false);
        let (mut boxed, mut boxed_map) = (0.0, 0.0);
        for _ in 0..reps {
            e.synchronize()?;
            boxed_map += super::bench::time_ms(&part_stream, || sp.map_uploaded(&e.l))?;
            e.synchronize()?;
            let (f, g) = (e.l.addr(&e.f), e.l.addr(&e.f_next));
            boxed += super::bench::time_ms(&fluid_stream, || sp.collide(&e.l, &p, f, g, f))?;
            e.synchronize()?;
            sp.reduce_kernel(&e.l)?;
        }
        sp.set_lattice_order(true);
        sp.map_uploaded(&e.l)?;
        let boxed_us = boxed * 1e3 / reps as f64;
        let boxed_map_us = boxed_map * 1e3 / reps as f64;
        let us = acc.map(|t| t * 1e3 / reps as f64);
        let psc: f64 = us.iter().sum();
        // the fused pass: the fluid step and the PSC of the covered cells in one kernel
        let mut fused_ms = 0.0;
        for _ in 0..reps {
            e.synchronize()?;
            let bufs = [
                e.l.addr(&e.f),
                e.l.addr(&e.f_next),
                e.l.addr(&e.rho),
                e.l.addr(&e.u),
                e.l.addr(&e.inlet3),
            ];
            fused_ms += super::bench::time_ms(&fluid_stream, || {
                sp.stream_collide_fused(&e.l, &p, e.block, bufs)
            })?;
        }
        let fused = fused_ms * 1e3 / reps as f64;
        // the DEM of the same spheres (one block, 10 sub-steps, the paper's spring)
        let mut sph = crate::particles::dem3::Spheres::default();
        for c in &centres {
            sph.push(
                *c,
                [0.0; 3],
                r,
                871.0,
                crate::particles::dem3::Motion3::Free,
            );
        }
        let d3 = crate::particles::dem3::Domain3 {
            n: [n as f64; 3],
            periodic: [true, false, false],
        };
        let prm = crate::particles::dem3::Dem3Params {
            stiffness: 500.0,
            restitution: None,
            tangential_stiffness: 0.0,
            friction: 0.0,
            wall_velocity: [0.0; 2],
            gravity: [0.0; 3],
            buoyancy: false,
            skin: 0.5,
            substeps: 10,
            walls: true,
        };
        // one block (dem3_step) and the cooperative grid (dem3_step_grid)
        let mut dem_us = [0.0; 2];
        for (k, grid) in [false, true].into_iter().enumerate() {
            let mut dem = super::dem3::GpuDem3::<super::Gpu>::new(&e.l, &sph, &d3, &prm)?;
            dem.set_grid(&e.l, grid)?;
            dem.step(&e.l)?;
            let dreps = 5;
            let mut dem_ms = 0.0;
            for _ in 0..dreps {
                dem_ms += super::bench::time_ms(&part_stream, || dem.launch(&e.l))?;
            }
            dem.check(&e.l)?;
            dem_us[k] = dem_ms * 1e3 / dreps as f64;
        }
        println!(
            "spheres3 f32 duct {n}^3: {count} spheres of r = {r} (volume fraction {:.3}): map {:.1} us, psc_collide3 {:.1} us, reduce {:.1} us, dem3_step one block {:.1} us, grid {:.1} us; fluid-only {fluid:.1} us/step; fluid + PSC = {:.2}x, + DEM (grid) = {:.2}x",
            count as f64 * vol / (n * n * n) as f64,
            us[0],
            us[1],
            us[2],
            dem_us[0],
            dem_us[1],
            (fluid + psc) / fluid,
            (fluid + psc + dem_us[1]) / fluid
        );
        println!(
            "spheres3 f32 duct {n}^3, {count} spheres, fused pass (stream_collide3_psc {fused:.1} us for the fluid step and psc_collide3): fluid + PSC = {:.2}x, + DEM (grid) = {:.2}x",
            (fused + us[0] + us[2]) / fluid,
            (fused + us[0] + us[2] + dem_us[1]) / fluid
        );
        println!(
            "spheres3 f32 duct {n}^3, {count} spheres: psc_collide3 over the covered cells in lattice order {:.1} us, box by box {boxed_us:.1} us; the mapping finalized over the lattice {:.1} us, box by box {boxed_map_us:.1} us",
            us[1], us[0]
        );
    }
    Ok(())
}
