//! The DEM of spheres (particles::dem3) against the analytic spring-dashpot
//! results, its pair list against the brute-force search, and free spheres
//! coupled to the D3Q19 fluid by PSC (cpu::psc3): the momentum of fluid plus
//! spheres conserved to round-off, and a sphere on an axle in shear turning
//! at the fluid's rotation rate.
use psc_lbm::cpu::fluid3::{cells3, stream_collide3, totals3};
use psc_lbm::cpu::psc3::{map_solid_fraction3, psc_collide3, reduce_particle_forces3, PscMap3};
use psc_lbm::lattice3::{feq3, Q3};
use psc_lbm::params::*;
use psc_lbm::particles::dem::dashpot_gamma;
use psc_lbm::particles::dem3::{
    brute_force_contacts3, Dem3, Dem3Params, Domain3, Motion3, Spheres,
};
use psc_lbm::particles::seed::SplitMix64;
use psc_lbm::particles::sphere::SphereFractionMethod;
use std::f64::consts::PI;

/// Uniform in [a, b) from the seeded generator of the placement.
struct Rng(SplitMix64);
impl Rng {
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.0.uniform()
    }
}

fn params(k: f64, e: Option<f64>, kt: f64, mu: f64, substeps: u32) -> Dem3Params {
    Dem3Params {
        stiffness: k,
        restitution: e,
        tangential_stiffness: kt,
        friction: mu,
        wall_velocity: [0.0; 2],
        gravity: [0.0; 3],
        buoyancy: false,
        skin: 0.5,
        substeps,
        walls: true,
    }
}

/// Two equal spheres head-on along a diagonal (the normal along no axis), no
/// friction: the relative normal velocity leaves at -e times its arrival,
/// and the contact lasts t_c = pi / sqrt(k / m_eff - (gamma / 2 m_eff)^2).
/// One sub-step per LBM step and a soft spring, so that a contact lasts about
/// 95 steps and the step counts time it. Tolerances 1 % (as in 2D): the
/// dashpot at the half-step velocity lags by half a step, an error of order
/// zeta omega dt in e (measured, printed: -0.8 % at e = 0.7, -0.6 % at
/// 0.3), and t_c is
/// counted in whole steps.
#[test]
fn head_on_collision_gives_the_restitution_and_the_contact_time() {
    let d = Domain3 {
        n: [40.0, 40.0, 40.0],
        periodic: [true; 3],
    };
    for e in [1.0, 0.7, 0.3] {
        let k = 0.125;
        let mut dem = Dem3::new(params(k, Some(e), 0.0, 0.0, 1));
        let mut s = Spheres::default();
        let n = [1.0, 1.0, 1.0].map(|v: f64| v / 3f64.sqrt());
        let v0 = 0.02;
        s.push(
            [20.0 - 3.5 * n[0], 20.0 - 3.5 * n[1], 20.0 - 3.5 * n[2]],
            n.map(|c| v0 * c),
            3.0,
            2.0,
            Motion3::Free,
        );
        s.push(
            [20.0 + 3.5 * n[0], 20.0 + 3.5 * n[1], 20.0 + 3.5 * n[2]],
            n.map(|c| -v0 * c),
            3.0,
            2.0,
            Motion3::Free,
        );
        let m_eff = 0.5 * s.mass(0);
        let (mut t_on, mut t_off) = (None, None);
        for step in 0..4000 {
            dem.step(&mut s, &d);
            let r = d.separation(s.x[0], s.x[1]);
            let touching = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() < 6.0;
            if touching && t_on.is_none() {
                t_on = Some(step);
            }
            if !touching && t_on.is_some() && t_off.is_none() {
                t_off = Some(step);
                break;
            }
        }
        let vrel: f64 = (0..3).map(|a| (s.v[1][a] - s.v[0][a]) * n[a]).sum();
        let e_measured = vrel / (2.0 * v0);
        let gamma = dashpot_gamma(e, m_eff, k);
        let tc = PI / (k / m_eff - (gamma / (2.0 * m_eff)).powi(2)).sqrt();
        let steps = (t_off.unwrap() - t_on.unwrap()) as f64;
        println!("e {e}: measured {e_measured:.5}, contact {steps} steps against t_c {tc:.2}");
        assert!((e_measured / e - 1.0).abs() < 0.01, "e {e}: {e_measured}");
        assert!((steps / tc - 1.0).abs() < 0.01, "t_c {tc}, {steps} steps");
        // momentum: equal and opposite
        for a in 0..3 {
            assert!((s.v[0][a] + s.v[1][a]).abs() < 1e-15);
        }
    }
}

