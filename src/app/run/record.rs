//! Recording a run into an MCAP log (docs/log-format.md): a [`Tap`] on the event loop takes
//! states, collisions, frames and bins on a [`Schedule`] and hands them to a [`Sink`], and
//! [`run_logged`] runs a scenario through a tap into a [`FileSink`] and finishes the log however
//! the run ends.
//!
//! The tap only reads the system, so a logged run is bit for bit the run without a log. States
//! are taken between events, where every particle's state at the current time is exact.

use std::path::{Path, PathBuf};

use super::{Control, Outcome, Phased, Recorder, Resumed, RunError};
use crate::io::log::{FileSink, LogError, LogSpec, Schedule, Sink, encode, writer};
use crate::md::{Record, Simulation};
use crate::scenario::Scenario;

/// A [`Recorder`] that takes states at the collision counts of a [`Schedule`] (and the first
/// and last state of the run), frames at its display times, every collision if asked and every
/// bin, and hands them to a [`Sink`].
pub struct Tap<S> {
    sink: S,
    schedule: Schedule,
    /// Start time and index of the next frame (frame `k` is at `start + k / fps`).
    frames: (f64, u64),
    /// Time and event count of the last state taken.
    last: Option<(f64, u64)>,
    /// Time the run started (stored in every state); the start time of the tap's first state
    /// unless the tap continues an earlier run.
    origin: Option<f64>,
}

impl<S: Sink> Tap<S> {
    /// A tap feeding `sink` on `schedule`.
    pub fn new(sink: S, schedule: Schedule) -> Self {
        Tap {
            sink,
            schedule,
            frames: (0.0, 0),
            last: None,
            origin: None,
        }
    }

    /// A tap on the continuation of a run that started at time `origin`.
    pub fn resumed(sink: S, schedule: Schedule, origin: f64) -> Self {
        Tap {
            origin: Some(origin),
            ..Tap::new(sink, schedule)
        }
    }

    fn take_state(&mut self, sim: &Simulation) -> Result<(), LogError> {
        let key = (sim.now(), sim.counters().events);
        if self.last == Some(key) {
            return Ok(());
        }
        let origin = *self.origin.get_or_insert(key.0);
        self.last = Some(key);
        let snapshot = match self.sink.spare() {
            Some(mut snap) => {
                sim.snapshot_into(&mut snap);
                snap
            }
            None => sim.snapshot(),
        };
        self.sink.state(sim.setup(), origin, snapshot)
    }

    /// Take the run's last state (unless just taken) and hand back the sink.
    pub fn close(mut self, sim: &Simulation) -> Result<S, LogError> {
        self.take_state(sim)?;
        Ok(self.sink)
    }

    /// The sink, without a last state (after a failed run).
    pub fn into_sink(self) -> S {
        self.sink
    }
}

impl<S: Sink> Recorder for Tap<S> {
    fn start(&mut self, sim: &Simulation) -> Result<(), RunError> {
        self.frames = (sim.now(), 0);
        Ok(self.take_state(sim)?)
    }

    fn before(&mut self, sim: &Simulation, next: f64) -> Result<(), RunError> {
        if self.schedule.scene_fps > 0.0 {
            loop {
                let (start, k) = self.frames;
                let t = start + k as f64 / self.schedule.scene_fps;
                if t >= next {
                    break;
                }
                self.sink.scene(sim, t)?;
                self.frames.1 += 1;
            }
        }
        Ok(())
    }

    fn event(&mut self, sim: &Simulation, record: &Record) -> Result<(), RunError> {
        if let Record::Collision { t, i, j, image, dp } = *record {
            if self.schedule.collisions {
                let frame = encode::CollisionFrame {
                    t,
                    i: i as u32,
                    j: j as u32,
                    dp,
                    image,
                };
                self.sink.collision(t, &encode::encode_collision(&frame))?;
            }
            let every = self.schedule.state_every;
            if every > 0 && sim.counters().collisions.is_multiple_of(every) {
                self.take_state(sim)?;
            }
        }
        Ok(())
    }

    fn bin(&mut self, sim: &Simulation, bin: &Phased) -> Result<(), RunError> {
        Ok(self.sink.observables(sim, bin)?)
    }

    fn quiet(&self, sim: &Simulation) -> Option<(f64, u64)> {
        if self.schedule.collisions {
            return None;
        }
        let frame = if self.schedule.scene_fps > 0.0 {
            let (start, k) = self.frames;
            start + k as f64 / self.schedule.scene_fps
        } else {
            f64::INFINITY
        };
        let every = self.schedule.state_every;
        let state = sim
            .counters()
            .collisions
            .checked_div(every)
            .map_or(u64::MAX, |k| (k + 1) * every);
        Some((frame, state))
    }

