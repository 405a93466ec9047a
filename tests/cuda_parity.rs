//! CUDA engine against the CPU reference (docs/DESIGN.md), on random valid input:
//! each kernel alone (f32 GPU vs f64 CPU: relative L2 < 1e-5; f64 GPU vs CPU:
//! < 1e-12), every boundary kind and both collision operators; whole runs;
//! determinism; Poiseuille on the GPU; restart bit for bit; PSC mapping, collision
//! and force reduction; two- and four-way particle runs.
//!
//! Without a CUDA device (or a build without kernels) every test is reported as
//! ignored, with the reason printed above the results (tests/harness), unless
//! PSC_LBM_REQUIRE_GPU=1, which makes them fail. Run on the GPU machine: scripts/gpu.sh.
use psc_lbm::case::{Coupling, DragLaw};
use psc_lbm::cpu::CpuEngine;
use psc_lbm::cuda::{self, CudaEngine, CudaOptions, Real};
use psc_lbm::engine::{Engine, EngineInit, ParticleInit};
use psc_lbm::lattice::{feq, Q};
use psc_lbm::params::*;
use psc_lbm::particles::geometry::SolidFractionMethod;
use psc_lbm::sim::{self, Ending, Prepared, RunOptions};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

#[macro_use]
#[path = "harness/mod.rs"]
mod harness;
#[path = "kernel_common/mod.rs"]
mod kernel_common;
use kernel_common::*;

/// One GPU test at a time (they share the device and print tables).
static GPU: Mutex<()> = Mutex::new(());

fn gpu() -> std::sync::MutexGuard<'static, ()> {
    GPU.lock().unwrap_or_else(|e| e.into_inner())
}

/// Why these tests cannot run here, or None where a CUDA device is usable.
fn no_gpu() -> Option<String> {
    if !cuda::built_with_kernels() {
        return Some(cuda::NOT_BUILT.to_string());
    }
    match cuda::devices() {
        Ok(d) if !d.is_empty() => None,
        Ok(_) => Some("the driver reports no device".into()),
        Err(e) => Some(format!("{e:#}")),
    }
}

fn init(p: LbmParams, f: Vec<f64>, particles: Option<ParticleInit>) -> EngineInit {
    EngineInit {
        params: p,
        f,
        particles,
    }
}

/// One stream_collide step with macro output on GPU (precision T) and CPU.
fn one_step<T: Real>(p: LbmParams, f: &[f64]) -> [f64; 3] {
    let n = (p.nx * p.ny) as usize;
    let mut cpu = CpuEngine::new(init(p, f.to_vec(), None)).unwrap();
    let mut gpu = CudaEngine::<T>::new(init(p, f.to_vec(), None), 0).unwrap();
    cpu.stream_collide(true).unwrap();
    gpu.stream_collide(true).unwrap();
    let (rc, uc) = cpu.macro_fields().unwrap();
    let (rg, ug) = gpu.macro_fields().unwrap();
    assert_eq!(rg.len(), n);
    // the probe gather reads exactly the values of the fields, on both engines
    let cells: Vec<u64> = [0, 1, p.nx as usize, n / 2, n - 2, n - 1]
        .iter()
        .map(|&c| c as u64)
        .collect();
    for (e, (r, u)) in [
        (&mut gpu as &mut dyn Engine, (&rg, &ug)),
        (&mut cpu as &mut dyn Engine, (&rc, &uc)),
    ] {
        let s = e.sample(&cells).unwrap();
        for (k, &c) in cells.iter().enumerate() {
            let c = c as usize;
            assert_eq!(s[k], [r[c], u[2 * c], u[2 * c + 1]], "sample of cell {c}");
        }
    }
    [
        rel_l2(&gpu.f().unwrap(), &cpu.f().unwrap()),
        rel_l2(&rg, &rc),
        rel_l2(&ug, &uc),
    ]
}

fn stream_collide_matches_cpu_every_boundary_and_operator() {
    let _g = gpu();
    // 37 x 23: not a multiple of any block size; corners, walls, inlet, outlet.
    let (nx, ny) = (37, 23);
    let f = random_f((nx * ny) as usize, 7);
    let (mut w32, mut w64) = (0.0f64, 0.0f64);
    for collision in [COLLISION_BGK, COLLISION_TRT] {
        for bx in [BOUNDARY_X_PERIODIC, BOUNDARY_X_INLET_OUTLET] {
            for by in [BOUNDARY_Y_PERIODIC, BOUNDARY_Y_WALLS] {
                for force in [false, true] {
                    let p = params(nx, ny, collision, bx, by, force);
                    let e32 = one_step::<f32>(p, &f);
                    let e64 = one_step::<f64>(p, &f);
                    eprintln!(
                        "collision {collision} bx {bx} by {by} force {force}: f32 (f, rho, u) {}, f64 {}",
                        sci(&e32),
                        sci(&e64)
                    );
                    for e in e32 {
                        assert!(e < 1e-5, "f32: {e32:?}");
                        w32 = w32.max(e);
                    }
                    for e in e64 {
                        assert!(e < 1e-12, "f64: {e64:?}");
                        w64 = w64.max(e);
                    }
                }
            }
        }
    }
    eprintln!("stream_collide one step: worst relative L2 f32 {w32:.2e}, f64 {w64:.2e}");
}

