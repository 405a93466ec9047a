//! Acceptance item 1: total momentum of fluid plus particles is conserved
//! (the checks and their tolerances: tests/particles_common/momentum.rs).

mod particles_common;
use particles_common::{momentum, Backend};

#[test]
fn fluid_plus_particle_momentum_is_conserved_to_round_off() {
    momentum::fluid_plus_particle_momentum_is_conserved_to_round_off(Backend::Cpu);
}

#[test]
fn bidisperse_momentum_is_conserved_to_round_off() {
    momentum::bidisperse_momentum_is_conserved_to_round_off(Backend::Cpu);
}

#[test]
fn body_force_adds_exactly_f_per_cell_to_fluid_plus_particles() {
    momentum::body_force_adds_exactly_f_per_cell_to_fluid_plus_particles(Backend::Cpu);
}
