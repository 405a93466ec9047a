//! The CUDA kernels' own source (kernels/fluid.cu, psc.cu, dem.cu, drag.cu),
//! compiled for the CPU by the C++ compiler and launched serially
//! (src/cuda/host.rs), against the CPU reference: the kernel-by-kernel check of
//! tests/cuda_parity.rs on machines without a GPU, so that CI sees a change to a
//! kernel formula.
//!
//! Tolerances. f64: the host compile has no FMA contraction and the kernels
//! mirror the reference's operations and their order (kernels/common.cuh), so
//! one step agrees to a few units in the last place (relative L2 < 1e-14; the
//! card, with FMA, is held to 1e-12). f32 one step: the rounding of values of
//! order 0.1 at 2^-24 relative and of the few operations after it; u is a
//! difference of populations ten times larger than itself, so it carries ten
//! times their relative error (measured: up to 7e-7): < 2e-6 (the card: 1e-5). Forces are sums of differences of nearly equal
//! populations, so they lose the digits those differences cancel: f64 < 1e-11,
//! f32 < 1e-3, as on the card.
//!
//! DEM: the kernels mirror particles::dem::Dem expression for expression and in
//! the same accumulation order, so without FMA the positions follow it to
//! round-off over hundreds of steps (measured: bit for bit); held to 1e-9 cells
//! (the card, with FMA: < 1e-6 cells).
//!
//! What this cannot see: launch configurations and several threads at once,
//! the 32-bit index limit, FMA, streams and events, the DEM's shared-memory
//! staging. The parity tests on a card do.
use psc_lbm::case::{Coupling, DragLaw};
use psc_lbm::cpu::fluid;
use psc_lbm::cpu::{particle_states, psc, CpuEngine};
use psc_lbm::cuda::host::{self, HostDem, HostPsc, HostReal};
use psc_lbm::cuda::{store, unstore};
use psc_lbm::engine::{Engine, EngineInit, ParticleInit};
use psc_lbm::lattice::{feq, Q};
use psc_lbm::params::*;
use psc_lbm::particles::dem::Dem;
use psc_lbm::particles::geometry::SolidFractionMethod;
use psc_lbm::particles::{drag, particle_domain};

#[path = "kernel_common/mod.rs"]
mod kernel_common;
use kernel_common::*;

/// Every test is ignored, with the reason, in a build without the host kernels
/// (decided by build.rs); this guard stays for `--include-ignored`.
fn built() -> bool {
    if !host::available() {
        eprintln!("skipped: {}", host::NOT_BUILT);
    }
    host::available()
}

/// Every boundary kind, both operators, with and without the body force, on a
/// lattice of odd sizes: one step of f, rho and u.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn stream_collide_kernel_matches_cpu_every_boundary_and_operator() {
    if !built() {
        return;
    }
    let (nx, ny) = (37, 23);
    let f = random_f((nx * ny) as usize, 3);
    let mut worst = [0.0f64; 2];
    for collision in [COLLISION_BGK, COLLISION_TRT] {
        for bx in [BOUNDARY_X_PERIODIC, BOUNDARY_X_INLET_OUTLET] {
            for by in [BOUNDARY_Y_PERIODIC, BOUNDARY_Y_WALLS] {
                for force in [false, true] {
                    for profile in [INLET_UNIFORM, INLET_PARABOLIC] {
                        let mut p = params(nx, ny, collision, bx, by, force);
                        p.inlet_profile = profile;
                        p.write_macro = 1;
                        let c = cpu_step(&p, &f);
                        let k64 = kernel_step::<f64>(&p, &f);
                        let k32 = kernel_step::<f32>(&p, &f);
                        let e64: Vec<f64> = (0..3).map(|k| rel_l2(&k64[k], &c[k])).collect();
                        let e32: Vec<f64> = (0..3).map(|k| rel_l2(&k32[k], &c[k])).collect();
                        let e64m = e64.iter().copied().fold(0.0, f64::max);
                        let e32m = e32.iter().copied().fold(0.0, f64::max);
                        assert!(
                            e64m < 1e-14,
                            "f64 kernel vs CPU, collision {collision} bx {bx} by {by} force {force}: \
                             relative L2 (f, rho, u) {e64:?}"
                        );
                        assert!(
                            e32m < 2e-6,
                            "f32 kernel vs CPU, collision {collision} bx {bx} by {by} force {force}: \
                             relative L2 (f, rho, u) {e32:?}"
                        );
                        worst[0] = worst[0].max(e64m);
                        worst[1] = worst[1].max(e32m);
                    }
                }
            }
        }
    }
    eprintln!(
        "stream_collide, 32 combinations: worst relative L2 f64 {:.1e}, f32 {:.1e}",
        worst[0], worst[1]
    );
}