/// The same on a lattice wider than a block and with the uniform inlet.
fn stream_collide_matches_cpu_on_a_larger_lattice() {
    let _g = gpu();
    let (nx, ny) = (301, 77);
    let f = random_f((nx * ny) as usize, 11);
    let mut p = params(
        nx,
        ny,
        COLLISION_BGK,
        BOUNDARY_X_INLET_OUTLET,
        BOUNDARY_Y_WALLS,
        false,
    );
    p.inlet_profile = INLET_UNIFORM;
    for streaming in [false, true] {
        for block in [32, 64, 128, 256] {
            let run = |prec: &str| -> [f64; 3] {
                let i = init(p, f.clone(), None);
                let mut cpu = CpuEngine::new(i.clone()).unwrap();
                let mut g: Box<dyn Engine> = if prec == "f64" {
                    let mut e = CudaEngine::<f64>::new(i, 0).unwrap();
                    e.set_block(block);
                    e.set_streaming(streaming);
                    Box::new(e)
                } else {
                    let mut e = CudaEngine::<f32>::new(i, 0).unwrap();
                    e.set_block(block);
                    e.set_streaming(streaming);
                    Box::new(e)
                };
                cpu.stream_collide(true).unwrap();
                g.stream_collide(true).unwrap();
                let (rc, uc) = cpu.macro_fields().unwrap();
                let (rg, ug) = g.macro_fields().unwrap();
                [
                    rel_l2(&g.f().unwrap(), &cpu.f().unwrap()),
                    rel_l2(&rg, &rc),
                    rel_l2(&ug, &uc),
                ]
            };
            let (e32, e64) = (run("f32"), run("f64"));
            eprintln!(
                "301 x 77 uniform inlet, block {block}, streaming stores {streaming}: f32 {}, f64 {}",
                sci(&e32),
                sci(&e64)
            );
            assert!(e32.iter().all(|&e| e < 1e-5) && e64.iter().all(|&e| e < 1e-12));
        }
    }
}

