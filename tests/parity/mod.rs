//! The parity tests of the CUDA engine against the CPU reference (docs/DESIGN.md),
//! one body for both launchers (src/cuda/launch.rs): tests/cuda_parity.rs runs
//! them on a card, tests/host_parity.rs with the host-compiled kernels on any
//! machine. On random valid input: each kernel alone (f32 vs the f64 CPU:
//! relative L2 < 1e-5; f64 vs CPU: < 1e-12), every boundary kind and both
//! collision operators; whole runs; determinism; Poiseuille; restart bit for
//! bit; PSC mapping slot for slot, collision and force reduction; the DEM and
//! the drag; two- and four-way particle runs; the particle validation checks.
//!
//! Where the two launchers differ, the bound is the card's, and the host's is
//! tighter where it has a reason: the host compiles without FMA contraction
//! (build.rs), so in f64 it repeats the CPU's operations exactly and differs
//! from it by round-off of a few operations, not of contracted ones ([`tol`]).
//!
//! The including binary defines `L` (the launcher), `HOST` (whether it is the
//! host one) and `backend` (the particles_common backend of a precision).
#![allow(dead_code)]
use super::{backend, HOST, L};
use crate::kernel_common::*;
use crate::particles_common::{collision, cylinder, momentum};
use psc_lbm::case::{Coupling, DragLaw};
use psc_lbm::cpu::{self, CpuEngine};
use psc_lbm::cuda::{self, CudaEngine, CudaOptions, Real};
use psc_lbm::engine::{Engine, EngineInit, ParticleInit};
use psc_lbm::lattice::{feq, Q};
use psc_lbm::lattice3::Q3;
use psc_lbm::params::*;
use psc_lbm::particles::geometry::SolidFractionMethod;
use psc_lbm::sim::{self, Ending, Prepared, RunOptions};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// One test at a time (they share the device and print tables).
static LOCK: Mutex<()> = Mutex::new(());

fn gpu() -> std::sync::MutexGuard<'static, ()> {
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The bound of a check: the card's, or on the host launcher the host's.
pub fn tol(card: f64, host: f64) -> f64 {
    if HOST {
        host
    } else {
        card
    }
}

fn init(p: LbmParams, f: Vec<f64>, particles: Option<ParticleInit>) -> EngineInit {
    EngineInit {
        spheres: None,
        params: p,
        f,
        particles,
    }
}

