//! MCAP trajectory logs: written during a run, read back, verified, exported, and
//! continued.
//!
//! Owns the log format and its ends:
//! - [`run_logged`] runs a scenario with a [`Tap`] on its event loop writing `/state` (exact
//!   engine snapshots, [`encode`]), `/collisions`, `/observables` (per-bin JSON with the exact
//!   bins) and `/scene` (Foxglove frames, [`scene`]) through a [`writer::FileSink`];
//! - [`replay`] reads a log, checks it against itself and re-simulates the run segment by
//!   segment (from one logged state to the next, [`segments`]) to check that it reproduces the
//!   logged states and collisions bit for bit;
//! - [`export`] writes its states as CSV or XYZ frames and recomputes observables over a window;
//! - [`resume_run`] continues a logged run from its last state, bit for bit.
//!
//! The tap only reads the system, so a logged run is bit for bit the run without a log. States
//! are taken between events, where every particle's state at the current time is exact.

mod checks;
pub mod encode;
pub mod export;
mod file;
mod pipeline;
mod read;
pub mod replay;
pub mod resume;
pub mod scene;
pub mod segments;
mod tail;
pub mod writer;

use std::path::{Path, PathBuf};

use crate::md::{Record, Setup, Simulation, Snapshot};
use crate::run::{self, Control, Outcome, Phased, Recorder, Resumed, RunError};
use crate::scenario::{Output, Scenario};

pub use checks::CONTACT_TOLERANCE;
pub use replay::{Replay, ReplayOptions, replay};
pub use resume::{Checkpoint, resume_run};
pub use segments::{Reproduced, Resimulate};
pub use writer::FileSink;

/// Topic of exact states.
pub const STATE_TOPIC: &str = "/state";
/// Topic of collisions.
pub const COLLISION_TOPIC: &str = "/collisions";
/// Topic of per-bin observables.
pub const OBSERVABLES_TOPIC: &str = "/observables";
/// Topic of 3D frames.
pub const SCENE_TOPIC: &str = "/scene";
/// Name of the metadata record describing the run.
pub const RUN_METADATA: &str = "shearbox";
/// Name of the metadata record written when the run ended.
pub const END_METADATA: &str = "shearbox.end";

/// What goes wrong with a log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The log file cannot be created or finished.
    #[error("cannot write MCAP log {path}: {reason}; choose another --mcap path")]
    Create {
        /// Path.
        path: String,
        /// Why.
        reason: String,
    },
    /// Exported frames cannot be written.
    #[error("cannot write the export {path}: {reason}; choose another --export path")]
    Export {
        /// Path.
        path: String,
        /// Why.
        reason: String,
    },
    /// The MCAP writer failed.
    #[error("writing MCAP log {path} failed: {reason}")]
    Write {
        /// Path.
        path: String,
        /// Why.
        reason: String,
    },
    /// The disk (or the user's quota on it) has no room for the log.
    #[error(
        "the disk is full ({reason}) while writing {path}; free space or choose another --mcap"
    )]
    DiskFull {
        /// Path.
        path: String,
        /// The system's words for it.
        reason: String,
    },
    /// The file cannot be read at all.
    #[error("cannot read {path}: {reason}")]
    Read {
        /// Path.
        path: String,
        /// Why.
        reason: String,
    },
    /// A readable MCAP that is not a shearbox log.
    #[error("{path} is not a shearbox log: {reason}")]
    Foreign {
        /// Path.
        path: String,
        /// What is missing.
        reason: String,
    },
    /// A log whose reading breaks off (at damage or a cut) before what a shearbox log needs.
    #[error("{path}: {reason}; nothing before it is readable ({missing} before it)")]
    Broken {
        /// Path.
        path: String,
        /// Where the reading broke off, and why.
        reason: String,
        /// What the part before it lacks.
        missing: String,
    },
    /// A message that does not decode.
    #[error("corrupt log: {reason}")]
    Corrupt {
        /// What is wrong.
        reason: String,
    },
    /// A logged state overlaps, or the re-simulation disagrees with the log.
    #[error("verification failed: {reason}")]
    Mismatch {
        /// The first disagreement.
        reason: String,
    },
    /// A log that cannot be resumed with the scenario given.
    #[error("cannot resume: {reason}")]
    Resume {
        /// Why.
        reason: String,
    },
    /// A spec the run cannot log with.
    #[error("invalid log option: {reason}")]
    Spec {
        /// What is wrong.
        reason: String,
    },
}

