//! The command line's grammar: every subcommand, its arguments and their help text (clap).

use std::path::PathBuf;

use crate::choices::{CompressArg, FormatArg, ResimulateArg, TableArg};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(
    name = "shearbox",
    version,
    about = "Exact event-driven simulation of sheared gas-solid suspensions"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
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
        mcap_compression: Option<CompressArg>,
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
        #[arg(long, value_enum, default_value_t = ResimulateArg::Sample)]
        resimulate: ResimulateArg,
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
        #[arg(long, value_enum, default_value_t = FormatArg::Csv, requires = "export")]
        format: FormatArg,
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
        kind: TableArg,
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
        /// Run only the K-th of N shares of the runs (K from 0, as $SLURM_ARRAY_TASK_ID),
        /// balanced by expected cost; shares of one folder run side by side, and the results
        /// are written by a later --collect (or a plain rerun).
        #[arg(
            long,
            value_name = "K/N",
            conflicts_with = "collect",
            allow_hyphen_values = true
        )]
        shard: Option<String>,
        /// Run nothing: write sweep.csv, sweep.json, each point's results and the figure from
        /// the runs in the folder, if every run is finished.
        #[arg(long)]
        collect: bool,
    },
    /// Write Slurm batch scripts into DIR/slurm/ (and with --submit, submit them): a job array
    /// whose task K runs `sweep --shard K/N` or `critical --shard K/N`, and a collect job after
    /// it.
    Slurm {
        /// What to run on the cluster.
        #[command(subcommand)]
        what: SlurmCommand,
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
        /// Run only the K-th of N shares of each stage's runs (K from 0, as
        /// $SLURM_ARRAY_TASK_ID), going through the stages as they finish; shares of one folder
        /// run side by side, and the tables are written by a later --collect.
        #[arg(
            long,
            value_name = "K/N",
            conflicts_with = "collect",
            allow_hyphen_values = true
        )]
        shard: Option<String>,
        /// Run nothing: write the tables and the figure from the runs in the folder, if every
        /// stage is finished.
        #[arg(long)]
        collect: bool,
    },
    /// Print a shipped scenario, sweep or protocol file (NAME as listed without it, e.g.
    /// `quickstart` or `fig1-2`); write it to a file with `> NAME.ron` and run it.
    Example {
        /// Which file; none lists them.
        name: Option<String>,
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
pub enum Validation {
    /// MD against DSMC at St = 7, 10, 20; DSMC's convergence in the time step and N.
    Dsmc,
    /// The quoted standard errors against the scatter between seeds at three points.
    Errors,
}

/// What `shearbox slurm` writes scripts for.
#[derive(Subcommand)]
pub enum SlurmCommand {
    /// A sweep, as a job array of --tasks shares plus a collect job.
    Sweep {
        /// Sweep file (RON), reachable from every node.
        sweep: PathBuf,
        /// Output folder on a filesystem every node shares.
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        #[command(flatten)]
        job: Job,
    },
    /// A critical-point protocol, as a job array of --tasks shares of every stage plus a
    /// collect job.
    Critical {
        /// Protocol file (RON), reachable from every node.
        protocol: PathBuf,
        /// Output folder on a filesystem every node shares.
        #[arg(long, default_value = "out/critical")]
        out: PathBuf,
        #[command(flatten)]
        job: Job,
    },
}

/// The job array a `shearbox slurm` command asks for.
#[derive(clap::Args)]
pub struct Job {
    /// Array tasks (shares of the runs).
    #[arg(long)]
    pub tasks: usize,
    /// CPUs (threads) per task.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// Wall-time limit per task (Slurm's syntax, e.g. 02:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// Partition (default: the cluster's).
    #[arg(long)]
    pub partition: Option<String>,
    /// Submit the scripts with sbatch and print the job ids.
    #[arg(long)]
    pub submit: bool,
}
