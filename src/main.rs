//! `psc-lbm`: run, check and benchmark cases from the command line.
use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use psc_lbm::case::Case;
use psc_lbm::sim::{self, Ending, Prepared, RunOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "psc-lbm",
    version,
    about = "D2Q9 lattice Boltzmann with partially saturated cells and DEM"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
    /// More log output: -v debug, -vv trace (RUST_LOG, when set, decides instead).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Only warnings, errors and the one line of what ran: no table, no progress bar, no file list.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// the CUDA engine if a device and the kernels are there, else the CPU engine
    Auto,
    /// the f64 CPU reference engine (all cores)
    Cpu,
    /// the CUDA engine (fp32 unless the case asks for numerical.precision = "f64")
    Cuda,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a case.
    Run {
        /// The TOML case file.
        case: PathBuf,
        /// Engine to run on.
        #[arg(long, value_enum, default_value = "auto")]
        backend: Backend,
        /// CUDA device ordinal.
        #[arg(long, default_value_t = 0)]
        device: usize,
        /// Stop after this step (a checkpoint is written there); at least 1, and
        /// after the step a restart starts at.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        steps: Option<u64>,
        /// Output folder (default: the case's output.dir, else out/<case name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue from a checkpoint written by an earlier run.
        #[arg(long)]
        restart: Option<PathBuf>,
        /// With --restart: continue a checkpoint of another case (changed physics,
        /// numerics or particles) into this one; the differences are logged.
        #[arg(long, requires = "restart")]
        restart_into_changed_case: bool,
        /// Replace the output of another case found in the output folder
        /// (otherwise such a run is refused).
        #[arg(long, conflicts_with = "restart_into_changed_case")]
        overwrite: bool,
        /// Override a key of the case: KEY=VALUE, e.g. numerical.cells_across=2000
        /// (repeatable; validated like the file; the effective case is stored
        /// with the output).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Remove a key or a table of the case before the --set overrides, e.g.
        /// `--unset particles` (repeatable).
        #[arg(long = "unset", value_name = "KEY")]
        unsets: Vec<String>,
    },
    /// Validate a case as a run would, without running it: the derived lattice
    /// numbers, the particles, and the memory each engine needs.
    Check {
        /// The TOML case file.
        case: PathBuf,
        /// The engine whose memory needs must fit this machine.
        #[arg(long, value_enum, default_value = "auto")]
        backend: Backend,
        /// Override a key of the case: KEY=VALUE (repeatable), as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Remove a key or a table of the case (repeatable), as for `run`.
        #[arg(long = "unset", value_name = "KEY")]
        unsets: Vec<String>,
        /// Print the derived numbers as one JSON object (for scripts) instead of
        /// the table; the memory check of the engines is skipped.
        #[arg(long, conflicts_with = "print_case")]
        json: bool,
        /// Print the effective case (the file with the overrides applied, as a run
        /// stores it) instead of the table.
        #[arg(long)]
        print_case: bool,
    },
    /// Run a parameter study: every run of a sweep file (a base case and the
    /// keys to vary, or a table of runs), each a `run` of its own, with resume
    /// (a finished run is not rerun, a stopped one continues from its
    /// checkpoint), and one CSV summary (src/sweep.rs documents the file).
    Sweep {
        /// The TOML sweep file.
        sweep: PathBuf,
        /// Engine of every run.
        #[arg(long, value_enum, default_value = "auto")]
        backend: Backend,
        /// CUDA devices to use, one run on each at a time (e.g. 0,1,2,3).
        #[arg(long, value_delimiter = ',', default_value = "0")]
        devices: Vec<usize>,
        /// Runs at a time on each device (small runs that fit on one card together).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=64))]
        per_device: u64,
        /// Runs at a time with --backend cpu (each uses every core: more than 1
        /// only for small runs).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=256))]
        jobs: u64,
        /// Only the runs whose place in the sweep is i modulo N (a job array's
        /// task i of N); the summary is summary_i_of_N.csv.
        #[arg(long, value_name = "i/N")]
        shard: Option<String>,
    },
    /// Build features and the CUDA devices this machine has.
    Info,
    /// Benchmark the engines (MLUPS) on the 4000 x 1000 channel.
    Bench {
        /// Engine to measure (auto: as cpu).
        #[arg(long, value_enum, default_value = "cpu")]
        backend: Backend,
        /// Steps per measurement.
        #[arg(long, default_value_t = 30)]
        steps: u64,
        /// Only one part of the CUDA bench (the copy bandwidth is always
        /// measured): the fluid-only lattices, the spheres or the disks.
        #[arg(long, value_enum)]
        only: Option<psc_lbm::bench::Part>,
    },
}

