//! Driving one MD run from a scenario to its result files.
//!
//! Owns the run protocol: build the system (box from `particles` and `volume_fraction`, cells,
//! initial state, or the final state of a previous run), warm up, measure in bins, optionally
//! audit overlaps, show progress, stop cleanly on request, and reduce (`summary`) and write
//! the results. A run stopped early still writes a summary of what it measured, marked
//! `partial`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64};

use serde::{Deserialize, Serialize};

use crate::Vec3;
use crate::md::audit;
use crate::md::{Counters, Record, Simulation};
use crate::measure::marginal::Marginals;
use crate::measure::observe::Phased;
use crate::physics::init::InitError;
use crate::scenario::{Method, Scenario};

mod build;
mod engine;
mod files;
mod meter;
pub mod record;
mod summary;
pub use build::{System, build, build_from, check_memory, dsmc_params, flow, fresh_dsmc, setup};
pub use files::{RESULT_FILES, prepare_output, write_outcome};
pub use meter::Halt;
pub use record::{Tap, run_logged};
pub use summary::summarize_any;
pub use summary::{Outcome, summarize};

/// What can stop a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The initial state cannot be made.
    #[error(transparent)]
    Init(#[from] InitError),
    /// The output folder cannot be used.
    #[error(transparent)]
    Folder(#[from] crate::io::output::OutputError),
    /// A file cannot be written.
    #[error("cannot write {path}: {}; choose another --out", crate::io::output::describe(.reason))]
    Output {
        /// File or folder.
        path: String,
        /// OS reason.
        reason: std::io::Error,
    },
    /// A ramp's previous state does not fit this point's scenario.
    #[error("cannot continue from the previous point: {reason}")]
    Continuation {
        /// What differs.
        reason: String,
    },
    /// The overlap audit found interpenetrating spheres: an engine defect, not a user error.
    #[error("overlap audit failed at event {event}, t = {time}: {overlap}")]
    Overlap {
        /// Event count.
        event: u64,
        /// Time.
        time: f64,
        /// What was found.
        overlap: audit::Overlap,
    },
    /// Writing, reading or verifying an MCAP log failed.
    #[error(transparent)]
    Log(#[from] crate::io::log::LogError),
    /// A DSMC time step too long for the initial state.
    #[error(transparent)]
    TimeStep(#[from] crate::dsmc::TimeStepError),
    /// The state alone would not fit in the memory the machine has free.
    #[error(
        "particles = {particles} needs at least {:.1} GB of memory, more than the {:.1} GB this machine has free; lower particles",
        *need as f64 / 1e9, *free as f64 / 1e9
    )]
    Memory {
        /// The scenario's particle count.
        particles: usize,
        /// Least bytes its state takes.
        need: u64,
        /// Bytes free (available memory and free swap).
        free: u64,
    },
    /// An option the scenario's method does not support.
    #[error("{what}")]
    Unsupported {
        /// What was asked and how to fix it.
        what: &'static str,
    },
}

impl RunError {
    /// Whether the user can fix this (exit code 2) rather than an internal failure (exit code 1).
    pub fn is_user_error(&self) -> bool {
        match self {
            RunError::Overlap { .. } => false,
            RunError::Log(e) => e.is_user_error(),
            _ => true,
        }
    }
}

/// Watches a run from inside its event loop (an MCAP log, or a replay comparing with one).
///
/// A recorder only reads the system, so a recorded run is event for event, bit for bit the run
/// without it. Every method defaults to doing nothing.
pub trait Recorder {
    /// Once, before the first event, with the system at its start time.
    fn start(&mut self, _sim: &Simulation) -> Result<(), RunError> {
        Ok(())
    }
    /// Before the event at time `next`, or at a bin's end time with no event left before it:
    /// every event before `next` has been processed, so [`Simulation::state_at`] is valid at
    /// any time in `[sim.now(), next]`.
    fn before(&mut self, _sim: &Simulation, _next: f64) -> Result<(), RunError> {
        Ok(())
    }
    /// Right after each event.
    fn event(&mut self, _sim: &Simulation, _record: &Record) -> Result<(), RunError> {
        Ok(())
    }
    /// After each bin is closed (stored states are then all at `sim.now()`).
    fn bin(&mut self, _sim: &Simulation, _bin: &Phased) -> Result<(), RunError> {
        Ok(())
    }
    /// Whether the recorder has all it wants, asked after each event: the run then stops
    /// there as if stopped by [`Control::stop`] (partial, its bin left open), instead of at the
    /// stop flag's next poll thousands of events later.
    fn done(&self) -> bool {
        false
    }
    /// A stretch the recorder wants nothing from: no [`Recorder::before`] call for events up
    /// to time `.0`, and no [`Recorder::event`] call before the event that brings the collision
    /// count to `.1`. The run then goes through it without showing each event; only the
    /// stretch's last event is shown to [`Recorder::event`], which must ignore it if it is not
    /// that one. `None` (the default): every event is wanted.
    fn quiet(&self, _sim: &Simulation) -> Option<(f64, u64)> {
        None
    }
}

/// How a run shows its progress.
#[derive(Debug, Clone, Default)]
pub enum Progress {
    /// Silent.
    #[default]
    Hidden,
    /// Its own progress bar on standard error.
    Bar,
    /// Adds its collisions to a counter shared with other runs (one bar for a whole sweep).
    Shared(Arc<AtomicU64>),
}

/// How a run is driven.
#[derive(Debug, Clone, Default)]
pub struct Control {
    /// Audit with parry after every collision and every `AUDIT_EVERY` events.
    pub check: bool,
    /// Where progress goes.
    pub progress: Progress,
    /// Set from outside (Ctrl-C) to stop after the current event.
    pub stop: Arc<AtomicBool>,
    /// DSMC only: end the run (complete, not partial) at the first bin end whose temperature is
    /// above [`crate::scenario::Scenario::ignition_threshold`], recording the time in
    /// [`Measurement::ignited_at`]; for quenched-state measurements, which an ignition ends.
    pub stop_on_ignition: bool,
}

/// The state a run ended in: enough to continue it under another scenario of the same box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalState {
    /// Method that produced it.
    #[serde(default = "md_method")]
    pub method: Method,
    /// Time reached; the sliding-brick offset depends on it, so a continuation starts here.
    pub time: f64,
    /// Box side.
    pub box_side: f64,
    /// Shear rate the offset has been sliding with.
    pub shear_rate: f64,
    /// Positions and peculiar velocities at `time` (positions are zero for DSMC, which has
    /// none).
    pub particles: Vec<(Vec3, Vec3)>,
}