/// The absorbing layer: the kernel's increment to the populations of the last
/// columns equals the CPU's, for both inlet profiles and a reference density
/// gradient. Increments are compared (they are sigma times deviations of
/// order 0.01, so the f32 increments carry the rounding of the stored
/// populations, ~1e-9, relative to ~1e-4: < 1e-3).
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn absorb_kernel_matches_cpu() {
    if !built() {
        return;
    }
    let (nx, ny) = (41, 13);
    let f = random_f((nx * ny) as usize, 11);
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
        p.absorb_cells = 9;
        p.absorb_strength = 0.3;
        p.absorb_drho_dx = -2e-4;
        let mut c = f.clone();
        fluid::absorb(&p, &mut c);
        let dc: Vec<f64> = c.iter().zip(&f).map(|(a, b)| a - b).collect();
        let n = (nx * ny) as usize;
        // only the layer moved
        for (k, d) in dc.iter().enumerate() {
            let x = (k % n) % nx as usize;
            assert!(
                x >= (nx - 9) as usize || *d == 0.0,
                "cell {k} outside the layer moved"
            );
        }
        let kernel = |prec32: bool| -> Vec<f64> {
            let out = if prec32 {
                let mut g: Vec<f32> = store(&f);
                host::absorb(&p, &mut g).unwrap();
                unstore::<f32>(g.into_iter().map(f64::from).collect())
            } else {
                let mut g: Vec<f64> = store(&f);
                host::absorb(&p, &mut g).unwrap();
                unstore::<f64>(g)
            };
            out.iter().zip(&f).map(|(a, b)| a - b).collect()
        };
        let (e64, e32) = (rel_l2(&kernel(false), &dc), rel_l2(&kernel(true), &dc));
        eprintln!("absorb, inlet profile {profile}: relative L2 of the increment f64 {e64:.1e}, f32 {e32:.1e}");
        assert!(e64 < 1e-13, "f64 {e64}");
        assert!(e32 < 1e-3, "f32 {e32}");
    }
}

/// fill_equilibrium writes feq(1, u_inlet(y), 0); check_stability finds the
/// first bad cell, whichever kind of bad it is.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn fill_equilibrium_and_check_stability_kernels() {
    if !built() {
        return;
    }
    let p = params(
        29,
        17,
        COLLISION_BGK,
        BOUNDARY_X_INLET_OUTLET,
        BOUNDARY_Y_WALLS,
        false,
    );
    let n = (p.nx * p.ny) as usize;
    let mut f = vec![0.0f64; Q * n];
    host::fill_equilibrium::<f64>(&p, &mut f).unwrap();
    let f = unstore::<f64>(f);
    let mut err = 0.0f64;
    for c in 0..n {
        let ux = fluid::inlet_velocity(&p, c / p.nx as usize);
        for i in 0..Q {
            err = err.max((f[i * n + c] - feq(i, 1.0, ux, 0.0)).abs());
        }
    }
    assert!(err < 1e-16, "fill_equilibrium: largest difference {err:e}");
    // f32 stores f - w: the equilibrium to the rounding of values near 0.1
    let mut f32s = vec![0.0f32; Q * n];
    host::fill_equilibrium::<f32>(&p, &mut f32s).unwrap();
    let e32 = max_abs(
        &unstore::<f32>(f32s.iter().map(|&v| v as f64).collect()),
        &f,
    );
    assert!(
        e32 < 1e-8,
        "fill_equilibrium f32: largest difference {e32:e}"
    );
    let mut rho = vec![1.0f64; n];
    let mut u = vec![0.01f64; 2 * n];
    assert_eq!(host::check_stability(&rho, &u, [0.5, 2.0]).unwrap(), None);
    rho[200] = 2.5;
    u[2 * 300 + 1] = f64::NAN;
    assert_eq!(
        host::check_stability(&rho, &u, [0.5, 2.0]).unwrap(),
        Some(200)
    );
    rho[200] = 1.0;
    assert_eq!(
        host::check_stability(&rho, &u, [0.5, 2.0]).unwrap(),
        Some(300)
    );
    let (r32, u32_): (Vec<f32>, Vec<f32>) = (
        rho.iter().map(|&v| v as f32).collect(),
        u.iter().map(|&v| v as f32).collect(),
    );
    assert_eq!(
        host::check_stability(&r32, &u32_, [0.5, 2.0]).unwrap(),
        Some(300)
    );
}

