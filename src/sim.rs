//! The time loop, written once for both engines. One step:
//!
//! map particles to cells -> stream/collide with partially saturated cells ->
//! reduce hydrodynamic force and torque (or the one-way drag) -> DEM sub-steps
//! (pair list, contacts, integrate) -> stability check and output.
//!
//! Output, checkpoints and restart are driven from here too (the checkpoint format
//! is `output`'s): a checkpoint holds everything the loop needs to continue bit
//! for bit.

use crate::case::{BoundaryY, Case, Coupling};
use crate::engine::{Engine, EngineInit};
pub use crate::folder::OtherCase;
use crate::output::{self, Checkpoint, Frame, Grid, Output, ParticleFrame, SphereFrame};
use crate::particles::dem::Particles;
use crate::probes::{Budget, Forces, ParticleBody, Probes};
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
    /// What to do with an output folder that holds another case's output.
    pub other_case: OtherCase,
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

/// Which engine a run asks for (`--backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The CUDA engine if it opens, else the CPU engine.
    Auto,
    Cpu,
    Cuda,
}

/// What `check` and `run` establish before anything large is allocated.
#[derive(Debug, Clone)]
pub struct Preflight {
    /// Particles the case inserts (0 without particles).
    pub particles: usize,
    /// The spheres placed (the 3D lattice), at rest: what `check`'s table
    /// reports, so that they are drawn once.
    pub spheres: Option<crate::particles::dem3::Spheres>,
    /// Host bytes with the CPU engine, and host and device bytes with the CUDA
    /// engine in the case's precision.
    pub cpu_host: u64,
    pub cuda_host: u64,
    pub cuda_device: u64,
    /// What this process may still allocate, and what limits it.
    pub available: Option<(u64, String)>,
}

impl Preflight {
    /// The lines `check` prints.
    pub fn describe(&self) -> String {
        use crate::resources::gib;
        let mut s = format!(
            "memory: CPU engine {} (host); CUDA engine {} on the card + {} host\n",
            gib(self.cpu_host),
            gib(self.cuda_device),
            gib(self.cuda_host)
        );
        if let Some((b, what)) = &self.available {
            s.push_str(&format!("memory free here: {} ({what})\n", gib(*b)));
        }
        s
    }

    /// Refuses `need` host bytes when this process cannot have them.
    pub fn ensure_host(&self, need: u64, what: &str) -> Result<()> {
        use crate::resources::gib;
        if let Some((free, limit)) = &self.available {
            if need > *free {
                bail!(
                    "the {what} needs {} of memory; {} is free here ({limit}). Lower numerical.cells_across, \
                     or run on a machine with more memory",
                    gib(need),
                    gib(*free)
                );
            }
        }
        Ok(())
    }
}

impl Prepared {
    /// Every check of a run before its time loop that needs no large
    /// allocation: the particles are placed and validated (the DEM spring against
    /// its sub-step included), and the host memory the `backend` needs is
    /// compared with what this process may still take. `check` runs exactly this;
    /// `run` runs it before allocating the lattice.
    pub fn preflight(&self, backend: Backend, restart: bool) -> Result<Preflight> {
        use crate::resources::{self, EngineKind, Footprint};
        let parts = crate::model::particles(&self.case, &self.units, None)?;
        let spheres = crate::model::spheres(&self.case, &self.units, None)?;
        let np = parts.as_ref().map_or(0, |p| p.particles.len())
            + spheres.as_ref().map_or(0, |s| s.spheres.len());
        let coupling = self.case.particles.as_ref().map(|s| s.coupling);
        let u = &self.units;
        let cells = (u.nx as u64)
            .saturating_mul(u.ny as u64)
            .saturating_mul(u.nz as u64);
        let fp = Footprint {
            cells,
            three_d: u.nz > 1,
            particles: coupling.map(|c| (np as u64, c)),
            restart,
            auto: false,
        };
        let f64 = self.case.numerical.precision == "f64";
        let cpu_host = resources::host_bytes(&fp, EngineKind::Cpu);
        let cuda_host = resources::host_bytes(&fp, EngineKind::Cuda { f64 });
        let (nx, ny, nz) = (u.nx, u.ny, u.nz);
        let np_opt = coupling.map(|_| np);
        let cuda_device = if f64 {
            crate::cuda::CudaEngine::<f64>::bytes_needed(nx, ny, nz, np_opt)
        } else {
            crate::cuda::CudaEngine::<f32>::bytes_needed(nx, ny, nz, np_opt)
        } as u64;
        let pf = Preflight {
            particles: np,
            spheres: spheres.map(|s| s.spheres),
            cpu_host,
            cuda_host,
            cuda_device,
            available: resources::available_host_bytes(),
        };
        let need = match backend {
            Backend::Cpu => cpu_host,
            Backend::Cuda => cuda_host,
            // the CPU need is checked again if the CUDA engine does not open
            Backend::Auto => cuda_host.min(cpu_host),
        };
        pf.ensure_host(need, &format!("{} lattice", lattice_text(nx, ny, nz)))?;
        Ok(pf)
    }
}