/// One stream_collide step with macro output on GPU (precision T) and CPU.
fn one_step<T: Real>(p: LbmParams, f: &[f64]) -> [f64; 3] {
    let n = (p.nx * p.ny) as usize;
    let mut cpu = CpuEngine::new(init(p, f.to_vec(), None)).unwrap();
    let mut gpu = CudaEngine::<T, L>::new(init(p, f.to_vec(), None), 0).unwrap();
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

/// Every boundary kind, both operators, with and without the body force, both
/// inlet profiles, on a lattice of odd sizes: one step of f, rho and u.
pub fn stream_collide_matches_cpu_every_boundary_and_operator() {
    let _g = gpu();
    // 37 x 23: not a multiple of any block size; corners, walls, inlet, outlet.
    let (nx, ny) = (37, 23);
    let f = random_f((nx * ny) as usize, 7);
    let (mut w32, mut w64) = (0.0f64, 0.0f64);
    let (t32, t64) = (tol(1e-5, 2e-6), tol(1e-12, 1e-14));
    for collision in [COLLISION_BGK, COLLISION_TRT] {
        for bx in [BOUNDARY_X_PERIODIC, BOUNDARY_X_INLET_OUTLET] {
            for by in [BOUNDARY_Y_PERIODIC, BOUNDARY_Y_WALLS] {
                for force in [false, true] {
                    for profile in [INLET_UNIFORM, INLET_PARABOLIC] {
                        let mut p = params(nx, ny, collision, bx, by, force);
                        p.inlet_profile = profile;
                        let e32 = one_step::<f32>(p, &f);
                        let e64 = one_step::<f64>(p, &f);
                        eprintln!(
                            "collision {collision} bx {bx} by {by} force {force} inlet {profile}: f32 (f, rho, u) {}, f64 {}",
                            sci(&e32),
                            sci(&e64)
                        );
                        for e in e32 {
                            assert!(e < t32, "f32: {e32:?}");
                            w32 = w32.max(e);
                        }
                        for e in e64 {
                            assert!(e < t64, "f64: {e64:?}");
                            w64 = w64.max(e);
                        }
                    }
                }
            }
        }
    }
    eprintln!("stream_collide one step: worst relative L2 f32 {w32:.2e}, f64 {w64:.2e}");
}

/// A channel (Zou-He inlet and outlet, walls) run for 3000 steps from rest,
/// against the CPU reference: f64 stays at round-off; the f32 drift is printed
/// with its size and bounded; no cell is flagged unstable.
pub fn a_channel_run_from_rest_follows_cpu() {
    let _g = gpu();
    let mut p = params(
        120,
        30,
        COLLISION_BGK,
        BOUNDARY_X_INLET_OUTLET,
        BOUNDARY_Y_WALLS,
        false,
    );
    p.u_wall_bottom = 0.0;
    p.u_wall_top = 0.0;
    p.u_inlet = 0.05;
    let n = (p.nx * p.ny) as usize;
    let mut f0 = vec![0.0; Q * n];
    for c in 0..n {
        for i in 0..Q {
            f0[i * n + c] = feq(i, 1.0, 0.0, 0.0);
        }
    }
    let steps = 3000;
    let mut cpu = CpuEngine::new(init(p, f0.clone(), None)).unwrap();
    let mut k64 = CudaEngine::<f64, L>::new(init(p, f0.clone(), None), 0).unwrap();
    let mut k32 = CudaEngine::<f32, L>::new(init(p, f0, None), 0).unwrap();
    for e in [&mut cpu as &mut dyn Engine, &mut k64, &mut k32] {
        run_steps(e, steps);
    }
    assert!(k32.check_stability([0.5, 2.0]).unwrap().is_none());
    let fc = cpu.f().unwrap();
    let e64 = rel_l2(&k64.f().unwrap(), &fc);
    let f32w = k32.f().unwrap();
    let e32 = rel_l2(&f32w, &fc);
    // velocity at the centre of the outlet half, as the probes read it
    let c = (p.ny as usize / 2) * p.nx as usize + 3 * p.nx as usize / 4;
    let (_, uc, _) = cpu::fluid::macroscopic(&p, &std::array::from_fn(|i| fc[i * n + c]));
    let (_, uk, _) = cpu::fluid::macroscopic(&p, &std::array::from_fn(|i| f32w[i * n + c]));
    eprintln!(
        "channel 120 x 30, {steps} steps: relative L2 of f, f64 {e64:.1e}, f32 {e32:.1e}; \
         centre u {uc:.7} (CPU) vs {uk:.7} (f32, {:+.1e} relative)",
        uk / uc - 1.0
    );
    // f64: 3000 steps of round-off at 1e-16 a step, accumulated at worst linearly
    assert!(e64 < 1e-12, "f64 drifts from the CPU: {e64:e}");
    // f32: a few ulp (6e-8) a step, damped by the viscous decay of errors
    assert!(e32 < 1e-5, "f32 drifts from the CPU: {e32:e}");
}

/// The absorbing layer (kernels/fluid.cu `absorb`): its increment to the
/// populations of the last columns equals the CPU's, for both inlet profiles
/// and a reference density gradient. The increment is one step with the layer
/// minus the same step without (the rest of the step cancels exactly: the same
/// operations on the same input). It is sigma times deviations of order 0.01,
/// so in f32 it carries the rounding of the stored populations, ~1e-9,
/// relative to ~1e-4: < 1e-3; f64 < 1e-13 (1e-10 on a card, FMA in the step
/// it is taken from).
pub fn absorb_matches_cpu() {
    let _g = gpu();
    let (nx, ny) = (41, 13);
    let f = random_f((nx * ny) as usize, 11);
    let n = (nx * ny) as usize;
    for profile in [INLET_UNIFORM, INLET_PARABOLIC] {
        let mut p = params(
            nx,
            ny,
            COLLISION_BGK,
            BOUNDARY_X_INLET_OUTLET,
            BOUNDARY_Y_WALLS,
            false,
        );
        p.inlet_profile = profile;
        let mut layer = p;
        layer.absorb_cells = 9;
        layer.absorb_strength = 0.3;
        layer.absorb_drho_dx = -2e-4;
        let stepped = |mut e: Box<dyn Engine>| -> Vec<f64> {
            e.stream_collide(false).unwrap();
            e.f().unwrap()
        };
        let diff = |mk: &dyn Fn(LbmParams) -> Box<dyn Engine>| -> Vec<f64> {
            let (a, b) = (stepped(mk(layer)), stepped(mk(p)));
            a.iter().zip(&b).map(|(x, y)| x - y).collect()
        };
        let dc = diff(&|q| Box::new(CpuEngine::new(init(q, f.clone(), None)).unwrap()));
        for (k, d) in dc.iter().enumerate() {
            let x = (k % n) % nx as usize;
            assert!(
                x >= (nx - 9) as usize || *d == 0.0,
                "cell {k} outside the layer moved"
            );
        }
        assert!(dc.iter().any(|&d| d != 0.0), "the layer must act");
        let d64 =
            diff(&|q| Box::new(CudaEngine::<f64, L>::new(init(q, f.clone(), None), 0).unwrap()));
        let d32 =
            diff(&|q| Box::new(CudaEngine::<f32, L>::new(init(q, f.clone(), None), 0).unwrap()));
        let (e64, e32) = (rel_l2(&d64, &dc), rel_l2(&d32, &dc));
        eprintln!("absorb, inlet profile {profile}: relative L2 of the increment f64 {e64:.1e}, f32 {e32:.1e}");
        assert!(e64 < tol(1e-10, 1e-13), "f64 {e64}");
        assert!(e32 < 1e-3, "f32 {e32}");
    }
}

/// `fill_equilibrium` writes feq(1, u_inlet(y), 0) (f64 to the last bit, f32
/// to the rounding of values near 0.1); `check_stability` finds the first bad
/// cell, whichever kind of bad it is (a density out of range, a NaN velocity).
pub fn fill_equilibrium_and_check_stability() {
    let _g = gpu();
    let p = params(
        29,
        17,
        COLLISION_BGK,
        BOUNDARY_X_INLET_OUTLET,
        BOUNDARY_Y_WALLS,
        false,
    );
    let n = (p.nx * p.ny) as usize;
    let want: Vec<f64> = (0..Q * n)
        .map(|k| {
            let c = k % n;
            feq(
                k / n,
                1.0,
                cpu::fluid::inlet_velocity(&p, c / p.nx as usize),
                0.0,
            )
        })
        .collect();
    let f64s = CudaEngine::<f64, L>::new_filled(p, 0).unwrap().f().unwrap();
    let e64 = max_abs(&f64s, &want);
    assert!(
        e64 < 1e-16,
        "fill_equilibrium f64: largest difference {e64:e}"
    );
    let f32s = CudaEngine::<f32, L>::new_filled(p, 0).unwrap().f().unwrap();
    let e32 = max_abs(&f32s, &want);
    assert!(
        e32 < 1e-8,
        "fill_equilibrium f32: largest difference {e32:e}"
    );
    // rest populations changed at cells 200 (density 2.5) and 300 (NaN): the
    // rest population does not stream, so after one step rho there is
    // 1 + the change (collision keeps the mass of a cell)
    let mut q = params(
        29,
        17,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_PERIODIC,
        false,
    );
    q.u_wall_bottom = 0.0;
    q.u_wall_top = 0.0;
    let rest: Vec<f64> = (0..Q * n).map(|k| feq(k / n, 1.0, 0.01, 0.0)).collect();
    let first_bad = |bad: &[(usize, f64)]| -> Vec<Option<usize>> {
        let mut f = rest.clone();
        for &(c, v) in bad {
            f[c] += v;
        }
        let mut es: Vec<Box<dyn Engine>> = vec![
            Box::new(CpuEngine::new(init(q, f.clone(), None)).unwrap()),
            Box::new(CudaEngine::<f64, L>::new(init(q, f.clone(), None), 0).unwrap()),
            Box::new(CudaEngine::<f32, L>::new(init(q, f, None), 0).unwrap()),
        ];
        es.iter_mut()
            .map(|e| {
                e.stream_collide(true).unwrap();
                e.check_stability([0.5, 2.0]).unwrap().map(|u| u.cell)
            })
            .collect()
    };
    assert_eq!(first_bad(&[]), vec![None; 3]);
    assert_eq!(
        first_bad(&[(200, 1.5), (300, f64::NAN)]),
        vec![Some(200); 3]
    );
    assert_eq!(first_bad(&[(300, f64::NAN)]), vec![Some(300); 3]);
    eprintln!(
        "fill_equilibrium: f64 {e64:.1e}, f32 {e32:.1e}; check_stability finds cells 200 and 300"
    );
}

/// The same on a lattice wider than a block and with the uniform inlet.
pub fn stream_collide_matches_cpu_on_a_larger_lattice() {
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
                    let mut e = CudaEngine::<f64, L>::new(i, 0).unwrap();
                    e.set_block(block);
                    e.set_streaming(streaming);
                    Box::new(e)
                } else {
                    let mut e = CudaEngine::<f32, L>::new(i, 0).unwrap();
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

pub fn thousand_steps_of_the_channel_match_cpu() {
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
        let mut g32 = CudaEngine::<f32, L>::new(ini.clone(), 0).unwrap();
        let mut g64 = CudaEngine::<f64, L>::new(ini, 0).unwrap();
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

/// Two runs give the same bits, and so does a third whose fluid steps are
/// launched programmatically (CudaOptions::pdl: each scheduled while the one
/// before drains, waiting for it on the card).
pub fn two_gpu_runs_are_bit_identical() {
    let _g = gpu();
    let prep = prepared(&case_text("", 1000, "f32"), "determinism");
    let (ini, _) = sim::start(&prep, None).unwrap();
    let runs: Vec<Vec<f64>> = [false, false, true]
        .into_iter()
        .map(|pdl| {
            let opts = CudaOptions {
                pdl,
                ..CudaOptions::from_env()
            };
            let mut g = CudaEngine::<f32, L>::new_with(ini.clone(), 0, opts).unwrap();
            run_steps(&mut g, 1000);
            g.f().unwrap()
        })
        .collect();
    for r in &runs[1..] {
        assert!(runs[0]
            .iter()
            .zip(r)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
    eprintln!("determinism: three f32 runs of 1000 steps (the third launched programmatically) bit-identical");
}

/// Body-force Poiseuille flow between walls from rest, TRT (Lambda = 3/16 puts
/// the half-way walls exactly): the steady GPU profile against the parabola.
pub fn poiseuille_profile_on_the_gpu() {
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
        let mut e = cuda::open_on::<L>(ini.clone(), 0, prec).unwrap();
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
pub fn restart_on_the_gpu_is_bit_identical() {
    let _g = gpu();
    for prec in ["f32", "f64"] {
        let stop = Arc::new(AtomicBool::new(false));
        let text = case_text("check_every = 50", 1000, prec);
        // uninterrupted
        let prep = prepared(&text, &format!("restart-full-{prec}"));
        let (ini, s0) = sim::start(&prep, None).unwrap();
        let mut a = cuda::open_on::<L>(ini, 0, prec).unwrap();
        let opts = RunOptions::default();
        let rep = sim::run(&prep, a.as_mut(), s0, &opts, None, stop.clone()).unwrap();
        assert_eq!(rep.ending, Ending::Done);
        // stopped at 600, restarted
        let prep2 = prepared(&text, &format!("restart-part-{prec}"));
        let (ini, s0) = sim::start(&prep2, None).unwrap();
        let mut b = cuda::open_on::<L>(ini, 0, prec).unwrap();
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
        let mut c = cuda::open_on::<L>(ini, 0, prec).unwrap();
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

pub fn map_solid_fraction_matches_cpu() {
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
                CudaEngine::<f64, L>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts)
                    .unwrap();
            let mut g32 =
                CudaEngine::<f32, L>::new_with(init(p, f.clone(), Some(pi)), 0, opts).unwrap();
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

/// The slots of each cell (count, particle, solid fraction) of the kernels'
/// mapping (map_solid_fraction, psc_finalize) against cpu::psc's, for every
/// method, with a disk across the periodic seam and cells that three disks
/// reach (the overflow rule), mapped twice (the second clears the first), the
/// second time after the disks moved; finalized box by box (psc_finalize) and
/// over the lattice (psc_finalize_cells), with the list of the covered cells
/// and without it, for the fused pass (a lattice of 90 x 41 cells: its last
/// chunk is partial).
pub fn mapping_slots_match_cpu() {
    let _g = gpu();
    let (nx, ny) = (90, 41);
    let p = params(
        nx,
        ny,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        false,
    );
    let n = (nx * ny) as usize;
    // and three overlapping disks: many cells with three candidates
    let mut placed = disks();
    for x in [[40.0, 12.0], [42.0, 12.0], [41.0, 13.5]] {
        placed.push((x, [0.37, -0.21], 0.0, 3.0));
    }
    for method in methods() {
        for (mirror, cells, fused) in [
            (false, false, false),
            (true, false, false),
            (false, true, false),
            (false, true, true),
        ] {
            let mut pi = particle_init(p, method, Coupling::TwoWay, &placed);
            pi.dem.gravity = [0.0, 0.0];
            let opts = CudaOptions {
                polygon_mirror: mirror,
                host_dem: true,
                psc_cells: Some(cells),
                fused_psc: Some(fused),
                ..CudaOptions::from_env()
            };
            let f = random_f(n, 3);
            let mut k = CudaEngine::<f64, L>::new_with(init(p, f, Some(pi)), 0, opts).unwrap();
            for pass in 0..2 {
                if pass == 1 {
                    // moves the disks (the host DEM, no contacts)
                    k.dem_step(false).unwrap();
                }
                k.map_solid_fraction().unwrap();
                let mut states = Vec::new();
                cpu::particle_states(&k.particles().unwrap().unwrap(), &mut states);
                let mut cpu_map = cpu::psc::PscMap::new(n);
                cpu::psc::map_solid_fraction(
                    &mut cpu_map,
                    &states,
                    method,
                    nx as usize,
                    ny as usize,
                    true,
                );
                let slots = k.psc_slots().unwrap().expect("mapped");
                assert_eq!(slots.count, cpu_map.count, "{method:?}: slot counts differ");
                let mut worst = 0.0f64;
                for c in 0..n {
                    for s in 0..cpu_map.count[c] as usize {
                        let j = c * PSC_SLOTS as usize + s;
                        assert_eq!(
                            slots.pid[j], cpu_map.pid[j],
                            "{method:?}: particle of cell {c} slot {s}"
                        );
                        worst = worst.max((slots.eps[j] - cpu_map.eps[j]).abs());
                    }
                }
                // the sector-clipping polygon is the CPU's clipping to round-off
                assert!(
                    worst < tol(1e-12, 1e-13),
                    "{method:?} mirror {mirror}: solid fractions differ by {worst:e}"
                );
                assert!(
                    slots.overflow_entries > 0,
                    "the test set must reach the overflow rule"
                );
                eprintln!(
                    "{method:?} mirror {mirror} cells {cells} fused {fused} pass {pass}: slots equal, eps to {worst:.1e}; {} overflow entries, CPU {}",
                    slots.overflow_entries, cpu_map.overflows
                );
            }
        }
    }
}

/// The polygon fraction of the kernels (Green's theorem over the edges of the
/// sectors a cell spans, kernels/psc.cu polygon_cell_area) against the CPU's
/// Sutherland-Hodgman clipping, over random disks: radii from 0.3 to 12 cells,
/// 3 to 128 sides (6 and 10 have edges parallel to the cell sides), centres
/// random, on cell corners and on cell centres. Tolerance 1e-13: the two
/// algorithms sum different products of coordinates of order r, each exact to
/// 2^-53 relative, so they agree to a few 1e-16 times r^2 (1e-12 on a card:
/// FMA).
pub fn polygon_fraction_matches_cpu_clipping_over_random_disks() {
    let _g = gpu();
    let (nx, ny) = (96, 64);
    let p = params(
        nx,
        ny,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        false,
    );
    let n = (nx * ny) as usize;
    let f = random_f(n, 5);
    let mut rng = psc_lbm::particles::seed::SplitMix64(7);
    let mut worst = 0.0f64;
    let mut cells = 0usize;
    let opts = CudaOptions {
        host_dem: true,
        ..CudaOptions::from_env()
    };
    for sides in [3u32, 4, 5, 6, 7, 8, 10, 12, 16, 31, 32, 64, 128] {
        let method = SolidFractionMethod::Polygon { sides };
        for trial in 0..6 {
            let placed: Vec<([f64; 2], [f64; 2], f64, f64)> = (0..12)
                .map(|_| {
                    let r = 0.3 + 11.7 * rng.uniform().powi(2);
                    let (mut x, mut y) = (
                        nx as f64 * rng.uniform(),
                        r + (ny as f64 - 2.0 * r) * rng.uniform(),
                    );
                    match trial % 3 {
                        1 => (x, y) = (x.round(), y.round()),
                        2 => (x, y) = (x.floor() + 0.5, y.floor() + 0.5),
                        _ => {}
                    }
                    ([x, y], [0.0; 2], 0.0, r)
                })
                .collect();
            let pi = particle_init(p, method, Coupling::TwoWay, &placed);
            let mut states = Vec::new();
            cpu::particle_states(&pi.particles, &mut states);
            let mut k =
                CudaEngine::<f64, L>::new_with(init(p, f.clone(), Some(pi)), 0, opts).unwrap();
            k.map_solid_fraction().unwrap();
            let slots = k.psc_slots().unwrap().expect("mapped");
            let mut cpu_map = cpu::psc::PscMap::new(n);
            cpu::psc::map_solid_fraction(
                &mut cpu_map,
                &states,
                method,
                nx as usize,
                ny as usize,
                true,
            );
            assert_eq!(
                slots.count, cpu_map.count,
                "{sides} sides: slot counts differ"
            );
            for c in 0..n {
                for s in 0..cpu_map.count[c] as usize {
                    let j = c * PSC_SLOTS as usize + s;
                    assert_eq!(
                        slots.pid[j], cpu_map.pid[j],
                        "{sides} sides: cell {c} slot {s}"
                    );
                    worst = worst.max((slots.eps[j] - cpu_map.eps[j]).abs());
                    cells += 1;
                }
            }
        }
    }
    eprintln!("polygons: {cells} cell slots, largest difference {worst:e}");
    assert!(cells > 50_000, "the test must reach many cells");
    assert!(
        worst < tol(1e-12, 1e-13),
        "solid fractions differ by {worst:e}"
    );
}

/// One step with particles: stream_collide + psc_collide, then the reduced force
/// and torque on each particle.
pub fn psc_collide_and_reduce_match_cpu() {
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
            // the two kernels (stream_collide, psc_collide) and the fused one
            // (stream_collide_psc), each precision
            let mut gs: Vec<(&str, Box<dyn Engine>)> = Vec::new();
            for fused in [false, true] {
                let opts = CudaOptions {
                    fused_psc: Some(fused),
                    ..CudaOptions::from_env()
                };
                let i = || init(p, f.clone(), Some(pi.clone()));
                gs.push((
                    if fused { "f64 fused" } else { "f64" },
                    Box::new(CudaEngine::<f64, L>::new_with(i(), 0, opts).unwrap()),
                ));
                gs.push((
                    if fused { "f32 fused" } else { "f32" },
                    Box::new(CudaEngine::<f32, L>::new_with(i(), 0, opts).unwrap()),
                ));
            }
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
            for (name, g) in gs.iter_mut() {
                step(g.as_mut());
                let pg = g.particles().unwrap().unwrap();
                let fg: Vec<f64> = pg.force.iter().flatten().copied().collect();
                let ef = rel_l2(&g.f().unwrap(), &fc);
                let eforce = rel_l2(&fg, &fcpu);
                let etorque = rel_l2(&pg.torque, &tcpu);
                eprintln!("psc step collision {collision} bx {bx} op {op} {name}: relative L2 f {ef:.2e}, force {eforce:.2e}, torque {etorque:.2e}");
                if name.starts_with("f64") {
                    let (tf, tforce) = (tol(1e-12, 1e-14), tol(1e-10, 1e-11));
                    assert!(ef < tf && eforce < tforce && etorque < tforce, "{name}");
                    worst[0] = worst[0].max(ef);
                    worst[1] = worst[1].max(eforce.max(etorque));
                } else {
                    let tf = tol(1e-5, 2e-6);
                    assert!(ef < tf && eforce < 1e-3 && etorque < 1e-3, "{name}");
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
pub fn coupled_runs_follow_the_cpu() {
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
                "f64" => Box::new(CudaEngine::<f64, L>::new_with(i, 0, opts).unwrap()),
                _ => Box::new(CudaEngine::<f32, L>::new_with(i, 0, opts).unwrap()),
            }
        };
        let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
        // (these few disks take the box-by-box mapping and psc_collide by
        // default; the lattice's with the fused pass and the one-warp blocks)
        let fused = CudaOptions {
            fused_psc: Some(true),
            psc_cells: Some(true),
            ..gpu_dem()
        };
        // the mapping in one-warp blocks, finalized over the lattice,
        // psc_collide over the covered cells
        let warp = CudaOptions {
            map_warps: Some(true),
            psc_cells: Some(true),
            ..gpu_dem()
        };
        let mut engines = [
            ("f64 gpu-dem", mk("f64", gpu_dem()), 1e-8),
            ("f64 host-dem", mk("f64", host_dem()), 1e-8),
            ("f64 gpu-dem fused-psc psc-cells", mk("f64", fused), 1e-8),
            ("f64 gpu-dem map-warps psc-cells", mk("f64", warp), 1e-8),
            ("f32 gpu-dem", mk("f32", gpu_dem()), 1e-3),
            ("f32 host-dem", mk("f32", host_dem()), 1e-3),
            ("f32 gpu-dem fused-psc psc-cells", mk("f32", fused), 1e-3),
            ("f32 gpu-dem map-warps psc-cells", mk("f32", warp), 1e-3),
            // each kernel scheduled while the one before it drains: the same bits
            (
                "f32 gpu-dem pdl",
                mk(
                    "f32",
                    CudaOptions {
                        pdl: true,
                        ..gpu_dem()
                    },
                ),
                1e-3,
            ),
            (
                "f32 gpu-dem fused-psc psc-cells pdl",
                mk("f32", CudaOptions { pdl: true, ..fused }),
                1e-3,
            ),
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
        // the programmatic launches change no bit
        for (plain, pdl) in [
            ("f32 gpu-dem", "f32 gpu-dem pdl"),
            (
                "f32 gpu-dem fused-psc psc-cells",
                "f32 gpu-dem fused-psc psc-cells pdl",
            ),
        ] {
            let mut state = |name: &str| {
                let e = &mut engines.iter_mut().find(|e| e.0 == name).expect("engine").1;
                let p = e.particles().unwrap().unwrap();
                (e.f().unwrap(), p.x, p.v)
            };
            let (a, b) = (state(plain), state(pdl));
            assert!(a == b, "{pdl}: differs from {plain}");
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

/// The kernels' DEM alone against particles::dem::Dem (through the CPU
/// engine): settling disks under gravity in a box with walls (and a periodic
/// one), with the dashpot, tangential springs and held forces, over 200 steps
/// with pair-list rebuilds: one block (staged in shared memory, or not) and the
/// cooperative grid; the states the kernels write for the PSC; the tangential
/// history (on the host launcher: equal to the CPU's to 1e-9); then a restart
/// from the CPU's state and history, 100 steps more. Positions agree to 1e-9
/// cells on the host launcher (the CPU's operations), 1e-6 on a card (FMA, and
/// the chaotic growth of such differences over 200 steps).
pub fn gpu_dem_matches_cpu_dem() {
    let _g = gpu();
    let (nx, ny) = (64, 48);
    let t = tol(1e-6, 1e-9);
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
        for (grid, stage) in [(false, true), (false, false), (true, false)] {
            // per-particle arrays staged in shared memory (n <= 240) or not
            let opts = CudaOptions {
                dem_stage: stage,
                dem_grid: Some(grid),
                ..gpu_dem()
            };
            let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
            let mut g =
                CudaEngine::<f64, L>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts)
                    .unwrap();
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
            let pc = cpu.particles().unwrap().unwrap();
            // the kernel's states for the PSC are the positions it stepped
            let st = g.psc_states().unwrap().expect("particles");
            let ds = (0..pc.len())
                .map(|i| ((st[i].x - pc.x[i][0]).abs()).max((st[i].y - pc.x[i][1]).abs()))
                .fold(0.0, f64::max);
            let (hc, hg) = (cpu.dem_history().unwrap(), g.dem_history().unwrap());
            eprintln!(
                "kernel dem periodic {periodic} grid {grid} staged {stage}: {steps} steps, max position difference {worst:.2e} cells, states {ds:.1e}; tangential histories {} (cpu) {} (kernels)",
                hc[0], hg[0]
            );
            assert!(hc[0] > 0.0, "the test must reach tangential contacts");
            assert!(worst < t && ds < t, "{worst:e} {ds:e}");
            if HOST {
                assert_eq!(
                    hc.len(),
                    hg.len(),
                    "tangential histories of different length"
                );
                let dh = max_abs(&hg, &hc);
                assert!(dh < 1e-9, "tangential histories differ by {dh:e}");
            }
            // restart from the CPU's state and history: 100 more steps on both
            let mut rp = pi.clone();
            rp.particles = pc;
            rp.dem_history = hc;
            let mut gr =
                CudaEngine::<f64, L>::new_with(init(p, f.clone(), Some(rp)), 0, opts).unwrap();
            for _ in 0..100 {
                cpu.dem_step(true).unwrap();
                gr.dem_step(true).unwrap();
            }
            let wr = max_dist(
                &gr.particles().unwrap().unwrap().x,
                &cpu.particles().unwrap().unwrap().x,
            );
            assert!(wr < t, "after a restart from the history: {wr:e}");
        }
    }
}

/// The one-way drag kernel (kernels/drag.cu) against drag::drag_forces for the
/// three laws on frozen random fields, periodic and walled: the held force to
/// 1e-14 relative (1e-12 on a card), no torque.
pub fn drag_matches_cpu() {
    let _g = gpu();
    let (nx, ny) = (40, 30);
    let n = nx * ny;
    let mut r = Rng(17);
    let u: Vec<f64> = (0..2 * n).map(|_| 0.05 * (r.next() - 0.3)).collect();
    let rho: Vec<f64> = (0..n).map(|_| 1.0 + 0.01 * (r.next() - 0.5)).collect();
    let placed: Vec<([f64; 2], [f64; 2], f64, f64)> = (0..25)
        .map(|_| {
            (
                [nx as f64 * r.next(), ny as f64 * r.next()],
                [0.02 * (r.next() - 0.5), 0.01 * (r.next() - 0.5)],
                0.0,
                1.0 + 2.0 * r.next(),
            )
        })
        .collect();
    for bx in [BOUNDARY_X_PERIODIC, BOUNDARY_X_INLET_OUTLET] {
        for law in [DragLaw::Constant, DragLaw::Stokes, DragLaw::SchillerNaumann] {
            let p = params(
                nx as i32,
                ny as i32,
                COLLISION_BGK,
                bx,
                BOUNDARY_Y_WALLS,
                false,
            );
            let mut pi = particle_init(p, SolidFractionMethod::Exact, Coupling::OneWay, &placed);
            pi.model.drag = law;
            pi.frozen_u = Some(u.clone());
            pi.frozen_rho = Some(rho.clone());
            let periodic = bx == BOUNDARY_X_PERIODIC;
            let mut want = pi.particles.clone();
            psc_lbm::particles::drag::drag_forces(&pi.model, &mut want, &u, &rho, nx, ny, periodic);
            let f = vec![0.0; Q * n];
            for prec in ["f64", "f32"] {
                let mut e =
                    cuda::open_on::<L>(init(p, f.clone(), Some(pi.clone())), 0, prec).unwrap();
                e.drag_force().unwrap();
                let got = e.particles().unwrap().unwrap();
                let fc: Vec<f64> = want.force.iter().flatten().copied().collect();
                let fk: Vec<f64> = got.force.iter().flatten().copied().collect();
                let err = rel_l2(&fk, &fc);
                assert!(
                    err < tol(1e-12, 1e-14),
                    "drag {law:?} periodic {periodic} {prec}: relative L2 {err:e}"
                );
                assert!(got.torque.iter().all(|&t| t == 0.0));
            }
        }
    }
    eprintln!("drag: three laws, periodic and walled, on the frozen f64 fields");
}

/// The cooperative-grid DEM (`dem_step_grid`, several blocks and a grid
/// barrier) against the one-block DEM (the same operations in the same order)
/// and against particles::dem::Dem, on 720 settling disks
/// (3 blocks of 256 threads) with rebuilds of the pair list.
pub fn gpu_dem_grid_matches_block_and_cpu() {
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
        CudaEngine::<f64, L>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts).unwrap()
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
pub fn particle_restart_on_the_gpu_is_bit_identical() {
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
            CudaEngine::<f32, L>::new_with(init(p, f0.clone(), Some(pi.clone())), 0, opts).unwrap();
        for s in 0..200 {
            coupled_step(&mut a, s, 200, Coupling::FourWay);
        }
        let mut b =
            CudaEngine::<f32, L>::new_with(init(p, f0.clone(), Some(pi.clone())), 0, opts).unwrap();
        for s in 0..120 {
            coupled_step(&mut b, s, 120, Coupling::FourWay);
        }
        let mut pi2 = pi.clone();
        pi2.particles = b.particles().unwrap().unwrap();
        pi2.dem_history = b.dem_history().unwrap();
        let mut c =
            CudaEngine::<f32, L>::new_with(init(p, b.f().unwrap(), Some(pi2)), 0, opts).unwrap();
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

pub fn gpu_fluid_plus_particle_momentum_is_conserved_to_round_off() {
    let _g = gpu();
    momentum::fluid_plus_particle_momentum_is_conserved_to_round_off(backend("f64"));
}

pub fn gpu_bidisperse_momentum_is_conserved_to_round_off() {
    let _g = gpu();
    momentum::bidisperse_momentum_is_conserved_to_round_off(backend("f64"));
}

pub fn gpu_body_force_adds_exactly_f_per_cell_to_fluid_plus_particles() {
    let _g = gpu();
    momentum::body_force_adds_exactly_f_per_cell_to_fluid_plus_particles(backend("f64"));
}

pub fn gpu_fixed_cylinder_drag_at_10_cells_per_diameter() {
    let _g = gpu();
    cylinder::fixed_cylinder_drag_at_10_cells_per_diameter(backend("f32"));
}

pub fn gpu_four_way_collision_matches_the_spring_dashpot() {
    let _g = gpu();
    collision::four_way_collision_through_the_engine_matches_the_spring_dashpot(backend("f32"));
}

pub fn gpu_bidisperse_collision_matches_the_spring_dashpot() {
    let _g = gpu();
    collision::bidisperse_collision_through_the_engine_matches_the_spring_dashpot(backend("f32"));
}

pub fn gpu_two_way_coupling_has_no_particle_contacts() {
    let _g = gpu();
    collision::two_way_coupling_has_no_particle_contacts(backend("f32"));
}

/// Free-slip walls (specular reflection) against the CPU, one step on random
/// populations, to the tolerances of every other boundary kind above.
pub fn gpu_free_slip_matches_cpu() {
    let _g = gpu();
    let (mut w32, mut w64) = (0.0f64, 0.0f64);
    for p in slip_params() {
        let f = random_f((p.nx * p.ny) as usize, 7);
        for e in one_step::<f32>(p, &f) {
            assert!(
                e < tol(1e-5, 2e-6),
                "f32 slip {}/{}: {e:e}",
                p.slip_bottom,
                p.slip_top
            );
            w32 = w32.max(e);
        }
        for e in one_step::<f64>(p, &f) {
            assert!(
                e < tol(1e-12, 1e-14),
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

/// Moving walls in the DEM (bottom +0.01, top -0.005, lattice units): the
/// tangential contact velocity is taken relative to each wall, as the CPU's
/// particles::dem::Dem does; one block and the cooperative grid, to 1e-9 cells
/// on the host launcher, 1e-6 on a card (FMA). The moving walls move the disks
/// (the test would pass trivially if they did not).
pub fn gpu_dem_with_moving_walls_matches_cpu_dem() {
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
    let f = vec![0.0; Q * (p.nx * p.ny) as usize];
    let at_rest = {
        let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
        for _ in 0..200 {
            cpu.dem_step(true).unwrap();
        }
        cpu.particles().unwrap().unwrap()
    };
    pi.dem.wall_velocity = [0.01, -0.005];
    for grid in [false, true] {
        let opts = CudaOptions {
            dem_grid: Some(grid),
            ..gpu_dem()
        };
        let mut cpu = CpuEngine::new(init(p, f.clone(), Some(pi.clone()))).unwrap();
        let mut g =
            CudaEngine::<f64, L>::new_with(init(p, f.clone(), Some(pi.clone())), 0, opts).unwrap();
        for _ in 0..200 {
            cpu.dem_step(true).unwrap();
            g.dem_step(true).unwrap();
        }
        let (a, b) = (
            cpu.particles().unwrap().unwrap(),
            g.particles().unwrap().unwrap(),
        );
        let worst = max_dist(&a.x, &b.x);
        let moved = max_dist(&a.x, &at_rest.x);
        eprintln!("kernel dem, moving walls, grid {grid}: 200 steps, max position difference {worst:.2e} cells; the walls moved the disks by up to {moved:.2e} cells");
        assert!(worst < tol(1e-6, 1e-9), "{worst:e}");
        assert!(moved > 1e-3, "the wall velocity changed nothing: {moved:e}");
    }
}

// ---- the 3D lattice ----

/// One `stream_collide3` of precision T through launcher L: (f, rho, u).
fn kernel_step3<T: Real>(p: &LbmParams, f: &[f64]) -> [Vec<f64>; 3] {
    use psc_lbm::cuda::launch::{arg, Kernel, Lane, Launcher};
    let l = L::open(0, &CudaOptions::default()).unwrap();
    let n = cpu::fluid3::cells3(p);
    let fa = l.upload(Lane::Fluid, &cuda::store3::<T>(f), "f").unwrap();
    let ga = l.zeros::<T>(Q3 * n, "g").unwrap();
    let ra = l.zeros::<T>(n, "rho").unwrap();
    let ua = l.zeros::<T>(3 * n, "u").unwrap();
    let prof: Vec<T> = psc_lbm::developed::inlet_profile(p)
        .into_iter()
        .map(T::from_f64)
        .collect();
    let ia = l.upload(Lane::Fluid, &prof, "inlet").unwrap();
    let (fp, gp, rp, up) = (l.addr(&fa), l.addr(&ga), l.addr(&ra), l.addr(&ua));
    let ip = l.addr(&ia);
    let mut q = *p;
    q.write_macro = 1;
    let cfg = cudarc::driver::LaunchConfig {
        grid_dim: ((p.nx as u32).div_ceil(128), p.ny as u32, p.nz as u32),
        block_dim: (128, 1, 1),
        shared_mem_bytes: 0,
    };
    // SAFETY: (LbmParams, f, g of 19 n, rho of n, u of 3 n, inlet of ny nz) of this launcher
    unsafe {
        l.launch(
            Lane::Fluid,
            Kernel::of::<T>(KERNEL_STREAM_COLLIDE3),
            cfg,
            &mut [arg(&q), arg(&fp), arg(&gp), arg(&rp), arg(&up), arg(&ip)],
        )
    }
    .unwrap();
    let wide = |v: Vec<T>| -> Vec<f64> { v.into_iter().map(Into::into).collect() };
    let g = l.read(Lane::Fluid, &ga, "g").unwrap();
    let rho = l.read(Lane::Fluid, &ra, "rho").unwrap();
    let u = l.read(Lane::Fluid, &ua, "u").unwrap();
    [cuda::unstore3::<T>(wide(g)), wide(rho), wide(u)]
}

/// The D3Q19 kernel `stream_collide3` (kernels/fluid3.cu) against
/// cpu::fluid3::stream_collide3, one step on random populations of a
/// 13 x 11 x 7 lattice (no size a multiple of the block): every combination of
/// periodic and walled y and z, moving y walls, the inlet (the duct's series
/// profile, and uniform) and outlet, BGK and TRT, with and without a body
/// force; (f, rho, u) to the 2D bounds (f64 1e-14 on the host launcher,
/// 1e-12 on a card; f32 2e-6 and 1e-5).
pub fn stream_collide3_matches_cpu() {
    let _g = gpu();
    let (nx, ny, nz) = (13, 11, 7);
    let n = nx * ny * nz;
    let mut r = Rng(31);
    let f: Vec<f64> = (0..Q3 * n)
        .map(|k| {
            psc_lbm::lattice3::feq3(k / n, 1.0, [0.03, -0.01, 0.02])
                * (1.0 + 0.2 * (r.next() - 0.5))
        })
        .collect();
    let (mut w32, mut w64) = (0.0f64, 0.0f64);
    // walls in y and z, and last the inlet and outlet (a duct, parabolic and uniform)
    let kinds = [
        (false, false, None),
        (true, false, None),
        (false, true, None),
        (true, true, None),
        (true, true, Some(INLET_PARABOLIC)),
        (false, true, Some(INLET_UNIFORM)),
    ];
    for (wy, wz, io) in kinds {
        for trt in [false, true] {
            for force in [false, true] {
                let tau = 0.9;
                let p = LbmParams {
                    nx: nx as i32,
                    ny: ny as i32,
                    nz: nz as i32,
                    collision: if trt { COLLISION_TRT } else { COLLISION_BGK },
                    boundary_x: if io.is_some() {
                        BOUNDARY_X_INLET_OUTLET
                    } else {
                        BOUNDARY_X_PERIODIC
                    },
                    inlet_profile: io.unwrap_or(INLET_PARABOLIC),
                    u_inlet: 0.04,
                    rho_outlet: 0.99,
                    boundary_y: if wy {
                        BOUNDARY_Y_WALLS
                    } else {
                        BOUNDARY_Y_PERIODIC
                    },
                    boundary_z: if wz {
                        BOUNDARY_Z_WALLS
                    } else {
                        BOUNDARY_Z_PERIODIC
                    },
                    omega_plus: 1.0 / tau,
                    omega_minus: if trt {
                        psc_lbm::lattice::trt_omega_minus(tau, 3.0 / 16.0)
                    } else {
                        1.0 / tau
                    },
                    tau,
                    force_x: if force { 1e-5 } else { 0.0 },
                    force_y: if force { -2e-6 } else { 0.0 },
                    force_z: if force { 3e-6 } else { 0.0 },
                    u_wall_bottom: if wy { 0.01 } else { 0.0 },
                    u_wall_top: if wy { -0.02 } else { 0.0 },
                    write_macro: 1,
                    ..Default::default()
                };
                let mut g = vec![0.0; Q3 * n];
                let (mut rho, mut u) = (vec![0.0; n], vec![0.0; 3 * n]);
                cpu::fluid3::stream_collide3(
                    &p,
                    &f,
                    &mut g,
                    Some(cpu::fluid3::Macro3 {
                        rho: &mut rho,
                        u: &mut u,
                    }),
                    &psc_lbm::developed::inlet_profile(&p),
                );
                let want = [g, rho, u];
                let k64 = kernel_step3::<f64>(&p, &f);
                let k32 = kernel_step3::<f32>(&p, &f);
                let e64: Vec<f64> = (0..3).map(|k| rel_l2(&k64[k], &want[k])).collect();
                let e32: Vec<f64> = (0..3).map(|k| rel_l2(&k32[k], &want[k])).collect();
                eprintln!(
                    "stream_collide3 walls y {wy} z {wz} inlet {io:?} trt {trt} force {force}: (f, rho, u) f64 {}, f32 {}",
                    sci(&e64),
                    sci(&e32)
                );
                for k in 0..3 {
                    assert!(e64[k] < tol(1e-12, 1e-14), "f64: {e64:?}");
                    assert!(e32[k] < tol(1e-5, 2e-6), "f32: {e32:?}");
                    w64 = w64.max(e64[k]);
                    w32 = w32.max(e32[k]);
                }
            }
        }
    }
    eprintln!("stream_collide3, 24 combinations: worst relative L2 f64 {w64:.2e}, f32 {w32:.2e}");
}

/// The 3D lattice through the engines: a square duct (walls in y moving in
/// opposite directions, walls in z, a body force along x and z), x periodic
/// with BGK and TRT, and TRT between the duct's inlet and outlet, 300 steps of the CUDA engine (f64 and f32) against the CPU
/// engine: f, rho and u (three components) to the bounds of the 2D whole runs
/// (f64 1e-11, f32 1e-4), the stability check quiet, the samples equal to the
/// fields; then 200 + 100 steps through a restart from `f` equal to 300 steps,
/// bit for bit.
pub fn engines_in_3d_follow_cpu() {
    let _g = gpu();
    let (nx, ny, nz) = (12usize, 10usize, 9usize);
    let n = nx * ny * nz;
    // BGK and TRT with x periodic, and TRT between an inlet and an outlet
    for (trt, io) in [(false, false), (true, false), (true, true)] {
        let tau = 0.8;
        let p = LbmParams {
            nx: nx as i32,
            ny: ny as i32,
            nz: nz as i32,
            collision: if trt { COLLISION_TRT } else { COLLISION_BGK },
            boundary_x: if io {
                BOUNDARY_X_INLET_OUTLET
            } else {
                BOUNDARY_X_PERIODIC
            },
            inlet_profile: INLET_PARABOLIC,
            u_inlet: 0.03,
            boundary_y: BOUNDARY_Y_WALLS,
            boundary_z: BOUNDARY_Z_WALLS,
            omega_plus: 1.0 / tau,
            omega_minus: if trt {
                psc_lbm::lattice::trt_omega_minus(tau, 3.0 / 16.0)
            } else {
                1.0 / tau
            },
            tau,
            force_x: 2e-5,
            force_z: -5e-6,
            u_wall_bottom: 0.01,
            u_wall_top: -0.01,
            rho_outlet: 1.0,
            ..Default::default()
        };
        let f0: Vec<f64> = (0..Q3 * n)
            .map(|k| psc_lbm::lattice3::feq3(k / n, 1.0, [0.0; 3]))
            .collect();
        let i0 = init(p, f0, None);
        let steps = 300;
        let mut cpu = CpuEngine::new(i0.clone()).unwrap();
        run_steps(&mut cpu, steps);
        let (rc, uc) = cpu.macro_fields().unwrap();
        let fc = cpu.f().unwrap();
        assert_eq!(uc.len(), 3 * n);
        for (name, tol_f) in [("f64", 1e-11), ("f32", 1e-4)] {
            let open = |i: EngineInit| cuda::open_on::<L>(i, 0, name).unwrap();
            let mut e = open(i0.clone());
            run_steps(e.as_mut(), steps);
            let (r, u) = e.macro_fields().unwrap();
            let errs = [
                rel_l2(&e.f().unwrap(), &fc),
                rel_l2(&r, &rc),
                rel_l2(&u, &uc),
            ];
            eprintln!(
                "3D duct 12 x 10 x 9, trt {trt}, inlet/outlet {io}, {steps} steps, {name}: relative L2 (f, rho, u) {}",
                sci(&errs)
            );
            assert!(errs.iter().all(|&x| x < tol_f), "{name}: {errs:?}");
            assert!(e.check_stability([0.5, 2.0]).unwrap().is_none());
            let cells = [0u64, 7, (n / 2) as u64, (n - 1) as u64];
            for (k, s) in e.sample(&cells).unwrap().iter().enumerate() {
                let c = cells[k] as usize;
                assert_eq!(*s, [r[c], u[3 * c], u[3 * c + 1]], "sample of cell {c}");
            }
            // restart from f after 200 steps
            let mut a = open(i0.clone());
            run_steps(a.as_mut(), 200);
            let mut b = open(init(p, a.f().unwrap(), None));
            run_steps(b.as_mut(), 100);
            let fb = b.f().unwrap();
            let fe = e.f().unwrap();
            assert!(
                fb.iter().zip(&fe).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{name}: 200 + 100 steps differ from 300, relative L2 {:e}",
                rel_l2(&fb, &fe)
            );
        }
    }
    // what the 3D lattice does not have yet is refused with the reason
    let mut q = params(
        8,
        6,
        COLLISION_BGK,
        BOUNDARY_X_PERIODIC,
        BOUNDARY_Y_WALLS,
        false,
    );
    q.nz = 4;
    q.slip_top = 1;
    let e = CudaEngine::<f64, L>::new(init(q, vec![0.0; Q3 * 8 * 6 * 4], None), 0)
        .err()
        .unwrap();
    assert!(e.to_string().contains("free-slip"), "{e}");
    eprintln!(
        "3D engines: both collisions, restart bit for bit; a free-slip wall in 3D refused: {e}"
    );
}

/// Every parity test, needing requirement `req` (tests/harness).
/// The sphere PSC kernels (kernels/psc3.cu: map_solid_fraction3, psc_finalize,
/// psc_collide3, reduce_particle_forces3; src/cuda/psc3.rs) against cpu::psc3,
/// one step on random populations of a 24 x 20 x 18 lattice after
/// stream_collide3: six spheres of radius 2.3 to 4.1, two pairs close enough to
/// share cells (two slots) and one crossing the periodic x and z faces, moving
/// and spinning; x and z periodic with y walls, and y and z walls with the
/// inlet and outlet; BGK and TRT, both weightings, the printed operator, a body
/// force; the plane cut and 3^3-point supersampling. The slots must match slot
/// for slot (count and ids exactly, eps to 1e-12 in f64, f32's rounding in
/// f32), f, force and torque to the 2D PSC bounds (f64 1e-12 / 1e-10, f32
/// 1e-5 / 1e-3; host 1e-14 / 1e-11 and 2e-6).
pub fn psc3_matches_cpu() {
    use psc_lbm::particles::sphere::SphereFractionMethod;
    let _g = gpu();
    let (nx, ny, nz) = (24usize, 20usize, 18usize);
    let n = nx * ny * nz;
    let mut r = Rng(47);
    let f: Vec<f64> = (0..Q3 * n)
        .map(|k| {
            psc_lbm::lattice3::feq3(k / n, 1.0, [0.03, -0.01, 0.02])
                * (1.0 + 0.2 * (r.next() - 0.5))
        })
        .collect();
    let sphere = |x: f64, y: f64, z: f64, radius: f64, r: &mut Rng| SphereState {
        x,
        y,
        z,
        vx: 0.02 * (r.next() - 0.5),
        vy: 0.02 * (r.next() - 0.5),
        vz: 0.02 * (r.next() - 0.5),
        omega_x: 0.004 * (r.next() - 0.5),
        omega_y: 0.004 * (r.next() - 0.5),
        omega_z: 0.004 * (r.next() - 0.5),
        radius,
    };
    let spheres = vec![
        sphere(6.3, 6.1, 5.7, 3.1, &mut r),
        sphere(12.4, 6.6, 6.2, 2.9, &mut r), // shares cells with the first
        sphere(0.8, 13.7, 16.9, 3.6, &mut r), // across x = 0 and z = nz
        sphere(17.2, 14.1, 9.3, 4.1, &mut r),
        sphere(17.9, 6.2, 12.8, 2.3, &mut r),
        sphere(11.0, 14.3, 4.2, 2.6, &mut r), // close to the fourth
    ];
    let rmax = 4.1;
    let methods = [
        SphereFractionMethod::Plane,
        SphereFractionMethod::Supersample { n: 3 },
    ];
    let mut worst = [0.0f64; 4];
    let mut shared = 0;
    for (io, collision, weight, op, force) in [
        (
            false,
            COLLISION_BGK,
            PSC_WEIGHT_NOBLE,
            PSC_OPERATOR_NOBLE,
            true,
        ),
        (
            false,
            COLLISION_TRT,
            PSC_WEIGHT_EPS,
            PSC_OPERATOR_NOBLE,
            false,
        ),
        (
            true,
            COLLISION_BGK,
            PSC_WEIGHT_NOBLE,
            PSC_OPERATOR_NOBLE,
            false,
        ),
        (
            false,
            COLLISION_BGK,
            PSC_WEIGHT_NOBLE,
            PSC_OPERATOR_PRINTED,
            false,
        ),
    ] {
        let tau = 0.8;
        let p = LbmParams {
            nx: nx as i32,
            ny: ny as i32,
            nz: nz as i32,
            collision,
            boundary_x: if io {
                BOUNDARY_X_INLET_OUTLET
            } else {
                BOUNDARY_X_PERIODIC
            },
            inlet_profile: INLET_PARABOLIC,
            u_inlet: 0.04,
            rho_outlet: 0.99,
            boundary_y: BOUNDARY_Y_WALLS,
            boundary_z: if io {
                BOUNDARY_Z_WALLS
            } else {
                BOUNDARY_Z_PERIODIC
            },
            omega_plus: 1.0 / tau,
            omega_minus: if collision == COLLISION_TRT {
                psc_lbm::lattice::trt_omega_minus(tau, 3.0 / 16.0)
            } else {
                1.0 / tau
            },
            tau,
            psc_weight: weight,
            psc_operator: op,
            force_x: if force { 1e-5 } else { 0.0 },
            force_y: if force { -2e-6 } else { 0.0 },
            force_z: if force { 3e-6 } else { 0.0 },
            u_wall_bottom: 0.01,
            write_macro: 1,
            ..Default::default()
        };
        let inlet = psc_lbm::developed::inlet_profile(&p);
        for method in methods {
            // the CPU: stream_collide3, then the PSC pass
            let mut map = cpu::psc3::PscMap3::new(n);
            cpu::psc3::map_solid_fraction3(&mut map, &p, &spheres, method);
            let mut g = vec![0.0; Q3 * n];
            cpu::fluid3::stream_collide3(&p, &f, &mut g, None, &inlet);
            cpu::psc3::psc_collide3(&p, &f, &mut g, &mut map, &spheres, &inlet);
            let (mut force_c, mut torque_c) = (vec![[0.0; 3]; 6], vec![[0.0; 3]; 6]);
            cpu::psc3::reduce_particle_forces3(&map, &mut force_c, &mut torque_c);
            shared = shared.max((0..n).filter(|&c| map.count[c] == 2).count());
            let flat = |v: &[[f64; 3]]| -> Vec<f64> { v.iter().flatten().copied().collect() };
            for f64_kernels in [true, false] {
                let (g_k, slots, (force_k, torque_k)) = if f64_kernels {
                    psc3_kernel_step::<f64>(&p, &f, &inlet, &spheres, rmax, method)
                } else {
                    psc3_kernel_step::<f32>(&p, &f, &inlet, &spheres, rmax, method)
                };
                // slot for slot
                let eps_tol = if f64_kernels { 1e-12 } else { 1e-7 };
                for c in 0..n {
                    assert_eq!(
                        slots.count[c], map.count[c],
                        "{method:?}: count of cell {c}"
                    );
                    for s in 0..map.count[c] as usize {
                        let k = c * PSC_SLOTS as usize + s;
                        assert_eq!(
                            slots.pid[k], map.pid[k],
                            "{method:?}: id of cell {c} slot {s}"
                        );
                        assert!(
                            (slots.eps[k] - map.eps[k]).abs() <= eps_tol,
                            "{method:?}: eps of cell {c} slot {s}: {} against {}",
                            slots.eps[k],
                            map.eps[k]
                        );
                    }
                }
                let ef = rel_l2(&g_k, &g);
                let eforce = rel_l2(&flat(&force_k), &flat(&force_c));
                let etorque = rel_l2(&flat(&torque_k), &flat(&torque_c));
                let name = if f64_kernels { "f64" } else { "f32" };
                eprintln!(
                    "psc3 io {io} collision {collision} weight {weight} op {op} {method:?} {name}: relative L2 f {ef:.2e}, force {eforce:.2e}, torque {etorque:.2e}"
                );
                if f64_kernels {
                    let (tf, tforce) = (tol(1e-12, 1e-14), tol(1e-10, 1e-11));
                    assert!(ef < tf && eforce < tforce && etorque < tforce, "{name}");
                    worst[0] = worst[0].max(ef);
                    worst[1] = worst[1].max(eforce.max(etorque));
                } else {
                    assert!(
                        ef < tol(1e-5, 2e-6) && eforce < 1e-3 && etorque < 1e-3,
                        "{name}"
                    );
                    worst[2] = worst[2].max(ef);
                    worst[3] = worst[3].max(eforce.max(etorque));
                }
            }
        }
    }
    assert!(
        shared > 0,
        "no cell holds two spheres: the test misses the second slot"
    );
    eprintln!(
        "psc3 worst: f64 (f {:.1e}, forces {:.1e}), f32 (f {:.1e}, forces {:.1e}); {shared} cells with two spheres",
        worst[0], worst[1], worst[2], worst[3]
    );
}

/// One step of the sphere PSC stage through the launcher: stream_collide3, the
/// mapping, psc_collide3 and the reduction; f (f64, unstored), the slots, and
/// the spheres' force and torque.
fn psc3_kernel_step<T: Real>(
    p: &LbmParams,
    f: &[f64],
    inlet: &[f64],
    spheres: &[SphereState],
    rmax: f64,
    method: psc_lbm::particles::sphere::SphereFractionMethod,
) -> (Vec<f64>, cuda::PscSlots, psc_lbm::cuda::psc3::SphereForces) {
    use psc_lbm::cuda::launch::{arg, Kernel, Lane, Launcher};
    use psc_lbm::cuda::psc3::GpuSpheres;
    let l = L::open(0, &CudaOptions::default()).unwrap();
    let n = cpu::fluid3::cells3(p);
    let fa = l.upload(Lane::Fluid, &cuda::store3::<T>(f), "f").unwrap();
    let ga = l.zeros::<T>(Q3 * n, "g").unwrap();
    let ra = l.zeros::<T>(n, "rho").unwrap();
    let ua = l.zeros::<T>(3 * n, "u").unwrap();
    let prof: Vec<T> = inlet.iter().map(|&v| T::from_f64(v)).collect();
    let ia = l.upload(Lane::Fluid, &prof, "inlet").unwrap();
    let (fp, gp, rp, up, ip) = (
        l.addr(&fa),
        l.addr(&ga),
        l.addr(&ra),
        l.addr(&ua),
        l.addr(&ia),
    );
    let mut sp = GpuSpheres::<T, L>::new(&l, p, spheres.len(), rmax, method).unwrap();
    sp.map(&l, spheres).unwrap();
    let cfg = cudarc::driver::LaunchConfig {
        grid_dim: ((p.nx as u32).div_ceil(128), p.ny as u32, p.nz as u32),
        block_dim: (128, 1, 1),
        shared_mem_bytes: 0,
    };
    // SAFETY: (LbmParams, f, g of 19 n, rho of n, u of 3 n, inlet of ny nz) of this launcher
    unsafe {
        l.launch(
            Lane::Fluid,
            Kernel::of::<T>(KERNEL_STREAM_COLLIDE3),
            cfg,
            &mut [arg(p), arg(&fp), arg(&gp), arg(&rp), arg(&up), arg(&ip)],
        )
    }
    .unwrap();
    // the mapping (particle lane) before the collision (fluid lane)
    l.synchronize().unwrap();
    sp.collide(&l, p, fp, gp, ip).unwrap();
    let forces = sp.reduce(&l).unwrap();
    let slots = sp.slots(&l).unwrap();
    let g: Vec<f64> = l
        .read(Lane::Fluid, &ga, "g")
        .unwrap()
        .into_iter()
        .map(Into::into)
        .collect();
    (cuda::unstore3::<T>(g), slots, forces)
}

/// The DEM of spheres (kernels/dem3.cu `dem3_step`, cuda::dem3::GpuDem3) against
/// particles::dem3::Dem3, 200 LBM steps of 10 sub-steps: 400 spheres of two
/// sizes (r 1 and 1.5, 20 % by volume) at random positions, velocities and
/// spins in a box periodic in x with walls in y (the top one moving) and z,
/// friction, a dashpot, gravity with buoyancy (the spheres pile up on the wall
/// y = 0), a held hydrodynamic force and torque, one
/// fixed sphere, one on an axle and one prescribed. Positions, velocities and
/// spins every 20 steps, and the rebuilds: on the host launcher bit for bit
/// over all 200 steps (the same operations in the same order, no FMA); on a
/// card to 1e-9 relative over the first 100 steps, and printed after them: the
/// FMA contraction's differences, ~1e-16 at first, grow 2 to 26 times every
/// 20 steps through the collisions (on an H100: 2.4e-14 in v at step 20,
/// 9.7e-12 at 100, 1.3e-8 in omega at 160), the chaos of a granular pile, not
/// an error. The cooperative-grid form (`dem3_step_grid`) against the one
/// block: the same rebuilds, positions to 1e-12 (the same operations; on the
/// host launcher a grid of one block).
pub fn dem3_matches_cpu() {
    use psc_lbm::cuda::dem3::GpuDem3;
    use psc_lbm::cuda::launch::Launcher;
    use psc_lbm::particles::dem3::{Dem3, Dem3Params, Domain3, Motion3, Spheres};
    let _g = gpu();
    let l = L::open(0, &CudaOptions::default()).unwrap();
    let d = Domain3 {
        n: [30.0, 24.0, 20.0],
        periodic: [true, false, false],
    };
    let mut r = Rng(71);
    let mut s = Spheres::default();
    while s.len() < 400 {
        let rad = if s.len() % 3 == 0 { 1.5 } else { 1.0 };
        let x = [
            30.0 * r.next(),
            rad + (24.0 - 2.0 * rad) * r.next(),
            rad + (20.0 - 2.0 * rad) * r.next(),
        ];
        let clear = (0..s.len()).all(|q| {
            let m = d.separation(s.x[q], x);
            (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() > rad + s.radius[q]
        });
        if !clear {
            continue;
        }
        let v = [
            0.1 * (r.next() - 0.5),
            0.1 * (r.next() - 0.5),
            0.1 * (r.next() - 0.5),
        ];
        let motion = match s.len() {
            7 => Motion3::Fixed,
            11 => Motion3::Rotating,
            13 => Motion3::Prescribed {
                v: [0.01, 0.0, -0.005],
                omega: [0.0, 0.002, 0.0],
            },
            _ => Motion3::Free,
        };
        s.push(x, v, rad, 1.8, motion);
        let k = s.len() - 1;
        s.omega[k] = [
            0.02 * (r.next() - 0.5),
            0.02 * (r.next() - 0.5),
            0.02 * (r.next() - 0.5),
        ];
        s.force[k] = [
            1e-4 * (r.next() - 0.5),
            1e-4 * (r.next() - 0.5),
            1e-4 * (r.next() - 0.5),
        ];
        s.torque[k] = [
            1e-5 * (r.next() - 0.5),
            1e-5 * (r.next() - 0.5),
            1e-5 * (r.next() - 0.5),
        ];
    }
    let prm = Dem3Params {
        stiffness: 20.0,
        restitution: Some(0.8),
        tangential_stiffness: 10.0,
        friction: 0.3,
        wall_velocity: [0.0, 0.02],
        gravity: [0.0, -2e-3, 0.0],
        buoyancy: true,
        skin: 0.5,
        substeps: 10,
        walls: true,
    };
    let s0 = s.clone();
    let mut dem = Dem3::new(prm);
    let mut touching = 0;
    let gd = GpuDem3::<L>::new(&l, &s, &d, &prm).unwrap();
    // the cooperative grid (dem3_step_grid): the one block's operations
    let mut gg = GpuDem3::<L>::new(&l, &s, &d, &prm).unwrap();
    gg.set_grid(&l, true).unwrap();
    let mut sg = s.clone();
    let mut sgg = s.clone();
    let mut worst = 0.0f64;
    let (mut team, mut identical) = (0.0f64, true);
    for step in 1..=200 {
        dem.step(&mut s, &d);
        gd.step(&l).unwrap();
        gg.step(&l).unwrap();
        if step % 20 != 0 {
            continue;
        }
        let rebuilds = gd.download(&l, &mut sg).unwrap();
        let rebuilds_grid = gg.download(&l, &mut sgg).unwrap();
        identical &= sg.x == sgg.x && sg.v == sgg.v && sg.omega == sgg.omega;
        team = team.max(rel_l2(&flat3(&sgg.x), &flat3(&sg.x)));
        assert_eq!(rebuilds_grid, rebuilds, "grid rebuilds at step {step}");
        let (cf, _) = dem.contact_force();
        touching += cf.iter().filter(|f| f.iter().any(|v| *v != 0.0)).count();
        let flat = |v: &[[f64; 3]]| -> Vec<f64> { v.iter().flatten().copied().collect() };
        let ex = rel_l2(&flat(&sg.x), &flat(&s.x));
        let ev = rel_l2(&flat(&sg.v), &flat(&s.v));
        let eo = rel_l2(&flat(&sg.omega), &flat(&s.omega));
        worst = worst.max(ex.max(ev).max(eo));
        eprintln!(
            "dem3 step {step}: relative L2 x {ex:.2e}, v {ev:.2e}, omega {eo:.2e}; rebuilds {rebuilds} (CPU {})",
            dem.pairs.rebuilds()
        );
        if HOST || step <= 100 {
            assert!(ex.max(ev).max(eo) <= tol(1e-9, 0.0), "step {step}");
            assert_eq!(rebuilds, dem.pairs.rebuilds(), "rebuilds at step {step}");
        }
    }
    eprintln!(
        "dem3 worst relative L2 {worst:.2e}; {touching} spheres in contact summed over the ten samples; \
         grid against one block: positions {team:.1e} (identical {identical})"
    );
    assert!(
        team <= 1e-12,
        "grid and block sphere DEM differ by {team:e}"
    );
    assert!(touching > 500, "too few contacts to test them: {touching}");
    // without wall contacts (particles.wall_contacts = false), 60 steps: the
    // kernel as the CPU, and the spheres the walls pushed back before now
    // elsewhere (the walls' absence is seen)
    let off = Dem3Params {
        walls: false,
        ..prm
    };
    let (mut c_on, mut c_off, mut g_off) = (s0.clone(), s0.clone(), s0.clone());
    let (mut d_on, mut d_off) = (Dem3::new(prm), Dem3::new(off));
    let gd = GpuDem3::<L>::new(&l, &s0, &d, &off).unwrap();
    for _ in 0..60 {
        d_on.step(&mut c_on, &d);
        d_off.step(&mut c_off, &d);
        gd.step(&l).unwrap();
    }
    gd.download(&l, &mut g_off).unwrap();
    let flat = |v: &[[f64; 3]]| -> Vec<f64> { v.iter().flatten().copied().collect() };
    let e_off = rel_l2(&flat(&g_off.x), &flat(&c_off.x));
    let seen = rel_l2(&flat(&c_on.x), &flat(&c_off.x));
    eprintln!("dem3 without wall contacts, 60 steps: relative L2 x {e_off:.2e} to the CPU; {seen:.2e} from the walled run");
    assert!(e_off <= tol(1e-9, 0.0), "{e_off}");
    assert!(seen > 1e-6, "the walls made no difference: {seen}");
}

/// A box of 24 x 20 x 16 cells (x periodic, walls in y, z periodic or walled)
/// with a body force along x and 14 spheres of r = 2.5 and 3 (density 2,
/// gravity along -y with buoyancy) at random positions, velocities and spins,
/// packed near the bottom wall so that they collide; and its engine start.
fn sphere_box(walls_z: bool, coupling: Coupling) -> EngineInit {
    use psc_lbm::engine::SphereInit;
    use psc_lbm::lattice3::feq3;
    use psc_lbm::particles::dem3::{Dem3Params, Motion3, Spheres};
    use psc_lbm::particles::sphere::SphereFractionMethod;
    let (nx, ny, nz) = (24usize, 20usize, 16usize);
    let p = LbmParams {
        nx: nx as i32,
        ny: ny as i32,
        nz: nz as i32,
        collision: COLLISION_BGK,
        boundary_x: BOUNDARY_X_PERIODIC,
        boundary_y: BOUNDARY_Y_WALLS,
        boundary_z: if walls_z {
            BOUNDARY_Z_WALLS
        } else {
            BOUNDARY_Z_PERIODIC
        },
        omega_plus: 1.0 / 0.8,
        omega_minus: 1.0 / 0.8,
        tau: 0.8,
        rho_outlet: 1.0,
        force_x: 2e-6,
        ..Default::default()
    };
    let n = nx * ny * nz;
    let mut f = vec![0.0; Q3 * n];
    for c in 0..n {
        let y = ((c / nx) % ny) as f64 + 0.5;
        let ux = 0.02 * 4.0 * y * (ny as f64 - y) / (ny * ny) as f64;
        for i in 0..Q3 {
            f[i * n + c] = feq3(i, 1.0, [ux, 0.0, 0.0]);
        }
    }
    let d = psc_lbm::engine::sphere_domain(&p, false);
    let mut r = Rng(5);
    let mut s = Spheres::default();
    // two pairs on collision courses (one across the periodic x seam) and a
    // sphere heading for the bottom wall, then random ones
    for (x, v, rad) in [
        ([6.0, 12.0, 8.0], [0.03, 0.0, 0.0], 2.5),
        ([11.8, 12.5, 8.5], [-0.03, 0.0, 0.0], 3.0),
        ([0.5, 15.0, 3.5], [-0.03, 0.005, 0.0], 2.5),
        ([19.3, 15.2, 3.0], [0.03, 0.0, 0.01], 2.5),
        ([14.0, 2.8, 12.0], [0.0, -0.02, 0.0], 2.5),
    ] {
        // heavy, so that the fluid does not stop them before they touch
        s.push(x, v, rad, 8.0, Motion3::Free);
    }
    while s.len() < 14 {
        let rad = if s.len() % 2 == 0 { 2.5 } else { 3.0 };
        let lo_z = if walls_z { rad } else { 0.0 };
        let x = [
            nx as f64 * r.next(),
            rad + 0.7 * (ny as f64 - 2.0 * rad) * r.next(),
            lo_z + (nz as f64 - 2.0 * lo_z) * r.next(),
        ];
        let clear = (0..s.len()).all(|q| {
            let m = d.separation(s.x[q], x);
            (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() > rad + s.radius[q] + 0.2
        });
        if !clear {
            continue;
        }
        let v = [0.0; 3].map(|_: f64| 0.08 * (r.next() - 0.5));
        let motion = if s.len() == 3 {
            Motion3::Fixed
        } else {
            Motion3::Free
        };
        s.push(x, v, rad, 2.0, motion);
        let k = s.len() - 1;
        s.omega[k] = [0.0; 3].map(|_: f64| 2e-3 * (r.next() - 0.5));
    }
    EngineInit {
        params: p,
        f,
        particles: None,
        spheres: Some(SphereInit {
            spheres: s,
            coupling,
            method: SphereFractionMethod::Plane,
            dem: Dem3Params {
                stiffness: 2.0,
                restitution: Some(0.7),
                tangential_stiffness: 1.0,
                friction: 0.3,
                wall_velocity: [0.0; 2],
                gravity: [0.0, -1e-4, 0.0],
                buoyancy: true,
                skin: 0.5,
                substeps: 8,
                walls: true,
            },
            dem_history: vec![],
            drag: Default::default(),
            recycle: false,
        }),
    }
}

fn flat3(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

/// Whole coupled runs of spheres on the 3D lattice, the CUDA engine (f64 and
/// f32) against the CPU's: 60 steps of two-way (walls only) and four-way
/// coupling in the box of [`sphere_box`] with z periodic and walled. After the
/// run: f, the positions, velocities and spins, the hydrodynamic forces and
/// the solid fraction; the spheres collide, so the four-way trajectories
/// differ from the two-way ones (which have wall contacts only). f64: relative
/// L2 within 1e-11 on the host launcher (the kernels repeat the CPU's
/// operations; the PSC's sums differ by round-off, 1e-16, which the coupling
/// carries on), 1e-8 on a card (FMA); f32 against the f64 CPU: f 1e-5, the
/// sphere state 1e-4 (the storage's rounding in every PSC node, carried into
/// the forces and integrated). A third engine, f32 with the fused pass
/// (`CudaOptions::fused_psc`: `stream_collide3_psc`), equals the f32 one of two
/// kernels bit for bit on the host launcher and to 1e-6 on a card.
pub fn sphere_runs_follow_the_cpu() {
    let _g = gpu();
    for walls_z in [false, true] {
        let mut two_way_x = Vec::new();
        for coupling in [Coupling::TwoWay, Coupling::FourWay] {
            let init = sphere_box(walls_z, coupling);
            let mut cpu = CpuEngine::new(init.clone()).unwrap();
            let fused = CudaOptions {
                fused_psc: Some(true),
                ..gpu_dem()
            };
            let mut engines: [(&str, Box<dyn Engine>, f64, f64); 3] = [
                (
                    "f64",
                    Box::new(CudaEngine::<f64, L>::new_with(init.clone(), 0, gpu_dem()).unwrap()),
                    tol(1e-8, 1e-11),
                    tol(1e-8, 1e-11),
                ),
                (
                    "f32",
                    Box::new(CudaEngine::<f32, L>::new_with(init.clone(), 0, gpu_dem()).unwrap()),
                    1e-5,
                    1e-4,
                ),
                (
                    "f32 fused",
                    Box::new(CudaEngine::<f32, L>::new_with(init.clone(), 0, fused).unwrap()),
                    1e-5,
                    1e-4,
                ),
            ];
            let steps = 60;
            for s in 0..steps {
                coupled_step(&mut cpu, s, steps, coupling);
            }
            let sc = cpu.spheres().unwrap().unwrap();
            let fc = cpu.f().unwrap();
            let ec = cpu.solid_fraction().unwrap();
            let moved =
                sc.x.iter()
                    .zip(&init.spheres.as_ref().unwrap().spheres.x)
                    .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max))
                    .fold(0.0, f64::max);
            for (name, e, bf, bs) in engines.iter_mut() {
                for s in 0..steps {
                    coupled_step(e.as_mut(), s, steps, coupling);
                }
                let sg = e.spheres().unwrap().unwrap();
                let errs = [
                    rel_l2(&e.f().unwrap(), &fc),
                    rel_l2(&flat3(&sg.x), &flat3(&sc.x)),
                    rel_l2(&flat3(&sg.v), &flat3(&sc.v)),
                    rel_l2(&flat3(&sg.omega), &flat3(&sc.omega)),
                    rel_l2(&flat3(&sg.force), &flat3(&sc.force)),
                    rel_l2(&e.solid_fraction().unwrap(), &ec),
                ];
                eprintln!(
                    "spheres {coupling:?} z walls {walls_z} {name}: relative L2 f {:.1e}, x {:.1e}, v {:.1e}, omega {:.1e}, force {:.1e}, solid fraction {:.1e}; the spheres moved up to {moved:.2} cells",
                    errs[0], errs[1], errs[2], errs[3], errs[4], errs[5]
                );
                assert!(errs[0] <= *bf, "{name} f");
                assert!(
                    errs[1..].iter().all(|e| *e <= *bs),
                    "{name} spheres {errs:?}"
                );
            }
            // the fused pass (stream_collide3_psc) repeats the two kernels'
            // operations: the same bits on the host launcher, f32 round-off
            // (the compiler's own contractions) on a card
            let (fa, fb) = (engines[1].1.f().unwrap(), engines[2].1.f().unwrap());
            let (xa, xb) = (
                engines[1].1.spheres().unwrap().unwrap().x,
                engines[2].1.spheres().unwrap().unwrap().x,
            );
            let d = rel_l2(&fb, &fa).max(rel_l2(&flat3(&xb), &flat3(&xa)));
            eprintln!("spheres {coupling:?} z walls {walls_z}: fused against two kernels {d:.1e}");
            assert!(d <= tol(1e-6, 0.0), "fused pass {d:e}");
            assert!(moved > 0.5, "the spheres barely moved: {moved}");
            if coupling == Coupling::TwoWay {
                two_way_x = flat3(&sc.x);
            } else {
                let d = rel_l2(&flat3(&sc.x), &two_way_x);
                eprintln!("spheres z walls {walls_z}: four-way against two-way positions {d:.1e}");
                assert!(d > 1e-4, "no sphere-sphere contact changed the run");
            }
        }
    }
}

/// The one-way drag of spheres (kernels/drag.cu `drag_force3`) against
/// drag::drag_forces3 for the three laws on random frozen f64 fields, with x,
/// y, z periodic and with x open, y and z walled (the trilinear weights wrap
/// or clamp): the held force to 1e-14 relative on the host launcher (its
/// kernels repeat the CPU's operations), 1e-12 on a card (FMA), torque zero;
/// the f32 engine reads the frozen fields with the f64 kernel, so the same
/// bounds hold. Then the live fields (no frozen ones): after one
/// stream_collide3 with the macroscopic output, f64 to 1e-12 (1e-14 host) and
/// f32 to 1e-5 (the single-precision rho and u).
pub fn sphere_drag_matches_cpu() {
    let _g = gpu();
    let (nx, ny, nz) = (14usize, 11usize, 9usize);
    let n = nx * ny * nz;
    let mut r = Rng(23);
    let u: Vec<f64> = (0..3 * n).map(|_| 0.05 * (r.next() - 0.3)).collect();
    let rho: Vec<f64> = (0..n).map(|_| 1.0 + 0.01 * (r.next() - 0.5)).collect();
    for (bx, by, bz) in [
        (
            BOUNDARY_X_PERIODIC,
            BOUNDARY_Y_PERIODIC,
            BOUNDARY_Z_PERIODIC,
        ),
        (BOUNDARY_X_INLET_OUTLET, BOUNDARY_Y_WALLS, BOUNDARY_Z_WALLS),
    ] {
        for law in [DragLaw::Constant, DragLaw::Stokes, DragLaw::SchillerNaumann] {
            let mut init = sphere_drag_init((nx, ny, nz), (bx, by, bz), law, &mut r);
            let si = init.spheres.as_mut().unwrap();
            si.drag.frozen_u = Some(u.clone());
            si.drag.frozen_rho = Some(rho.clone());
            let (dims, periodic) = cpu::psc3::axes(&init.params);
            let mut want = si.spheres.clone();
            psc_lbm::particles::drag::drag_forces3(
                law, si.drag.cd, si.drag.nu, &mut want, &u, &rho, dims, periodic,
            );
            let mut cpu = CpuEngine::new(init.clone()).unwrap();
            cpu.drag_force().unwrap();
            let on_cpu = cpu.spheres().unwrap().unwrap();
            assert!(on_cpu.force == want.force, "the CPU engine's drag stage");
            for prec in ["f64", "f32"] {
                let mut e = cuda::open_on::<L>(init.clone(), 0, prec).unwrap();
                e.drag_force().unwrap();
                let got = e.spheres().unwrap().unwrap();
                let err = rel_l2(&flat3(&got.force), &flat3(&want.force));
                assert!(
                    err < tol(1e-12, 1e-14),
                    "sphere drag {law:?} axes {bx}{by}{bz} {prec}: relative L2 {err:e}"
                );
                assert!(got.torque.iter().flatten().all(|&t| t == 0.0));
            }
            // the live fields of the last stream_collide3
            let si = init.spheres.as_mut().unwrap();
            si.drag.frozen_u = None;
            si.drag.frozen_rho = None;
            let mut cpu = CpuEngine::new(init.clone()).unwrap();
            cpu.stream_collide(true).unwrap();
            cpu.drag_force().unwrap();
            let want = cpu.spheres().unwrap().unwrap();
            assert!(want.force.iter().flatten().any(|&f| f != 0.0));
            for (prec, bound) in [("f64", tol(1e-12, 1e-14)), ("f32", 1e-5)] {
                let mut e = cuda::open_on::<L>(init.clone(), 0, prec).unwrap();
                e.stream_collide(true).unwrap();
                e.drag_force().unwrap();
                let got = e.spheres().unwrap().unwrap();
                let err = rel_l2(&flat3(&got.force), &flat3(&want.force));
                assert!(
                    err < bound,
                    "sphere drag on the live fields {law:?} axes {bx}{by}{bz} {prec}: relative L2 {err:e}"
                );
            }
        }
    }
    eprintln!("sphere drag: three laws, periodic and walled, frozen f64 and live fields");
}

/// Twenty spheres on random fields of a `dims` lattice with the boundaries
/// `(x, y, z)`, one-way with drag law `law`, moving (v up to 0.02), no
/// frozen fields yet: what [`sphere_drag_matches_cpu`] drags.
fn sphere_drag_init(
    (nx, ny, nz): (usize, usize, usize),
    (bx, by, bz): (i32, i32, i32),
    law: DragLaw,
    r: &mut Rng,
) -> EngineInit {
    use psc_lbm::engine::{SphereDrag, SphereInit};
    use psc_lbm::lattice3::feq3;
    use psc_lbm::particles::dem3::{Dem3Params, Motion3, Spheres};
    use psc_lbm::particles::sphere::SphereFractionMethod;
    let p = LbmParams {
        nx: nx as i32,
        ny: ny as i32,
        nz: nz as i32,
        collision: COLLISION_BGK,
        boundary_x: bx,
        boundary_y: by,
        boundary_z: bz,
        omega_plus: 1.0 / 0.8,
        omega_minus: 1.0 / 0.8,
        tau: 0.8,
        rho_outlet: 1.0,
        u_inlet: 0.01,
        ..Default::default()
    };
    let n = nx * ny * nz;
    let mut f = vec![0.0; Q3 * n];
    for c in 0..n {
        let uc = [
            0.03 * r.next(),
            0.01 * (r.next() - 0.5),
            0.01 * (r.next() - 0.5),
        ];
        let rc = 1.0 + 0.01 * (r.next() - 0.5);
        for i in 0..Q3 {
            f[i * n + c] = feq3(i, rc, uc);
        }
    }
    let mut s = Spheres::default();
    for _ in 0..20 {
        // anywhere, half a cell beyond the walls too (the clamped weights)
        let x = [
            nx as f64 * r.next(),
            -0.3 + (ny as f64 + 0.6) * r.next(),
            -0.3 + (nz as f64 + 0.6) * r.next(),
        ];
        let v = [0.02 * (r.next() - 0.5), 0.01 * (r.next() - 0.5), 0.0];
        s.push(x, v, 0.5 + 2.0 * r.next(), 2.0, Motion3::Free);
    }
    EngineInit {
        params: p,
        f,
        particles: None,
        spheres: Some(SphereInit {
            spheres: s,
            coupling: Coupling::OneWay,
            method: SphereFractionMethod::Plane,
            dem: Dem3Params {
                stiffness: 2.0,
                restitution: Some(0.7),
                tangential_stiffness: 1.0,
                friction: 0.3,
                wall_velocity: [0.0; 2],
                gravity: [0.0; 3],
                buoyancy: false,
                skin: 0.5,
                substeps: 4,
                walls: true,
            },
            dem_history: vec![],
            drag: SphereDrag {
                law,
                cd: 1.2,
                nu: (0.8 - 0.5) / 3.0,
                frozen_u: None,
                frozen_rho: None,
            },
            recycle: true,
        }),
    }
}

/// Whole runs of the CUDA engine against the CPU's: one-way spheres (the
/// drag of the frozen flow of [`sphere_box`], Schiller-Naumann, 60 steps; the
/// spheres wall contacts only, the fluid never stepped) and four-way spheres
/// with an inlet and outlet, recycled (80 steps; a heavy fast sphere starts
/// before the outlet and comes back at the inlet). One-way: the sphere state
/// to 1e-11 on the host launcher, 1e-8 on a card, in both precisions (the
/// frozen fields are f64). Recycled: as [`sphere_runs_follow_the_cpu`].
pub fn one_way_and_recycled_sphere_runs_follow_the_cpu() {
    let _g = gpu();
    // one-way in the frozen flow
    let mut init = sphere_box(true, Coupling::OneWay);
    let n = 24 * 20 * 16;
    let mut u0 = vec![0.0; 3 * n];
    for c in 0..n {
        let y = ((c / 24) % 20) as f64 + 0.5;
        u0[3 * c] = 0.02 * 4.0 * y * (20.0 - y) / 400.0;
    }
    {
        let si = init.spheres.as_mut().unwrap();
        si.drag.law = DragLaw::SchillerNaumann;
        si.drag.nu = (0.8 - 0.5) / 3.0;
        si.drag.frozen_u = Some(u0);
        si.drag.frozen_rho = Some(vec![1.0; n]);
    }
    let steps = 60;
    let mut cpu = CpuEngine::new(init.clone()).unwrap();
    for s in 0..steps {
        coupled_step(&mut cpu, s, steps, Coupling::OneWay);
    }
    let sc = cpu.spheres().unwrap().unwrap();
    for prec in ["f64", "f32"] {
        let mut e = cuda::open_on::<L>(init.clone(), 0, prec).unwrap();
        for s in 0..steps {
            coupled_step(e.as_mut(), s, steps, Coupling::OneWay);
        }
        let sg = e.spheres().unwrap().unwrap();
        let errs = [
            rel_l2(&flat3(&sg.x), &flat3(&sc.x)),
            rel_l2(&flat3(&sg.v), &flat3(&sc.v)),
            rel_l2(&flat3(&sg.force), &flat3(&sc.force)),
        ];
        eprintln!(
            "one-way spheres {prec}: relative L2 x {:.1e}, v {:.1e}, force {:.1e}",
            errs[0], errs[1], errs[2]
        );
        assert!(
            errs.iter().all(|e| *e <= tol(1e-8, 1e-11)),
            "{prec}: {errs:?}"
        );
    }
    let x0 = &init.spheres.as_ref().unwrap().spheres.x;
    let moved = (0..x0.len())
        .map(|k| (sc.x[k][0] - x0[k][0]).abs())
        .fold(0.0, f64::max);
    assert!(moved > 0.5, "the one-way spheres barely moved: {moved}");
    // four-way with an inlet and outlet, recycled
    let mut init = sphere_box(true, Coupling::FourWay);
    init.params.boundary_x = BOUNDARY_X_INLET_OUTLET;
    init.params.inlet_profile = INLET_PARABOLIC;
    init.params.u_inlet = 0.02;
    init.params.force_x = 0.0;
    {
        let si = init.spheres.as_mut().unwrap();
        si.recycle = true;
        let s = &mut si.spheres;
        let d = psc_lbm::engine::sphere_domain(&init.params, true);
        // the first clear place before the outlet
        let r = s.radius[3];
        let clear = |x: [f64; 3]| {
            (0..s.len()).filter(|&q| q != 3).all(|q| {
                let m = d.separation(s.x[q], x);
                (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() > r + s.radius[q] + 0.2
            })
        };
        let x = (0..64)
            .map(|k| [22.6, 4.0 + (k % 8) as f64 * 1.5, 3.0 + (k / 8) as f64 * 1.3])
            .find(|&x| clear(x))
            .expect("a clear place before the outlet");
        s.x[3] = x;
        s.v[3] = [0.06, 0.0, 0.0];
    }
    let steps = 80;
    let mut cpu = CpuEngine::new(init.clone()).unwrap();
    for s in 0..steps {
        coupled_step(&mut cpu, s, steps, Coupling::FourWay);
    }
    let sc = cpu.spheres().unwrap().unwrap();
    assert!(
        sc.x[3][0] < 10.0,
        "the fast sphere did not come back at the inlet: x = {:?}",
        sc.x[3]
    );
    let fc = cpu.f().unwrap();
    for (prec, bf, bs) in [
        ("f64", tol(1e-8, 1e-11), tol(1e-8, 1e-11)),
        ("f32", 1e-5, 1e-4),
    ] {
        let mut e = cuda::open_on::<L>(init.clone(), 0, prec).unwrap();
        for s in 0..steps {
            coupled_step(e.as_mut(), s, steps, Coupling::FourWay);
        }
        let sg = e.spheres().unwrap().unwrap();
        let ef = rel_l2(&e.f().unwrap(), &fc);
        let es = [
            rel_l2(&flat3(&sg.x), &flat3(&sc.x)),
            rel_l2(&flat3(&sg.v), &flat3(&sc.v)),
            rel_l2(&flat3(&sg.force), &flat3(&sc.force)),
        ];
        eprintln!(
            "recycled spheres {prec}: relative L2 f {ef:.1e}, x {:.1e}, v {:.1e}, force {:.1e}; the fast sphere at x = {:.2}",
            es[0], es[1], es[2], sc.x[3][0]
        );
        assert!(ef <= bf, "{prec} f {ef:e}");
        assert!(es.iter().all(|e| *e <= bs), "{prec} spheres {es:?}");
    }
}

/// A four-way sphere run on the CUDA engine stopped, restarted from (f,
/// spheres, DEM history) and continued equals the uninterrupted run bit for
/// bit, and so do two uninterrupted runs (f32 and f64, z walled: the wall
/// histories too); the CPU engine's restart likewise. The contacts carry
/// tangential history over the stop (the test fails if none does).
pub fn sphere_restart_on_the_gpu_is_bit_identical() {
    let _g = gpu();
    fn check<T: Real>() {
        let init = sphere_box(true, Coupling::FourWay);
        let run = |i: EngineInit, steps: u64| {
            let mut e = CudaEngine::<T, L>::new_with(i, 0, gpu_dem()).unwrap();
            for s in 0..steps {
                coupled_step(&mut e, s, steps, Coupling::FourWay);
            }
            e
        };
        let mut a = run(init.clone(), 70);
        let mut a2 = run(init.clone(), 70);
        let mut b = run(init.clone(), 40);
        let history = b.dem_history().unwrap();
        let mut i2 = init.clone();
        let si = i2.spheres.as_mut().unwrap();
        si.spheres = b.spheres().unwrap().unwrap();
        si.dem_history = history.clone();
        i2.f = b.f().unwrap();
        let mut c = run(i2, 30);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (sa, sa2, sc) = (
            a.spheres().unwrap().unwrap(),
            a2.spheres().unwrap().unwrap(),
            c.spheres().unwrap().unwrap(),
        );
        let fa = bits(&a.f().unwrap());
        let same = |x: &mut CudaEngine<T, L>, s: &psc_lbm::particles::dem3::Spheres| {
            bits(&x.f().unwrap()) == fa
                && bits(&flat3(&s.x)) == bits(&flat3(&sa.x))
                && bits(&flat3(&s.omega)) == bits(&flat3(&sa.omega))
        };
        let (twice, restarted) = (same(&mut a2, &sa2), same(&mut c, &sc));
        eprintln!(
            "sphere restart {}: two runs identical {twice}, restarted run identical {restarted}; {} pair histories and {} values carried",
            T::NAME,
            history[0],
            history.len()
        );
        assert!(history[0] > 0.0, "no tangential history to carry");
        assert!(twice && restarted);
    }
    check::<f32>();
    check::<f64>();
    // the CPU engine the same way (its `Dem3::set_history`)
    let init = sphere_box(true, Coupling::FourWay);
    let run = |i: EngineInit, steps: u64| {
        let mut e = CpuEngine::new(i).unwrap();
        for s in 0..steps {
            coupled_step(&mut e, s, steps, Coupling::FourWay);
        }
        e
    };
    let mut a = run(init.clone(), 70);
    let mut b = run(init.clone(), 40);
    let mut i2 = init;
    let si = i2.spheres.as_mut().unwrap();
    si.spheres = b.spheres().unwrap().unwrap();
    si.dem_history = b.dem_history().unwrap();
    i2.f = b.f().unwrap();
    let mut c = run(i2, 30);
    let (sa, sc) = (a.spheres().unwrap().unwrap(), c.spheres().unwrap().unwrap());
    assert!(a.f().unwrap() == c.f().unwrap() && sa.x == sc.x && sa.omega == sc.omega);
}

pub fn all(req: &'static str) -> Vec<crate::harness::Test> {
    macro_rules! list {
        ($($f:ident),* $(,)?) => {
            vec![$((stringify!($f), req, $f as fn())),*]
        };
    }
    list![
        stream_collide_matches_cpu_every_boundary_and_operator,
        stream_collide_matches_cpu_on_a_larger_lattice,
        a_channel_run_from_rest_follows_cpu,
        absorb_matches_cpu,
        fill_equilibrium_and_check_stability,
        thousand_steps_of_the_channel_match_cpu,
        two_gpu_runs_are_bit_identical,
        poiseuille_profile_on_the_gpu,
        restart_on_the_gpu_is_bit_identical,
        map_solid_fraction_matches_cpu,
        mapping_slots_match_cpu,
        polygon_fraction_matches_cpu_clipping_over_random_disks,
        psc_collide_and_reduce_match_cpu,
        coupled_runs_follow_the_cpu,
        gpu_dem_matches_cpu_dem,
        gpu_dem_grid_matches_block_and_cpu,
        drag_matches_cpu,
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
        stream_collide3_matches_cpu,
        engines_in_3d_follow_cpu,
        psc3_matches_cpu,
        dem3_matches_cpu,
        sphere_runs_follow_the_cpu,
        sphere_restart_on_the_gpu_is_bit_identical,
        sphere_drag_matches_cpu,
        one_way_and_recycled_sphere_runs_follow_the_cpu,
    ]
}