fn case_text(extra_numerical: &str, steps: u64, precision: &str) -> String {
    format!(
        r#"
title = "cuda parity channel"
[physical]
width = 1.0e-3
length = 4.0e-3
velocity = 1.377
velocity_kind = "mean"
reynolds = 91.1
density = 1.205
[numerical]
cells_across = 50
collision = "bgk"
lattice_velocity = 0.05
boundary_x = "inlet-outlet"
boundary_y = "walls"
inlet_profile = "parabolic"
initial = "poiseuille"
steps = {steps}
precision = "{precision}"
{extra_numerical}
[output]
every = 0
"#
    )
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("psc-lbm-cuda-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn prepared(text: &str, out: &str) -> Prepared {
    let case = psc_lbm::case::Case::parse(text).unwrap();
    Prepared::new(
        case,
        text.to_string(),
        std::path::Path::new("cuda.toml"),
        Some(tmp(out)),
    )
    .unwrap()
}

fn run_steps(e: &mut dyn Engine, steps: u64) {
    for s in 0..steps {
        e.stream_collide(s + 1 == steps).unwrap();
    }
}

fn thousand_steps_of_the_channel_match_cpu() {
    let _g = gpu();
    // the third run with the absorbing layer (kernels/fluid.cu absorb)
    for (collision, extra) in [("bgk", ""), ("trt", ""), ("bgk", "absorbing_layer = 40")] {
        let tol32 = 1e-4;
        let text = case_text(extra, 1000, "f32").replace(
            "collision = \"bgk\"",
            &format!("collision = \"{collision}\""),
        );
        let prep = prepared(&text, "thousand");
        let (ini, _) = sim::start(&prep, None).unwrap();
        let mut cpu = CpuEngine::new(ini.clone()).unwrap();
        let mut g32 = CudaEngine::<f32>::new(ini.clone(), 0).unwrap();
        let mut g64 = CudaEngine::<f64>::new(ini, 0).unwrap();
        run_steps(&mut cpu, 1000);
        run_steps(&mut g32, 1000);
        run_steps(&mut g64, 1000);
        let (rc, uc) = cpu.macro_fields().unwrap();
        let fc = cpu.f().unwrap();
        for (name, e, tol) in [
            ("f32", &mut g32 as &mut dyn Engine, tol32),
            ("f64", &mut g64, 1e-11),
        ] {
            let (r, u) = e.macro_fields().unwrap();
            let errs = [
                rel_l2(&e.f().unwrap(), &fc),
                rel_l2(&r, &rc),
                rel_l2(&u, &uc),
            ];
            eprintln!(
                "{collision} {extra} 1000 steps 200x50 {name}: relative L2 (f, rho, u) {}",
                sci(&errs)
            );
            assert!(errs.iter().all(|&x| x < tol), "{name}: {errs:?}");
        }
    }
}

fn two_gpu_runs_are_bit_identical() {
    let _g = gpu();
    let prep = prepared(&case_text("", 1000, "f32"), "determinism");
    let (ini, _) = sim::start(&prep, None).unwrap();
    let runs: Vec<Vec<f64>> = (0..2)
        .map(|_| {
            let mut g = CudaEngine::<f32>::new(ini.clone(), 0).unwrap();
            run_steps(&mut g, 1000);
            g.f().unwrap()
        })
        .collect();
    assert!(runs[0]
        .iter()
        .zip(&runs[1])
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    eprintln!("determinism: two f32 runs of 1000 steps bit-identical");
}

/// Body-force Poiseuille flow between walls from rest, TRT (Lambda = 3/16 puts
/// the half-way walls exactly): the steady GPU profile against the parabola.
fn poiseuille_profile_on_the_gpu() {
    let _g = gpu();
    let text = r#"
title = "poiseuille body force"
[physical]
width = 1.0e-3
length = 2.5e-4
velocity = 1.0
velocity_kind = "mean"
reynolds = 10.0
[numerical]
cells_across = 32
collision = "trt"
lattice_velocity = 0.05
boundary_x = "periodic"
boundary_y = "walls"
drive = "body-force"
initial = "rest"
steps = 20000
precision = "f32"
[output]
every = 0
"#;
    let prep = prepared(text, "poiseuille");
    let (ini, _) = sim::start(&prep, None).unwrap();
    let (nx, ny) = (prep.units.nx, prep.units.ny);
    let umax = prep.units.u_max_lb;
    for prec in ["f32", "f64"] {
        let mut e = cuda::open(ini.clone(), 0, prec).unwrap();
        run_steps(e.as_mut(), prep.units.steps);
        let (_, u) = e.macro_fields().unwrap();
        let h = ny as f64;
        let x = nx / 2;
        let got: Vec<f64> = (0..ny).map(|y| u[2 * (y * nx + x)]).collect();
        let want: Vec<f64> = (0..ny)
            .map(|y| {
                let yc = y as f64 + 0.5;
                umax * 4.0 * yc * (h - yc) / (h * h)
            })
            .collect();
        let err = rel_l2(&got, &want);
        eprintln!(
            "poiseuille {nx}x{ny} TRT {prec}: relative L2 error of u(y) {err:.2e} (u_max {umax})"
        );
        assert!(err < 1e-3, "{prec}: {err}");
    }
}

/// A run stopped at a step limit and restarted from its checkpoint ends with the
/// same f as an uninterrupted run, bit for bit (f32 and f64).
fn restart_on_the_gpu_is_bit_identical() {
    let _g = gpu();
    for prec in ["f32", "f64"] {
        let stop = Arc::new(AtomicBool::new(false));
        let text = case_text("check_every = 50", 1000, prec);
        // uninterrupted
        let prep = prepared(&text, &format!("restart-full-{prec}"));
        let (ini, s0) = sim::start(&prep, None).unwrap();
        let mut a = cuda::open(ini, 0, prec).unwrap();
        let opts = RunOptions::default();
        let rep = sim::run(&prep, a.as_mut(), s0, &opts, None, stop.clone()).unwrap();
        assert_eq!(rep.ending, Ending::Done);
        // stopped at 600, restarted
        let prep2 = prepared(&text, &format!("restart-part-{prec}"));
        let (ini, s0) = sim::start(&prep2, None).unwrap();
        let mut b = cuda::open(ini, 0, prec).unwrap();
        let opts = RunOptions {
            steps: Some(600),
            ..Default::default()
        };
        let rep = sim::run(&prep2, b.as_mut(), s0, &opts, None, stop.clone()).unwrap();
        let Ending::StepLimit(ck) = rep.ending else {
            panic!("expected a step limit, got {:?}", rep.ending)
        };
        drop(b);
        let (ini, s1) = sim::start(&prep2, Some(&ck)).unwrap();
        assert_eq!(s1, 600);
        let mut c = cuda::open(ini, 0, prec).unwrap();
        let opts = RunOptions {
            restart: Some(ck),
            ..Default::default()
        };
        let rep = sim::run(&prep2, c.as_mut(), s1, &opts, None, stop).unwrap();
        assert_eq!(rep.ending, Ending::Done);
        let (fa, fc) = (a.f().unwrap(), c.f().unwrap());
        assert!(
            fa.iter().zip(&fc).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{prec}: restart differs, relative L2 {:e}",
            rel_l2(&fc, &fa)
        );
        eprintln!("restart {prec}: 0..600 + 600..1000 == 0..1000 bit for bit");
    }
}

// ---- particles ----

fn methods() -> [SolidFractionMethod; 3] {
    [
        SolidFractionMethod::Exact,
        SolidFractionMethod::Polygon { sides: 32 },
        SolidFractionMethod::Supersample { n: 8 },
    ]
}

fn map_solid_fraction_matches_cpu() {
    let _g = gpu();
    let (nx, ny) = (90, 40);
    let f = random_f(nx * ny, 3);
    for bx in [BOUNDARY_X_PERIODIC, BOUNDARY_X_INLET_OUTLET] {
        let p = params(
            nx as i32,
            ny as i32,
            COLLISION_BGK,
            bx,
            BOUNDARY_Y_WALLS,
            false,
        );
        let mut placed = disks();
        if bx != BOUNDARY_X_PERIODIC {
            placed[0].0[0] = 6.0;
        }
        // random disks too (overlaps allowed: cells with three candidates)
        let mut r = Rng(17 + bx as u64);
        for _ in 0..30 {
            let rad = 0.7 + 7.0 * r.next();
            let cx = if bx == BOUNDARY_X_PERIODIC {
                nx as f64 * r.next()
            } else {
                rad + (nx as f64 - 2.0 * rad) * r.next()
            };
            placed.push(([cx, ny as f64 * r.next()], [0.0; 2], 0.0, rad));
        }
        let mut list: Vec<(SolidFractionMethod, bool)> =
            methods().iter().map(|&m| (m, false)).collect();
        for sides in [6, 32, 128] {
            list.push((SolidFractionMethod::Polygon { sides }, true));
            list.push((SolidFractionMethod::Polygon { sides }, false));
        }
        for (m, mirror) in list {
            let opts = CudaOptions {
                polygon_mirror: mirror,
                ..CudaOptions::from_env()
            };
            let pi = particle_init(p, m, Coupling::TwoWay, &placed);
            let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
            let mut g64 =
                CudaEngine::<f64>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts).unwrap();
            let mut g32 =
                CudaEngine::<f32>::new_with(init(p, f.clone(), Some(pi)), 0, opts).unwrap();
            // twice: the second mapping clears the first
            for _ in 0..2 {
                cpu.map_solid_fraction().unwrap();
                g64.map_solid_fraction().unwrap();
                g32.map_solid_fraction().unwrap();
            }
            let sc = cpu.solid_fraction().unwrap();
            let (e64, e32) = (
                max_abs(&g64.solid_fraction().unwrap(), &sc),
                max_abs(&g32.solid_fraction().unwrap(), &sc),
            );
            eprintln!("map_solid_fraction {m:?} (CPU's polygon algorithm: {mirror}) bx {bx}: max |eps GPU - CPU| f64 {e64:.2e}, f32 {e32:.2e}; covered {}", sc.iter().filter(|&&e| e > 0.0).count());
            assert!(e64 < 1e-12 && e32 < 1e-6, "{e64} {e32}");
        }
    }
}

/// One step with particles: stream_collide + psc_collide, then the reduced force
/// and torque on each particle.
fn psc_collide_and_reduce_match_cpu() {
    let _g = gpu();
    let (nx, ny) = (90, 40);
    let f = random_f(nx * ny, 5);
    let mut worst = [0.0f64; 4];
    for collision in [COLLISION_BGK, COLLISION_TRT] {
        for (bx, force, weight, op) in [
            (
                BOUNDARY_X_PERIODIC,
                true,
                PSC_WEIGHT_NOBLE,
                PSC_OPERATOR_NOBLE,
            ),
            (
                BOUNDARY_X_INLET_OUTLET,
                false,
                PSC_WEIGHT_EPS,
                PSC_OPERATOR_NOBLE,
            ),
            (
                BOUNDARY_X_PERIODIC,
                false,
                PSC_WEIGHT_NOBLE,
                PSC_OPERATOR_PRINTED,
            ),
        ] {
            let mut p = params(nx as i32, ny as i32, collision, bx, BOUNDARY_Y_WALLS, force);
            p.psc_weight = weight;
            p.psc_operator = op;
            let mut placed = disks();
            if bx != BOUNDARY_X_PERIODIC {
                placed[0].0[0] = 6.0;
            }
            let pi = particle_init(
                p,
                SolidFractionMethod::Polygon { sides: 32 },
                Coupling::TwoWay,
                &placed,
            );
            let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
            let mut gs: Vec<Box<dyn Engine>> = vec![
                Box::new(CudaEngine::<f64>::new(init(p, f.clone(), Some(pi.clone())), 0).unwrap()),
                Box::new(CudaEngine::<f32>::new(init(p, f.clone(), Some(pi)), 0).unwrap()),
            ];
            let step = |e: &mut dyn Engine| {
                e.map_solid_fraction().unwrap();
                e.stream_collide(true).unwrap();
                e.reduce_particle_forces().unwrap();
            };
            step(&mut cpu);
            let pc = cpu.particles().unwrap().unwrap();
            let fcpu: Vec<f64> = pc.force.iter().flatten().copied().collect();
            let tcpu = pc.torque.clone();
            let fc = cpu.f().unwrap();
            for (k, g) in gs.iter_mut().enumerate() {
                step(g.as_mut());
                let pg = g.particles().unwrap().unwrap();
                let fg: Vec<f64> = pg.force.iter().flatten().copied().collect();
                let ef = rel_l2(&g.f().unwrap(), &fc);
                let eforce = rel_l2(&fg, &fcpu);
                let etorque = rel_l2(&pg.torque, &tcpu);
                let name = if k == 0 { "f64" } else { "f32" };
                eprintln!("psc step collision {collision} bx {bx} {name}: relative L2 f {ef:.2e}, force {eforce:.2e}, torque {etorque:.2e}");
                if k == 0 {
                    assert!(ef < 1e-12 && eforce < 1e-10 && etorque < 1e-10);
                    worst[0] = worst[0].max(ef);
                    worst[1] = worst[1].max(eforce.max(etorque));
                } else {
                    assert!(ef < 1e-5 && eforce < 1e-3 && etorque < 1e-3);
                    worst[2] = worst[2].max(ef);
                    worst[3] = worst[3].max(eforce.max(etorque));
                }
            }
        }
    }
    eprintln!(
        "psc one step worst: f64 (f {:.1e}, forces {:.1e}), f32 (f {:.1e}, forces {:.1e})",
        worst[0], worst[1], worst[2], worst[3]
    );
}

/// The DEM on the host; the rest of the schedule as the environment says (so
/// every test can be rerun with one stream and the one-block DEM:
/// PSC_LBM_CUDA_ONE_STREAM=1 PSC_LBM_DEM_GRID=0).
fn host_dem() -> CudaOptions {
    CudaOptions {
        host_dem: true,
        ..CudaOptions::from_env()
    }
}

/// The DEM on the device; the rest as [`host_dem`].
fn gpu_dem() -> CudaOptions {
    CudaOptions {
        host_dem: false,
        ..CudaOptions::from_env()
    }
}

fn coupled_step(e: &mut dyn Engine, s: u64, steps: u64, coupling: Coupling) {
    if coupling != Coupling::OneWay {
        e.map_solid_fraction().unwrap();
        e.stream_collide(s + 1 == steps).unwrap();
        e.reduce_particle_forces().unwrap();
    } else {
        e.drag_force().unwrap();
    }
    e.dem_step(coupling == Coupling::FourWay).unwrap();
}

/// Short coupled runs: one-way (frozen flow, drag), two-way (walls only) and
/// four-way (contacts), trajectories of the GPU engine (GPU DEM and host DEM)
/// against the CPU's.
fn coupled_runs_follow_the_cpu() {
    let _g = gpu();
    let (nx, ny) = (90, 40);
    let mut p = params(
        nx as i32,
        ny as i32,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        true,
    );
    p.u_wall_bottom = 0.0;
    p.u_wall_top = 0.0;
    let n = nx * ny;
    let mut f = vec![0.0; Q * n];
    let mut rho0 = vec![1.0; n];
    let mut u0 = vec![0.0; 2 * n];
    for c in 0..n {
        let y = (c / nx) as f64 + 0.5;
        let ux = 0.03 * 4.0 * y * (ny as f64 - y) / (ny * ny) as f64;
        u0[2 * c] = ux;
        rho0[c] = 1.0 + 1e-3 * ((c % nx) as f64 / nx as f64);
        for i in 0..Q {
            f[i * n + c] = feq(i, rho0[c], ux, 0.0);
        }
    }
    for coupling in [Coupling::OneWay, Coupling::TwoWay, Coupling::FourWay] {
        let mut pi = particle_init(
            p,
            SolidFractionMethod::Polygon { sides: 32 },
            coupling,
            &disks(),
        );
        if coupling == Coupling::OneWay {
            pi.model.drag = DragLaw::SchillerNaumann;
            pi.frozen_u = Some(u0.clone());
            pi.frozen_rho = Some(rho0.clone());
        }
        let mk = |prec: &str, opts: CudaOptions| -> Box<dyn Engine> {
            let i = init(p, f.clone(), Some(pi.clone()));
            match prec {
                "f64" => Box::new(CudaEngine::<f64>::new_with(i, 0, opts).unwrap()),
                _ => Box::new(CudaEngine::<f32>::new_with(i, 0, opts).unwrap()),
            }
        };
        let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
        let fused = CudaOptions {
            fused_psc: true,
            ..gpu_dem()
        };
        let mut engines = [
            ("f64 gpu-dem", mk("f64", gpu_dem()), 1e-8),
            ("f64 host-dem", mk("f64", host_dem()), 1e-8),
            ("f64 gpu-dem fused-psc", mk("f64", fused), 1e-8),
            ("f32 gpu-dem", mk("f32", gpu_dem()), 1e-3),
            ("f32 host-dem", mk("f32", host_dem()), 1e-3),
            ("f32 gpu-dem fused-psc", mk("f32", fused), 1e-3),
        ];
        let steps = 300;
        for s in 0..steps {
            coupled_step(&mut cpu, s, steps, coupling);
        }
        let pc = cpu.particles().unwrap().unwrap();
        for (name, e, tol) in engines.iter_mut() {
            for s in 0..steps {
                coupled_step(e.as_mut(), s, steps, coupling);
            }
            let pg = e.particles().unwrap().unwrap();
            let d = max_dist(&pg.x, &pc.x);
            let dv = max_dist(&pg.v, &pc.v);
            let extra = if coupling == Coupling::OneWay {
                String::new()
            } else {
                let (r, u) = e.macro_fields().unwrap();
                let (rc, uc) = cpu.macro_fields().unwrap();
                format!("; rho {:.1e}, u {:.1e}", rel_l2(&r, &rc), rel_l2(&u, &uc))
            };
            eprintln!("{coupling:?} {steps} steps {name}: max position difference {d:.2e} cells, velocity {dv:.2e}{extra}");
            assert!(d < *tol, "{name}: {d}");
        }
        if coupling == Coupling::FourWay {
            // the run did have contacts
            let h = cpu.dem_history().unwrap();
            eprintln!(
                "four-way: {} pairs with tangential history at the end",
                h[0]
            );
        }
    }
}

/// The GPU DEM alone against particles::dem::Dem: settling disks under gravity
/// in a box with walls, dashpot, tangential springs and held forces.
fn gpu_dem_matches_cpu_dem() {
    let _g = gpu();
    let (nx, ny) = (64, 48);
    for periodic in [true, false] {
        let p = params(
            nx,
            ny,
            COLLISION_BGK,
            if periodic {
                BOUNDARY_X_PERIODIC
            } else {
                BOUNDARY_X_INLET_OUTLET
            },
            BOUNDARY_Y_WALLS,
            false,
        );
        let pi = settling_disks(p);
        let f = vec![0.0; Q * (nx * ny) as usize];
        for stage in [true, false] {
            // per-particle arrays staged in shared memory (n <= 240) or not
            let opts = CudaOptions {
                dem_stage: stage,
                ..gpu_dem()
            };
            let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
            let mut g =
                CudaEngine::<f64>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts).unwrap();
            let steps = 200;
            let mut worst: f64 = 0.0;
            for s in 0..steps {
                cpu.dem_step(true).unwrap();
                g.dem_step(true).unwrap();
                if s % 50 == 49 || s + 1 == steps {
                    let (a, b) = (
                        cpu.particles().unwrap().unwrap(),
                        g.particles().unwrap().unwrap(),
                    );
                    worst = worst.max(max_dist(&a.x, &b.x));
                }
            }
            let (hc, hg) = (cpu.dem_history().unwrap(), g.dem_history().unwrap());
            eprintln!(
                "gpu dem periodic {periodic} staged {stage}: {steps} steps, max position difference {worst:.2e} cells; tangential histories {} (cpu) {} (gpu)",
                hc[0], hg[0]
            );
            assert!(worst < 1e-6, "{worst}");
        }
    }
}

