//! Driving one MD run from a scenario to its result files.
//!
//! Owns the run protocol: build the system (box from `particles` and `volume_fraction`, cells,
//! initial state, or the final state of a previous run), warm up, measure in bins, optionally
//! audit overlaps, show progress, stop cleanly on request, and reduce ([`summary`]) and write
//! the results. A run stopped early still writes a summary of what it measured, marked
//! `partial`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64};

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::Vec3;
use crate::md::audit::{self, OVERLAP_TOLERANCE};
use crate::md::cells::Grid;
use crate::md::{Counters, Record, Setup, Simulation};
use crate::measure::marginal::Marginals;
use crate::measure::observe::Phased;
use crate::measure::report::Moments;
use crate::physics::RADIUS;
use crate::physics::boundary::SlidingBrick;
use crate::physics::init::{self, InitError};
use crate::physics::trajectory::{Drag, Flow};
use crate::scenario::{Method, Scenario};

mod files;
mod meter;
pub mod record;
mod summary;
mod system;
pub use files::{RESULT_FILES, prepare_output, write_outcome};
pub use meter::Halt;
use meter::Meter;
pub use record::{Tap, run_logged};
pub use summary::{Outcome, summarize};
pub use system::{System, dsmc_params, fresh_dsmc, summarize_any};

/// Cell width in mean interparticle spacings (never below a diameter). Measured at phi = 0.01,
/// St = 10, N = 10^4: 1.0 -> 1.6e4, 0.7 -> 3.3e4, 0.5 -> 3.4e4 collisions/s; narrower cells
/// trade fewer candidate pairs for more transits.
const CELL_WIDTH_PER_SPACING: f64 = 0.7;
/// Events between whole-system audits under `--check` (pairs are audited at every collision).
const AUDIT_EVERY: u64 = 20_000;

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
    #[error("cannot write to output folder {path}: {}; choose another --out", crate::io::output::describe(.reason))]
    Output {
        /// Folder.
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

/// The recorder of an unrecorded but audited run.
struct Silent;

impl Recorder for Silent {}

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

/// The imposed flow and drag law of a scenario.
pub fn flow(sc: &Scenario) -> Flow {
    Flow {
        shear: sc.shear_rate,
        drag: match sc.drag_time {
            Some(tau) => Drag::Linear { tau },
            None => Drag::None,
        },
    }
}

/// Flow, box and cell grid of a scenario.
pub fn setup(sc: &Scenario) -> Setup {
    let sigma = 2.0 * RADIUS;
    let n = sc.particles as f64;
    let side = (n * 4.0 / 3.0 * std::f64::consts::PI * RADIUS.powi(3) / sc.volume_fraction).cbrt();
    let spacing = side / n.cbrt();
    let k = Grid::cells_for(side, sigma, CELL_WIDTH_PER_SPACING * spacing);
    Setup {
        flow: flow(sc),
        bx: SlidingBrick::cube(side, sc.shear_rate),
        sigma,
        restitution: sc.restitution,
        cells: [k; 3],
    }
}

/// The scenario's initial MD system.
pub fn build(sc: &Scenario) -> Result<Simulation, RunError> {
    if sc.method != Method::MD {
        return Err(RunError::Unsupported {
            what: "this needs positions, which only method: MD has",
        });
    }
    let s = setup(sc);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(sc.seed);
    let r = init::positions(sc.particles, s.sigma, &s.bx, &mut rng)?;
    let c = init::velocities(sc.particles, sc.initial_temperature, &mut rng);
    Ok(Simulation::new(s, r.into_iter().zip(c).collect(), 0.0))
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
            particles: (0..sim.particles().len())
                .map(|p| sim.state_at(p, t))
                .collect(),
        }
    }
}