fn main() {
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => "warn",
        (false, 0) => "info",
        (false, 1) => "debug",
        (false, _) => "trace",
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level)),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = real_main(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

impl From<Backend> for sim::Backend {
    fn from(b: Backend) -> Self {
        match b {
            Backend::Auto => sim::Backend::Auto,
            Backend::Cpu => sim::Backend::Cpu,
            Backend::Cuda => sim::Backend::Cuda,
        }
    }
}

/// Writes to stdout; a closed stdout (`psc-lbm info | head`) ends the program
/// quietly instead of with a panic.
fn out(s: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(s.as_bytes()).and_then(|()| o.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(1);
    }
}

/// `println!` through [`out`].
macro_rules! outln {
    ($($t:tt)*) => { out(&format!("{}\n", format_args!($($t)*))) };
}

fn real_main(cli: Cli) -> Result<()> {
    let quiet = cli.quiet;
    let wall = std::time::Instant::now();
    let since = std::time::SystemTime::now() - std::time::Duration::from_secs(1);
    match cli.cmd {
        Cmd::Check {
            case,
            backend,
            sets,
            unsets,
            json,
            print_case,
        } => {
            let (c, text) = Case::load_with(&case, &sets, &unsets)?;
            if print_case {
                out(&text);
                return Ok(());
            }
            let prep = Prepared::new(c, text, &case, None)?;
            if json {
                // the case's numbers, whatever this machine's memory
                outln!("{}", psc_lbm::report::check_json(&prep));
                return Ok(());
            }
            let pf = prep.preflight(backend.into(), false)?;
            out(&psc_lbm::report::check_table(&prep, Some(&pf)));
            out(&pf.describe());
            Ok(())
        }
        Cmd::Sweep {
            sweep,
            backend,
            devices,
            per_device,
            jobs,
            shard,
        } => {
            let opts = psc_lbm::sweep::Options {
                backend: match backend {
                    Backend::Auto => "auto",
                    Backend::Cpu => "cpu",
                    Backend::Cuda => "cuda",
                }
                .into(),
                devices,
                per_device: per_device as usize,
                jobs: jobs as usize,
                shard: shard
                    .as_deref()
                    .map(psc_lbm::sweep::parse_shard)
                    .transpose()?,
                progress: !quiet,
            };
            let (summary, results) = psc_lbm::sweep::run(&sweep, &opts)?;
            let failed = results
                .iter()
                .filter(|(_, s)| matches!(s, psc_lbm::sweep::Status::Failed(_)))
                .count();
            println!(
                "sweep: {} runs, {failed} failed; summary {}",
                results.len(),
                summary.display()
            );
            if failed > 0 {
                anyhow::bail!(
                    "{failed} of {} runs failed (their run.log says why)",
                    results.len()
                );
            }
            Ok(())
        }
        Cmd::Info => {
            outln!("psc-lbm {}", env!("CARGO_PKG_VERSION"));
            outln!(
                "engines: cpu (f64, {} threads)",
                rayon::current_num_threads()
            );
            if psc_lbm::cuda::built_with_kernels() {
                outln!("cuda kernels: {}", psc_lbm::cuda::images());
            } else {
                outln!("cuda kernels: {}", psc_lbm::cuda::NOT_BUILT);
            }
            match psc_lbm::cuda::devices() {
                Ok(d) if d.is_empty() => outln!("cuda: no devices"),
                Ok(d) => {
                    for (k, name) in d.iter().enumerate() {
                        outln!("cuda device {k}: {name}");
                    }
                }
                Err(e) => outln!("cuda: {e:#}"),
            }
            Ok(())
        }
        Cmd::Bench {
            backend,
            steps,
            only,
        } => psc_lbm::bench::run(backend == Backend::Cuda, steps, only),
        Cmd::Run {
            case,
            backend,
            device,
            steps,
            out,
            restart,
            restart_into_changed_case,
            overwrite,
            sets,
            unsets,
        } => {
            let (c, text) = Case::load_with(&case, &sets, &unsets)?;
            let prep = Prepared::new(c, text, &case, out)?;
            let pf = prep.preflight(backend.into(), restart.is_some())?;
            if !quiet {
                print!("{}", psc_lbm::report::check_table(&prep, Some(&pf)));
            }
            let (init, start, ck_precision) =
                sim::start_checked(&prep, restart.as_deref(), restart_into_changed_case)?;
            let frozen = init.frozen();
            let precision = prep.case.numerical.precision.clone();
            let mut engine: Box<dyn psc_lbm::engine::Engine> = match backend {
                Backend::Cpu => Box::new(psc_lbm::cpu::CpuEngine::new(init)?),
                Backend::Cuda => psc_lbm::cuda::open(init, device, &precision)?,
                Backend::Auto => match psc_lbm::cuda::open(init.clone(), device, &precision) {
                    Ok(e) => e,
                    Err(e) => {
                        tracing::warn!("--backend auto: using the CPU engine ({e:#})");
                        pf.ensure_host(pf.cpu_host, "run on the CPU engine")?;
                        Box::new(psc_lbm::cpu::CpuEngine::new(init)?)
                    }
                },
            };
            if !quiet {
                println!("engine: {}", engine.describe());
            }
            let engine_precision = if engine.describe().contains("f32") {
                "f32"
            } else {
                "f64"
            };
            if let Some(ck) = ck_precision.filter(|p| p != engine_precision) {
                if !restart_into_changed_case {
                    anyhow::bail!(
                        "--restart: the checkpoint was written by an engine in {ck}, this run's engine computes in {engine_precision}; \
                         the result would not continue the run bit for bit. Use the same engine and precision, \
                         or pass --restart-into-changed-case"
                    );
                }
                tracing::warn!("--restart-into-changed-case: a {ck} checkpoint continues in {engine_precision}");
            }
            let stop = Arc::new(AtomicBool::new(false));
            {
                let s = stop.clone();
                ctrlc::set_handler(move || {
                    if s.swap(true, Ordering::SeqCst) {
                        std::process::exit(130);
                    }
                    eprintln!(
                        "\ninterrupted (Ctrl-C or SIGTERM): finishing the step and writing a checkpoint \
                         (Ctrl-C again to abort)"
                    );
                })
                .context("installing the Ctrl-C handler")?;
            }
            let opts = RunOptions {
                steps,
                out: None,
                restart,
                progress: !quiet,
                other_case: if overwrite {
                    sim::OtherCase::Overwrite
                } else if restart_into_changed_case {
                    sim::OtherCase::Continue
                } else {
                    sim::OtherCase::Refuse
                },
            };
            let rep = sim::run(&prep, engine.as_mut(), start, &opts, frozen, stop)?;
            let frozen_note = if rep.fluid_steps < rep.steps_run {
                format!(
                    " (fluid updated in {} of the steps: one-way, frozen after insertion)",
                    rep.fluid_steps
                )
            } else {
                String::new()
            };
            // this line's form is read by scripts/paper.sh and paper_report.py
            println!(
                "ran {} steps (to step {}) in {:.2} s: {:.1} MLUPS{frozen_note}",
                rep.steps_run, rep.last_step, rep.seconds, rep.mlups
            );
            if !quiet {
                println!(
                    "wall time {:.2} s (time loop {:.2} s); wrote into {}:",
                    wall.elapsed().as_secs_f64(),
                    rep.seconds,
                    prep.out_dir.display()
                );
                for line in psc_lbm::report::written_files(&prep.out_dir, &rep.frames, since) {
                    println!("  {line}");
                }
            }
            if let Some(peak) = psc_lbm::resources::peak_resident_bytes().filter(|_| !quiet) {
                let estimate = if engine.describe().starts_with("cpu") {
                    pf.cpu_host
                } else {
                    pf.cuda_host
                };
                println!(
                    "peak memory {} (host; estimated before the run: {})",
                    psc_lbm::resources::gib(peak),
                    psc_lbm::resources::gib(estimate)
                );
            }
            match rep.ending {
                Ending::Done => {}
                Ending::StepLimit(ck) => println!("step limit: checkpoint {}", ck.display()),
                Ending::Interrupted(ck) => {
                    println!("interrupted: checkpoint {}", ck.display());
                    std::process::exit(130);
                }
            }
            Ok(())
        }
    }
}