/// A sphere sliding into the wall y = 0 at an angle, with Coulomb friction
/// mu and a stiff tangential spring: when it slides throughout the contact
/// (v_t > 7/2 mu (1 + e) v_n) the wall takes the tangential impulse
/// mu (1 + e) m v_n, so v_t falls by mu (1 + e) v_n and the spin becomes
/// omega_z = -5/2 mu (1 + e) v_n / r (rolling forward on the wall), the
/// normal velocity leaves at e v_n. Tolerance 1 %: the tangential spring
/// sticks for the first sub-steps (k_t = k, about 2 of 80), and e itself to
/// O(dt^2).
#[test]
fn oblique_wall_impact_in_the_sliding_regime() {
    let d = Domain3 {
        n: [40.0, 40.0, 40.0],
        periodic: [true, false, true],
    };
    let (k, e, mu) = (50.0, 0.8, 0.1);
    let mut dem = Dem3::new(params(k, Some(e), k, mu, 20));
    let mut s = Spheres::default();
    let (vn, vt, r) = (0.01, 0.02, 3.0);
    s.push([20.0, 3.2, 20.0], [vt, -vn, 0.0], r, 2.0, Motion3::Free);
    assert!(vt > 3.5 * mu * (1.0 + e) * vn);
    for _ in 0..400 {
        dem.step(&mut s, &d);
    }
    let dv = mu * (1.0 + e) * vn;
    let expect = ([vt - dv, e * vn, 0.0], -2.5 * dv / r);
    println!(
        "v {:?} omega {:?}; expected v ({:.6}, {:.6}, 0), omega_z {:.6e}",
        s.v[0], s.omega[0], expect.0[0], expect.0[1], expect.1
    );
    assert!((s.v[0][1] / expect.0[1] - 1.0).abs() < 0.01);
    assert!((s.v[0][0] - expect.0[0]).abs() < 0.01 * dv);
    assert!((s.omega[0][2] / expect.1 - 1.0).abs() < 0.01);
    assert!(s.v[0][2].abs() < 1e-15 && s.omega[0][0].abs() < 1e-15 && s.omega[0][1].abs() < 1e-15);
}

/// A dense gas of 300 spheres of two sizes in a periodic box, with friction,
/// over 300 steps: every overlapping pair of the brute-force search is in the
/// pair list at every step (the skin criterion holds), the list is rebuilt
/// now and then, and the total momentum is conserved to round-off (1e-15 of
/// the sum of |m v| per step).
#[test]
fn pair_list_holds_every_contact_and_momentum_is_conserved() {
    let d = Domain3 {
        n: [30.0, 30.0, 30.0],
        periodic: [true; 3],
    };
    let mut rng = Rng(SplitMix64(3));
    let mut s = Spheres::default();
    while s.len() < 300 {
        let r = if s.len() % 2 == 0 { 1.5 } else { 1.0 };
        let x = [
            rng.uniform(0.0, 30.0),
            rng.uniform(0.0, 30.0),
            rng.uniform(0.0, 30.0),
        ];
        let clear = (0..s.len()).all(|q| {
            let m = d.separation(s.x[q], x);
            (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt() > r + s.radius[q]
        });
        if clear {
            let v = [
                rng.uniform(-0.05, 0.05),
                rng.uniform(-0.05, 0.05),
                rng.uniform(-0.05, 0.05),
            ];
            s.push(x, v, r, 1.5, Motion3::Free);
        }
    }
    let mut dem = Dem3::new(params(20.0, Some(0.8), 10.0, 0.3, 10));
    let momentum = |s: &Spheres| -> ([f64; 3], f64) {
        let mut p = [0.0; 3];
        let mut scale = 0.0;
        for q in 0..s.len() {
            for (pa, va) in p.iter_mut().zip(s.v[q]) {
                *pa += s.mass(q) * va;
                scale += (s.mass(q) * va).abs();
            }
        }
        (p, scale)
    };
    let (p0, scale) = momentum(&s);
    let mut contacts = 0;
    for _ in 0..300 {
        dem.step(&mut s, &d);
        let list = dem.pairs.pairs();
        for pr in brute_force_contacts3(&s, &d) {
            assert!(
                list.binary_search(&pr).is_ok(),
                "contact {pr:?} not in the list"
            );
            contacts += 1;
        }
    }
    let (p1, _) = momentum(&s);
    println!(
        "{contacts} contacts seen, {} rebuilds, momentum change {:?}",
        dem.pairs.rebuilds(),
        [p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]]
    );
    assert!(contacts > 100 && dem.pairs.rebuilds() > 2);
    for a in 0..3 {
        assert!((p1[a] - p0[a]).abs() < 1e-15 * scale * 300.0, "axis {a}");
    }
}