/// The cooperative-grid DEM (`dem_step_grid`, several blocks and a grid
/// barrier) against the one-block DEM (the same operations in the same order)
/// and against particles::dem::Dem, on 720 settling disks
/// (3 blocks of 256 threads) with rebuilds of the pair list.
fn gpu_dem_grid_matches_block_and_cpu() {
    let _g = gpu();
    let (nx, ny) = (300, 160);
    let p = params(
        nx,
        ny,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        false,
    );
    let placed = disk_rows(7, 720, 40, [7.4, 8.4], 0.05);
    let mut pi = particle_init(p, SolidFractionMethod::Exact, Coupling::FourWay, &placed);
    pi.dem.gravity = [0.0, -5e-4];
    pi.dem.stiffness = 0.2;
    pi.dem.skin = 1.0;
    let f = vec![0.0; Q * (nx * ny) as usize];
    let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
    let mk = |grid: bool| {
        let opts = CudaOptions {
            dem_grid: Some(grid),
            ..gpu_dem()
        };
        CudaEngine::<f64>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts).unwrap()
    };
    let (mut block, mut grid) = (mk(false), mk(true));
    let steps = 300;
    let (mut worst, mut team, mut identical): (f64, f64, bool) = (0.0, 0.0, true);
    for s in 0..steps {
        cpu.dem_step(true).unwrap();
        block.dem_step(true).unwrap();
        grid.dem_step(true).unwrap();
        if s % 50 == 49 || s + 1 == steps {
            let a = cpu.particles().unwrap().unwrap();
            let b = block.particles().unwrap().unwrap();
            let c = grid.particles().unwrap().unwrap();
            identical &= b.x == c.x && b.v == c.v && b.omega == c.omega;
            team = team.max(max_dist(&b.x, &c.x));
            worst = worst.max(max_dist(&a.x, &c.x));
        }
    }
    let (hc, hb, hg) = (
        cpu.dem_history().unwrap(),
        block.dem_history().unwrap(),
        grid.dem_history().unwrap(),
    );
    let hist_identical = hb == hg;
    let moved = {
        let a = cpu.particles().unwrap().unwrap();
        max_dist(&a.x, &pi.particles.x)
    };
    eprintln!(
        "gpu dem grid: 720 disks, {steps} steps: grid vs block max position difference {team:.2e} cells (bit-identical: states {identical}, histories {hist_identical}); to the CPU {worst:.2e} cells (largest move {moved:.2} cells); tangential histories {} (cpu) {} (gpu)",
        hc[0], hg[0]
    );
    // The two teams run the same expressions in the same order, so they should
    // agree bit for bit; nvcc may contract a multiply-add into an FMA
    // differently in the two instantiations, which moves a position by an ulp
    // and lets it grow over 300 steps, hence 1e-12 cells rather than equality.
    // A barrier that lets a phase read stale data is off by far more (a whole
    // sub-step of motion, ~1e-3 cells and up).
    assert!(team < 1e-12, "grid and block DEM differ by {team:e} cells");
    // f64 against f64 with the same operation order; 1e-6 cells leaves room for
    // the chaotic growth of round-off differences (sqrt, division) over 300 steps
    assert!(worst < 1e-6, "{worst}");
    assert!(
        moved > 1.0,
        "the disks should settle by more than a cell: {moved}"
    );
}