impl LogError {
    /// Whether the user can fix this (exit code 2); a failed verification is not (exit code 1).
    pub fn is_user_error(&self) -> bool {
        !matches!(self, LogError::Mismatch { .. })
    }
}

/// What to log, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct LogSpec {
    /// Final file name; it is written as `<path>.partial` and renamed when complete.
    pub path: PathBuf,
    /// A `/state` after every this many collisions (0: only the first and the last state).
    pub state_every: u64,
    /// `/scene` frames per unit of simulated time (0: no `/scene`).
    pub scene_fps: f64,
    /// Particles shown in `/scene` (the first ones by index); `None` shows all.
    pub scene_particles: Option<usize>,
    /// Log every collision on `/collisions`.
    pub collisions: bool,
    /// Chunk compression.
    pub compression: Compress,
}

/// Default of [`LogSpec::state_every`] (`--state-every`, and the scenario's `output` section).
pub const DEFAULT_STATE_EVERY: u64 = 1000;
/// Default of [`LogSpec::scene_fps`] (`--scene-fps`, and the scenario's `output` section).
pub const DEFAULT_SCENE_FPS: f64 = 10.0;

/// Chunk compression of a log, done on the writer thread. At N = 10^4 with a state every 1000
/// collisions and 10 frames per time unit, zstd (level 1) writes 121 MB for 228 MB of messages
/// and is 85% of the writer thread's work; lz4 is faster and compresses less. The command line
/// takes it as is (`--mcap-compression`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
pub enum Compress {
    /// zstd, level 1.
    #[default]
    Zstd,
    /// lz4.
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl LogSpec {
    /// A spec with the defaults of `shearbox run --mcap`: a state every 1000 collisions, 10
    /// frames per time unit, every particle shown, no collision log, zstd.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        LogSpec {
            path: path.into(),
            state_every: DEFAULT_STATE_EVERY,
            scene_fps: DEFAULT_SCENE_FPS,
            scene_particles: None,
            collisions: false,
            compression: Compress::Zstd,
        }
    }

    /// The spec of a scenario's `output` section, with a relative file name taken relative to
    /// the folder `dir` (the run's `--out`).
    pub fn of_output(output: &Output, dir: &Path) -> Self {
        LogSpec {
            path: dir.join(&output.mcap),
            state_every: output.state_every,
            scene_fps: output.scene_fps,
            scene_particles: output.scene_particles,
            collisions: output.collisions,
            compression: output.compression,
        }
    }

    fn validate(&self) -> Result<(), LogError> {
        if !(self.scene_fps.is_finite() && self.scene_fps >= 0.0) {
            return Err(LogError::Spec {
                reason: format!(
                    "--scene-fps must be a finite number >= 0, not {}",
                    self.scene_fps
                ),
            });
        }
        Ok(())
    }
}

/// The logging flags of `shearbox run`, each replacing a field of the log spec when given.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogFlags {
    /// `--mcap`: the file (relative to the working folder).
    pub mcap: Option<PathBuf>,
    /// `--state-every`.
    pub state_every: Option<u64>,
    /// `--scene-fps`.
    pub scene_fps: Option<f64>,
    /// `--scene-particles`.
    pub scene_particles: Option<usize>,
    /// `--collisions` (it can only turn the collision log on).
    pub collisions: bool,
    /// `--mcap-compression`.
    pub compression: Option<Compress>,
}

