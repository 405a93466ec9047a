//! A fluid case run to its end on the CPU engine, for the validation tests of
//! boundaries and drives (tests/body_force.rs, free_slip.rs, inlet_uniform.rs).

use psc_lbm::case::Case;
use psc_lbm::cpu::CpuEngine;
use psc_lbm::engine::Engine;
use psc_lbm::sim::{self, Prepared};
use std::path::Path;

/// Runs the case text's steps; returns the case and the last step's rho and u
/// (lattice units, u interleaved).
pub fn run_case(text: &str) -> (Prepared, Vec<f64>, Vec<f64>) {
    let case = Case::parse(text).unwrap();
    let prep = Prepared::new(case, text.to_string(), Path::new("t.toml"), None).unwrap();
    let (init, _) = sim::start(&prep, None).unwrap();
    let mut e = CpuEngine::new(init).unwrap();
    for s in 0..prep.units.steps {
        e.stream_collide(s + 1 == prep.units.steps).unwrap();
    }
    let (rho, u) = e.macro_fields().unwrap();
    (prep, rho, u)
}
