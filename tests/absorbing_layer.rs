//! The absorbing layer in front of the outlet (`numerical.absorbing_layer`,
//! cpu::fluid::absorb; docs/DESIGN.md, "Absorbing layer").
//!
//! 1. Sound leaves through it. An impulsive start (fluid at rest, a uniform
//!    inlet of u0 = 0.05, periodic in y: a one-dimensional channel whose steady
//!    state is exactly rho = 1, u = u0) sends a step wave down the channel. The
//!    Zou-He outlet reflects it, the velocity inlet reflects it back, and the
//!    channel rings: without the layer the acoustic energy of the deviation
//!    from the steady state, E = sum (c_s^2 rho'^2 + |u'|^2) / 2 over the
//!    cells outside the layer, is still 0.88 of its start value after 2400
//!    steps (3.5 crossings of the 400-cell channel at c_s; only viscosity
//!    damps it). With a layer of 40 cells (a tenth of the channel) at the
//!    default strength 0.1 it falls to 5e-2 after 1200 steps, 3e-3 after
//!    1600 and 2.1e-6 after 2400 (measured). Asserted at 2400: below 1e-4 with
//!    the layer, above 0.5 without it. (The layer's reference momentum follows
//!    the inlet node's density, which the ringing moves by u0 / c_s = 8.7 %
//!    here: a wave at the inlet reaches the reference at once, weighted by the
//!    Mach number, which leaves a reflection of a few per cent of the
//!    amplitude per crossing; the layer itself, two passes through its
//!    sigma, damps it by exp(-2 sum sigma / c_s) ~ 1e-2.)
//! 2. It leaves the developed channel alone. Poiseuille flow (walls,
//!    parabolic inlet, TRT) settled with and without a layer of 40 cells in a
//!    200 x 20 channel: the pressure gradient outside the layer agrees to 1e-4
//!    of itself (measured 6e-6), the inlet's density to 1 % of the channel's
//!    pressure drop (measured 0.04 %), and the mass leaving the outlet equals
//!    the mass entering to 2e-4 (measured 3e-5): the layer's reference is the
//!    flow that arrives, so it takes almost nothing out of it.

#[path = "fluid_common/mod.rs"]
mod fluid_common;
use psc_lbm::case::Case;
use psc_lbm::cpu::CpuEngine;
use psc_lbm::engine::Engine;
use psc_lbm::sim::{self, Prepared};
use std::path::Path;

/// Impulsive start of a uniform stream across a periodic y in a channel of
/// `nx` cells with a layer of `layer` cells; returns the acoustic energy of the
/// deviation from the steady state outside the layer after `steps`, over its
/// value at the start.
fn start_up_energy(nx: usize, layer: usize, steps: u64) -> f64 {
    let u0 = 0.05;
    let text = format!(
        r#"
[physical]
width = 4.0
length = {len}
velocity = {u0}
velocity_kind = "mean"
reynolds = 2.0
[numerical]
cells_across = 4
lattice_velocity = {u0}
boundary_y = "periodic"
inlet_profile = "uniform"
initial = "rest"
steps = {steps}
absorbing_layer = {layer}
"#,
        len = nx as f64
    );
    let case = Case::parse(&text).unwrap();
    let prep = Prepared::new(case, text.clone(), Path::new("t.toml"), None).unwrap();
    let (init, _) = sim::start(&prep, None).unwrap();
    let mut e = CpuEngine::new(init).unwrap();
    let ny = prep.units.ny;
    for s in 0..steps {
        e.stream_collide(s + 1 == steps).unwrap();
    }
    let (rho, u) = e.macro_fields().unwrap();
    let outside = nx - layer.max(1);
    let mut en = 0.0;
    for y in 0..ny {
        for x in 0..outside {
            let c = y * nx + x;
            let dr = rho[c] - 1.0;
            let (dx, dy) = (u[2 * c] - u0, u[2 * c + 1]);
            en += 0.5 * (dr * dr / 3.0 + dx * dx + dy * dy);
        }
    }
    // at rest, the deviation is -u0 everywhere
    en / (0.5 * u0 * u0 * (outside * ny) as f64)
}

#[test]
fn the_start_up_wave_leaves_through_the_layer() {
    let (nx, steps) = (400, 2400);
    let without = start_up_energy(nx, 0, steps);
    let with = start_up_energy(nx, 40, steps);
    eprintln!("E({steps}) / E(0): without the layer {without:.3}, with 40 cells {with:.1e}");
    assert!(
        without > 0.5,
        "the channel should ring without the layer: {without}"
    );
    assert!(with < 1e-4, "the layer should absorb the wave: {with}");
}

/// (pressure gradient outside the layer, inlet density - 1, outflow / inflow - 1)
/// of the settled Poiseuille channel with a layer of `layer` cells.
fn settled_channel(layer: usize) -> (f64, f64, f64) {
    let text = format!(
        r#"
[physical]
width = 1.0
length = 10.0
velocity = 0.02
velocity_kind = "max"
reynolds = 20.0
[numerical]
cells_across = 20
lattice_velocity = 0.02
collision = "trt"
steps = 20000
absorbing_layer = {layer}
"#
    );
    let (prep, rho, u) = fluid_common::run_case(&text);
    let (nx, ny) = (prep.units.nx, prep.units.ny);
    let col = |x: usize| (0..ny).map(|y| rho[y * nx + x]).sum::<f64>() / ny as f64;
    let flux = |x: usize| {
        (0..ny)
            .map(|y| rho[y * nx + x] * u[2 * (y * nx + x)])
            .sum::<f64>()
    };
    let grad = (col(nx / 4) - col(nx / 2)) / (nx as f64 / 4.0);
    (grad, col(0) - 1.0, flux(nx - 1) / flux(0) - 1.0)
}

#[test]
fn the_layer_leaves_the_developed_channel_alone() {
    let (g0, r0, _) = settled_channel(0);
    let (g, r, q) = settled_channel(40);
    eprintln!(
        "gradient with / without - 1 = {:.1e}; inlet density change / pressure drop = {:.1e}; outflow / inflow - 1 = {q:.1e}",
        g / g0 - 1.0,
        (r - r0) / r0
    );
    assert!((g / g0 - 1.0).abs() < 1e-4, "gradient {g} vs {g0}");
    assert!(((r - r0) / r0).abs() < 1e-2, "inlet density {r} vs {r0}");
    assert!(q.abs() < 2e-4, "outflow / inflow - 1 = {q}");
}