impl LogFlags {
    /// The log a run of `sc` with output folder `out` writes: the scenario's `output` section
    /// (see [`LogSpec::of_output`]) or `--mcap`, with the flags given replacing its fields;
    /// `None` without either. A flag with no log to set up is refused.
    pub fn spec(self, sc: &Scenario, out: &Path) -> Result<Option<LogSpec>, LogError> {
        let base = match (self.mcap, &sc.output) {
            (Some(path), Some(output)) => Some(LogSpec {
                path,
                ..LogSpec::of_output(output, out)
            }),
            (Some(path), None) => Some(LogSpec::new(path)),
            (None, Some(output)) => Some(LogSpec::of_output(output, out)),
            (None, None) => None,
        };
        let Some(mut spec) = base else {
            let given = [
                ("--state-every", self.state_every.is_some()),
                ("--scene-fps", self.scene_fps.is_some()),
                ("--scene-particles", self.scene_particles.is_some()),
                ("--collisions", self.collisions),
                ("--mcap-compression", self.compression.is_some()),
            ];
            return match given.iter().find(|(_, set)| *set) {
                Some((flag, _)) => Err(LogError::Spec {
                    reason: format!(
                        "{flag} sets up a log, and there is none: add --mcap FILE or an output section to the scenario"
                    ),
                }),
                None => Ok(None),
            };
        };
        spec.state_every = self.state_every.unwrap_or(spec.state_every);
        spec.scene_fps = self.scene_fps.unwrap_or(spec.scene_fps);
        spec.scene_particles = self.scene_particles.or(spec.scene_particles);
        spec.collisions |= self.collisions;
        spec.compression = self.compression.unwrap_or(spec.compression);
        Ok(Some(spec))
    }
}

/// Where a [`Tap`] sends what it takes from the run.
pub trait Sink {
    /// The state `snapshot` of a system with `setup`, in a run that started at time `origin`
    /// (to be encoded as [`encode::STATE_LAYOUT`] says).
    fn state(&mut self, setup: &Setup, origin: f64, snapshot: Snapshot) -> Result<(), LogError>;
    /// A snapshot done with, for the next state to be taken into (its memory reused); `None`
    /// if the sink keeps none, and the state is taken fresh.
    fn spare(&mut self) -> Option<Snapshot> {
        None
    }
    /// An encoded collision.
    fn collision(&mut self, t: f64, data: &[u8; encode::COLLISION_BYTES]) -> Result<(), LogError>;
    /// A 3D frame of `sim` at time `t`; only called when the schedule has frames.
    fn scene(&mut self, _sim: &Simulation, _t: f64) -> Result<(), LogError> {
        Ok(())
    }
    /// A closed bin.
    fn observables(&mut self, _sim: &Simulation, _bin: &Phased) -> Result<(), LogError> {
        Ok(())
    }
    /// Whether the sink has all it wants, so that the run may stop (see [`Recorder::done`]).
    fn done(&self) -> bool {
        false
    }
}

/// When a [`Tap`] takes states, collisions and frames: the part of a [`LogSpec`] that a replay
/// must repeat exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// See [`LogSpec::state_every`].
    pub state_every: u64,
    /// See [`LogSpec::scene_fps`].
    pub scene_fps: f64,
    /// See [`LogSpec::collisions`].
    pub collisions: bool,
}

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

/// Run scenario `sc` from its initial state like [`run::execute`], logging it as `spec` asks.
///
/// The log is finished (last state, an end record, summary and footer) however the run ends:
/// completed, stopped by `control.stop`, or failed; it is then renamed to its final name.
/// Returns the outcome and the log's path.
pub fn run_logged(
    sc: &Scenario,
    control: &Control,
    spec: &LogSpec,
) -> Result<(Outcome, PathBuf), RunError> {
    spec.validate()?;
    let mut sim = run::build(sc)?;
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
fn drive(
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
    let measured = run::measure_resumed(sc, sim, control, Some(&mut tap), from);
    let sink = match &measured {
        Ok(_) => tap.close(sim)?,
        Err(_) => tap.into_sink(),
    };
    match measured {
        Ok(m) => {
            let partial = m.partial;
            let outcome = run::summarize(sc, sim.setup(), &[m]);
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
