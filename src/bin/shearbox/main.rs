//! `shearbox` command line: a thin layer over the library.

mod args;
mod choices;
mod cluster;
mod examples;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use shearbox::app::figures;
use shearbox::app::ignition::protocol::{self, ProtocolError};
use shearbox::app::ignition::spec::Spec;
use shearbox::app::replay::{self, ReplayOptions, Resimulate, export};
use shearbox::app::run::{self, Control, Progress, RunError};
use shearbox::app::signals::{Signals, on_stop_signals};
use shearbox::app::sweep::shard::Shard;
use shearbox::app::sweep::{Figure, Part, Sweep, SweepControl};
use shearbox::io::log::{LogError, LogFlags};
use shearbox::io::output::OutputError;
use shearbox::scenario::{Method, Scenario};
use shearbox::theory::table::{self, Axes};
use shearbox::theory::{Coefficients, TheoryError};

use args::{Cli, Command, Validation};

/// A failure and its exit code: 2 for the user's mistakes, 1 for the program's, 128 + n when
/// stopped by signal n (docs/reference.md).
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
                compression: mcap_compression.map(Into::into),
            };
            let spec = flags.spec(&sc, &out).map_err(user_error)?;
            if let Some(spec) = &spec {
                spec.check_path(&scenario, &out, &run::RESULT_FILES)
                    .map_err(user_error)?;
            }
            if resume.is_none() {
                run::check_memory(&sc)?;
            }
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
            let signal = on_stop_signals(&control.stop);
            if let Some(cost) = sc.cost_note() {
                eprintln!("{cost}");
            }
            let (outcome, log_file) = match (&resume, spec) {
                (Some(from), spec) => {
                    let (outcome, path, cp) =
                        replay::resume_run(&sc, &control, from, spec.as_ref())?;
                    if let Some(why) = &cp.truncated {
                        eprintln!(
                            "note: {} is truncated or damaged ({why}); resumed from its last complete state",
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
                    let (outcome, path) = run::run_logged(&sc, &control, &spec)?;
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
            match signal.received() {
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
            let window = export::Window::new(from, to)?;
            if let Some(out) = export {
                let (frames, truncated) =
                    export::export_frames(&file, window, format.into(), &out)?;
                eprintln!(
                    "wrote {frames} frames to {}{}",
                    out.display(),
                    cut_short(truncated)
                );
                return Ok(());
            }
            if observables {
                let (outcome, bins, truncated) = export::observables(&file, window)?;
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
            let resimulate = if quick {
                Resimulate::None
            } else {
                resimulate.into()
            };
            let found = replay::replay(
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
            let t = table::table(kind.into(), &axes, coeffs)?;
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
            shard,
            collect,
        } => {
            let part = match (shard, collect) {
                (Some(s), _) => Part::Shard(s.parse::<Shard>().map_err(user_error)?),
                (None, true) => Part::Collect,
                (None, false) => Part::All,
            };
            let spec = Sweep::load(&sweep).map_err(user_error)?;
            at_least_one(threads)?;
            let control = SweepControl {
                threads,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                check,
                part,
                ..SweepControl::default()
            };
            let signal = on_stop_signals(&control.stop);
            let report = shearbox::app::sweep::run(&spec, &out, &control)?;
            if let Part::Shard(s) = part {
                eprintln!(
                    "share {s}: {} runs now, {} found done, in {:.1} s; {} of {} points complete in {}; wrote {}",
                    report.ran,
                    report.skipped,
                    report.wall_seconds,
                    report.points,
                    spec.points.len(),
                    out.display(),
                    shown(&report.files)
                );
                if signal.received().is_some() || !report.unfinished.is_empty() {
                    let (why, code) = stop_cause(&signal, &report.unfinished);
                    return Err(Failure {
                        message: format!(
                            "{why}: share {s} is unfinished; rerun the same command to finish it"
                        ),
                        code,
                    });
                }
                return Ok(());
            }
            if part == Part::Collect && report.files.is_empty() {
                return Err(Failure {
                    message: format!("{}: {}", out.display(), report.unfinished),
                    code: 1,
                });
            }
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
                    .then_some(Figure::Rheology)
            });
            if let Some(figure) = figure.filter(|_| !report.finished.is_empty()) {
                let dir = figures.unwrap_or_else(|| out.clone());
                shearbox::io::output::writable(&dir)?;
                let files = figures::draw(figure, &out, &dir).map_err(user_error)?;
                eprintln!("figures: {}", shown(&files));
            }
            if report.finished.len() < report.points {
                let (why, code) = stop_cause(&signal, &report.unfinished);
                let fix = match signal.received() {
                    Some(_) => "rerun the same command to finish the rest",
                    None => "change what stopped that run, then rerun the same command",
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
        Command::Slurm { what } => cluster::slurm(what),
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
            let signal = on_stop_signals(&control.stop);
            let (mut found, name, failed) = match what {
                Validation::Dsmc => (
                    shearbox::app::validate::dsmc(&out, &control)?,
                    "dsmc.md",
                    "MD and DSMC disagree beyond the criterion (see the table)",
                ),
                Validation::Errors => (
                    shearbox::app::validate::errors::errors(&out, &control)?,
                    "errors.md",
                    "the quoted errors do not match the scatter between seeds (see the tables)",
                ),
            };
            if let Some(dir) = report {
                shearbox::io::output::writable(&dir)?;
                let copy = dir.join(name);
                shearbox::io::output::write_atomic(&copy, found.markdown.as_bytes()).map_err(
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
                let (why, code) = stop_cause(&signal, UNFINISHED);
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
            shard,
            collect,
        } => {
            let shard = shard
                .map(|s| s.parse::<Shard>())
                .transpose()
                .map_err(user_error)?;
            let spec = Spec::load(&protocol).map_err(user_error)?;
            at_least_one(threads)?;
            let control = protocol::Control {
                threads,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                ..Default::default()
            };
            let signal = on_stop_signals(&control.stop);
            if let Some(s) = shard {
                let r = shearbox::app::ignition::shard::run_share(&spec, &out, s, &control)?;
                let balance = r.overall_balance().map_or(String::new(), |b| {
                    format!(" (largest share {b:.3} times the mean expected cost)")
                });
                eprintln!(
                    "share {s}: {} runs in {} stages{balance}; {}",
                    r.ran,
                    r.stages,
                    if r.stopped {
                        "stopped"
                    } else {
                        "no stage is left: collect with --collect"
                    }
                );
                if r.stopped {
                    let (why, code) = stop_cause(&signal, UNFINISHED);
                    return Err(Failure {
                        message: format!(
                            "{why}: share {s} is unfinished; rerun the same command to finish it"
                        ),
                        code,
                    });
                }
                return Ok(());
            }
            let (found, mut files) = if collect {
                let threads = threads.unwrap_or(1);
                match shearbox::app::ignition::shard::collect(&spec, &out, threads)? {
                    Ok(done) => done,
                    Err(unfinished) => {
                        return Err(Failure {
                            message: format!("{}: {unfinished}", out.display()),
                            code: 1,
                        });
                    }
                }
            } else {
                protocol::run(&spec, &out, &control)?
            };
            let dir = figures.unwrap_or_else(|| out.clone());
            shearbox::io::output::writable(&dir)?;
            files.extend(figures::critical::draw(&out, &dir).map_err(user_error)?);
            let (n, wall) = (found.ensembles.len(), found.wall_seconds);
            eprintln!("{n} ensembles in {wall:.1} s; wrote {}", shown(&files));
            if found.partial {
                let (why, code) = stop_cause(&signal, UNFINISHED);
                let message = format!("{why}: {} holds the finished ensembles", out.display());
                return Err(Failure { message, code });
            }
            Ok(())
        }
        Command::Example { name: None } => {
            print!("{}", examples::list());
            Ok(())
        }
        Command::Example { name: Some(name) } => match examples::find(&name) {
            Some(text) => {
                print!("{text}");
                Ok(())
            }
            None => Err(user_error(format!(
                "no example called {name:?}; `shearbox example` lists them"
            ))),
        },
        Command::Plot { dir, out } => {
            let target = out.unwrap_or_else(|| dir.clone());
            shearbox::io::output::writable(&target)?;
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
                .unwrap_or(Figure::Rheology);
            let files = figures::draw(figure, &dir, &target).map_err(user_error)?;
            eprintln!("wrote {}", shown(&files));
            Ok(())
        }
    }
}

/// The note on an export from a log cut short (`why`, if it is).
fn cut_short(why: Option<String>) -> String {
    let note = |why| {
        format!(" (the log is truncated or damaged: {why}; read up to its last complete chunk)")
    };
    why.map(note).unwrap_or_default()
}

/// `--threads 0` is a mistake.
fn at_least_one(threads: Option<usize>) -> Result<(), Failure> {
    match threads {
        Some(0) => Err(user_error("--threads must be at least 1")),
        _ => Ok(()),
    }
}

/// Why work ended unfinished: a stop signal (exit 128 + its number) or, without one, runs that
/// stopped early by their own limits, as `unfinished` says (exit 1).
fn stop_cause(signal: &Signals, unfinished: &str) -> (String, u8) {
    match signal.received() {
        Some((name, code)) => (format!("stopped by {name}"), code),
        None => (unfinished.to_owned(), 1),
    }
}

/// [`stop_cause`]'s reason where the work does not say which run stopped.
const UNFINISHED: &str = "some runs stopped before their end (see max_events)";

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