fn md_method() -> Method {
    Method::MD
}

impl FinalState {
    /// Every particle's state at the simulation's current time.
    pub fn of(sim: &Simulation) -> Self {
        let t = sim.now();
        FinalState {
            method: Method::MD,
            time: t,
            box_side: sim.setup().bx.l.x,
            shear_rate: sim.setup().bx.shear,
            particles: (0..sim.len()).map(|p| sim.state_at(p, t)).collect(),
        }
    }
}

/// What one run measured, before reduction: the input of [`summarize`], kept on disk by sweeps
/// so that finished runs need not be repeated and replicas can be reduced together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Seed of this run.
    pub seed: u64,
    /// Time the run started at.
    pub start: f64,
    /// Time the run reached.
    pub end: f64,
    /// Bins in time order.
    pub bins: Vec<Phased>,
    /// Event counters.
    pub counters: Counters,
    /// Stopped before the scenario's end.
    pub partial: bool,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// Bytes of simulation state.
    pub state_bytes: usize,
    /// DSMC counts (None for MD).
    #[serde(default)]
    pub dsmc: Option<crate::dsmc::Counters>,
    /// What the user should be told about this run.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Marginal velocity distributions over the measurement (DSMC, and MD with
    /// `velocity_distribution`; otherwise None).
    #[serde(default)]
    pub marginals: Option<Marginals>,
    /// When a run under [`Control::stop_on_ignition`] ignited and was ended.
    #[serde(default)]
    pub ignited_at: Option<f64>,
    /// Why the run stopped before the scenario's end (`None`: it reached the end).
    #[serde(default)]
    pub stopped_by: Option<Halt>,
}

impl Measurement {
    /// The measurement a log's recorded `bins` amount to, for re-reducing them (no counts, no
    /// timings); an empty window starts and ends at `empty_at`.
    pub fn of_bins(seed: u64, bins: Vec<Phased>, empty_at: f64) -> Self {
        Measurement {
            seed,
            start: bins.first().map_or(empty_at, |b| b.bin.t0),
            end: bins.last().map_or(empty_at, |b| b.bin.t1),
            bins,
            counters: Counters::default(),
            partial: false,
            wall_seconds: 0.0,
            state_bytes: 0,
            dsmc: None,
            warnings: Vec::new(),
            marginals: None,
            ignited_at: None,
            stopped_by: None,
        }
    }
}

/// Run a scenario of either method from its initial state to completion (or until
/// `control.stop`).
pub fn execute(sc: &Scenario, control: &Control) -> Result<Outcome, RunError> {
    let mut system = System::build(sc)?;
    let m = system.measure(sc, control)?;
    Ok(summarize_any(sc, &[m]))
}

/// Warm up and measure `sim` for scenario `sc`'s durations, starting at the system's current
/// time; the system is left where the run ended.
pub fn measure(
    sc: &Scenario,
    sim: &mut Simulation,
    control: &Control,
) -> Result<Measurement, RunError> {
    measure_recorded(sc, sim, control, None)
}

/// [`measure`], shown to `recorder` as it runs. Without a recorder or `control.check` the loop
/// is [`Simulation::run_until`] itself; with either, events are stepped one at a time.
pub fn measure_recorded(
    sc: &Scenario,
    sim: &mut Simulation,
    control: &Control,
    recorder: Option<&mut dyn Recorder>,
) -> Result<Measurement, RunError> {
    let now = sim.now();
    let from = Resumed {
        start: now,
        bin_start: now,
        bins: Vec::new(),
    };
    measure_resumed(sc, sim, control, recorder, from)
}

/// Where a run restored from a snapshot stands in its measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct Resumed {
    /// Time the run started: its warm-up and measurement are timed from here.
    pub start: f64,
    /// Start of the open bin.
    pub bin_start: f64,
    /// Bins closed before the snapshot (empty if they are not wanted in the measurement).
    pub bins: Vec<Phased>,
}

/// [`measure_recorded`] for a system restored from a snapshot: the run goes on to the scenario's
/// end with the bin edges of the run the snapshot was taken of, and the measurement covers it
/// from `from.start`.
pub fn measure_resumed(
    sc: &Scenario,
    sim: &mut Simulation,
    control: &Control,
    recorder: Option<&mut dyn Recorder>,
    from: Resumed,
) -> Result<Measurement, RunError> {
    engine::drive(
        sc,
        engine::Md::new(sc, sim, recorder, control.check),
        control,
        from,
    )
}

/// Memory free for a new run, from `/proc/meminfo` (Linux): the available memory and the free
/// swap, in bytes.
pub fn free_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb = |key: &str| -> Option<u64> {
        let line = info.lines().find(|l| l.starts_with(key))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    Some((kb("MemAvailable:")? + kb("SwapFree:").unwrap_or(0)) * 1024)
}

/// Peak resident memory of this process, from `/proc/self/status` (Linux), in bytes.
pub fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