/// Four-way run on the GPU stopped, restarted from (f, particles, DEM history)
/// and continued equals the uninterrupted run bit for bit.
fn particle_restart_on_the_gpu_is_bit_identical() {
    let _g = gpu();
    let (nx, ny) = (90, 40);
    let p = params(
        nx as i32,
        ny as i32,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        true,
    );
    let f0 = random_f(nx * ny, 21);
    let pi = particle_init(
        p,
        SolidFractionMethod::Polygon { sides: 32 },
        Coupling::FourWay,
        &disks(),
    );
    for opts in [gpu_dem(), host_dem()] {
        let mut a =
            CudaEngine::<f32>::new_with(init(p, f0.clone(), Some(pi.clone())), 0, opts).unwrap();
        for s in 0..200 {
            coupled_step(&mut a, s, 200, Coupling::FourWay);
        }
        let mut b =
            CudaEngine::<f32>::new_with(init(p, f0.clone(), Some(pi.clone())), 0, opts).unwrap();
        for s in 0..120 {
            coupled_step(&mut b, s, 120, Coupling::FourWay);
        }
        let mut pi2 = pi.clone();
        pi2.particles = b.particles().unwrap().unwrap();
        pi2.dem_history = b.dem_history().unwrap();
        let mut c =
            CudaEngine::<f32>::new_with(init(p, b.f().unwrap(), Some(pi2)), 0, opts).unwrap();
        for s in 0..80 {
            coupled_step(&mut c, s, 80, Coupling::FourWay);
        }
        let (pa, pc) = (
            a.particles().unwrap().unwrap(),
            c.particles().unwrap().unwrap(),
        );
        let same_f = a
            .f()
            .unwrap()
            .iter()
            .zip(&c.f().unwrap())
            .all(|(x, y)| x.to_bits() == y.to_bits());
        let same_x =
            pa.x.iter()
                .flatten()
                .zip(pc.x.iter().flatten())
                .all(|(x, y)| x.to_bits() == y.to_bits());
        eprintln!("particle restart {opts:?}: f identical {same_f}, positions identical {same_x} (max difference {:.1e})", max_dist(&pa.x, &pc.x));
        assert!(same_f && same_x);
    }
}