    fn done(&self) -> bool {
        self.sink.done()
    }
}

/// Run scenario `sc` from its initial state like [`super::execute`], logging it as `spec` asks.
///
/// The log is finished (last state, an end record, summary and footer) however the run ends:
/// completed, stopped by `control.stop`, or failed; it is then renamed to its final name.
/// Returns the outcome and the log's path.
///
/// # Example
///
/// Log a short run, then read the log back and verify it by re-simulating every segment:
///
/// ```
/// use shearbox::app::replay::{self, ReplayOptions, Resimulate};
/// use shearbox::app::run::{self, Control};
/// use shearbox::io::log::LogSpec;
/// use shearbox::scenario::Scenario;
///
/// let text = "(method: MD, particles: 64, volume_fraction: 0.01, shear_rate: 1.0,
///              drag_time: Some(10.0), initial_temperature: 3000.0, seed: 3,
///              warmup: 0.0, measure: 1.0)";
/// let sc = Scenario::from_ron_str(text, "example").unwrap();
/// let dir = std::env::temp_dir().join(format!("shearbox-doc-log-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let spec = LogSpec::new(dir.join("run.mcap"));
/// let (outcome, path) = run::run_logged(&sc, &Control::default(), &spec).unwrap();
///
/// let options = ReplayOptions { resimulate: Resimulate::All, threads: Some(1) };
/// let found = replay::replay(&path, options).unwrap();
/// assert_eq!(found.scenario, sc);
/// assert!(found.states >= 2 && found.truncated.is_none());
/// // A segment that did not reproduce its logged end bit for bit would have been an error.
/// let reproduced = found.reproduced.expect("segments were re-simulated");
/// assert_eq!(reproduced.segments.len(), reproduced.of);
/// # assert!(outcome.summary["collisions"].as_u64().unwrap() > 0);
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub fn run_logged(
    sc: &Scenario,
    control: &Control,
    spec: &LogSpec,
) -> Result<(Outcome, PathBuf), RunError> {
    spec.validate()?;
    let mut sim = super::build(sc)?;
    let now = sim.now();
    let from = Resumed {
        start: now,
        bin_start: now,
        bins: Vec::new(),
    };
    drive(sc, &mut sim, control, spec, from, None)
}

/// Measure `sim` from `from` under `control`, logging as `spec` asks (see [`run_logged`]), and
/// summarize; a continued run first logs the bins closed before it, so that its log is complete.
pub(crate) fn drive(
    sc: &Scenario,
    sim: &mut Simulation,
    control: &Control,
    spec: &LogSpec,
    from: Resumed,
    resumed_from: Option<&Path>,
) -> Result<(Outcome, PathBuf), RunError> {
    let sink = FileSink::create(spec, sc, resumed_from)?;
    let logged = measure_into(sc, sim, control, spec, from, sink);
    // After an error, a `.partial` file is left only if the log could not be finished: that
    // is no log, and it takes room (on a full disk, the room wanted). A user stopping the run
    // still wants the complete chunks it holds, which replay and resume read.
    if logged.is_err() && !control.stop.load(std::sync::atomic::Ordering::Relaxed) {
        let _ = std::fs::remove_file(writer::partial_name(&spec.path));
    }
    logged
}

/// The part of [`drive`] after the log is created: measure into `sink` and finish the log.
fn measure_into(
    sc: &Scenario,
    sim: &mut Simulation,
    control: &Control,
    spec: &LogSpec,
    from: Resumed,
    mut sink: FileSink,
) -> Result<(Outcome, PathBuf), RunError> {
    for bin in &from.bins {
        sink.observables(sim, bin)?;
    }
    let schedule = Schedule {
        state_every: spec.state_every,
        scene_fps: spec.scene_fps,
        collisions: spec.collisions,
    };
    let mut tap = Tap::resumed(sink, schedule, from.start);
    let measured = super::measure_resumed(sc, sim, control, Some(&mut tap), from);
    let sink = match &measured {
        Ok(_) => tap.close(sim)?,
        Err(_) => tap.into_sink(),
    };
    match measured {
        Ok(m) => {
            let partial = m.partial;
            let outcome = super::summarize(sc, sim.setup(), &[m]);
            let summary = outcome.summary.clone();
            let path = sink.finish(sim, writer::Ending::Ran { partial, summary })?;
            Ok((outcome, path))
        }
        Err(e) => {
            // The run's error is the one to report; the log is finished as far as it can be.
            let _ = sink.finish(sim, writer::Ending::Failed(e.to_string()));
            Err(e)
        }
    }
}
