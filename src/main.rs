//! `shearbox` command line: a thin layer over the library.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use clap::{Parser, Subcommand, ValueEnum};
use shearbox::figures;
use shearbox::ignition::protocol::{self, ProtocolError};
use shearbox::ignition::spec::Spec;
use shearbox::log::{self, Compress, LogError, LogFlags, ReplayOptions, Resimulate};
use shearbox::output::OutputError;
use shearbox::run::{self, Control, Progress, RunError};
use shearbox::scenario::{Method, Scenario};
use shearbox::sweep::{Sweep, SweepControl};
use shearbox::theory::table::{self, Axes, TableKind};
use shearbox::theory::{Coefficients, TheoryError};

#[derive(Parser)]
#[command(
    name = "shearbox",
    version,
    about = "Exact event-driven simulation of sheared gas-solid suspensions"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write summary.json and timeseries.csv.
    Run {
        /// Scenario file (RON).
        scenario: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Override a scenario field, e.g. --set particles=500 (RON value syntax).
        #[arg(long = "set", value_name = "FIELD=VALUE")]
        set: Vec<String>,
        /// Audit every collision and, periodically, all pairs for overlap (independent parry check).
        #[arg(long)]
        check: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Also write an MCAP log of the run to this file (written as FILE.partial, then renamed);
        /// overrides the file of the scenario's `output` section. The flags below override its
        /// other fields, and need one of the two.
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
        /// Collisions between exact states on /state (0: only the first and last state)
        /// [default: 1000].
        #[arg(long, value_name = "N")]
        state_every: Option<u64>,
        /// /scene frames per unit of simulated time (0: no /scene) [default: 10].
        #[arg(long, value_name = "F")]
        scene_fps: Option<f64>,
        /// Show only the first K particles in /scene.
        #[arg(long, value_name = "K")]
        scene_particles: Option<usize>,
        /// Log every collision on /collisions.
        #[arg(long)]
        collisions: bool,
        /// Chunk compression of the log [default: zstd].
        #[arg(long, value_enum)]
        mcap_compression: Option<Compress>,
        /// Continue the run logged in this MCAP file from its last state, bit for bit as if it
        /// had not stopped, to the scenario's end (the scenario must be the logged one).
        #[arg(long, value_name = "LOG")]
        resume: Option<PathBuf>,
    },
    /// Read an MCAP log, check it against itself, audit it for overlaps and re-simulate segments
    /// of the run (from a logged state to the next) to compare them bit for bit; print a summary.
    Replay {
        /// The log (.mcap).
        file: PathBuf,
        /// Which segments to re-simulate.
        #[arg(long, value_enum, default_value_t = Resimulate::Sample)]
        resimulate: Resimulate,
        /// Only read, check and audit: --resimulate none.
        #[arg(long, conflicts_with = "resimulate")]
        quick: bool,
        /// Threads of the re-simulation (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Instead of verifying, write the logged states within --from/--to to this file.
        #[arg(long, value_name = "FILE")]
        export: Option<PathBuf>,
        /// Format of --export.
        #[arg(long, value_enum, default_value_t = log::export::Format::Csv, requires = "export")]
        format: log::export::Format,
        /// Instead of verifying, print the run's summary recomputed from the bins in --from/--to.
        #[arg(long, conflicts_with = "export")]
        observables: bool,
        /// Start of the time window of --export and --observables.
        #[arg(long, value_name = "T", default_value_t = 0.0)]
        from: f64,
        /// End of the time window of --export and --observables.
        #[arg(long, value_name = "T", default_value_t = f64::INFINITY)]
        to: f64,
    },
    /// Print the paper's moment theory (Tsao & Koch 1995, sections 3-6) as a table.
    Theory {
        /// Which table.
        kind: TableKind,
        /// Stokes numbers: VALUE, START:STOP:COUNT or START:STOP:logCOUNT.
        #[arg(long, value_name = "RANGE")]
        st: Option<String>,
        /// Volume fractions, same syntax as --st.
        #[arg(long, value_name = "RANGE")]
        phi: Option<String>,
        /// Particle to gas density ratio rho_p/rho_f (nonlinear only; default 1000).
        #[arg(long, value_name = "RATIO")]
        density_ratio: Option<f64>,
        /// Use the coefficients as printed in the paper instead of the re-derived ones.
        #[arg(long)]
        published: bool,
        /// Write CSV to stdout instead of aligned columns.
        #[arg(long)]
        csv: bool,
    },
    /// Run a sweep of scenarios (in parallel, or as a ramp) and write sweep.csv, each point's
    /// results and the sweep's figure (its `figure` field; by default figures 1-2 when the
    /// Stokes number varies). Rerunning skips finished points.
    Sweep {
        /// Sweep file (RON).
        sweep: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Worker threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Folder for the figures (default: the output folder).
        #[arg(long)]
        figures: Option<PathBuf>,
        /// Audit every run for overlaps.
        #[arg(long)]
        check: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Run a long validation (minutes, not part of `cargo test`) and write its report.
    Validate {
        /// Which validation.
        what: Validation,
        /// Output folder (one sub-folder per sweep; the report is DIR/dsmc.md or DIR/errors.md).
        #[arg(long, default_value = "out/validate")]
        out: PathBuf,
        /// Also copy the report into this folder (e.g. docs/validation).
        #[arg(long)]
        report: Option<PathBuf>,
        /// Worker threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Locate the critical points of figure 9 by first-passage ensembles (ignition from rest,
    /// quenching from a large variance) over seeds and particle numbers, and draw the figure.
    Critical {
        /// Protocol file (RON), e.g. scenarios/fig9.ron.
        protocol: PathBuf,
        /// Output folder (runs.csv, ensembles.csv, critical.csv, critical.json).
        #[arg(long, default_value = "out/critical")]
        out: PathBuf,
        /// Folder for the figure (default: the output folder).
        #[arg(long)]
        figures: Option<PathBuf>,
        /// Worker threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Draw a sweep's figure (PNG and SVG; figures 1-2 unless the sweep names another) from its
    /// output folder, or figure 9 from a `critical` output folder.
    Plot {
        /// A sweep's output folder (holding sweep.csv).
        dir: PathBuf,
        /// Folder for the figures (default: the sweep's folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// The long validations.
#[derive(Clone, Copy, ValueEnum)]
enum Validation {
    /// MD against DSMC at St = 7, 10, 20; DSMC's convergence in the time step and N.
    Dsmc,
    /// The quoted standard errors against the scatter between seeds at three points.
    Errors,
}

/// A failure and its exit code: 2 for the user's mistakes, 1 for the program's, 130 when
/// interrupted.
struct Failure {
    message: String,
    code: u8,
}

/// Library errors that know whether the user can fix them (exit code 2) or not (1).
macro_rules! failure_from {
    ($($t:ty),*) => {$(
        impl From<$t> for Failure {
            fn from(e: $t) -> Self {
                Failure {
                    code: if e.is_user_error() { 2 } else { 1 },
                    message: e.to_string(),
                }
            }
        }
    )*};
}

failure_from!(RunError, TheoryError, ProtocolError, LogError, OutputError);

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

fn dispatch(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Run {
            scenario,
            out,
            set,
            check,
            quiet,
            mcap,
            state_every,
            scene_fps,
            scene_particles,
            collisions,
            mcap_compression,
            resume,
        } => {
            let sc = Scenario::load(&scenario, &set).map_err(user_error)?;
            if sc.method == Method::DSMC && (mcap.is_some() || resume.is_some()) {
                return Err(user_error(
                    "--mcap and --resume work on MD trajectories, and DSMC has no positions; drop them or use method: MD",
                ));
            }
            let flags = LogFlags {
                mcap,
                state_every,
                scene_fps,
                scene_particles,
                collisions,
                compression: mcap_compression,
            };
            let spec = flags.spec(&sc, &out).map_err(user_error)?;
            let mut folder = run::prepare_output(&out)?;
            let control = Control {
                check,
                progress: if !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
                    Progress::Bar
                } else {
                    Progress::Hidden
                },
                ..Control::default()
            };
            let signal = stop_on_signals(&control.stop);
            announce(&sc);
            let (outcome, log_file) = match (&resume, spec) {
                (Some(from), spec) => {
                    let (outcome, path, cp) = log::resume_run(&sc, &control, from, spec.as_ref())?;
                    if let Some(why) = &cp.truncated {
                        eprintln!(
                            "note: {} is truncated ({why}); resumed from its last complete state",
                            from.display()
                        );
                    }
                    eprintln!(
                        "resumed at t = {} after {} collisions",
                        cp.snapshot.now, cp.snapshot.counters.collisions
                    );
                    (outcome, path)
                }
                (None, Some(spec)) => {
                    let (outcome, path) = log::run_logged(&sc, &control, &spec)?;
                    (outcome, Some(path))
                }
                (None, None) => (run::execute(&sc, &control)?, None),
            };
            let mut files = run::write_outcome(&mut folder, &outcome)?;
            files.extend(log_file);
            let mut lines = outcome.report_lines();
            let result = lines.pop().unwrap_or_default();
            lines.iter().for_each(|w| eprintln!("{w}"));
            eprintln!("{result}; wrote {}", shown(&files));
            match interrupted(&signal) {
                Some((name, code)) if outcome.partial() => Err(Failure {
                    message: format!(
                        "stopped by {name}: the files above hold what was measured so far (\"partial\": true)"
                    ),
                    code,
                }),
                _ if outcome.stopped_by_itself() => Err(user_error(
                    "the run could not reach its end (see the warning above); its files hold what was measured (\"partial\": true)",
                )),
                _ => Ok(()),
            }
        }
        Command::Replay {
            file,
            resimulate,
            quick,
            threads,
            export,
            format,
            observables,
            from,
            to,
        } => {
            let window = log::export::Window { from, to };
            if let Some(out) = export {
                let (frames, truncated) = log::export::export_frames(&file, window, format, &out)?;
                eprintln!(
                    "wrote {frames} frames to {}{}",
                    out.display(),
                    cut_short(truncated)
                );
                return Ok(());
            }
            if observables {
                let (outcome, bins, truncated) = log::export::observables(&file, window)?;
                println!(
                    "{}",
                    serde_json::to_string_pretty(&outcome.summary).expect("plain JSON")
                );
                eprintln!(
                    "recomputed from the {bins} logged bins within t = {from} .. {to}{}",
                    cut_short(truncated)
                );
                return Ok(());
            }
            at_least_one(threads)?;
            let resimulate = if quick { Resimulate::None } else { resimulate };
            let found = log::replay(
                &file,
                ReplayOptions {
                    resimulate,
                    threads,
                },
            )?;
            print!("{found}");
            match found.truncated {
                Some(why) if found.data_complete => Err(user_error(format!(
                    "{} is truncated or damaged after its data section ({why}); the summary above covers all its data",
                    file.display()
                ))),
                Some(why) => Err(user_error(format!(
                    "{} is truncated ({why}); the summary above covers its complete chunks up to t = {}",
                    file.display(),
                    found.span.1
                ))),
                None => Ok(()),
            }
        }
        Command::Theory {
            kind,
            st,
            phi,
            density_ratio,
            published,
            csv,
        } => {
            let sweep = |s: Option<String>| s.map(|s| s.parse::<table::Sweep>()).transpose();
            let axes = Axes {
                st: sweep(st)?,
                phi: sweep(phi)?,
                density_ratio,
            };
            let coeffs = if published {
                Coefficients::Published
            } else {
                Coefficients::Rederived
            };
            let t = table::table(kind, &axes, coeffs)?;
            print!("{}", if csv { t.to_csv() } else { t.to_text() });
            Ok(())
        }
        Command::Sweep {
            sweep,
            out,
            threads,
            figures,
            check,
            quiet,
        } => {
            let spec = Sweep::load(&sweep).map_err(user_error)?;
            at_least_one(threads)?;
            let control = SweepControl {
                threads,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                check,
                ..SweepControl::default()
            };
            let signal = stop_on_signals(&control.stop);
            let report = shearbox::sweep::run(&spec, &out, &control)?;
            eprintln!(
                "{} of {} points finished ({} runs now, {} found done) in {:.1} s; wrote {}",
                report.finished.len(),
                report.points,
                report.ran,
                report.skipped,
                report.wall_seconds,
                shown(&report.files)
            );
            let stokes: Vec<f64> = report
                .finished
                .iter()
                .filter_map(|(_, s)| s["stokes"].as_f64())
                .collect();
            let figure = spec.figure.or_else(|| {
                stokes
                    .iter()
                    .any(|&s| s != stokes[0])
                    .then_some(figures::Figure::Rheology)
            });
            if let Some(figure) = figure.filter(|_| !report.finished.is_empty()) {
                let dir = figures.unwrap_or_else(|| out.clone());
                shearbox::output::writable(&dir)?;
                let files = figure.draw(&out, &dir).map_err(user_error)?;
                eprintln!("figures: {}", shown(&files));
            }
            if report.finished.len() < report.points {
                let (why, code, fix) = match interrupted(&signal) {
                    Some((name, code)) => (
                        format!("stopped by {name}"),
                        code,
                        "rerun the same command to finish the rest",
                    ),
                    None => (
                        report.unfinished.clone(),
                        1,
                        "change what stopped that run, then rerun the same command",
                    ),
                };
                return Err(Failure {
                    message: format!(
                        "{why}: {} of {} points are finished and kept in {}; {fix}",
                        report.finished.len(),
                        report.points,
                        out.display()
                    ),
                    code,
                });
            }
            Ok(())
        }
        Command::Validate {
            what,
            out,
            report,
            threads,
            quiet,
        } => {
            at_least_one(threads)?;
            let control = SweepControl {
                threads,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                ..SweepControl::default()
            };
            let signal = stop_on_signals(&control.stop);
            let (mut found, name, failed) = match what {
                Validation::Dsmc => (
                    shearbox::validate::dsmc(&out, &control)?,
                    "dsmc.md",
                    "MD and DSMC disagree beyond the criterion (see the table)",
                ),
                Validation::Errors => (
                    shearbox::validate::errors::errors(&out, &control)?,
                    "errors.md",
                    "the quoted errors do not match the scatter between seeds (see the tables)",
                ),
            };
            if let Some(dir) = report {
                shearbox::output::writable(&dir)?;
                let copy = dir.join(name);
                shearbox::output::write_atomic(&copy, found.markdown.as_bytes()).map_err(
                    |reason| RunError::Output {
                        path: copy.display().to_string(),
                        reason,
                    },
                )?;
                found.files.push(copy);
            }
            print!("{}", found.markdown);
            eprintln!("wrote {}", shown(&found.files));
            if !found.complete {
                let (why, code) = stop_cause(&signal);
                return Err(Failure {
                    message: format!(
                        "{why}: finished runs are kept in {}; rerun the same command to finish",
                        out.display()
                    ),
                    code,
                });
            }
            if !found.passed {
                return Err(Failure {
                    message: failed.into(),
                    code: 1,
                });
            }
            Ok(())
        }
        Command::Critical {
            protocol,
            out,
            figures,
            threads,
            quiet,
        } => {
            let spec = Spec::load(&protocol).map_err(user_error)?;
            at_least_one(threads)?;
            let control = protocol::Control {
                threads,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                ..Default::default()
            };
            let signal = stop_on_signals(&control.stop);
            let (found, mut files) = protocol::run(&spec, &out, &control)?;
            let dir = figures.unwrap_or_else(|| out.clone());
            shearbox::output::writable(&dir)?;
            files.extend(figures::critical::draw(&out, &dir).map_err(user_error)?);
            let (n, wall) = (found.ensembles.len(), found.wall_seconds);
            eprintln!("{n} ensembles in {wall:.1} s; wrote {}", shown(&files));
            if found.partial {
                let (why, code) = stop_cause(&signal);
                let message = format!("{why}: {} holds the finished ensembles", out.display());
                return Err(Failure { message, code });
            }
            Ok(())
        }
        Command::Plot { dir, out } => {
            let target = out.unwrap_or_else(|| dir.clone());
            shearbox::output::writable(&target)?;
            if dir.join("critical.json").exists() {
                let files = figures::critical::draw(&dir, &target).map_err(user_error)?;
                eprintln!("wrote {}", shown(&files));
                return Ok(());
            }
            // The sweep records its figure in sweep.json; older sweeps drew figures 1-2.
            let figure = std::fs::read_to_string(dir.join("sweep.json"))
                .ok()
                .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
                .and_then(|meta| serde_json::from_value(meta["figure"].clone()).ok())
                .flatten()
                .unwrap_or(figures::Figure::Rheology);
            let files = figure.draw(&dir, &target).map_err(user_error)?;
            eprintln!("wrote {}", shown(&files));
            Ok(())
        }
    }
}

/// The note on an export from a log cut short (`why`, if it is).
fn cut_short(why: Option<String>) -> String {
    let note = |why| format!(" (the log is truncated: {why}; read up to its last complete chunk)");
    why.map(note).unwrap_or_default()
}

/// Print the expected cost of a large run before it starts.
fn announce(sc: &Scenario) {
    let collisions = sc.expected_collisions();
    if collisions > shearbox::scenario::ANNOUNCE_COLLISIONS {
        let hours = collisions / ASSUMED_RATE / 3600.0;
        eprintln!(
            "expected about {collisions:.1e} collisions: about {hours:.1} h at {ASSUMED_RATE:e} collisions/s (set max_events to cap it)"
        );
    }
}

/// Collisions per second assumed for [`announce`]'s estimate (MD at N = 10^4, phi = 0.01).
const ASSUMED_RATE: f64 = 1e5;

/// `--threads 0` is a mistake.
fn at_least_one(threads: Option<usize>) -> Result<(), Failure> {
    match threads {
        Some(0) => Err(user_error("--threads must be at least 1")),
        _ => Ok(()),
    }
}

/// The signals that ask a run to stop cleanly: Ctrl-C, `kill` and batch schedulers' time
/// limits (SIGTERM, then SIGKILL after a grace period), a closed terminal, a CPU-time limit.
const STOP_SIGNALS: [(i32, &str); 4] = [
    (signal_hook::consts::SIGINT, "SIGINT (Ctrl-C)"),
    (signal_hook::consts::SIGTERM, "SIGTERM"),
    (signal_hook::consts::SIGHUP, "SIGHUP"),
    (signal_hook::consts::SIGXCPU, "SIGXCPU"),
];

/// The first of [`STOP_SIGNALS`] sets `stop` (the run finishes its event and writes its partial
/// results) and is recorded in the returned cell; a second one ends the process at once with
/// 128 + its number. If a handler cannot be installed the signal keeps its default action.
fn stop_on_signals(stop: &Arc<AtomicBool>) -> Arc<AtomicUsize> {
    let which = Arc::new(AtomicUsize::new(0));
    for (signal, _) in STOP_SIGNALS {
        let _ =
            signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, stop.clone());
        let _ = signal_hook::flag::register_usize(signal, which.clone(), signal as usize);
        let _ = signal_hook::flag::register(signal, stop.clone());
    }
    which
}

/// Why work ended unfinished: a stop signal (exit 128 + its number) or, without one, runs that
/// stopped early by their own limits (exit 1).
fn stop_cause(which: &AtomicUsize) -> (String, u8) {
    match interrupted(which) {
        Some((name, code)) => (format!("stopped by {name}"), code),
        None => (
            "some runs stopped before their end (see max_events)".into(),
            1,
        ),
    }
}

/// The name and exit code (128 + its number) of the stop signal received, if any.
fn interrupted(which: &AtomicUsize) -> Option<(&'static str, u8)> {
    let got = which.load(Ordering::Relaxed) as i32;
    STOP_SIGNALS
        .iter()
        .find(|(s, _)| *s == got)
        .map(|&(s, name)| (name, (128 + s) as u8))
}

/// A mistake the user can fix: exit code 2.
fn user_error(e: impl std::fmt::Display) -> Failure {
    Failure {
        message: e.to_string(),
        code: 2,
    }
}

fn shown(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
