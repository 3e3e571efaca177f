//! `shearbox` command line: a thin layer over the library.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

use clap::{Parser, Subcommand};
use shearbox::run::{self, Control, RunError};
use shearbox::scenario::Scenario;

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
    },
}

/// A failure and its exit code: 2 for the user's mistakes, 1 for the program's, 130 when
/// interrupted.
struct Failure {
    message: String,
    code: u8,
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        Failure {
            code: if e.is_user_error() { 2 } else { 1 },
            message: e.to_string(),
        }
    }
}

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
        } => {
            let sc = Scenario::load(&scenario, &set).map_err(|e| Failure {
                message: e.to_string(),
                code: 2,
            })?;
            run::prepare_output(&out)?;
            let control = Control {
                check,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                ..Control::default()
            };
            let stop = control.stop.clone();
            let flag = stop.clone();
            // If the handler cannot be installed, Ctrl-C simply ends the process as usual.
            let _ = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed));
            let outcome = run::execute(&sc, &control)?;
            let files = run::write_outcome(&out, &outcome)?;
            let s = &outcome.summary;
            let partial = s["partial"].as_bool().unwrap_or(false);
            if s["steady"] == false {
                eprintln!(
                    "warning: the temperature differs between the two halves of the measurement (steady = false, warmup = {}); lengthen warmup or measure",
                    s["warmup_used"]
                );
            }
            eprintln!(
                "{}T = {} ± {}, collisions = {}, {:.3e} collisions/s; wrote {}",
                if partial {
                    "stopped early (partial): "
                } else {
                    ""
                },
                s["temperature"],
                s["temperature_stderr"],
                s["collisions"],
                s["collisions_per_second"].as_f64().unwrap_or(0.0),
                files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            if stop.load(Ordering::Relaxed) {
                return Err(Failure {
                    message: "interrupted: the files above hold what was measured so far".into(),
                    code: 130,
                });
            }
            Ok(())
        }
    }
}
