//! The time loop, written once for both engines. One step:
//!
//! map particles to cells -> stream/collide with partially saturated cells ->
//! reduce hydrodynamic force and torque (or the one-way drag) -> DEM sub-steps
//! (pair list, contacts, integrate) -> stability check and output.
//!
//! Output, checkpoints and restart live here too: a checkpoint holds everything
//! the loop needs to continue bit for bit.

use crate::case::{Case, Coupling};
use crate::engine::{Engine, EngineInit};
use crate::output::{self, Checkpoint, Frame, Grid, Output, ParticleFrame};
use crate::particles::dem::{Motion, Particles};
use crate::units::Units;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// All the case's steps were run.
    Done,
    /// Stopped at a step limit (`--steps`) before the case's end; checkpoint written.
    StepLimit(PathBuf),
    /// Stopped by Ctrl-C; checkpoint written.
    Interrupted(PathBuf),
}

/// Summary of a finished run.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub ending: Ending,
    pub steps_run: u64,
    pub last_step: u64,
    pub seconds: f64,
    /// Steps that updated the fluid: all of them, except in one-way runs, whose
    /// fluid is frozen once the particles are in.
    pub fluid_steps: u64,
    /// Fluid lattice updates per second (fluid_steps x cells / seconds), millions.
    pub mlups: f64,
    pub frames: Vec<PathBuf>,
}

/// Options of one run beyond the case.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop after this step (absolute step number); default the case's end.
    pub steps: Option<u64>,
    /// Output folder (overrides the case's).
    pub out: Option<PathBuf>,
    /// Continue from this checkpoint.
    pub restart: Option<PathBuf>,
    /// Show a progress bar.
    pub progress: bool,
}

/// A case ready to run: parsed, converted and with its output folder.
pub struct Prepared {
    pub case: Case,
    pub case_text: String,
    pub units: Units,
    pub out_dir: PathBuf,
}

impl Prepared {
    pub fn new(
        case: Case,
        case_text: String,
        case_path: &Path,
        out: Option<PathBuf>,
    ) -> Result<Self> {
        let units = Units::new(&case)?;
        let out_dir = out.or_else(|| case.output.dir.clone()).unwrap_or_else(|| {
            PathBuf::from("out").join(case_path.file_stem().unwrap_or_default())
        });
        Ok(Self {
            case,
            case_text,
            units,
            out_dir,
        })
    }
}