/// Free spheres in a periodic fluid box, thrown at each other and spinning,
/// colliding: the total momentum of fluid (sum of c_i f_i) and spheres
/// (sum of m v) stays what it was, to round-off over 300 steps (the PSC
/// exchange is exact per cell and the DEM's contacts cancel in pairs; the
/// force of step n moves the spheres in the DEM step that follows it).
/// Tolerance 1e-12 of the spheres' initial momentum: sums over 19 x 24^3
/// populations. A second run gives the same bits (f and the spheres): the
/// covered cells are redone in parallel but written and summed in the
/// mapping's order.
#[test]
fn free_spheres_in_fluid_conserve_momentum() {
    let (f1, s1) = free_spheres_run(true);
    let (f2, s2) = free_spheres_run(false);
    assert!(
        f1.iter().zip(&f2).all(|(a, b)| a.to_bits() == b.to_bits()),
        "f differs"
    );
    assert_eq!(
        format!("{:?}", (s1.x, s1.v, s1.omega)),
        format!("{:?}", (s2.x, s2.v, s2.omega))
    );
}

/// The run of [`free_spheres_in_fluid_conserve_momentum`], checked when `check`.
fn free_spheres_run(check: bool) -> (Vec<f64>, Spheres) {
    let l = 24;
    let p = LbmParams {
        nx: l,
        ny: l,
        nz: l,
        collision: COLLISION_BGK,
        omega_plus: 1.0 / 0.8,
        omega_minus: 1.0 / 0.8,
        tau: 0.8,
        rho_outlet: 1.0,
        ..Default::default()
    };
    let n = cells3(&p);
    let d = Domain3 {
        n: [l as f64; 3],
        periodic: [true; 3],
    };
    let mut s = Spheres::default();
    s.push(
        [8.8, 12.2, 11.7],
        [0.025, 0.001, 0.0],
        3.5,
        2.0,
        Motion3::Free,
    );
    s.push(
        [15.6, 11.8, 12.4],
        [-0.03, 0.0, 0.002],
        3.0,
        1.5,
        Motion3::Free,
    );
    s.omega[0] = [0.0, 0.0, 2e-3];
    let mut dem = Dem3::new(params(5.0, Some(0.7), 2.0, 0.2, 10));
    let mut f: Vec<f64> = (0..Q3 * n).map(|k| feq3(k / n, 1.0, [0.0; 3])).collect();
    let mut g = f.clone();
    let mut map = PscMap3::new(n);
    let total = |f: &[f64], s: &Spheres| -> [f64; 3] {
        let (_, j) = totals3(f);
        std::array::from_fn(|a| j[a] + (0..s.len()).map(|q| s.mass(q) * s.v[q][a]).sum::<f64>())
    };
    let start = total(&f, &s);
    let scale = s.mass(0) * 0.025;
    let mut touched = false;
    for _ in 0..300 {
        coupled_step(&p, &mut f, &mut g, &mut map, &mut s, &mut dem, &d);
        touched |= dem.contact_force().0[0].iter().any(|&v| v != 0.0);
    }
    let end = total(&f, &s);
    if check {
        println!("momentum start {start:?} end {end:?}; contact {touched}");
        assert!(touched, "the spheres must collide");
        for a in 0..3 {
            assert!(
                (end[a] - start[a]).abs() < 1e-12 * scale,
                "axis {a}: {} against {}",
                end[a],
                start[a]
            );
        }
    }
    (f, s)
}

/// One coupled step: map, stream-collide, the PSC pass, the forces, the DEM.
fn coupled_step(
    p: &LbmParams,
    f: &mut Vec<f64>,
    g: &mut Vec<f64>,
    map: &mut PscMap3,
    s: &mut Spheres,
    dem: &mut Dem3,
    d: &Domain3,
) {
    let states = s.states();
    map_solid_fraction3(map, p, &states, SphereFractionMethod::Plane);
    stream_collide3(p, f, g, None, &[]);
    psc_collide3(p, f, g, map, &states, &[]);
    std::mem::swap(f, g);
    reduce_particle_forces3(map, &mut s.force, &mut s.torque);
    dem.step(s, d);
}

