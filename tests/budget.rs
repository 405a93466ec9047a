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
//! 3. Of spheres (the 3D lattice; N and N s over the duct's cross-section,
//!    no layer) it closes as in 1: in a 30 x 20 x 10 duct with walls in y
//!    and z, x periodic with the body force and the top wall moving, or a
//!    duct-profile inlet and a pressure outlet (recycled spheres, the
//!    moving wall at the ends' rims), gravity in x, y and z on four-way
//!    spheres heavier than the fluid: six at random, or a fixed one and a
//!    free one thrown at the bottom wall (without buoyancy). Tolerance 1e-9
//!    of the largest term as in 1 (sums over 6000 cells of 19 populations;
//!    measured 6e-12). Two spheres that touch nothing have contacts of zero
//!    to 1e-12 of the largest term (the DEM's m dv against the force and the
//!    weight, round-off; measured 3e-15).
//! 4. It reads right in the settled duct (48 x 12 x 12, inlet and outlet,
//!    fluid only): every row closes; averaged over the last two rows (the
//!    outlet's period-two mode swings the ends and the walls by 0.4 %) the
//!    ends put in what the walls take (to 1e-6; measured 1e-9), and each end
//!    is the momentum flux A (p + rho u_x^2) of the section next to it, to
//!    4 % of the inlet's term: the sections lie 1.5 cells inside the faces
//!    the populations cross, 1.5 / 45 = 3.3 % of the pressure drop
//!    (measured 1.9 % and 1.8 %).

mod run_common;
use run_common::{columns, out_dir, run};
use std::collections::HashMap;

/// The particles of both lattices' cases: four-way, 0.2 mm, four times the
/// fluid's density, inserted after step 20 (the case's own keys follow).
const HEAVY_FOUR_WAY: &str = r#"[particles]
coupling = "four-way"
diameter = 0.2e-3
density = 4.0
substeps = 4
stiffness_lattice = 200.0
tangential_ratio = 0.5
insert_after = 20
"#;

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
{HEAVY_FOUR_WAY}{particles}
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
    closure(name, &c, &PLANE, 400, terms);
    columns(&out.join("across.csv"))
}

/// The columns of a budget.csv: the units their names end in, and whether
/// the lattice has an absorbing layer (2D).
struct Lattice {
    force: &'static str,
    momentum: &'static str,
    layer: bool,
    /// The terms whose largest size scales the closure's residual.
    scale: &'static [&'static str],
}

/// Of the plane channel: Pa over its height.
const PLANE: Lattice = Lattice {
    force: "_pa",
    momentum: "_pa_s",
    layer: true,
    scale: &["walls", "hydrodynamic", "layer", "contacts"],
};

/// Of the 3D duct: N over its cross-section, no layer; the body force drives
/// its periodic runs.
const DUCT: Lattice = Lattice {
    force: "_n",
    momentum: "_n_s",
    layer: false,
    scale: &["walls", "hydrodynamic", "body", "contacts"],
};

/// The closure of the budget columns `c` (module doc, 1): `rows` rows, the
/// row after the particles' insertion (step 21) left out; the worst residual
/// per step against 1e-9 of the largest term, and each of `terms` acted.
/// Returns the worst residual.
fn closure(
    name: &str,
    c: &HashMap<String, Vec<f64>>,
    l: &Lattice,
    rows: usize,
    terms: &[&str],
) -> f64 {
    let col = |n: &str| &c[&format!("{n}{}", l.force)];
    let (pf, pp) = (
        &c[&format!("fluid_momentum{}", l.momentum)],
        &c[&format!("particle_momentum{}", l.momentum)],
    );
    let t = &c["time_s"];
    assert_eq!(t.len(), rows);
    let dt = t[1] - t[0];
    let (mut worst, mut scale_max): (f64, f64) = (0.0, 0.0);
    let mut used: HashMap<&str, f64> = HashMap::new();
    for r in 0..rows - 1 {
        let s = r + 1;
        if c["step"][s] == 21.0 {
            continue; // the insertion brings the particles' momentum in
        }
        let lhs = (pf[s] + pp[s] - pf[r] - pp[r]) / dt;
        let early = col("inlet")[r] + col("outlet")[r] - col("walls")[r];
        let layer = if l.layer { col("layer")[s] } else { 0.0 };
        let late = layer + col("body")[s] - col("held")[s] + col("contacts")[s];
        let scale = l.scale.iter().map(|n| col(n)[r].abs()).fold(0.0, f64::max);
        worst = worst.max((lhs - early - late).abs() / scale);
        scale_max = scale_max.max(scale);
        for n in terms {
            *used.entry(n).or_default() += col(n)[s].abs() / rows as f64;
        }
    }
    eprintln!(
        "{name}: worst closure error {worst:.2e} of the largest term (up to {scale_max:.3e} {}); mean |term|: {used:?}",
        &l.force[1..]
    );
    let walls = col("walls").iter().map(|w| w.abs()).sum::<f64>() / rows as f64;
    for (n, v) in &used {
        assert!(
            *v > 1e-3 * walls,
            "{name}: {n} never acted ({v:e}; walls {walls:e})"
        );
    }
    assert!(worst < 1e-9, "{name}: the budget does not close: {worst:e}");
    worst
}

