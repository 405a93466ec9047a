//! Drag of a periodic square array of fixed cylinders in Stokes flow
//! (cases/validation/cylinder_array.toml) against Sangani & Acrivos (1982),
//! and how the drag of a PSC disk depends on tau, the collision operator and
//! the weighting B(eps) (docs/VALIDATION.md section 5.9).
//!
//! Reference: A. S. Sangani, A. Acrivos, Int. J. Multiphase Flow 8 (1982)
//! 193-206, square arrays: K = F / (mu U), F the force per cylinder and unit
//! length, U the mean velocity over the unit cell (the superficial velocity,
//! volume flux per unit area). Their Table 1 gives K = 24.83 at the area
//! fraction c = 0.1; their small-c series
//! K = 4 pi / (-ln(c)/2 - 0.738 + c - 0.887 c^2 + 2.038 c^3) gives 24.81 at
//! c = 0.1 (0.07 % below the table) and 15.554 at c = 0.05 (table 15.56), and
//! is the reference of the dilute array (c = 0.01), where its next term,
//! O(c^4), is below 1e-6 of K.
//!
//! Measurement, in lattice units: a body force F per cell drives the fully
//! periodic box of N = L^2 cells. In the steady state the fluid's momentum no
//! longer changes, so the force on the disk (the PSC momentum exchange plus
//! B_s F on its solid part, docs/DESIGN.md) is F N; the tests check this
//! balance. U is the x momentum of the post-collision populations over the
//! fluid's mass, sum c_x f* / sum f*: the volume flux through a
//! cross-section per step, averaged along x (in the steady state the
//! populations before and after collision carry the same momentum). So
//! K = F_p / (rho nu U). A disk with too little drag acts as a smaller disk:
//! the effective radius a_eff is the radius whose reference K is the measured
//! one (the reference curve inverted; the shift a_eff - a is in cells).
//!
//! Steady state: the flow settles on the time scale k / nu of the array's
//! permeability k = L^2 / K. The run goes in windows of L^2 / (40 nu) steps
//! (a fraction of that time) until U changes by less than 1e-8 over a
//! window; what remains to come is of the same order. Halving the body force
//! (Re 0.02 -> 0.01) moves K by 1.3e-6: the flow is Stokes flow.

mod particles_common;
use particles_common::Sim;
use psc_lbm::case::{Case, Collision, FractionMethod, PscWeight};
use std::f64::consts::PI;
use std::time::Instant;

const CASE: &str = include_str!("../cases/validation/cylinder_array.toml");

/// Sangani & Acrivos (1982), Table 1, square array: K = F / (mu U) at c = 0.1.
const K_TABLE_C01: f64 = 24.83;

/// Sangani & Acrivos's small-c series for the square array.
fn k_series(c: f64) -> f64 {
    4.0 * PI / (-0.5 * c.ln() - 0.738 + c - 0.887 * c * c + 2.038 * c * c * c)
}

/// The reference K at area fraction `c`: the table value near c = 0.1 (moved
/// to `c` along the series), the series alone for c <= 0.02.
fn k_reference(c: f64) -> f64 {
    if (c - 0.1).abs() < 1e-3 {
        K_TABLE_C01 * k_series(c) / k_series(0.1)
    } else {
        assert!(c <= 0.02, "no reference at c = {c}");
        k_series(c)
    }
}

