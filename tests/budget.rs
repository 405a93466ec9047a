//! The x-momentum budget (`output.budget_every`, budget.csv; src/probes.rs).
//!
//! 1. It closes: with a row every step, the change of fluid plus particle
//!    momentum from one row to the next equals the sources: inlet, outlet and
//!    walls of the earlier row (they act in the next pull), layer, body force,
//!    held particles and contacts of the later row. In a channel that has all
//!    of them: a parabolic inlet, a pressure outlet, no-slip walls, an
//!    absorbing layer, gravity in x and y, and four-way particles heavier than
//!    the fluid, either twelve at random recycled from the outlet to the inlet,
//!    or a fixed one and a free one sliding on the bottom wall. Each term comes
//!    from a different part of the step (the pull's boundaries, the layer's
//!    result, the DEM's velocity change), so this checks each of them and the
//!    step: the identity is exact in exact arithmetic. Tolerance 1e-9 of the
//!    largest term per step (round-off of sums over 3000 cells and of the
//!    CSV's shortest round-trip decimals; measured 7e-12). Each run must
//!    exercise the terms it names (asserted).
//! 2. It reads right: in the settled Poiseuille channel without particles
//!    (with a layer, which gives almost nothing: 0.15 % of the walls) the
//!    inlet, the outlet and the layer together put in what the walls take (to
//!    1e-6 of it: the flow is steady; measured 8e-15), and that is the
//!    pressure drop between x = 1 and x = nx - 2 plus the gain of momentum
//!    flux between them, to 4 %: the sections span 61 of the 64 cells the
//!    walls line, 4.7 % less wall, less the end columns' own pressure
//!    corrections (measured 2.9 %).

mod run_common;
use run_common::{columns, out_dir, run};
use std::collections::HashMap;

/// A channel with a parabolic inlet, a pressure outlet, no-slip walls, an
/// absorbing layer and gravity (x and y) on heavy four-way particles.
fn channel(particles: &str) -> String {
    format!(
        r#"
[physical]
width = 1.0e-3
length = 3.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 20.0
gravity = [2000.0, -20000.0]
[numerical]
cells_across = 32
lattice_velocity = 0.05
collision = "bgk"
absorbing_layer = 16
steps = 400
[particles]
coupling = "four-way"
diameter = 0.2e-3
density = 4.0
substeps = 4
stiffness_lattice = 200.0
tangential_ratio = 0.5
insert_after = 20
{particles}
[output]
budget_every = 1
"#
    )
}

/// Checks the step-by-step closure of `budget.csv` (module doc, 1) and that
/// each term of `terms` acted (a mean size of at least 1e-3 of the walls');
/// returns the columns of across.csv.
fn closes(name: &str, particles: &str, terms: &[&str]) -> HashMap<String, Vec<f64>> {
    let out = out_dir(name);
    run(&channel(particles), &out, None, None);
    let c = columns(&out.join("budget.csv"));
    let col = |n: &str| &c[n];
    let (pf, pp) = (col("fluid_momentum_pa_s"), col("particle_momentum_pa_s"));
    let t = col("time_s");
    let rows = t.len();
    assert_eq!(rows, 400);
    let dt = t[1] - t[0];
    let (mut worst, mut scale_max): (f64, f64) = (0.0, 0.0);
    let mut used: HashMap<&str, f64> = HashMap::new();
    for r in 0..rows - 1 {
        let s = r + 1;
        if col("step")[s] == 21.0 {
            continue; // the insertion brings the particles' momentum in
        }
        let lhs = (pf[s] + pp[s] - pf[r] - pp[r]) / dt;
        let early = col("inlet_pa")[r] + col("outlet_pa")[r] - col("walls_pa")[r];
        let late =
            col("layer_pa")[s] + col("body_pa")[s] - col("held_pa")[s] + col("contacts_pa")[s];
        let scale = ["walls_pa", "hydrodynamic_pa", "layer_pa", "contacts_pa"]
            .iter()
            .map(|n| col(n)[r].abs())
            .fold(0.0, f64::max);
        worst = worst.max((lhs - early - late).abs() / scale);
        scale_max = scale_max.max(scale);
        for n in terms {
            *used.entry(n).or_default() += col(n)[s].abs() / rows as f64;
        }
    }
    eprintln!("{name}: worst closure error {worst:.2e} of the largest term (up to {scale_max:.3e} Pa); mean |term|: {used:?}");
    let walls = col("walls_pa").iter().map(|w| w.abs()).sum::<f64>() / rows as f64;
    for (n, v) in &used {
        assert!(
            *v > 1e-3 * walls,
            "{name}: {n} never acted ({v:e}; walls {walls:e})"
        );
    }
    assert!(worst < 1e-9, "{name}: the budget does not close: {worst:e}");
    columns(&out.join("across.csv"))
}

/// Twelve particles at random, recycled from the outlet to the inlet: the
/// inlet's cells covered, the layer and gravity at work, wall contacts.
#[test]
fn the_budget_closes_with_recycled_particles() {
    let a = closes(
        "recycled",
        "count = 12\nseed = 7\nrandomness = 0.8\nvelocity_fraction = 0.5",
        &["layer_pa", "body_pa", "hydrodynamic_pa", "hydro_inlet_pa"],
    );
    let counted: f64 = a["particles"].iter().sum();
    assert_eq!(
        counted as usize,
        12 * (400 - 20),
        "across.csv counts every particle once a row"
    );
}

/// A fixed disk in the stream (its support takes the force) and a free one
/// falling past it onto the bottom wall.
#[test]
fn the_budget_closes_with_a_held_particle() {
    closes(
        "held",
        "[[particles.placed]]\nx = [1.0e-3, 0.5e-3]\nmotion = \"fixed\"\n\
         [[particles.placed]]\nx = [0.6e-3, 0.11e-3]\nv = [0.5, -0.5]",
        &["held_pa", "contacts_pa", "body_pa"],
    );
}

/// The settled Poiseuille channel (module doc, 2).
#[test]
fn the_settled_channel_balances_its_pressure_drop_and_wall_friction() {
    let text = r#"
[physical]
width = 1.0e-3
length = 4.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 10.0
[numerical]
cells_across = 16
lattice_velocity = 0.05
collision = "trt"
initial = "poiseuille"
steps = 30000
absorbing_layer = 16
[output]
budget_every = 5000
"#;
    let out = out_dir("settled");
    run(text, &out, None, None);
    let c = columns(&out.join("budget.csv"));
    let last = |n: &str| *c[n].last().unwrap();
    let ends = last("inlet_pa") + last("outlet_pa") + last("layer_pa");
    let (walls, dp) = (last("walls_pa"), last("dp_pa"));
    let fluxes = last("flux_inlet_pa") - last("flux_outlet_pa");
    eprintln!(
        "inlet + outlet + layer {ends:.6e} Pa, walls {walls:.6e} Pa, dp {dp:.6e} Pa, flux gain {fluxes:.2e} Pa: \
         (ends - walls) / walls = {:.1e}, ends / (dp + fluxes) - 1 = {:.2e}",
        (ends - walls) / walls,
        ends / (dp + fluxes) - 1.0
    );
    assert!(
        ((ends - walls) / walls).abs() < 1e-6,
        "not steady: {ends} vs {walls}"
    );
    assert!(
        (ends / (dp + fluxes) - 1.0).abs() < 0.04,
        "ends {ends} vs dp {dp} + {fluxes}"
    );
}
