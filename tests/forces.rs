//! Force and stress histories (`output.forces_every`, forces.csv, particles.csv,
//! profiles_mean.csv; src/probes.rs).
//!
//! 1. Walls: a body-force Poiseuille channel, periodic in x (TRT 3/16, exact
//!    for the parabola), settled: each wall holds back half the body force on
//!    the fluid, -F nx ny / 2 per wall (to 1e-6 of it: the momentum exchange
//!    is exact, and the analytic start has relaxed to 2.3e-8 after 3000
//!    steps, measured). The x- and
//!    time-averaged profile equals the parabola to 1e-4 of u_max (measured
//!    9.9e-6: the case's force is the continuum's for u_max, and the start
//!    still relaxing), and the probe columns that mean nothing
//!    with periodic x (inlet and outlet pressure) are not written.
//! 2. Particles: a disk settling between two walls (cases/validation/
//!    settling_stokes.toml, the Faxen test of tests/particles_settling.rs) at
//!    its terminal velocity: the fluid's force on it balances its buoyant
//!    weight (rho_p - rho_f) pi a^2 g to 1 % (at 16 000 steps it is within
//!    1e-3 of terminal: the settling test's window change), and forces.csv's
//!    force and kinetic energy are those of particles.csv's rows (to 1e-12).
//! 3. Restart: profiles_mean.csv of a run stopped and restarted equals that of
//!    the uninterrupted run (to 1e-12 of u_max: the sums are rebuilt from the
//!    written means).

mod run_common;
use run_common::{columns, out_dir, run};
use std::path::Path;

const CHANNEL: &str = r#"
[physical]
width = 1.0
length = 2.0
velocity = 0.01
velocity_kind = "max"
viscosity = 0.1
density = 1.0
[numerical]
cells_across = 16
tau = 0.8
collision = "trt"
boundary_x = "periodic"
boundary_y = "walls"
initial = "poiseuille"
drive = "body-force"
steps = 3000
[output]
probes_every = 500
profiles_at = [1.0]
forces_every = 250
average_after = 1000
"#;

#[test]
fn each_wall_holds_back_half_the_body_force_and_the_mean_profile_is_the_parabola() {
    let out = out_dir("walls");
    let prep = run(CHANNEL, &out, None, None);
    let u = &prep.units;
    let c = columns(&out.join("forces.csv"));
    let p = psc_lbm::model::lbm_params(&prep.case, u);
    let body = u.force(p.force_x * (u.nx * u.ny) as f64);
    let (bottom, top) = (
        *c["wall_bottom_on_fluid_fx_n_per_m"].last().unwrap(),
        *c["wall_top_on_fluid_fx_n_per_m"].last().unwrap(),
    );
    let worst = ((bottom + body / 2.0) / body)
        .abs()
        .max(((top + body / 2.0) / body).abs());
    eprintln!("body force {body:e} N/m; walls on the fluid {bottom:e}, {top:e}; worst {worst:.1e}");
    assert!(body > 0.0);
    assert!(worst < 1e-6, "walls {bottom}, {top} against -{body}/2");
    let m = columns(&out.join("profiles_mean.csv"));
    let umax = prep.case.physical.velocity; // velocity_kind = "max"
    let h = u.length(u.ny as f64);
    let mut err: f64 = 0.0;
    for (y, ux) in m["y_m"].iter().zip(&m["ux_m_per_s"]) {
        let exact = 4.0 * umax * y * (h - y) / (h * h);
        err = err.max((ux - exact).abs() / umax);
    }
    eprintln!("mean profile against the parabola: {err:.1e} of u_max");
    assert!(err < 1e-4, "mean profile off by {err:e} of u_max");
    let header = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    let header = header.lines().next().unwrap();
    assert_eq!(header, "step,time_s,u_centre_0_m_per_s");
}

#[test]
fn a_settling_disk_is_held_by_the_fluid_and_the_particle_rows_add_up() {
    let text = include_str!("../cases/validation/settling_stokes.toml")
        .replace("steps = 8000", "steps = 16000")
        + "\n[output]\nforces_every = 500\nparticle_history = true\n";
    let out = out_dir("settling");
    let prep = run(&text, &out, None, None);
    let c = columns(&out.join("forces.csv"));
    let h = columns(&out.join("particles.csv"));
    let case = &prep.case;
    let spec = case.particles.as_ref().unwrap();
    let a = spec.diameter / 2.0;
    let weight = (spec.density - case.physical.density)
        * std::f64::consts::PI
        * a
        * a
        * case.physical.gravity[0];
    let fx = *c["hydro_fx_n_per_m"].last().unwrap();
    eprintln!(
        "hydrodynamic force {fx:e} N/m against the buoyant weight {weight:e} N/m: ratio {:.4}",
        -fx / weight
    );
    assert!(
        (fx / -weight - 1.0).abs() < 0.01,
        "force {fx} against weight {weight}"
    );
    // one particle: forces.csv is its row of particles.csv
    assert_eq!(h["fx_n_per_m"].len(), c["hydro_fx_n_per_m"].len());
    let m = spec.density * std::f64::consts::PI * a * a;
    for (k, (&f, &hf)) in c["hydro_fx_n_per_m"]
        .iter()
        .zip(&h["fx_n_per_m"])
        .enumerate()
    {
        assert!(
            (f - hf).abs() <= 1e-12 * f.abs().max(1e-30),
            "row {k}: {f} vs {hf}"
        );
        let (vx, vy, w) = (
            h["vx_m_per_s"][k],
            h["vy_m_per_s"][k],
            h["omega_rad_per_s"][k],
        );
        let e = 0.5 * m * (vx * vx + vy * vy) + 0.25 * m * a * a * w * w;
        let ke = c["particle_kinetic_j_per_m"][k];
        assert!(
            (ke - e).abs() <= 1e-9 * e.max(1e-300),
            "row {k}: kinetic {ke} vs {e}"
        );
    }
}

#[test]
fn a_restarted_run_continues_the_mean_profile() {
    let text = CHANNEL.replace("initial = \"poiseuille\"", "initial = \"rest\"");
    let (whole, parts) = (out_dir("whole"), out_dir("parts"));
    run(&text, &whole, None, None);
    run(&text, &parts, Some(2000), None);
    run(&text, &parts, None, Some(&parts.join("checkpoint.h5")));
    let (a, b) = (
        columns(&whole.join("profiles_mean.csv")),
        columns(&parts.join("profiles_mean.csv")),
    );
    let umax = a["ux_m_per_s"].iter().cloned().fold(0.0, f64::max);
    assert!(umax > 0.0);
    let worst = a["ux_m_per_s"]
        .iter()
        .zip(&b["ux_m_per_s"])
        .map(|(x, y)| (x - y).abs() / umax)
        .fold(0.0, f64::max);
    eprintln!("restarted mean profile against the uninterrupted one: {worst:.1e} of u_max");
    assert!(
        worst < 1e-12,
        "restart changed the mean profile by {worst:e} of u_max"
    );
    let head = |d: &Path| {
        std::fs::read_to_string(d.join("profiles_mean.csv"))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_string()
    };
    assert_eq!(head(&whole), head(&parts));
}
