//! Acceptance item 2: the Schaefer & Turek (1996) benchmark 2D-1 with the
//! cylinder as a fixed PSC particle (the benchmark, the driver and the
//! tolerances: tests/particles_common/cylinder.rs).

mod particles_common;
use particles_common::cylinder::{drag, report, CD_REF};
use particles_common::{cylinder, Backend};

#[test]
fn fixed_cylinder_drag_at_10_cells_per_diameter() {
    cylinder::fixed_cylinder_drag_at_10_cells_per_diameter(Backend::Cpu);
}

#[test]
#[ignore = "long: resolutions 10, 20 and 40 cells per diameter (to 96k steps on 880 x 164), ~4 min on 2 cores"]
fn fixed_cylinder_drag_converges_within_3_percent_at_40_cells() {
    let mut errs = Vec::new();
    for n in [10, 20, 40] {
        let r = drag(n, Backend::Cpu);
        report(n, &r);
        assert!(r.change < 2e-4, "N = {n} not steady: {:e}", r.change);
        errs.push((n, r.cd / CD_REF - 1.0));
    }
    for w in errs.windows(2) {
        eprintln!(
            "observed order between N = {} and {}: {:.2}",
            w[0].0,
            w[1].0,
            (w[0].1 / w[1].1).abs().log2()
        );
    }
    // Acceptance: within 3 % at 40 cells per diameter (the benchmark's own
    // spread is 5.57-5.59, 0.4 %; PSC's smeared boundary is first to second
    // order in dx, so 3 % at N = 40 is the bound, not a tight one).
    let (_, e40) = errs[2];
    assert!(
        e40.abs() < 0.03,
        "C_D error at N = 40: {:.2} %",
        100.0 * e40
    );
    assert!(errs[0].1.abs() > errs[1].1.abs() && errs[1].1.abs() > e40.abs());
}

/// C_D against tau for BGK and TRT and both PSC weightings at D = 20 cells
/// (docs/VALIDATION.md section 5.9). The benchmark's Re = 20 ties the
/// lattice velocity to tau (u_mean = Re nu / D), so tau above 0.8 would pass
/// the Mach limit at this resolution, and tau and Mach change together here:
/// Mach 0.043, 0.13 and 0.26 at tau 0.55, 0.65 and 0.8.
#[test]
#[ignore = "long: 12 runs at 440 x 82 cells (to 72 000 steps), ~5 min on 2 cores"]
fn fixed_cylinder_drag_with_tau_collision_and_weighting() {
    use psc_lbm::case::{Collision, PscWeight};
    let n = 20;
    let mut rows = Vec::new();
    for tau in [0.55, 0.65, 0.8] {
        let mut row = format!("| {tau} |");
        for collision in [Collision::Bgk, Collision::Trt] {
            for weight in [PscWeight::Noble, PscWeight::Eps] {
                let mut case = cylinder::case(n);
                case.numerical.lattice_velocity = None;
                case.numerical.tau = Some(tau);
                case.numerical.collision = collision;
                case.particles.as_mut().unwrap().psc_weight = weight;
                let r = cylinder::drag_of(case, Backend::Cpu);
                eprint!("tau {tau}, {collision:?}, {weight:?}: ");
                report(n, &r);
                assert!(r.change < 2e-4, "not steady: {:e}", r.change);
                row += &format!(" {:.4} ({:+.2} %) |", r.cd, 100.0 * (r.cd / CD_REF - 1.0));
            }
        }
        rows.push(row);
    }
    eprintln!("| tau | BGK noble | BGK eps | TRT noble | TRT eps |");
    eprintln!("{}", rows.join("\n"));
}

/// Windows of 20 D / U_mean: (mean C_D, standard deviation of the per-step C_D
/// over the mean) of each of `windows` windows, with an absorbing layer of
/// `layer` cells in front of the outlet.
fn drag_windows(layer: usize, windows: usize) -> Vec<(f64, f64)> {
    use particles_common::Sim;
    let mut case = cylinder::case(10);
    case.numerical.absorbing_layer = layer;
    let mut sim = Sim::on(Backend::Cpu, case, |_| {});
    let um = sim.units.u_mean_lb;
    let d = 2.0 * sim.particles().radius[0];
    let window = (20.0 * d / um).round() as u64;
    (0..windows)
        .map(|_| {
            let v: Vec<f64> = (0..window)
                .map(|k| {
                    sim.step(k + 1 == window);
                    2.0 * sim.particles().force[0][0] / (um * um * d)
                })
                .collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
            (m, var.sqrt() / m)
        })
        .collect()
}

/// The absorbing layer (docs/DESIGN.md) on the benchmark at 10 cells per
/// diameter: without it the start rings between inlet and outlet, and the
/// per-step C_D still scatters by 1.1e-3 of itself in the fourth window of
/// 20 D / U (steps 6000-8000) and by 6e-5 in the eighth; with a layer of 20
/// cells (a ninth of the channel) the scatter is 7e-7 in the fourth window
/// (measured). The settled C_D moves by 1.3e-4 (measured: 6.0403 with the
/// layer after four windows, 6.0395 without it after eight). Asserted: the
/// fourth window's scatter below 1e-5 with the layer and above 3e-4 without,
/// and the two C_D within 1e-3 of each other (the layer's reference is the
/// developed channel downstream, which the wake of a Re 20 cylinder has
/// almost reached 1.6 m downstream).
#[test]
fn an_absorbing_layer_settles_the_drag_without_moving_it() {
    let without = drag_windows(0, 8);
    let with = drag_windows(20, 4);
    let show = |v: &[(f64, f64)]| {
        v.iter()
            .map(|(m, s)| format!("{m:.5} ({s:.1e})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    eprintln!("C_D per window (scatter), no layer: {}", show(&without));
    eprintln!(
        "C_D per window (scatter), layer of 20 cells: {}",
        show(&with)
    );
    assert!(with[3].1 < 1e-5, "with the layer: scatter {:e}", with[3].1);
    assert!(without[3].1 > 3e-4, "without: scatter {:e}", without[3].1);
    let change = with[3].0 / without[7].0 - 1.0;
    assert!(change.abs() < 1e-3, "C_D moved by {change:e}");
}