/// Builds the engine's start: fresh from the case, or from a checkpoint. Returns
/// the init and the step it starts at. A checkpoint of another case is refused
/// (see [`start_checked`]).
pub fn start(prep: &Prepared, restart: Option<&Path>) -> Result<(EngineInit, u64)> {
    start_checked(prep, restart, false).map(|(i, s, _)| (i, s))
}

/// [`start`], also returning the precision the checkpoint was written in. The
/// checkpoint must come from a run of the same case (`identity`: physics and
/// numerics, not the run length or the output) with the same particles, or
/// from none; with `changed_case` a restart into a changed case goes ahead and
/// the differences are logged.
pub fn start_checked(
    prep: &Prepared,
    restart: Option<&Path>,
    changed_case: bool,
) -> Result<(EngineInit, u64, Option<String>)> {
    let mut init = crate::model::engine_init(&prep.case, &prep.units)?;
    let Some(path) = restart else {
        return Ok((init, 0, None));
    };
    let ck =
        output::read_checkpoint(path).with_context(|| format!("--restart {}", path.display()))?;
    let mut differs: Vec<String> = match Case::parse(&ck.case_text) {
        Ok(old) => crate::identity::diff(&old, &prep.case),
        Err(e) => vec![format!("the checkpoint's case does not parse here ({e})")],
    };
    let ck_np = ck.particle_count();
    let np = match (&init.particles, &init.spheres) {
        (Some(p), _) => Some(p.particles.len()),
        (_, Some(s)) => Some(s.spheres.len()),
        _ => None,
    };
    match (ck_np, np) {
        (Some(a), None) => differs.push(format!(
            "the checkpoint holds {a} particles, the case has none (they would be dropped)"
        )),
        (None, Some(b)) => differs.push(format!(
            "the checkpoint holds no particles, the case inserts {b}"
        )),
        (Some(a), Some(b)) if a != b => {
            differs.push(format!("the checkpoint holds {a} particles, the case {b}"))
        }
        _ => {}
    }
    if !differs.is_empty() {
        if !changed_case {
            bail!(
                "--restart {}: the checkpoint is of another case: {}. Restart with the case that wrote it, \
                 or pass --restart-into-changed-case to continue into this one",
                path.display(),
                differs.join("; ")
            );
        }
        tracing::warn!(
            "--restart-into-changed-case: continuing {} into a changed case: {}",
            path.display(),
            differs.join("; ")
        );
    }
    let u = &prep.units;
    if (ck.nx, ck.ny, ck.nz) != (u.nx, u.ny, u.nz) {
        bail!(
            "--restart {}: the checkpoint holds a {} lattice, the case needs {}",
            path.display(),
            lattice_text(ck.nx, ck.ny, ck.nz),
            lattice_text(u.nx, u.ny, u.nz)
        );
    }
    if let Some(pi) = init.particles.as_mut() {
        ck.restore_particles(pi)?;
    }
    if let Some(si) = init.spheres.as_mut() {
        ck.restore_spheres(si)?;
    }
    init.f = ck.f;
    Ok((init, ck.step, Some(ck.precision)))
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
    if let Some(s) = opts.steps {
        if s <= start_step {
            bail!(
                "--steps {s}: the run would stop before its first step (it starts at step {start_step}); give a later step"
            );
        }
    }
    if start_step >= total {
        bail!(
            "the run starts at step {start_step}, at or after the case's last step {total}: nothing to run; \
             raise numerical.steps or numerical.time to continue it"
        );
    }
    let end = opts.steps.unwrap_or(total).min(total).max(start_step);
    // the folder first: a second run into it, an unwritable folder or another
    // case's output stop the run before its first step
    let _folder = crate::folder::take(&prep.out_dir, &prep.case, &prep.case_text, opts.other_case)?;
    let (nx, ny) = (u.nx, u.ny);
    let n = u.nx * u.ny * u.nz;
    let flags = crate::model::flags(engine.params());
    let mut out = Output::create(
        &prep.out_dir,
        Grid::lattice(nx, ny, u.nz, u.dx),
        &prep.case_text,
        &u.table()
            .into_iter()
            .filter(|(k, _)| !["dx", "nx", "ny", "nz"].contains(&k.as_str()))
            .collect::<Vec<_>>(),
    )?;
    out.set_frame_options(case.output.frame_options(u))?;
    let spec = case.particles.as_ref();
    let coupling = spec.map(|s| s.coupling);
    let insert_after = spec.map_or(0, |s| s.insert_after);
    let recycle = spec.is_some_and(|s| s.recycle);
    let every = case.output.every;
    let ck_every = case.output.checkpoint_every;
    let check_every = case.numerical.check_every;
    let ck_path = prep.out_dir.join("checkpoint.h5");
    let probes_every = case.output.probes_every;
    let particle_check = spec.map(|s| ParticleCheck {
        domain: crate::particles::dem::Domain {
            nx: u.nx as f64,
            ny: u.ny as f64,
            periodic_x: case.numerical.boundary_x == crate::case::BoundaryX::Periodic || s.recycle,
        },
        walls: case.numerical.boundary_y == BoundaryY::Walls,
        contacts: s.coupling == Coupling::FourWay,
        wall_contacts: s.wall_contacts,
    });
    let inlet_outlet = case.numerical.boundary_x == crate::case::BoundaryX::InletOutlet;
    let mut probes = Probes::open(
        &prep.out_dir,
        start_step,
        u,
        &case.output.profiles_at,
        inlet_outlet,
    )?;
    let forces_every = case.output.forces_every;
    let average_after = case.output.average_after;
    let mut forces = (forces_every > 0).then(|| {
        Forces::open(
            &prep.out_dir,
            start_step,
            case.output.particle_history,
            average_after,
            case.is_3d(),
        )
    });
    let budget_every = case.output.budget_every;
    let mut budget = (budget_every > 0).then(|| {
        let body = spec.map_or(Default::default(), |s| ParticleBody {
            gravity: case.physical.gravity2().map(|g| u.acceleration_lb(g)),
            buoyancy: s.buoyancy,
        });
        Budget::open(&prep.out_dir, start_step, body, case.is_3d())
    });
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
        let budget_now = budget_every > 0 && next % budget_every == 0;
        let forces_now = forces_every > 0 && next % forces_every == 0;
        let check_now = next % check_every == 0
            || output_now
            || next == insert_after
            || probe_now
            || (forces_now && average_after.is_some_and(|a| next > a));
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
            if let Some(b) = budget.as_mut().filter(|_| budget_now) {
                b.before_dem(engine)?;
            }
            engine.dem_step(coupling == Some(Coupling::FourWay))?;
        }
        step = next;
        if check_now && fluid_on {
            if let Some(bad) = engine.check_stability(case.numerical.rho_range)? {
                save_logs(&mut probes, budget.as_mut(), forces.as_mut(), u)?;
                let (x, y, z) = (bad.cell % nx, (bad.cell / nx) % ny, bad.cell / (nx * ny));
                let at = if u.nz > 1 {
                    format!("x = {x}, y = {y}, z = {z}")
                } else {
                    format!("x = {x}, y = {y}")
                };
                bail!(
                    "unstable at step {step}: cell ({at}) has rho = {:e}, u = ({:e}, {:e}) (lattice units; allowed rho in {:?}). \
                     Output up to the last good frame is kept in {}. Lower numerical.lattice_velocity or raise the resolution.",
                    bad.rho, bad.ux, bad.uy, case.numerical.rho_range, prep.out_dir.display()
                );
            }
        }
        if particles_on && (step % check_every == 0 || output_now) {
            if let Some(s) = engine.spheres()? {
                if let Some(bad) =
                    first_bad_sphere(&s, &crate::engine::sphere_domain(engine.params(), recycle))
                {
                    save_logs(&mut probes, budget.as_mut(), forces.as_mut(), u)?;
                    bail!(
                        "particles unstable at step {step}: sphere {bad} {} (x = ({:e}, {:e}, {:e}) m, v = ({:e}, {:e}, {:e}) m/s); \
                         raise particles.stiffness(_lattice) or particles.substeps, or check the forces (physical.gravity, densities). \
                         Output up to the last good frame is kept in {}.",
                        if s.x[bad].iter().chain(&s.v[bad]).all(|v| v.is_finite()) {
                            "left the box through a wall"
                        } else {
                            "is no longer finite"
                        },
                        u.length(s.x[bad][0]),
                        u.length(s.x[bad][1]),
                        u.length(s.x[bad][2]),
                        u.velocity(s.v[bad][0]),
                        u.velocity(s.v[bad][1]),
                        u.velocity(s.v[bad][2]),
                        prep.out_dir.display()
                    );
                }
            }
            if let Some(pc) = &particle_check {
                if let Some(p) = engine.particles()? {
                    if let Some(bad) = crate::particles::check::first_bad(
                        &p,
                        &pc.domain,
                        pc.walls,
                        pc.contacts,
                        pc.wall_contacts,
                    ) {
                        save_logs(&mut probes, budget.as_mut(), forces.as_mut(), u)?;
                        bail!(
                            "particles unstable at step {step}: {}. Output up to the last good frame is kept in {}.",
                            describe_bad(&bad, &p, u),
                            prep.out_dir.display()
                        );
                    }
                }
            }
        }
        if probe_now {
            let values = match (&frozen, one_way && particles_on) {
                (Some((rho, vel)), true) => crate::engine::sample_fields(rho, vel, &probes.cells),
                _ => engine.sample(&probes.cells)?,
            };
            probes.record(step, u, &values);
        }
        if let Some(b) = budget.as_mut().filter(|_| budget_now) {
            b.record(step, engine, u)?;
        }
        if let Some(fr) = forces.as_mut().filter(|_| forces_now) {
            let fields = match average_after {
                Some(a) if step > a => match (&frozen, one_way && particles_on) {
                    (Some(fz), true) => Some(fz.clone()),
                    _ => Some(engine.macro_fields()?),
                },
                _ => None,
            };
            fr.record(step, engine, u, fields.as_ref())?;
        }
        if output_now || (probe_now && probes.unsaved() >= 100) {
            probes.save()?;
        }
        if let Some(b) = budget.as_mut().filter(|b| output_now || b.unsaved() >= 100) {
            b.save()?;
        }
        if let Some(fr) = forces
            .as_mut()
            .filter(|fr| output_now || fr.unsaved() >= 100)
        {
            fr.save(u)?;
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
            save_logs(&mut probes, budget.as_mut(), forces.as_mut(), u)?;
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

/// "nx x ny", or "nx x ny x nz" on the 3D lattice.
pub fn lattice_text(nx: usize, ny: usize, nz: usize) -> String {
    if nz > 1 {
        format!("{nx} x {ny} x {nz}")
    } else {
        format!("{nx} x {ny}")
    }
}

/// Writes what the time series hold (before stopping, or with a checkpoint).
fn save_logs(
    probes: &mut Probes,
    budget: Option<&mut Budget>,
    forces: Option<&mut Forces>,
    u: &Units,
) -> Result<()> {
    probes.save()?;
    if let Some(b) = budget {
        b.save()?;
    }
    forces.map_or(Ok(()), |f| f.save(u))
}

/// The first sphere that is not finite or whose centre left the box along a
/// closed axis (the DEM walls failed).
fn first_bad_sphere(
    s: &crate::particles::dem3::Spheres,
    d: &crate::particles::dem3::Domain3,
) -> Option<usize> {
    (0..s.len()).find(|&k| {
        let finite = s.x[k]
            .iter()
            .chain(&s.v[k])
            .chain(&s.omega[k])
            .all(|v| v.is_finite());
        !finite || (0..3).any(|a| !d.periodic[a] && !(0.0..=d.n[a]).contains(&s.x[k][a]))
    })
}

/// What the particle check needs of the case.
struct ParticleCheck {
    domain: crate::particles::dem::Domain,
    walls: bool,
    contacts: bool,
    wall_contacts: bool,
}

/// A bad particle state in words, SI units.
fn describe_bad(bad: &crate::particles::check::Bad, p: &Particles, u: &Units) -> String {
    use crate::particles::check::{Bad, MAX_OVERLAP};
    let at = |i: usize| {
        format!(
            "x = ({:e}, {:e}) m, v = ({:e}, {:e}) m/s, omega = {:e} rad/s",
            u.length(p.x[i][0]),
            u.length(p.x[i][1]),
            u.velocity(p.v[i][0]),
            u.velocity(p.v[i][1]),
            u.angular(p.omega[i])
        )
    };
    let fix = "raise particles.stiffness(_lattice) or particles.substeps, or check the forces (physical.gravity, densities)";
    match *bad {
        Bad::NotFinite { id } => format!(
            "particle {id} is no longer finite ({}): the particle dynamics went unstable; {fix}",
            at(id)
        ),
        Bad::Outside { id } => format!(
            "particle {id} left the domain [0, {:e}] x [0, {:e}] m other than through the x wrap ({}); {fix}",
            u.length(u.nx as f64),
            u.length(u.ny as f64),
            at(id)
        ),
        Bad::Overlap { i, j, overlap } => format!(
            "particles {i} and {j} overlap by {:.0} % of the smaller radius, more than {:.0} %: the contact failed \
             (particle {i}: {}; particle {j}: {}); {fix}",
            100.0 * overlap,
            100.0 * MAX_OVERLAP,
            at(i),
            at(j)
        ),
        Bad::WallOverlap { id, wall, overlap } => format!(
            "particle {id} overlaps the wall y = {} by {:.0} % of its radius, more than {:.0} % ({}); {fix}",
            if wall == 0 { "0".to_string() } else { format!("{:e} m", u.length(u.ny as f64)) },
            100.0 * overlap,
            100.0 * MAX_OVERLAP,
            at(id)
        ),
    }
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
    // to SI in place: no second copy of the lattice's fields (a 3D frame's
    // stride or slice is taken by the writer)
    let (mut rho, mut vel) = match fields {
        Some(f) => f,
        None => engine.macro_fields()?,
    };
    rho.iter_mut().for_each(|r| *r = u.density(*r));
    vel.iter_mut().for_each(|v| *v = u.velocity(*v));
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
            p.density.iter().map(|&d| u.density(d)).collect::<Vec<_>>(),
        )
    });
    let spheres = engine.spheres()?;
    let conv3 = spheres.as_ref().map(|s| {
        let l3 =
            |v: &[[f64; 3]], f: &dyn Fn(f64) -> f64| v.iter().map(|a| a.map(f)).collect::<Vec<_>>();
        (
            l3(&s.x, &|a| u.length(a)),
            l3(&s.v, &|a| u.velocity(a)),
            l3(&s.omega, &|w| u.angular(w)),
            s.radius.iter().map(|&r| u.length(r)).collect::<Vec<_>>(),
            l3(&s.force, &|f| u.force3(f)),
            l3(&s.torque, &|t| u.torque3(t)),
            s.density.iter().map(|&d| u.density(d)).collect::<Vec<_>>(),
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
        solid_fraction: (parts.is_some() || spheres.is_some()).then_some(sf.as_slice()),
        particles: conv.as_ref().map(|c| ParticleFrame {
            x: &c.0,
            v: &c.1,
            omega: &c.2,
            radius: &c.3,
            density: &c.6,
            force: &c.4,
            torque: &c.5,
        }),
        spheres: conv3.as_ref().map(|c| SphereFrame {
            x: &c.0,
            v: &c.1,
            omega: &c.2,
            radius: &c.3,
            density: &c.6,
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
    let particles = match (engine.particles()?, engine.spheres()?) {
        (Some(p), _) => output::checkpoint_particles(&p, engine.dem_history()?, frozen),
        (_, Some(s)) => output::checkpoint_spheres(&s, engine.dem_history()?, frozen),
        _ => Vec::new(),
    };
    let desc = engine.describe();
    output::write_checkpoint(
        path,
        &Checkpoint {
            step,
            nx: p.nx as usize,
            ny: p.ny as usize,
            nz: p.nz.max(1) as usize,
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