// ---- the CPU validation tests of the particle issue, on the GPU ----
// (tests/particles_common/{momentum,cylinder,collision}.rs: same checks, same
// tolerances; momentum in f64, where round-off is what the 1e-12 bound is about,
// the cylinder drag and the collision in f32, the production precision)

#[path = "particles_common/mod.rs"]
mod particles_common;
use particles_common::{collision, cylinder, momentum, Backend};

fn gpu_fluid_plus_particle_momentum_is_conserved_to_round_off() {
    let _g = gpu();
    momentum::fluid_plus_particle_momentum_is_conserved_to_round_off(Backend::Cuda("f64"));
}

fn gpu_bidisperse_momentum_is_conserved_to_round_off() {
    let _g = gpu();
    momentum::bidisperse_momentum_is_conserved_to_round_off(Backend::Cuda("f64"));
}

fn gpu_body_force_adds_exactly_f_per_cell_to_fluid_plus_particles() {
    let _g = gpu();
    momentum::body_force_adds_exactly_f_per_cell_to_fluid_plus_particles(Backend::Cuda("f64"));
}

fn gpu_fixed_cylinder_drag_at_10_cells_per_diameter() {
    let _g = gpu();
    cylinder::fixed_cylinder_drag_at_10_cells_per_diameter(Backend::Cuda("f32"));
}