/// The mapping kernels (map_solid_fraction, psc_finalize) give the CPU's slots
/// for every method, with a disk across the periodic seam and cells that three
/// disks reach (the overflow rule), mapped twice (the clearing of the first).
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn mapping_kernels_match_cpu() {
    if !built() {
        return;
    }
    let (nx, ny) = (90, 40);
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
        placed.push((x, [0.0, 0.0], 0.0, 3.0));
    }
    let pi = particle_init(p, SolidFractionMethod::Exact, Coupling::TwoWay, &placed);
    let mut states = Vec::new();
    particle_states(&pi.particles, &mut states);
    let mut moved = states.clone();
    for s in &mut moved {
        s.x += 0.37;
        s.y -= 0.21;
    }
    for method in [
        SolidFractionMethod::Exact,
        SolidFractionMethod::Polygon { sides: 32 },
        SolidFractionMethod::Supersample { n: 8 },
    ] {
        for mirror in [false, true] {
            let mut cpu = psc::PscMap::new(n);
            let mut k = HostPsc::<f64>::new(&p, states.len(), method, mirror, true).unwrap();
            for st in [&states, &moved] {
                psc::map_solid_fraction(&mut cpu, st, method, nx as usize, ny as usize, true);
                k.map_solid_fraction(st).unwrap();
                assert_eq!(k.count, cpu.count, "{method:?}: slot counts differ");
                let mut worst = 0.0f64;
                for c in 0..n {
                    for s in 0..cpu.count[c] as usize {
                        let j = c * PSC_SLOTS as usize + s;
                        assert_eq!(
                            k.pid[j], cpu.pid[j],
                            "{method:?}: particle of cell {c} slot {s}"
                        );
                        worst = worst.max((k.eps[j] - cpu.eps[j]).abs());
                    }
                }
                // the sector-clipping polygon is the CPU's clipping to round-off
                assert!(
                    worst < 1e-13,
                    "{method:?} mirror {mirror}: solid fractions differ by {worst:e}"
                );
                assert!(
                    k.overflow_entries() > 0,
                    "the test set must reach the overflow rule"
                );
                eprintln!(
                    "{method:?} mirror {mirror}: {} overflow entries, CPU {}",
                    k.overflow_entries(),
                    cpu.overflows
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
/// 2^-53 relative, so they agree to a few 1e-16 times r^2.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn polygon_fraction_kernel_matches_cpu_clipping_over_random_disks() {
    if !built() {
        return;
    }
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
    let mut rng = psc_lbm::particles::seed::SplitMix64(7);
    let mut worst = 0.0f64;
    let mut cells = 0usize;
    for sides in [3u32, 4, 5, 6, 7, 8, 10, 12, 16, 31, 32, 64, 128] {
        let method = SolidFractionMethod::Polygon { sides };
        for trial in 0..6 {
            let states: Vec<ParticleState> = (0..12)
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
                    ParticleState {
                        x,
                        y,
                        vx: 0.0,
                        vy: 0.0,
                        omega: 0.0,
                        radius: r,
                    }
                })
                .collect();
            let mut cpu = psc::PscMap::new(n);
            let mut k = HostPsc::<f64>::new(&p, states.len(), method, false, true).unwrap();
            psc::map_solid_fraction(&mut cpu, &states, method, nx as usize, ny as usize, true);
            k.map_solid_fraction(&states).unwrap();
            assert_eq!(k.count, cpu.count, "{sides} sides: slot counts differ");
            for c in 0..n {
                for s in 0..cpu.count[c] as usize {
                    let j = c * PSC_SLOTS as usize + s;
                    assert_eq!(k.pid[j], cpu.pid[j], "{sides} sides: cell {c} slot {s}");
                    worst = worst.max((k.eps[j] - cpu.eps[j]).abs());
                    cells += 1;
                }
            }
        }
    }
    eprintln!("{cells} cell slots, largest difference {worst:e}");
    assert!(cells > 50_000, "the test must reach many cells");
    assert!(worst < 1e-13, "solid fractions differ by {worst:e}");
}

/// One coupled step (mapping, stream_collide, psc_collide, force reduction)
/// of the kernels against the CPU engine, both operators, periodic and
/// inlet/outlet, both weightings.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn psc_kernels_match_cpu_engine() {
    if !built() {
        return;
    }
    let (nx, ny) = (90, 40);
    let n = (nx * ny) as usize;
    let f = random_f(n, 5);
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
            let mut p = params(nx, ny, collision, bx, BOUNDARY_Y_WALLS, force);
            p.psc_weight = weight;
            p.psc_operator = op;
            let mut placed = disks();
            if bx != BOUNDARY_X_PERIODIC {
                placed[0].0[0] = 6.0;
            }
            let method = SolidFractionMethod::Polygon { sides: 32 };
            let pi = particle_init(p, method, Coupling::TwoWay, &placed);
            let mut states = Vec::new();
            particle_states(&pi.particles, &mut states);
            let periodic = bx == BOUNDARY_X_PERIODIC;
            let mut cpu = CpuEngine::new(EngineInit {
                params: p,
                f: f.clone(),
                particles: Some(pi),
            })
            .unwrap();
            cpu.map_solid_fraction().unwrap();
            cpu.stream_collide(false).unwrap();
            cpu.reduce_particle_forces().unwrap();
            let pc = cpu.particles().unwrap().unwrap();
            let fcpu: Vec<f64> = pc.force.iter().flatten().copied().collect();
            let (tcpu, gcpu) = (pc.torque.clone(), cpu.f().unwrap());
            let run = |prec: usize, fused: bool| -> [f64; 3] {
                if prec == 0 {
                    coupled_kernel_step::<f64>(&p, &f, &states, method, periodic, fused)
                } else {
                    coupled_kernel_step::<f32>(&p, &f, &states, method, periodic, fused)
                }
                .map_or_else(
                    |e| panic!("{e:#}"),
                    |(g, force, torque)| {
                        [
                            rel_l2(&g, &gcpu),
                            rel_l2(&force, &fcpu),
                            rel_l2(&torque, &tcpu),
                        ]
                    },
                )
            };
            // the two kernels, and the fused one (stream_collide_psc)
            for fused in [false, true] {
                let e64 = run(0, fused);
                let e32 = run(1, fused);
                eprintln!(
                    "psc step collision {collision} bx {bx} op {op} fused {fused}: relative L2 (f, force, torque) f64 {}, f32 {}",
                    sci(&e64),
                    sci(&e32)
                );
                assert!(
                    e64[0] < 1e-14 && e64[1] < 1e-11 && e64[2] < 1e-11,
                    "f64 (fused {fused}): {e64:?}"
                );
                assert!(
                    e32[0] < 2e-6 && e32[1] < 1e-3 && e32[2] < 1e-3,
                    "f32 (fused {fused}): {e32:?}"
                );
                worst[0] = worst[0].max(e64[0]);
                worst[1] = worst[1].max(e64[1].max(e64[2]));
                worst[2] = worst[2].max(e32[0]);
                worst[3] = worst[3].max(e32[1].max(e32[2]));
            }
        }
    }
    eprintln!(
        "psc one step worst: f64 (f {:.1e}, forces {:.1e}), f32 (f {:.1e}, forces {:.1e})",
        worst[0], worst[1], worst[2], worst[3]
    );
}

