//! A body force in any direction (`numerical.body_force`, m/s^2), in boxes of
//! any boundaries. Fully periodic box from rest: Guo forcing adds exactly F to
//! the momentum each step, so the uniform flow is u = a t to round-off (the
//! moments step N writes are those it collides: t = (N - 1) dt). Inclined
//! channel (periodic x, walls in y, force at 30 degrees): the x component
//! drives the Poiseuille profile u = a_x y (W - y) / (2 nu), exact with TRT at
//! Lambda = 3/16 for an incompressible fluid; here the y component is held by
//! a hydrostatic density gradient, c_s^2 d rho / dy = rho a_y, which varies the
//! density by 7e-4 across the channel, and the lattice force density is rho_0 a:
//! both profiles agree to that order (1e-3; measured 8.6e-5), the density slope
//! to 1e-4 (measured 2e-5), and the y component drives no flow
//! (|u_y| < 1e-12 of u_max).

#[path = "fluid_common/mod.rs"]
mod fluid_common;
use fluid_common::run_case;

#[test]
fn a_periodic_box_accelerates_as_u_equals_a_t() {
    let text = r#"
[physical]
width = 0.016
length = 0.016
velocity = 0.0
velocity_kind = "mean"
viscosity = 1.0e-6
[numerical]
cells_across = 16
tau = 0.8
boundary_x = "periodic"
boundary_y = "periodic"
initial = "rest"
body_force = [2.0e-6, -1.0e-6]
steps = 500
"#;
    let (prep, _, u) = run_case(text);
    let t = (prep.units.steps - 1) as f64 * prep.units.dt;
    let want = [2.0e-6 * t, -1.0e-6 * t];
    let worst = u
        .chunks(2)
        .map(|c| {
            let v = [prep.units.velocity(c[0]), prep.units.velocity(c[1])];
            ((v[0] - want[0]).abs()).max((v[1] - want[1]).abs())
        })
        .fold(0.0, f64::max);
    eprintln!(
        "periodic box: u = ({:e}, {:e}) m/s after {t} s, worst cell off by {worst:e}",
        want[0], want[1]
    );
    assert!(worst < 1e-12 * want[0].abs(), "{worst:e}");
}

#[test]
fn an_inclined_channel_flows_along_and_holds_the_normal_component() {
    let (ax, ay) = (
        1.0e-6 * 30f64.to_radians().cos(),
        -1.0e-6 * 30f64.to_radians().sin(),
    );
    let text = format!(
        r#"
[physical]
width = 0.016
length = 0.004
velocity = 0.0
velocity_kind = "max"
viscosity = 1.0e-6
[numerical]
cells_across = 16
collision = "trt"
tau = 1.0
boundary_x = "periodic"
boundary_y = "walls"
initial = "rest"
body_force = [{ax:e}, {ay:e}]
steps = 30000
"#
    );
    let (prep, rho, u) = run_case(&text);
    let un = &prep.units;
    let (nx, ny) = (un.nx, un.ny);
    let w = 0.016;
    let nu = 1.0e-6;
    let umax = ax * w * w / (8.0 * nu);
    let (mut ex, mut ey) = (0.0f64, 0.0f64);
    for y in 0..ny {
        let yc = (y as f64 + 0.5) * un.dx;
        let want = ax * yc * (w - yc) / (2.0 * nu);
        let c = y * nx + nx / 2;
        ex = ex.max((un.velocity(u[2 * c]) - want).abs() / umax);
        ey = ey.max(un.velocity(u[2 * c + 1]).abs() / umax);
    }
    // hydrostatic: d rho / dy = 3 rho a_y (lattice), over the channel
    let ay_lb = ay * un.dt * un.dt / un.dx;
    let slope = (rho[(ny - 1) * nx] - rho[0]) / (ny - 1) as f64;
    let want_slope = 3.0 * ay_lb * rho[(ny / 2) * nx];
    let es = (slope - want_slope).abs() / want_slope.abs();
    eprintln!("inclined channel: u_x off Poiseuille by {ex:e} of u_max, |u_y| {ey:e} of u_max, density slope {slope:e} (hydrostatic {want_slope:e}, off {es:e})");
    assert!(ex < 1e-3, "{ex:e}");
    assert!(ey < 1e-12, "{ey:e}");
    assert!(es < 1e-4, "{es:e}");
}
