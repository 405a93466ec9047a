//! Acceptance item 4, through the whole engine step: a head-on collision of two
//! disks against the linear spring-dashpot solution (the case, the driver and
//! the tolerances: tests/particles_common/collision.rs).

mod particles_common;
use particles_common::{collision, Backend};

#[test]
fn four_way_collision_through_the_engine_matches_the_spring_dashpot() {
    collision::four_way_collision_through_the_engine_matches_the_spring_dashpot(Backend::Cpu);
}

#[test]
fn bidisperse_collision_through_the_engine_matches_the_spring_dashpot() {
    collision::bidisperse_collision_through_the_engine_matches_the_spring_dashpot(Backend::Cpu);
}

#[test]
fn two_way_coupling_has_no_particle_contacts() {
    collision::two_way_coupling_has_no_particle_contacts(Backend::Cpu);
}
