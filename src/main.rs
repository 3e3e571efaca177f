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

/// A failure and whether the user caused it (exit code 2) or the program did (1).
struct Failure {
    message: String,
    user: bool,
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        Failure {
            user: e.is_user_error(),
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
            ExitCode::from(if f.user { 2 } else { 1 })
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
                user: true,
            })?;
            run::prepare_output(&out)?;
            let control = Control {
                check,
                progress: !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()),
                ..Control::default()
            };
            let stop = control.stop.clone();
            // A second Ctrl-C while the partial summary is written falls through to the default.
            let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
            let outcome = run::execute(&sc, &control)?;
            let files = run::write_outcome(&out, &outcome)?;
            let s = &outcome.summary;
            let partial = s["partial"].as_bool().unwrap_or(false);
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
            Ok(())
        }
    }
}