/// f after one coupled step of the kernels, and the per-particle force (2 np)
/// and torque (np).
fn coupled_kernel_step<T: HostReal>(
    p: &LbmParams,
    f: &[f64],
    states: &[ParticleState],
    method: SolidFractionMethod,
    periodic: bool,
    fused: bool,
) -> anyhow::Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let n = (p.nx * p.ny) as usize;
    let mut k = HostPsc::<T>::new(p, states.len(), method, false, periodic)?;
    k.map_solid_fraction(states)?;
    let fs: Vec<T> = store(f);
    let mut g = vec![T::default(); Q * n];
    let (mut rho, mut u) = (vec![T::default(); n], vec![T::default(); 2 * n]);
    if fused {
        k.stream_collide_psc(p, &fs, &mut g, &mut rho, &mut u, states)?;
    } else {
        host::stream_collide(p, &fs, &mut g, &mut rho, &mut u)?;
        k.psc_collide(p, &fs, &mut g, states)?;
    }
    k.reduce_particle_forces();
    let g = unstore::<T>(g.into_iter().map(Into::into).collect());
    Ok((g, k.force.clone(), k.torque.clone()))
}

/// A channel (Zou-He inlet and outlet, walls) run by the kernels for 3000 steps
/// from rest, against the CPU reference: f64 stays at round-off; the f32
/// drift is printed with its size and bounded.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn a_channel_run_of_the_kernels_follows_cpu() {
    if !built() {
        return;
    }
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
    let mut fc = vec![0.0; Q * n];
    for c in 0..n {
        for i in 0..Q {
            fc[i * n + c] = feq(i, 1.0, 0.0, 0.0);
        }
    }
    let mut f64k: Vec<f64> = store(&fc);
    let mut f32k: Vec<f32> = store(&fc);
    let (mut g64, mut g32) = (f64k.clone(), f32k.clone());
    let mut gc = fc.clone();
    let (mut r64, mut u64_) = (vec![0.0f64; n], vec![0.0f64; 2 * n]);
    let (mut r32, mut u32_) = (vec![0.0f32; n], vec![0.0f32; 2 * n]);
    let steps = 3000;
    for s in 0..steps {
        p.write_macro = (s + 1 == steps) as i32;
        fluid::stream_collide(&p, &fc, &mut gc, None);
        host::stream_collide(&p, &f64k, &mut g64, &mut r64, &mut u64_).unwrap();
        host::stream_collide(&p, &f32k, &mut g32, &mut r32, &mut u32_).unwrap();
        std::mem::swap(&mut fc, &mut gc);
        std::mem::swap(&mut f64k, &mut g64);
        std::mem::swap(&mut f32k, &mut g32);
    }
    assert_eq!(
        host::check_stability(&r32, &u32_, [0.5, 2.0]).unwrap(),
        None
    );
    let e64 = rel_l2(&unstore::<f64>(f64k), &fc);
    let f32w = unstore::<f32>(f32k.into_iter().map(Into::into).collect());
    let e32 = rel_l2(&f32w, &fc);
    // velocity at the centre of the outlet half, as the probes read it
    let c = (p.ny as usize / 2) * p.nx as usize + 3 * p.nx as usize / 4;
    let (_, uc, _) = fluid::macroscopic(&p, &std::array::from_fn(|i| fc[i * n + c]));
    let (_, uk, _) = fluid::macroscopic(&p, &std::array::from_fn(|i| f32w[i * n + c]));
    eprintln!(
        "channel 120 x 30, {steps} steps: relative L2 of f, f64 kernels {e64:.1e}, f32 kernels {e32:.1e}; \
         centre u {uc:.7} (CPU) vs {uk:.7} (f32 kernels, {:+.1e} relative)",
        uk / uc - 1.0
    );
    // f64: 3000 steps of round-off at 1e-16 a step, accumulated at worst linearly
    assert!(e64 < 1e-12, "f64 kernels drift from the CPU: {e64:e}");
    // f32: a few ulp (6e-8) a step, damped by the viscous decay of errors;
    // 1e-5 is the card's whole-run tolerance (tests/cuda_parity.rs)
    assert!(e32 < 1e-5, "f32 kernels drift from the CPU: {e32:e}");
}