/// The system of scenario `sc` continued from `state` (as a ramp does from the previous point).
///
/// The continuation needs the same box (particles and volume fraction) and the same shear rate:
/// the images' offset has slid with it since time 0 and cannot jump.
pub fn build_from(sc: &Scenario, state: &FinalState) -> Result<Simulation, RunError> {
    let s = setup(sc);
    let same_box = state.particles.len() == sc.particles
        && (state.box_side - s.bx.l.x).abs() <= 1e-12 * s.bx.l.x;
    if !same_box {
        return Err(RunError::Continuation {
            reason: format!(
                "the previous point has {} particles in a box of side {}, this one {} in a box of side {}; keep particles and volume_fraction fixed along a ramp",
                state.particles.len(),
                state.box_side,
                sc.particles,
                s.bx.l.x
            ),
        });
    }
    if state.shear_rate != sc.shear_rate {
        return Err(RunError::Continuation {
            reason: format!(
                "the previous point sheared at {}, this one at {}; keep shear_rate fixed along a ramp (vary drag_time to change the Stokes number)",
                state.shear_rate, sc.shear_rate
            ),
        });
    }
    Ok(Simulation::new(s, state.particles.clone(), state.time))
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
    /// Marginal velocity distributions over the measurement (DSMC; None for MD).
    #[serde(default)]
    pub marginals: Option<Marginals>,
    /// When a run under [`Control::stop_on_ignition`] ignited and was ended.
    #[serde(default)]
    pub ignited_at: Option<f64>,
    /// Why the run stopped by itself before the scenario's end (`None`: it reached the end, or
    /// was stopped from outside).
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
    mut recorder: Option<&mut dyn Recorder>,
    from: Resumed,
) -> Result<Measurement, RunError> {
    let Resumed {
        start: t_start,
        bin_start,
        mut bins,
    } = from;
    let mut meter = Meter::new(sc, control, t_start, sim.counters().collisions);
    let mut partial = false;
    let mut t = bin_start;
    let mut audited = 0u64;
    if control.check {
        audit_all(sim)?;
    }
    if let Some(r) = recorder.as_deref_mut() {
        r.start(sim)?;
    }
    while t < meter.end && !partial {
        let edge = meter.edge(t);
        let keep_going = |s: &Simulation| {
            let c = s.counters();
            meter.keep_going(s.now(), c.collisions, c.events)
        };
        let completed = match recorder.as_deref_mut() {
            Some(r) => run_stepwise(sim, edge, control.check, &mut audited, r, keep_going)?,
            None if control.check => {
                run_stepwise(sim, edge, true, &mut audited, &mut Silent, keep_going)?
            }
            None => sim.run_until(edge, keep_going),
        };
        partial = !completed;
        let warmup = t < meter.warm_end;
        // A stopped run leaves its system unclosed so that it can be resumed bit for bit.
        let bin = if completed {
            sim.close_bin()
        } else {
            sim.peek_bin()
        };
        if bin.duration() > 0.0 {
            meter.observe_temperature(
                Moments::of(&[&bin], sim.particles().len(), &flow(sc)).temperature(),
            );
            let phased = Phased { warmup, bin };
            if let Some(r) = recorder.as_deref_mut() {
                r.bin(sim, &phased)?;
            }
            bins.push(phased);
        }
        t = sim.now();
        // Bins shorter than the polling period are polled at their end.
        let c = sim.counters();
        partial |= t < meter.end && !meter.keep_going(t, c.collisions, c.events);
    }
    if control.check {
        audit_all(sim)?;
    }
    let started = meter.started;
    let (stopped_by, warnings) = meter.finish(sim.counters().collisions);
    Ok(Measurement {
        seed: sc.seed,
        start: t_start,
        end: sim.now(),
        bins,
        counters: sim.counters(),
        partial,
        wall_seconds: started.elapsed().as_secs_f64(),
        state_bytes: sim.state_bytes(),
        dsmc: None,
        warnings,
        marginals: None,
        ignited_at: None,
        stopped_by,
    })
}

/// Like [`Simulation::run_until`], one event at a time: each shown to `recorder`, and with
/// `check` each collision pair audited with parry and the whole system every `AUDIT_EVERY` events.
fn run_stepwise(
    sim: &mut Simulation,
    t_end: f64,
    check: bool,
    audited: &mut u64,
    recorder: &mut dyn Recorder,
    mut keep_going: impl FnMut(&Simulation) -> bool,
) -> Result<bool, RunError> {
    let mut polled = 0u32;
    while let Some(next) = sim.next_time() {
        if next > t_end {
            break;
        }
        if let (false, Some((t, collisions))) = (check, recorder.quiet(sim)) {
            let (last, going) =
                sim.run_quietly(t.min(t_end), collisions, &mut polled, &mut keep_going);
            if let Some(record) = last {
                recorder.event(sim, &record)?;
                if recorder.done() {
                    return Ok(false);
                }
            }
            if !going {
                return Ok(false);
            }
            if last.is_some() {
                continue;
            }
        }
        recorder.before(sim, next)?;
        let Some(record) = sim.step() else { break };
        if let (true, Record::Collision { t, i, j, .. }) = (check, record) {
            let bx = sim.setup().bx;
            let (ri, rj) = (sim.state_at(i, t).0, sim.state_at(j, t).0);
            audit::check_pair(
                i,
                j,
                &ri,
                &rj,
                &bx.l,
                bx.offset(t),
                RADIUS,
                OVERLAP_TOLERANCE,
            )
            .map_err(overlap_at(sim))?;
        }
        recorder.event(sim, &record)?;
        if recorder.done() {
            return Ok(false);
        }
        if check {
            *audited += 1;
            if (*audited).is_multiple_of(AUDIT_EVERY) {
                audit_all(sim)?;
            }
        }
        // The same polling period as `run_until`'s.
        polled += 1;
        if polled == 4096 {
            polled = 0;
            if !keep_going(sim) {
                return Ok(false);
            }
        }
    }
    recorder.before(sim, t_end)?;
    Ok(sim.run_until(t_end, keep_going))
}

fn audit_all(sim: &Simulation) -> Result<(), RunError> {
    let bx = sim.setup().bx;
    let t = sim.now();
    audit::check_all(
        &sim.positions(),
        &bx.l,
        bx.offset(t),
        RADIUS,
        OVERLAP_TOLERANCE,
    )
    .map_err(overlap_at(sim))
}

/// Wrap an overlap found now into the error that stops the run.
fn overlap_at(sim: &Simulation) -> impl FnOnce(audit::Overlap) -> RunError {
    let (event, time) = (sim.counters().events, sim.now());
    move |overlap| RunError::Overlap {
        event,
        time,
        overlap,
    }
}

/// Peak resident memory of this process, from `/proc/self/status` (Linux), in bytes.
pub fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