fn gpu_four_way_collision_matches_the_spring_dashpot() {
    let _g = gpu();
    collision::four_way_collision_through_the_engine_matches_the_spring_dashpot(Backend::Cuda(
        "f32",
    ));
}

fn gpu_bidisperse_collision_matches_the_spring_dashpot() {
    let _g = gpu();
    collision::bidisperse_collision_through_the_engine_matches_the_spring_dashpot(Backend::Cuda(
        "f32",
    ));
}

fn gpu_two_way_coupling_has_no_particle_contacts() {
    let _g = gpu();
    collision::two_way_coupling_has_no_particle_contacts(Backend::Cuda("f32"));
}

/// Free-slip walls (specular reflection) against the CPU, one step on random
/// populations, to the tolerances of every other boundary kind above.
fn gpu_free_slip_matches_cpu() {
    let _g = gpu();
    let (mut w32, mut w64) = (0.0f64, 0.0f64);
    for p in slip_params() {
        let f = random_f((p.nx * p.ny) as usize, 7);
        for e in one_step::<f32>(p, &f) {
            assert!(e < 1e-5, "f32 slip {}/{}: {e:e}", p.slip_bottom, p.slip_top);
            w32 = w32.max(e);
        }
        for e in one_step::<f64>(p, &f) {
            assert!(
                e < 1e-12,
                "f64 slip {}/{}: {e:e}",
                p.slip_bottom,
                p.slip_top
            );
            w64 = w64.max(e);
        }
    }
    eprintln!(
        "free-slip, {} configurations: worst relative L2 f32 {w32:.2e}, f64 {w64:.2e}",
        slip_params().len()
    );
}

