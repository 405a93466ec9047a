//! Free-slip walls (`numerical.walls`, half-way specular reflection), on the
//! CPU reference, the host-compiled kernels and the card.
//!
//! * A plug flow between two free-slip walls stays a plug: specular reflection
//!   keeps the tangential momentum, so a uniform state is an exact solution
//!   (1e-13 of U: round-off over the run).
//! * A body-force channel with one free-slip wall is the half of a channel twice
//!   as wide: u = u_max y (2W - y) / W^2 with its maximum at the free-slip wall.
//!   TRT with Lambda = 3/16 puts half-way bounce-back exactly at the wall for
//!   Poiseuille flow, and the specular wall is exactly the symmetry plane, so the
//!   profile is exact once steady (1e-9: the decay of the start after 20 viscous
//!   times).
//! * The kernels' stream_collide with free-slip walls follows the CPU's one step
//!   on random populations: tests/parity `gpu_free_slip_matches_cpu`, on the
//!   host launcher (tests/host_parity.rs, f64 1e-14 relative, f32 2e-6) and on
//!   a card (tests/cuda_parity.rs, 1e-12 and 1e-5).

#[path = "fluid_common/mod.rs"]
mod fluid_common;
use fluid_common::run_case;

const CHANNEL: &str = r#"
[physical]
width = 0.016
length = 0.008
velocity = 1.0e-4
velocity_kind = "max"
viscosity = 1.0e-6
[numerical]
cells_across = 16
collision = "trt"
tau = 1.0
boundary_x = "periodic"
boundary_y = "walls"
"#;

#[test]
fn a_plug_between_free_slip_walls_stays_a_plug() {
    let text = format!(
        "{CHANNEL}walls = [\"free-slip\", \"free-slip\"]\ndrive = \"none\"\nsteps = 2000\n"
    );
    let (prep, _, u) = run_case(&text);
    let want = 1.0e-4;
    let worst = u
        .chunks(2)
        .map(|c| {
            (prep.units.velocity(c[0]) - want)
                .abs()
                .max(prep.units.velocity(c[1]).abs())
        })
        .fold(0.0, f64::max);
    eprintln!("plug between free-slip walls: worst deviation {worst:e} m/s of {want:e}");
    assert!(worst < 1e-13 * want, "{worst:e}");
}

#[test]
fn one_free_slip_wall_gives_the_half_parabola() {
    for walls in [["no-slip", "free-slip"], ["free-slip", "no-slip"]] {
        let text = format!(
            "{CHANNEL}walls = [\"{}\", \"{}\"]\ninitial = \"rest\"\nsteps = 30000\n",
            walls[0], walls[1]
        );
        let (prep, _, u) = run_case(&text);
        let un = &prep.units;
        let (nx, ny) = (un.nx, un.ny);
        let h = ny as f64;
        let mut worst = 0.0f64;
        for y in 0..ny {
            let yc = y as f64 + 0.5;
            // distance from the no-slip wall
            let s = if walls[0] == "no-slip" { yc } else { h - yc };
            let want = 1.0e-4 * s * (2.0 * h - s) / (h * h);
            worst = worst.max((un.velocity(u[2 * (y * nx + nx / 2)]) - want).abs() / 1.0e-4);
        }
        eprintln!("walls {walls:?}: half-parabola error {worst:e} of u_max");
        assert!(worst < 1e-9, "{walls:?}: {worst:e}");
    }
}