/// A neutrally buoyant sphere on an axle (centre held, free to rotate) at the
/// centre of a plane Couette flow (H = 32, a = 4, walls at -U and +U): it
/// spins up to the torque-free rate, -gamma / 2 in unbounded shear; here
/// 0.994 of it by the interpolation of two prescribed rates
/// (tests/spheres3d.rs, the walls' share). Tolerance 1.5 %, as there; the
/// other components stay at round-off.
#[test]
fn sphere_on_an_axle_in_shear_turns_with_the_fluid() {
    let h = 32;
    let uw = 1e-3;
    let p = LbmParams {
        nx: h,
        ny: h,
        nz: h,
        collision: COLLISION_BGK,
        boundary_y: BOUNDARY_Y_WALLS,
        u_wall_bottom: -uw,
        u_wall_top: uw,
        omega_plus: 1.0,
        omega_minus: 1.0,
        tau: 1.0,
        rho_outlet: 1.0,
        ..Default::default()
    };
    let gamma = 2.0 * uw / h as f64;
    let n = cells3(&p);
    let nx = h as usize;
    let mut f = vec![0.0; Q3 * n];
    for c in 0..n {
        let y = (c / nx) % nx;
        let ux = -uw + gamma * (y as f64 + 0.5);
        for i in 0..Q3 {
            f[i * n + c] = feq3(i, 1.0, [ux, 0.0, 0.0]);
        }
    }
    let mut g = f.clone();
    let d = Domain3 {
        n: [h as f64; 3],
        periodic: [true, false, true],
    };
    let mut s = Spheres::default();
    let half = h as f64 / 2.0;
    s.push([half; 3], [0.0; 3], 4.0, 1.0, Motion3::Rotating);
    let mut dem = Dem3::new(params(1.0, None, 0.0, 0.0, 1));
    let mut map = PscMap3::new(n);
    let mut last = 0.0;
    for chunk in 0..40 {
        for _ in 0..100 {
            coupled_step(&p, &mut f, &mut g, &mut map, &mut s, &mut dem, &d);
        }
        let now = s.omega[0][2];
        if chunk > 3 && (now - last).abs() < 1e-5 * now.abs() {
            break;
        }
        last = now;
    }
    let rate = s.omega[0][2] / (-gamma / 2.0);
    println!("omega {:?}: omega_z / (-gamma / 2) = {rate:.4}", s.omega[0]);
    assert!((rate - 1.0).abs() < 0.015, "rate {rate}");
    assert!(s.omega[0][0].abs() < 1e-6 * gamma && s.omega[0][1].abs() < 1e-6 * gamma);
    assert_eq!(s.x[0], [half; 3]);
}