/// Flattens the particle state for a checkpoint.
fn particle_arrays(p: &Particles) -> Vec<(String, Vec<f64>)> {
    let flat2 = |v: &[[f64; 2]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let motion: Vec<f64> = p
        .motion
        .iter()
        .flat_map(|m| match *m {
            Motion::Free => [0.0, 0.0, 0.0, 0.0],
            Motion::Fixed => [1.0, 0.0, 0.0, 0.0],
            Motion::Prescribed { v, omega } => [2.0, v[0], v[1], omega],
            Motion::Rotating => [3.0, 0.0, 0.0, 0.0],
        })
        .collect();
    vec![
        ("x".into(), flat2(&p.x)),
        ("v".into(), flat2(&p.v)),
        ("omega".into(), p.omega.clone()),
        ("radius".into(), p.radius.clone()),
        ("density".into(), p.density.clone()),
        ("force".into(), flat2(&p.force)),
        ("torque".into(), p.torque.clone()),
        ("motion".into(), motion),
    ]
}

fn particles_from_arrays(a: &[(String, Vec<f64>)]) -> Result<Particles> {
    let get = |k: &str| {
        a.iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
            .with_context(|| format!("checkpoint lacks particles/{k}"))
    };
    let pairs = |v: Vec<f64>| v.chunks(2).map(|c| [c[0], c[1]]).collect::<Vec<_>>();
    let motion = get("motion")?
        .chunks(4)
        .map(|c| match c[0] as i32 {
            1 => Motion::Fixed,
            2 => Motion::Prescribed {
                v: [c[1], c[2]],
                omega: c[3],
            },
            3 => Motion::Rotating,
            _ => Motion::Free,
        })
        .collect();
    Ok(Particles {
        x: pairs(get("x")?),
        v: pairs(get("v")?),
        omega: get("omega")?,
        radius: get("radius")?,
        density: get("density")?,
        force: pairs(get("force")?),
        torque: get("torque")?,
        motion,
    })
}

/// Builds the engine's start: fresh from the case, or from a checkpoint. Returns
/// the init and the step it starts at.
pub fn start(prep: &Prepared, restart: Option<&Path>) -> Result<(EngineInit, u64)> {
    let mut init = crate::model::engine_init(&prep.case, &prep.units)?;
    let Some(path) = restart else {
        return Ok((init, 0));
    };
    let ck =
        output::read_checkpoint(path).with_context(|| format!("--restart {}", path.display()))?;
    if (ck.nx, ck.ny) != (prep.units.nx, prep.units.ny) {
        bail!(
            "--restart {}: the checkpoint holds a {} x {} lattice, the case needs {} x {}",
            path.display(),
            ck.nx,
            ck.ny,
            prep.units.nx,
            prep.units.ny
        );
    }
    init.f = ck.f;
    if let Some(pi) = init.particles.as_mut() {
        if !ck.particles.is_empty() {
            pi.particles = particles_from_arrays(&ck.particles)?;
        }
        if let Some((_, h)) = ck.particles.iter().find(|(n, _)| n == "dem_history") {
            pi.dem_history = h.clone();
        }
        let frozen: Vec<&(String, Vec<f64>)> = ck
            .particles
            .iter()
            .filter(|(n, _)| n.starts_with("frozen_"))
            .collect();
        for (n, v) in frozen {
            match n.as_str() {
                "frozen_u" => pi.frozen_u = Some(v.clone()),
                "frozen_rho" => pi.frozen_rho = Some(v.clone()),
                _ => {}
            }
        }
    }
    Ok((init, ck.step))
}

/// Runs the time loop on `engine` from `start_step`.
pub fn run(
    prep: &Prepared,
    engine: &mut dyn Engine,
    start_step: u64,
    opts: &RunOptions,
    frozen: Option<(Vec<f64>, Vec<f64>)>,
    stop: Arc<AtomicBool>,
) -> Result<RunReport> {
    let case = &prep.case;
    let u = &prep.units;
    let total = u.steps;
    let end = opts.steps.unwrap_or(total).min(total).max(start_step);
    let nx = u.nx;
    let n = u.nx * u.ny;
    let flags = crate::model::flags(engine.params());
    let mut out = Output::create(
        &prep.out_dir,
        Grid {
            nx,
            ny: u.ny,
            dx: u.dx,
        },
        &prep.case_text,
        &u.table()
            .into_iter()
            .filter(|(k, _)| k != "dx" && k != "nx" && k != "ny")
            .collect::<Vec<_>>(),
    )?;
    out.set_frame_options(case.output.frame_options())?;
    let spec = case.particles.as_ref();
    let coupling = spec.map(|s| s.coupling);
    let insert_after = spec.map_or(0, |s| s.insert_after);
    let every = case.output.every;
    let ck_every = case.output.checkpoint_every;
    let check_every = case.numerical.check_every;
    let ck_path = prep.out_dir.join("checkpoint.h5");
    let probes_every = case.output.probes_every;
    let mut probes = Probes::open(&prep.out_dir, start_step, u, &case.output.profiles_at)?;
    let mut frames = Vec::new();
    let bar = opts.progress.then(|| {
        let b = indicatif::ProgressBar::new(end - start_step);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} steps  {per_sec}  ETA {eta_precise}  {msg}",
            )
            .unwrap(),
        );
        b
    });
    let mut frozen = frozen;
    let t0 = Instant::now();
    let mut ending = Ending::Done;
    let mut step = start_step;
    let mut fluid_steps = 0u64;
    while step < end {
        let particles_on = coupling.is_some() && step >= insert_after;
        let one_way = coupling == Some(Coupling::OneWay);
        let fluid_on = !(one_way && particles_on);
        let next = step + 1;
        let output_now = next == end || (every > 0 && next % every == 0);
        let probe_now = probes_every > 0 && next % probes_every == 0;
        let check_now = next % check_every == 0 || output_now || next == insert_after || probe_now;
        if particles_on && !one_way {
            engine.map_solid_fraction()?;
        }
        if fluid_on {
            engine.stream_collide(check_now)?;
            fluid_steps += 1;
        }
        if particles_on {
            if one_way {
                if frozen.is_none() {
                    frozen = Some(engine.macro_fields()?);
                }
                engine.drag_force()?;
            } else {
                engine.reduce_particle_forces()?;
            }
            engine.dem_step(coupling == Some(Coupling::FourWay))?;
        }
        step = next;
        if check_now && fluid_on {
            if let Some(bad) = engine.check_stability(case.numerical.rho_range)? {
                probes.save()?;
                let (x, y) = (bad.cell % nx, bad.cell / nx);
                bail!(
                    "unstable at step {step}: cell (x = {x}, y = {y}) has rho = {:e}, u = ({:e}, {:e}) (lattice units; allowed rho in {:?}). \
                     Output up to the last good frame is kept in {}. Lower numerical.lattice_velocity or raise the resolution.",
                    bad.rho, bad.ux, bad.uy, case.numerical.rho_range, prep.out_dir.display()
                );
            }
        }
        if probe_now {
            let values = match (&frozen, one_way && particles_on) {
                (Some((rho, vel)), true) => crate::engine::sample_fields(rho, vel, &probes.cells),
                _ => engine.sample(&probes.cells)?,
            };
            probes.record(step, u, &values);
        }
        if output_now || (probe_now && probes.unsaved() >= 100) {
            probes.save()?;
        }
        if output_now {
            // one-way: the fluid is the frozen field the drag used
            let fields = if one_way && particles_on {
                frozen.clone()
            } else {
                None
            };
            frames.push(write_frame(
                engine,
                &mut out,
                u,
                &flags,
                step,
                n,
                &case.output.profiles_at,
                fields,
            )?);
        }
        let interrupted = stop.load(Ordering::SeqCst);
        if interrupted || (ck_every > 0 && step % ck_every == 0) || (step == end && end < total) {
            write_checkpoint(engine, &ck_path, step, &prep.case_text, frozen.as_ref())?;
            probes.save()?;
            if interrupted {
                ending = Ending::Interrupted(ck_path.clone());
                break;
            }
            if step == end && end < total {
                ending = Ending::StepLimit(ck_path.clone());
            }
        }
        if let Some(b) = &bar {
            b.inc(1);
            if step % 50 == 0 {
                let s = t0.elapsed().as_secs_f64();
                b.set_message(format!(
                    "{:.1} MLUPS",
                    fluid_steps as f64 * n as f64 / s / 1e6
                ));
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let seconds = t0.elapsed().as_secs_f64();
    let steps_run = step - start_step;
    Ok(RunReport {
        ending,
        steps_run,
        last_step: step,
        seconds,
        fluid_steps,
        mlups: fluid_steps as f64 * n as f64 / seconds.max(1e-12) / 1e6,
        frames,
    })
}

fn write_frame(
    engine: &mut dyn Engine,
    out: &mut Output,
    u: &Units,
    flags: &[u8],
    step: u64,
    n: usize,
    profiles_at: &[f64],
    fields: Option<(Vec<f64>, Vec<f64>)>,
) -> Result<PathBuf> {
    let (rho_lb, u_lb) = match fields {
        Some(f) => f,
        None => engine.macro_fields()?,
    };
    let rho: Vec<f64> = rho_lb.iter().map(|&r| u.density(r)).collect();
    let vel: Vec<f64> = u_lb.iter().map(|&v| u.velocity(v)).collect();
    let sf = engine.solid_fraction()?;
    let parts = engine.particles()?;
    let conv = parts.as_ref().map(|p| {
        let l2 = |v: &[[f64; 2]], f: &dyn Fn(f64) -> f64| {
            v.iter().map(|a| [f(a[0]), f(a[1])]).collect::<Vec<_>>()
        };
        (
            l2(&p.x, &|a| u.length(a)),
            l2(&p.v, &|a| u.velocity(a)),
            p.omega.iter().map(|&w| u.angular(w)).collect::<Vec<_>>(),
            p.radius.iter().map(|&r| u.length(r)).collect::<Vec<_>>(),
            l2(&p.force, &|a| u.force(a)),
            p.torque.iter().map(|&t| u.torque(t)).collect::<Vec<_>>(),
        )
    });
    debug_assert_eq!(rho.len(), n);
    let time = step as f64 * u.dt;
    let path = out.write_frame(&Frame {
        step,
        time,
        rho: &rho,
        u: &vel,
        flags,
        solid_fraction: parts.as_ref().map(|_| sf.as_slice()),
        particles: conv.as_ref().map(|c| ParticleFrame {
            x: &c.0,
            v: &c.1,
            omega: &c.2,
            radius: &c.3,
            force: &c.4,
            torque: &c.5,
        }),
    })?;
    if !profiles_at.is_empty() {
        out.write_profiles(step, time, &vel, profiles_at)?;
    }
    tracing::info!("step {step}: wrote {}", path.display());
    Ok(path)
}

fn write_checkpoint(
    engine: &mut dyn Engine,
    path: &Path,
    step: u64,
    case_text: &str,
    frozen: Option<&(Vec<f64>, Vec<f64>)>,
) -> Result<()> {
    let p = *engine.params();
    let mut particles = engine
        .particles()?
        .map(|p| particle_arrays(&p))
        .unwrap_or_default();
    if !particles.is_empty() {
        particles.push(("dem_history".into(), engine.dem_history()?));
        if let Some((rho, u)) = frozen {
            particles.push(("frozen_rho".into(), rho.clone()));
            particles.push(("frozen_u".into(), u.clone()));
        }
    }
    let desc = engine.describe();
    output::write_checkpoint(
        path,
        &Checkpoint {
            step,
            nx: p.nx as usize,
            ny: p.ny as usize,
            f: engine.f()?,
            precision: if desc.contains("f32") { "f32" } else { "f64" }.into(),
            particles,
            scalars: vec![],
            case_text: case_text.to_string(),
        },
    )?;
    tracing::info!("step {step}: checkpoint {}", path.display());
    Ok(())
}

/// probes.csv: one row per probe step (see `output.probes_every`), kept in memory
/// and rewritten atomically; rows of an earlier run up to the restart step are kept.
struct Probes {
    path: PathBuf,
    text: String,
    unsaved: usize,
    /// The cells a row reads (see `Probes::cells`).
    cells: Vec<u64>,
}

impl Probes {
    fn open(dir: &Path, start_step: u64, u: &Units, xs: &[f64]) -> Result<Self> {
        let path = dir.join("probes.csv");
        // column names carry their units; `unitless` is the header of earlier
        // versions (same columns), whose rows a restart keeps as well
        let mut header = "step,time_s,p_inlet_pa,p_outlet_pa,dp_pa".to_string();
        let mut unitless = "step,time,p_inlet,p_outlet,dp".to_string();
        for k in 0..xs.len() {
            header.push_str(&format!(",u_centre_{k}_m_per_s"));
            unitless.push_str(&format!(",u_centre_{k}"));
        }
        let mut text = header.clone() + "\n";
        if let Ok(old) = std::fs::read_to_string(&path) {
            let first = old.lines().next();
            if first == Some(header.as_str()) || first == Some(unitless.as_str()) {
                for line in old.lines().skip(1) {
                    let s: Option<u64> = line.split(',').next().and_then(|v| v.parse().ok());
                    if s.is_some_and(|s| s <= start_step) {
                        text.push_str(line);
                        text.push('\n');
                    }
                }
            }
        }
        Ok(Self {
            path,
            text,
            unsaved: 0,
            cells: Self::cells(u, xs),
        })
    }

    /// The cells a probe row reads: the columns next to the inlet (x = 1) and the
    /// outlet (x = nx - 2), then the centre-line cell of each cross-section.
    fn cells(u: &Units, xs: &[f64]) -> Vec<u64> {
        let (nx, ny) = (u.nx, u.ny);
        let column = |x: usize| (0..ny).map(move |y| (y * nx + x) as u64);
        let centre = xs.iter().map(|&x| {
            let col = ((x / u.dx - 0.5).round().max(0.0) as usize).min(nx - 1);
            ((ny / 2) * nx + col) as u64
        });
        column(1.min(nx - 1))
            .chain(column(nx.saturating_sub(2)))
            .chain(centre)
            .collect()
    }

    /// Cross-section mean pressure (Pa, relative to the reference density) next to
    /// the inlet and the outlet, and u on the centre line, from the values of
    /// `self.cells` (rho, ux, uy).
    fn record(&mut self, step: u64, u: &Units, values: &[[f64; 3]]) {
        let ny = u.ny;
        let mean_p =
            |col: &[[f64; 3]]| col.iter().map(|v| u.pressure(v[0])).sum::<f64>() / ny as f64;
        let (pi, po) = (mean_p(&values[..ny]), mean_p(&values[ny..2 * ny]));
        let mut row = format!(
            "{step},{:e},{pi:e},{po:e},{:e}",
            step as f64 * u.dt,
            pi - po
        );
        for v in &values[2 * ny..] {
            row.push_str(&format!(",{:e}", u.velocity(v[1])));
        }
        self.text.push_str(&row);
        self.text.push('\n');
        self.unsaved += 1;
    }

    fn unsaved(&self) -> usize {
        self.unsaved
    }

    fn save(&mut self) -> Result<()> {
        if self.unsaved > 0 {
            output::write_atomic(&self.path, self.text.as_bytes())?;
            self.unsaved = 0;
        }
        Ok(())
    }
}
