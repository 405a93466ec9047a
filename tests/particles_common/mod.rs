//! Shared driver of the particle validation tests (tests/particles_*.rs): a case
//! from TOML text, an engine (the CPU reference, or the CUDA engine for
//! tests/parity, on a card or its host launcher), and one step exactly as `sim::run` strings the engine
//! methods together (map_solid_fraction -> stream_collide (with psc_collide) ->
//! reduce_particle_forces or drag_force -> dem_step), without the output.
//! Particles are inserted at step 0 (`insert_after` is not used here).
//!
//! The checks that run on both engines live in the submodules (momentum,
//! cylinder, collision), with their tolerances and the reasons for them; the
//! CPU test files and tests/cuda_parity.rs call them with their backend.
#![allow(dead_code)]

pub mod collision;
pub mod cylinder;
pub mod momentum;

use psc_lbm::case::{Case, Coupling};
use psc_lbm::cpu::CpuEngine;
use psc_lbm::engine::{Engine, EngineInit};
use psc_lbm::lattice::{CX, CY, Q};
use psc_lbm::particles::dem::Particles;
use psc_lbm::units::Units;

/// Which engine a check runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// `cpu::CpuEngine` (f64).
    Cpu,
    /// The CUDA engine on device 0 in this precision ("f32" or "f64").
    Cuda(&'static str),
    /// The CUDA engine on its host launcher (the host-compiled kernels).
    Host(&'static str),
}

pub struct Sim {
    pub case: Case,
    pub units: Units,
    pub engine: Box<dyn Engine>,
    pub steps: u64,
}

impl Sim {
    /// Parses (and validates) the case text and starts the CPU engine.
    pub fn from_text(text: &str) -> Self {
        Self::new(Case::parse(text).expect("case parses"))
    }

    /// Starts the CPU engine on a case (validated again: tests edit parsed cases).
    pub fn new(case: Case) -> Self {
        Self::with_init(case, |_| {})
    }

    /// As [`Sim::new`], with a last change to the engine's start (lattice units).
    pub fn with_init(case: Case, edit: impl FnOnce(&mut EngineInit)) -> Self {
        Self::on(Backend::Cpu, case, edit)
    }

    /// As [`Sim::with_init`], on `backend`.
    pub fn on(backend: Backend, case: Case, edit: impl FnOnce(&mut EngineInit)) -> Self {
        case.validate().expect("case validates");
        let units = Units::new(&case).expect("units");
        let mut init = psc_lbm::model::engine_init(&case, &units).expect("engine init");
        edit(&mut init);
        let engine: Box<dyn Engine> = match backend {
            Backend::Cpu => Box::new(CpuEngine::new(init).expect("engine")),
            Backend::Cuda(precision) => {
                psc_lbm::cuda::open(init, 0, precision).expect("CUDA engine")
            }
            Backend::Host(precision) => {
                psc_lbm::cuda::open_on::<psc_lbm::cuda::Host>(init, 0, precision)
                    .expect("CUDA engine on the host launcher")
            }
        };
        Self {
            case,
            units,
            engine,
            steps: 0,
        }
    }

    fn coupling(&self) -> Option<Coupling> {
        self.case.particles.as_ref().map(|p| p.coupling)
    }

    /// One time step in `sim::run`'s order; `write_macro` also checks stability.
    pub fn step(&mut self, write_macro: bool) {
        let coupling = self.coupling();
        let one_way = coupling == Some(Coupling::OneWay);
        let e = &mut self.engine;
        if coupling.is_some() && !one_way {
            e.map_solid_fraction().unwrap();
        }
        if !one_way {
            e.stream_collide(write_macro).unwrap();
        }
        if coupling.is_some() {
            if one_way {
                e.drag_force().unwrap();
            } else {
                e.reduce_particle_forces().unwrap();
            }
            e.dem_step(coupling == Some(Coupling::FourWay)).unwrap();
        }
        self.steps += 1;
        if write_macro && !one_way {
            let bad = e.check_stability(self.case.numerical.rho_range).unwrap();
            assert!(bad.is_none(), "unstable at step {}: {bad:?}", self.steps);
        }
    }

    /// `n` steps, the last one writing the macroscopic fields.
    pub fn run(&mut self, n: u64) {
        for k in 0..n {
            self.step(k + 1 == n);
        }
    }

    /// The lattice parameters the engine runs with.
    pub fn params(&self) -> psc_lbm::params::LbmParams {
        *self.engine.params()
    }

    pub fn particles(&mut self) -> Particles {
        self.engine
            .particles()
            .unwrap()
            .expect("case has particles")
    }

    /// Total fluid mass and momentum sum_cells sum_i (1, c_i) f_i of the
    /// post-collision populations, summed with compensation so that the
    /// read-out adds no round-off of its own (a plain sum of 6000 equal values
    /// 1/9 is already off by ~1e-10).
    pub fn fluid_moments(&mut self) -> (f64, [f64; 2]) {
        let f = self.engine.f().unwrap();
        let n = f.len() / Q;
        let (mut m, mut jx, mut jy) = (
            Neumaier::default(),
            Neumaier::default(),
            Neumaier::default(),
        );
        for i in 0..Q {
            for &v in &f[i * n..(i + 1) * n] {
                m.add(v);
                jx.add(CX[i] as f64 * v);
                jy.add(CY[i] as f64 * v);
            }
        }
        (m.sum(), [jx.sum(), jy.sum()])
    }
}

/// Compensated summation (Neumaier 1974, improved Kahan-Babuska).
#[derive(Default, Clone, Copy)]
pub struct Neumaier {
    s: f64,
    c: f64,
}

impl Neumaier {
    pub fn add(&mut self, v: f64) {
        let t = self.s + v;
        if self.s.abs() >= v.abs() {
            self.c += (self.s - t) + v;
        } else {
            self.c += (v - t) + self.s;
        }
        self.s = t;
    }
    pub fn sum(&self) -> f64 {
        self.s + self.c
    }
}

/// Momentum sum_p m_p v_p of the particles (lattice units, fluid density 1).
pub fn particle_momentum(p: &Particles) -> [f64; 2] {
    let mut s = [0.0; 2];
    for k in 0..p.len() {
        let m = p.mass(k);
        s[0] += m * p.v[k][0];
        s[1] += m * p.v[k][1];
    }
    s
}