/// A free sphere settling through a periodic box (one sphere per box: a
/// simple cubic array falling as one) at c = 0.027, the box held still by a
/// uniform body force G = -W / L^3 on every cell (the mean pressure gradient
/// that carries the suspension's net weight W = (rho_p - 1) V g; total
/// momentum stays zero). Stokes flow being Galilean invariant, the steady
/// settling velocity relative to the fluid's flux is the fixed array's:
/// W = 6 pi mu a K U with K = 2.008 (Zick & Homsy 1982), U the flux per
/// area through the plane midway between the images less the sphere's
/// velocity. Tolerance 10 %: the PSC radius at a = 4.5 cells, as for the
/// fixed array at the same size (-8.3 %, tests/spheres3d.rs); measured
/// (printed) -8.3 % too.
#[test]
fn settling_array_falls_at_the_zick_homsy_velocity() {
    let l = 24;
    let tau = 1.0;
    let mu = (tau - 0.5) / 3.0;
    let c = 0.027;
    let a = l as f64 * (3.0 * c / (4.0 * PI)).cbrt();
    let (rho_p, gx) = (2.0, -2e-6);
    let volume = 4.0 / 3.0 * PI * a.powi(3);
    let w = (rho_p - 1.0) * volume * gx;
    let n = (l * l * l) as usize;
    let p = LbmParams {
        nx: l,
        ny: l,
        nz: l,
        collision: COLLISION_BGK,
        omega_plus: 1.0 / tau,
        omega_minus: 1.0 / tau,
        tau,
        rho_outlet: 1.0,
        force_x: -w / n as f64,
        ..Default::default()
    };
    let d = Domain3 {
        n: [l as f64; 3],
        periodic: [true; 3],
    };
    let mut s = Spheres::default();
    s.push([12.3, 12.1, 11.8], [0.0; 3], a, rho_p, Motion3::Free);
    let mut prm = params(1.0, None, 0.0, 0.0, 1);
    prm.gravity = [gx, 0.0, 0.0];
    prm.buoyancy = true;
    let mut dem = Dem3::new(prm);
    let mut f: Vec<f64> = (0..Q3 * n).map(|k| feq3(k / n, 1.0, [0.0; 3])).collect();
    let mut g = f.clone();
    let mut map = PscMap3::new(n);
    let mut last = 0.0;
    for chunk in 0..100 {
        for _ in 0..200 {
            coupled_step(&p, &mut f, &mut g, &mut map, &mut s, &mut dem, &d);
        }
        let now = s.v[0][0];
        if chunk > 3 && (now - last).abs() < 1e-4 * now.abs() {
            break;
        }
        last = now;
    }
    // the fluid's velocity at the plane midway between the images: one more
    // step with the macroscopic output (Guo-shifted u)
    let (mut rho, mut u) = (vec![0.0; n], vec![0.0; 3 * n]);
    let mut p_out = p;
    p_out.write_macro = 1;
    stream_collide3(
        &p_out,
        &f,
        &mut g,
        Some(psc_lbm::cpu::fluid3::Macro3 {
            rho: &mut rho,
            u: &mut u,
        }),
        &[],
    );
    let lu = l as usize;
    let xm = ((s.x[0][0] + l as f64 / 2.0).floor() as usize) % lu;
    let flux: f64 = (0..lu * lu).map(|r| u[3 * (r * lu + xm)]).sum::<f64>() / (lu * lu) as f64;
    let us = flux - s.v[0][0];
    let k = w.abs() / (6.0 * PI * mu * a * us.abs());
    println!(
        "sphere velocity {:?}, plane flux {flux:.4e}, K {k:.4} against 2.008 ({:+.4})",
        s.v[0],
        k / 2.008 - 1.0
    );
    assert!(us > 0.0, "the fluid passes the falling sphere upwards");
    assert!((k / 2.008 - 1.0).abs() < 0.10, "K {k}");
    assert!(s.v[0][1].abs() < 1e-3 * s.v[0][0].abs() && s.v[0][2].abs() < 1e-3 * s.v[0][0].abs());
}

/// One-way coupling: a sphere released from rest under gravity in fluid at
/// rest (the frozen field u = 0, rho = 1), Stokes' law. The drag of step n is
/// held over the DEM step, so the velocity follows the discrete exponential
/// v_n = v_t (1 - (1 - 1/T)^n), T = m / (6 pi mu a), to the terminal velocity
/// v_t = (rho_p - 1) V g / (6 pi mu a) (buoyancy on). Tolerance 1e-12 of v_t:
/// round-off over 400 steps.
#[test]
fn one_way_sphere_falls_to_the_stokes_velocity() {
    use psc_lbm::case::DragLaw;
    use psc_lbm::particles::drag::drag_forces3;
    let dims = [16, 16, 16];
    let n = 16 * 16 * 16;
    let (u, rho) = (vec![0.0; 3 * n], vec![1.0; n]);
    let nu = 1.0 / 6.0;
    let (a, rho_p, g) = (2.0, 3.0, 1e-6);
    let mut s = Spheres::default();
    s.push([8.0, 8.0, 8.0], [0.0; 3], a, rho_p, Motion3::Free);
    let mut prm = params(1.0, None, 0.0, 0.0, 4);
    prm.gravity = [0.0, 0.0, -g];
    prm.buoyancy = true;
    let mut dem = Dem3::new(prm);
    let d = Domain3 {
        n: [16.0; 3],
        periodic: [true; 3],
    };
    let six = 6.0 * PI * nu * a;
    let vt = -(rho_p - 1.0) * 4.0 / 3.0 * PI * a.powi(3) * g / six;
    let tau = s.mass(0) / six;
    for step in 1..=400 {
        drag_forces3(DragLaw::Stokes, 0.0, nu, &mut s, &u, &rho, dims, [true; 3]);
        dem.step(&mut s, &d);
        let want = vt * (1.0 - (1.0 - 1.0 / tau).powi(step));
        assert!(
            (s.v[0][2] - want).abs() < 1e-12 * vt.abs(),
            "step {step}: {} against {want}",
            s.v[0][2]
        );
    }
    println!(
        "T = {tau:.1} steps; v after 400 steps {:.6e}, terminal {vt:.6e}",
        s.v[0][2]
    );
    assert!((s.v[0][2] / vt - 1.0).abs() < 1e-6);
}