/// Settling disks under gravity in a box with walls (and a periodic one), with
/// the dashpot, tangential springs and held hydrodynamic forces, as
/// tests/cuda_parity.rs `gpu_dem_matches_cpu_dem`: the DEM kernels, as one
/// block and as a grid of one, against particles::dem::Dem over 200 steps with
/// pair-list rebuilds; then a restart from the CPU's tangential history.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn dem_kernels_match_cpu_dem() {
    if !built() {
        return;
    }
    let (nx, ny) = (64, 48);
    for periodic in [true, false] {
        let bx = if periodic {
            BOUNDARY_X_PERIODIC
        } else {
            BOUNDARY_X_INLET_OUTLET
        };
        let p = params(nx, ny, COLLISION_BGK, bx, BOUNDARY_Y_WALLS, false);
        let pi = settling_disks(p);
        let d = particle_domain(&p, Some(&pi.model));
        for grid in [false, true] {
            let mut cpu = pi.particles.clone();
            let mut dem = Dem::new(pi.dem);
            let mut k = HostDem::new(&pi, &d, grid).unwrap();
            let mut kp = pi.particles.clone();
            let mut worst = 0.0f64;
            for s in 0..200 {
                dem.step_with(&mut cpu, &d, true);
                k.dem_step(true).unwrap();
                if s % 50 == 49 {
                    k.particles_into(&mut kp);
                    worst = worst.max(max_dist(&kp.x, &cpu.x));
                }
            }
            let (hc, hk) = (dem.history(), k.history());
            assert_eq!(
                hc.len(),
                hk.len(),
                "tangential histories of different length"
            );
            let dh = max_abs(&hk, &hc);
            // the kernel's states for the PSC are the positions it stepped
            let st = k.states();
            let ds = (0..cpu.len())
                .map(|i| ((st[i].x - cpu.x[i][0]).abs()).max((st[i].y - cpu.x[i][1]).abs()))
                .fold(0.0, f64::max);
            eprintln!(
                "dem periodic {periodic} grid {grid}: 200 steps, {} rebuilds on the CPU, max position difference \
                 {worst:.1e} cells, states {ds:.1e}, history {} pairs, max difference {dh:.1e}",
                dem.pairs.rebuilds(),
                hc[0]
            );
            assert!(hc[0] > 0.0, "the test must reach tangential contacts");
            assert!(
                worst < 1e-9 && ds < 1e-9 && dh < 1e-9,
                "{worst:e} {ds:e} {dh:e}"
            );

            // restart from the CPU's state and history: 100 more steps on both
            let mut rp = pi.clone();
            rp.particles = cpu.clone();
            rp.dem_history = hc.clone();
            let mut kr = HostDem::new(&rp, &d, grid).unwrap();
            for _ in 0..100 {
                dem.step_with(&mut cpu, &d, true);
                kr.dem_step(true).unwrap();
            }
            kr.particles_into(&mut kp);
            let wr = max_dist(&kp.x, &cpu.x);
            assert!(wr < 1e-9, "after a restart from the history: {wr:e}");
        }
    }
}