/// Twelve particles at random, recycled from the outlet to the inlet: the
/// inlet's cells covered, the layer and gravity at work, wall contacts.
#[test]
fn the_budget_closes_with_recycled_particles() {
    let a = closes(
        "recycled",
        "count = 12\nseed = 7\nrandomness = 0.8\nvelocity_fraction = 0.5",
        &["layer", "body", "hydrodynamic", "hydro_inlet"],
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
        &["held", "contacts", "body"],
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

/// A duct on the 3D lattice, 30 x 20 x 10 cells with walls in y and z, x
/// periodic with the body force (`inlet = false`; the top wall moving in x)
/// or a duct profile inlet and a pressure outlet, gravity in x, y and z on
/// four-way spheres of 4 cells heavier than the fluid, inserted after step
/// 20, a budget row every step.
fn duct(inlet: bool, physical: &str, particles: &str) -> String {
    let x = if inlet {
        "boundary_x = \"inlet-outlet\"\ninitial = \"poiseuille\""
    } else {
        "boundary_x = \"periodic\""
    };
    format!(
        r#"
[physical]
width = 1.0e-3
depth = 0.5e-3
length = 1.5e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 20.0
{physical}
[numerical]
cells_across = 20
lattice_velocity = 0.05
collision = "bgk"
{x}
boundary_y = "walls"
boundary_z = "walls"
steps = 200
{HEAVY_FOUR_WAY}{particles}
[output]
budget_every = 1
"#
    )
}

/// Gravity on the spheres, down in y and z and along x.
const FALLING: &str = "gravity = [2000.0, -20000.0, -5000.0]";

/// Runs a `duct` case and checks its closure (module doc, 3); returns the
/// budget's columns and across.csv's.
fn duct_closes(
    name: &str,
    text: &str,
    terms: &[&str],
) -> (HashMap<String, Vec<f64>>, HashMap<String, Vec<f64>>) {
    let out = out_dir(name);
    let t0 = std::time::Instant::now();
    run(text, &out, None, None);
    eprintln!("{name}: 200 steps in {:.2} s", t0.elapsed().as_secs_f64());
    let c = columns(&out.join("budget.csv"));
    closure(name, &c, &DUCT, 200, terms);
    let a = columns(&out.join("across.csv"));
    let _ = std::fs::remove_dir_all(&out);
    (c, a)
}

/// Six spheres at random in the periodic duct driven by the body force, the
/// top wall moving: they fall onto the walls (contacts) through the moving
/// wall's shear; across.csv counts each sphere once a row, in bands of a
/// diameter (20 cells: five bands).
#[test]
fn the_duct_budget_closes_with_falling_spheres() {
    let text = duct(
        false,
        &format!("{FALLING}\nwall_velocity = [0.0, 0.5]"),
        "count = 6\nseed = 7",
    );
    let (_, a) = duct_closes(
        "duct-periodic",
        &text,
        &["body", "hydrodynamic", "contacts"],
    );
    let counted: f64 = a["particles"].iter().sum();
    assert_eq!(counted as usize, 6 * (200 - 20));
    assert_eq!(a["step"].iter().filter(|&&s| s == 200.0).count(), 5);
    let volume: f64 = a["volume_fraction"][a["step"].len() - 5..].iter().sum();
    // six spheres of 4/3 pi 2^3 cells over the 6000 cells, five bands
    let expected = 6.0 * 4.0 / 3.0 * std::f64::consts::PI * 8.0 / 6000.0 * 5.0;
    assert!(
        (volume / expected - 1.0).abs() < 1e-12,
        "{volume} vs {expected}"
    );
}

/// The same spheres between the duct's inlet and outlet, recycled from the
/// outlet to the inlet: what crosses the two ends (at the rims of the ends
/// too, where the moving wall meets them), and the spheres covering their
/// cells.
#[test]
fn the_duct_budget_closes_between_an_inlet_and_an_outlet() {
    let text = duct(
        true,
        &format!("{FALLING}\nwall_velocity = [0.0, 0.5]"),
        "count = 6\nseed = 7",
    );
    duct_closes(
        "duct-inlet",
        &text,
        &["inlet", "outlet", "hydrodynamic", "contacts", "hydro_inlet"],
    );
}

/// A fixed sphere in the stream (its support takes the force) and a free one
/// thrown at the bottom wall, without buoyancy.
#[test]
fn the_duct_budget_closes_with_a_held_sphere() {
    let text = duct(
        false,
        FALLING,
        "buoyancy = false\n\
         [[particles.placed]]\nx = [1.0e-3, 0.5e-3, 0.25e-3]\nmotion = \"fixed\"\n\
         [[particles.placed]]\nx = [0.4e-3, 0.12e-3, 0.25e-3]\nv = [0.5, -0.5, 0.0]",
    );
    duct_closes("duct-held", &text, &["held", "contacts", "body"]);
}

/// Two spheres on the duct's mid-plane, far from the walls and from each
/// other, pulled along x: nothing touches them, so the contacts are zero to
/// round-off (1e-12 of the largest term: the DEM's sums of m dv against the
/// force and the weight), while the budget closes.
#[test]
fn untouched_spheres_have_no_contacts() {
    let text = duct(
        false,
        "gravity = [2000.0, 0.0, 0.0]",
        "[[particles.placed]]\nx = [0.4e-3, 0.5e-3, 0.25e-3]\n\
         [[particles.placed]]\nx = [1.1e-3, 0.5e-3, 0.25e-3]",
    );
    let (c, _) = duct_closes("duct-untouched", &text, &["body", "hydrodynamic"]);
    let largest = DUCT
        .scale
        .iter()
        .flat_map(|n| c[&format!("{n}_n")].iter())
        .fold(0.0, |m: f64, v| m.max(v.abs()));
    let contacts = c["contacts_n"].iter().fold(0.0, |m: f64, v| m.max(v.abs()));
    eprintln!(
        "contacts up to {:.2e} of the largest term",
        contacts / largest
    );
    assert!(contacts < 1e-12 * largest, "{contacts} of {largest}");
}

/// The settled duct between an inlet and an outlet, fluid only (module doc,
/// 4).
#[test]
fn the_settled_duct_balances_its_ends_and_wall_friction() {
    let text = r#"
[physical]
width = 1.0e-3
depth = 1.0e-3
length = 4.0e-3
velocity = 1.0
velocity_kind = "mean"
reynolds = 10.0
[numerical]
cells_across = 12
lattice_velocity = 0.05
collision = "bgk"
boundary_x = "inlet-outlet"
boundary_y = "walls"
boundary_z = "walls"
initial = "poiseuille"
steps = 3000
[output]
budget_every = 1
probes_every = 1
"#;
    let out = out_dir("settled-duct");
    let t0 = std::time::Instant::now();
    run(text, &out, None, None);
    eprintln!(
        "settled duct: 3000 steps in {:.2} s",
        t0.elapsed().as_secs_f64()
    );
    let c = columns(&out.join("budget.csv"));
    let p = columns(&out.join("probes.csv"));
    let _ = std::fs::remove_dir_all(&out);
    closure("settled duct", &c, &DUCT, 3000, &["inlet", "outlet"]);
    // the last two rows (the outlet's period-two mode), the cross-section
    // 1 mm x 1 mm
    let mean = |col: &HashMap<String, Vec<f64>>, n: &str| col[n][2998..].iter().sum::<f64>() / 2.0;
    let at = |n: &str| mean(&c, n);
    let (inlet, outlet, walls) = (at("inlet_n"), at("outlet_n"), at("walls_n"));
    let area = 1.0e-6;
    let section_in = area * (mean(&p, "p_inlet_pa") + at("flux_inlet_pa"));
    let section_out = -area * (mean(&p, "p_outlet_pa") + at("flux_outlet_pa"));
    let steady = (inlet + outlet - walls) / walls;
    let (off_in, off_out) = ((inlet - section_in) / inlet, (outlet - section_out) / inlet);
    eprintln!(
        "inlet {inlet:.5e} N (its section {section_in:.5e}), outlet {outlet:.5e} N ({section_out:.5e}), walls {walls:.5e} N: \
         (ends - walls) / walls = {steady:.1e}; off their sections by {off_in:.2e}, {off_out:.2e} of the inlet's"
    );
    assert!(
        steady.abs() < 1e-6,
        "not steady: {inlet} + {outlet} vs {walls}"
    );
    assert!(
        off_in.abs() < 0.04 && off_out.abs() < 0.04,
        "the ends {inlet}, {outlet} vs their sections {section_in}, {section_out}"
    );
}