/// The GPU DEM with moving walls (bottom +0.01, top -0.005) against the CPU's:
/// the tangential contact velocity relative to each wall.
fn gpu_dem_with_moving_walls_matches_cpu_dem() {
    let _g = gpu();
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
    let f = vec![0.0; Q * (p.nx * p.ny) as usize];
    let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
    let mut g = CudaEngine::<f64>::new_with(init(p, f, Some(pi)), 0, gpu_dem()).unwrap();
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

fn main() {
    let tests = tests!["a CUDA device" => [
        stream_collide_matches_cpu_every_boundary_and_operator,
        stream_collide_matches_cpu_on_a_larger_lattice,
        thousand_steps_of_the_channel_match_cpu,
        two_gpu_runs_are_bit_identical,
        poiseuille_profile_on_the_gpu,
        restart_on_the_gpu_is_bit_identical,
        map_solid_fraction_matches_cpu,
        psc_collide_and_reduce_match_cpu,
        coupled_runs_follow_the_cpu,
        gpu_dem_matches_cpu_dem,
        gpu_dem_grid_matches_block_and_cpu,
        particle_restart_on_the_gpu_is_bit_identical,
        gpu_fluid_plus_particle_momentum_is_conserved_to_round_off,
        gpu_body_force_adds_exactly_f_per_cell_to_fluid_plus_particles,
        gpu_fixed_cylinder_drag_at_10_cells_per_diameter,
        gpu_four_way_collision_matches_the_spring_dashpot,
        gpu_bidisperse_collision_matches_the_spring_dashpot,
        gpu_bidisperse_momentum_is_conserved_to_round_off,
        gpu_two_way_coupling_has_no_particle_contacts,
        gpu_free_slip_matches_cpu,
        gpu_dem_with_moving_walls_matches_cpu_dem,
    ]];
    harness::run(
        tests,
        |_| no_gpu(),
        &[("a CUDA device", "PSC_LBM_REQUIRE_GPU")],
    )
}