/// The area fraction whose reference K is `k`, on the curve through the
/// reference at `c0` (the series scaled to it; bisection in ln c, the series
/// rises monotonically up to c = 0.3).
fn c_of_k(k: f64, c0: f64) -> f64 {
    let scale = k_reference(c0) / k_series(c0);
    let (mut lo, mut hi) = (1e-9f64.ln(), 0.3f64.ln());
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if scale * k_series(mid.exp()) < k {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

/// What a run varies: the lattice (box L cells, disk D cells), tau, the
/// collision operator, the PSC weighting, the solid-fraction method, and the
/// disk's centre offset from the box's middle node (cells).
#[derive(Debug, Clone, Copy)]
struct Setup {
    l: usize,
    d: f64,
    tau: f64,
    collision: Collision,
    weight: PscWeight,
    method: FractionMethod,
    offset: [f64; 2],
}

/// The file's array (c = 0.1) at `l` cells across, with `tau`, `collision`
/// and `weight`, exact fractions, the disk on the middle node.
fn array(l: usize, tau: f64, collision: Collision, weight: PscWeight) -> Setup {
    let case = Case::parse(CASE).unwrap();
    let d = case.particles.as_ref().unwrap().diameter / case.physical.width * l as f64;
    Setup {
        l,
        d,
        tau,
        collision,
        weight,
        method: FractionMethod::Exact,
        offset: [0.0, 0.0],
    }
}

/// The dilute array of the paper's numerics: a disk of 5 cells in a box of 44
/// (c = 0.0101), polygon of 32 sides, BGK at tau 2.15, `weight`.
fn paper(weight: PscWeight) -> Setup {
    Setup {
        l: 44,
        d: 5.0,
        tau: 2.15,
        collision: Collision::Bgk,
        weight,
        method: FractionMethod::Polygon,
        offset: [0.0, 0.0],
    }
}

/// The case of a setup: the file's SI disk in a box L / D times as wide, the
/// body force scaled by (L_file / L)^2 (the same force per cylinder: a more
/// dilute array flows faster, its K being smaller, Re 0.08 at c = 0.01).
fn case_of(s: &Setup) -> Case {
    let mut case = Case::parse(CASE).unwrap();
    let l0 = case.physical.width;
    let spec = case.particles.as_mut().unwrap();
    let dx = spec.diameter / s.d;
    let l = s.l as f64 * dx;
    spec.fraction_method = s.method;
    spec.psc_weight = s.weight;
    spec.placed[0].x = vec![
        (0.5 * s.l as f64 + s.offset[0]) * dx,
        (0.5 * s.l as f64 + s.offset[1]) * dx,
    ];
    case.physical.width = l;
    case.physical.length = l;
    case.numerical.cells_across = s.l;
    case.numerical.tau = Some(s.tau);
    case.numerical.collision = s.collision;
    let g = case.numerical.body_force.unwrap();
    let scale = (l0 / l).powi(2);
    case.numerical.body_force = Some(vec![g[0] * scale, g[1] * scale]);
    case
}

/// One steady state and its drag.
#[derive(Debug, Clone, Copy)]
struct Drag {
    c: f64,
    k: f64,
    k_ref: f64,
    /// K / K_ref - 1.
    err: f64,
    /// a_eff - a (cells).
    da: f64,
    /// F_p / (F N): 1 in the steady state.
    balance: f64,
    re: f64,
    steps: u64,
    change: f64,
}

fn measure(s: &Setup) -> Drag {
    let mut sim = Sim::new(case_of(s));
    let p = sim.params();
    let n = (p.nx * p.ny) as f64;
    let nu = sim.units.nu_lb;
    let a = sim.particles().radius[0];
    let c = PI * a * a / n;
    let window = ((n / (40.0 * nu)).round() as u64).max(50);
    let (mut prev, mut change, mut u) = (f64::NAN, f64::INFINITY, 0.0);
    while sim.steps < 400 * window {
        sim.run(window);
        let (mass, j) = sim.fluid_moments();
        u = j[0] / mass;
        change = ((u - prev) / u).abs();
        if change < 1e-8 {
            break;
        }
        prev = u;
    }
    let fp = sim.particles().force[0][0];
    let rho = sim.fluid_moments().0 / n;
    let k = fp / (rho * nu * u);
    let k_ref = k_reference(c);
    Drag {
        c,
        k,
        k_ref,
        err: k / k_ref - 1.0,
        da: (c_of_k(k, c) * n / PI).sqrt() - a,
        balance: fp / (p.force_x * n),
        re: u * 2.0 * a / nu,
        steps: sim.steps,
        change,
    }
}

fn label(s: &Setup) -> String {
    let c = match s.collision {
        Collision::Bgk => "BGK",
        Collision::Trt => "TRT",
    };
    let w = match s.weight {
        PscWeight::Noble => "noble",
        PscWeight::Eps => "eps",
    };
    format!("{c} tau {} {w} {:?}", s.tau, s.method).to_lowercase()
}

/// Runs a setup to its steady state, prints it, checks steadiness and the
/// force balance.
fn run(s: Setup) -> Drag {
    let r = measure(&s);
    eprintln!(
        "array L = {} D = {:.2} c = {:.5}, {}, offset {:?}: K = {:.4} (ref {:.4}), error {:+.3} %, a_eff - a = {:+.3} cells; F_p / (F N) = {:.8}, Re {:.4}, {} steps",
        s.l,
        s.d,
        r.c,
        label(&s),
        s.offset,
        r.k,
        r.k_ref,
        100.0 * r.err,
        r.da,
        r.balance,
        r.re,
        r.steps
    );
    assert!(r.change < 1e-8, "not steady: U changes by {:e}", r.change);
    // steady: the fluid's momentum no longer changes, the disk takes F N; the
    // 1e-8 left in U bounds what is left in the balance
    assert!(
        (r.balance - 1.0).abs() < 1e-6,
        "F_p / (F N) = {}",
        r.balance
    );
    // Stokes flow (the dilute array flows 3 times faster than the dense one)
    assert!(r.re < 0.1, "Re = {}", r.re);
    r
}

/// The CI test, part 1: TRT at tau = 1, 20 cells per diameter, c = 0.1
/// (56 x 56 cells, 19 270 steps): K within 2 % of Sangani & Acrivos
/// (measured -1.32 %).
///
/// Why 2 %: the error is the PSC boundary's discretisation error, second
/// order in resolution (-17.4, -4.91, -1.32, -0.34 % at D = 5, 10, 20, 40:
/// `array_drag_with_resolution`); the reference itself is known to better
/// than 0.1 % (table against series). A wrong force or flux is off by far
/// more: without the body force on its solid part, B_s F, the disk would
/// take only the fluid's share (1 - c) F N, 10 % low.
#[test]
fn array_drag_with_trt_at_tau_1_matches_sangani_acrivos() {
    let r = run(array(56, 1.0, Collision::Trt, PscWeight::Noble));
    assert!(r.err.abs() < 0.02, "K error {:+.3} %", 100.0 * r.err);
}

/// The CI test, part 2: BGK at the paper's tau = 2.15, same array: the PSC
/// disk acts smaller, K is 7.33 % low with Noble & Torczynski's weighting and
/// 6.33 % low with B = eps (measured). The bands, +-0.3 points around the
/// measured values, hold what may legitimately move them (the steady-state
/// criterion and round-off: 1e-6 of K) many times over and catch a change of
/// the PSC operator, the weighting (1 point apart here) or the BGK
/// collision; the ordering says that at this tau B = eps is the less wrong
/// weighting (docs/VALIDATION.md section 5.9).
#[test]
fn bgk_at_the_papers_tau_makes_the_psc_disk_act_smaller() {
    let noble = run(array(56, 2.15, Collision::Bgk, PscWeight::Noble));
    let eps = run(array(56, 2.15, Collision::Bgk, PscWeight::Eps));
    assert!(
        (noble.err + 0.0733).abs() < 0.003,
        "noble: K error {:+.3} %",
        100.0 * noble.err
    );
    assert!(
        (eps.err + 0.0633).abs() < 0.003,
        "eps: K error {:+.3} %",
        100.0 * eps.err
    );
    assert!(noble.da < eps.da && eps.da < -0.3);
}

/// The CI test, part 3: the paper's own numerics on a single, dilute disk:
/// D = 5 cells, polygon of 32 sides, BGK at tau 2.15, c = 0.0101 (44 x 44
/// cells, 10 032 steps). Its drag is 22.2 % below Sangani & Acrivos's series
/// with the Noble & Torczynski weighting (19.8 % with B = eps): the disk acts
/// as one of 3.2 cells (3.4) instead of 5. Band +-0.5 points around the
/// measured values: the disk's position in the cell moves them by up to
/// 0.5 points (`paper_numerics_with_position`), here the position is fixed
/// (on a node) and the band catches a change of the operator or weighting.
#[test]
fn papers_numerics_underestimate_a_single_disks_drag() {
    let noble = run(paper(PscWeight::Noble));
    let eps = run(paper(PscWeight::Eps));
    assert!(
        (noble.err + 0.222).abs() < 0.005,
        "noble: K error {:+.3} %",
        100.0 * noble.err
    );
    assert!(
        (eps.err + 0.198).abs() < 0.005,
        "eps: K error {:+.3} %",
        100.0 * eps.err
    );
}

/// The table of docs/VALIDATION.md section 5.9: K error against tau
/// for BGK and TRT, each weighting, at D = 20 (c = 0.1, exact fractions) and
/// with the paper's numerics (D = 5, c = 0.0101, polygon of 32 sides).
#[test]
#[ignore = "long: 40 runs to steady state (to 100 000 steps on 56 x 56), ~3 min on 2 cores"]
fn array_drag_with_tau_collision_and_weighting() {
    let t0 = Instant::now();
    let taus = [0.6, 0.8, 1.0, 1.5, 2.15];
    let options = [
        (Collision::Bgk, PscWeight::Noble),
        (Collision::Bgk, PscWeight::Eps),
        (Collision::Trt, PscWeight::Noble),
        (Collision::Trt, PscWeight::Eps),
    ];
    let mut rows = Vec::new();
    for &tau in &taus {
        let mut row = format!("| {tau} |");
        for &(collision, weight) in &options {
            let r = run(array(56, tau, collision, weight));
            row += &format!(" {:+.2} ({:+.3}) |", 100.0 * r.err, r.da);
        }
        for &(collision, weight) in &options {
            let mut s = paper(weight);
            s.tau = tau;
            s.collision = collision;
            let r = run(s);
            row += &format!(" {:+.1} ({:+.2}) |", 100.0 * r.err, r.da);
        }
        rows.push(row);
    }
    eprintln!("| tau | D = 20: BGK noble | BGK eps | TRT noble | TRT eps | D = 5: BGK noble | BGK eps | TRT noble | TRT eps |");
    eprintln!("{}", rows.join("\n"));
    eprintln!("{:.0} s", t0.elapsed().as_secs_f64());
}

/// Resolution: TRT at tau 1 and BGK at tau 2.15, both weightings, D = 5, 10,
/// 20, 40 at c = 0.1 (exact fractions); the dilute array (c = 0.0101) at
/// D = 5 and 10, and with BGK at tau 2.15 also at D = 20.
#[test]
#[ignore = "long: 21 runs, to 112 x 112 and 176 x 176 cells, ~3.5 min on 2 cores"]
fn array_drag_with_resolution() {
    let t0 = Instant::now();
    for (collision, tau) in [(Collision::Trt, 1.0), (Collision::Bgk, 2.15)] {
        for weight in [PscWeight::Noble, PscWeight::Eps] {
            let mut errs = Vec::new();
            for l in [14, 28, 56, 112] {
                errs.push(run(array(l, tau, collision, weight)).err);
            }
            let order: Vec<String> = errs
                .windows(2)
                .map(|w| format!("{:.2}", (w[0] / w[1]).abs().log2()))
                .collect();
            eprintln!("  observed order: {}", order.join(", "));
        }
    }
    for (collision, tau, sizes) in [
        (Collision::Trt, 1.0, &[1usize, 2][..]),
        (Collision::Bgk, 2.15, &[1, 2, 4][..]),
    ] {
        for &m in sizes {
            let mut s = paper(PscWeight::Noble);
            s.collision = collision;
            s.tau = tau;
            s.method = FractionMethod::Exact;
            s.l *= m;
            s.d *= m as f64;
            run(s);
        }
    }
    eprintln!("{:.0} s", t0.elapsed().as_secs_f64());
}

/// The paper's numerics (D = 5, c = 0.0101, BGK, tau 2.15) with the disk's
/// centre on a node, a quarter and half a cell off in x, and off in both:
/// polygon and exact fractions, both weightings.
#[test]
#[ignore = "long: 20 runs on 44 x 44 cells, ~20 s on 2 cores"]
fn paper_numerics_with_position() {
    for method in [FractionMethod::Polygon, FractionMethod::Exact] {
        for weight in [PscWeight::Noble, PscWeight::Eps] {
            let errs: Vec<f64> = [
                [0.0, 0.0],
                [0.25, 0.0],
                [0.5, 0.0],
                [0.25, 0.25],
                [0.5, 0.5],
            ]
            .iter()
            .map(|&offset| {
                let mut s = paper(weight);
                s.method = method;
                s.offset = offset;
                run(s).err
            })
            .collect();
            let lo = errs.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = errs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let mean = errs.iter().sum::<f64>() / errs.len() as f64;
            eprintln!(
                "  {method:?} {weight:?}: mean {:+.2} %, {:+.2} .. {:+.2} %",
                100.0 * mean,
                100.0 * lo,
                100.0 * hi
            );
        }
    }
}