/// The one-way drag kernel against drag::drag_forces for the three laws, on
/// random fields, periodic and walled.
#[test]
#[cfg_attr(
    not(psc_lbm_host_kernels),
    ignore = "built without the host-compiled kernels (no C++ compiler found by build.rs: install g++)"
)]
fn drag_kernel_matches_cpu() {
    if !built() {
        return;
    }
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
            let mut pi: ParticleInit =
                particle_init(p, SolidFractionMethod::Exact, Coupling::OneWay, &placed);
            pi.model.drag = law;
            let periodic = bx == BOUNDARY_X_PERIODIC;
            let d = particle_domain(&p, Some(&pi.model));
            let mut cpu = pi.particles.clone();
            drag::drag_forces(&pi.model, &mut cpu, &u, &rho, nx, ny, periodic);
            let mut k = HostDem::new(&pi, &d, false).unwrap();
            k.drag_force(&pi.model, &u, &rho, nx, ny, periodic).unwrap();
            let mut kp = pi.particles.clone();
            k.particles_into(&mut kp);
            let fc: Vec<f64> = cpu.force.iter().flatten().copied().collect();
            let fk: Vec<f64> = kp.force.iter().flatten().copied().collect();
            let e = rel_l2(&fk, &fc);
            assert!(
                e < 1e-14,
                "drag {law:?} periodic {periodic}: relative L2 {e:e}"
            );
            assert!(kp.torque.iter().all(|&t| t == 0.0));
        }
    }
}
