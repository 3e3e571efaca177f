//! The MCAP trajectory log format (docs/log-format.md): its topics, the binary layouts of
//! `/state` (exact engine snapshots, [`encode`]) and `/collisions`, the `/scene` frames for
//! Foxglove ([`scene`]), the writer that makes a log atomically ([`writer::FileSink`]), and the
//! reader that goes over a log once and checks its end ([`read`]).
//!
//! What a log is used for (recording a run, replaying and verifying it, resuming and
//! exporting it) is the applications' business: `app::run::record` and `app::replay`.

pub mod encode;
mod file;
pub mod read;
pub mod scene;
mod tail;
pub mod writer;

use std::path::{Path, PathBuf};

use crate::md::{Setup, Simulation, Snapshot};
use crate::measure::observe::Phased;
use crate::scenario::{Compress, DEFAULT_SCENE_FPS, DEFAULT_STATE_EVERY, Output, Scenario};

pub use writer::FileSink;

/// Most `/scene` frames a run may ask for: a million frames, ten a time unit over 10^5.
pub const MAX_SCENE_FRAMES: f64 = 1e6;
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
    #[error("corrupt log{}: {reason}", path.as_deref().map(|p| format!(" {p}")).unwrap_or_default())]
    Corrupt {
        /// The log, where the reader knows it (see [`LogError::in_file`]).
        path: Option<String>,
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
    /// A replay's time window that is none, or holds nothing of the log.
    #[error("replay window --from/--to: {reason}")]
    Window {
        /// What is wrong, and the log's span where known.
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

    /// This error with the log it was found in named, where it does not name one yet.
    pub fn in_file(self, path: &Path) -> Self {
        match self {
            LogError::Corrupt { path: None, reason } => LogError::Corrupt {
                path: Some(path.display().to_string()),
                reason,
            },
            other => other,
        }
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

    /// Refuse a log file that would take the place of something else, before the run starts:
    /// an existing folder, the scenario file `scenario`, or one of the files `results` the run
    /// writes into its folder `out`.
    pub fn check_path(
        &self,
        scenario: &Path,
        out: &Path,
        results: &[&str],
    ) -> Result<(), LogError> {
        let refuse = |what: String| {
            Err(LogError::Spec {
                reason: format!(
                    "the log {} would {what}; give the log another file name",
                    self.path.display()
                ),
            })
        };
        if self.path.is_dir() {
            return refuse("be a file in place of an existing folder".to_owned());
        }
        let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        if same(&self.path, scenario) {
            return refuse("overwrite the scenario file".to_owned());
        }
        let parent = match self.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let name = self.path.file_name().and_then(|n| n.to_str());
        if let Some(name) = name.filter(|n| results.contains(n))
            && (same(parent, out) || parent == out)
        {
            return refuse(format!("overwrite the run's {name}"));
        }
        Ok(())
    }

    /// Refuse a spec no log can follow.
    pub fn validate(&self) -> Result<(), LogError> {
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
        let fps_field = if self.scene_fps.is_some() {
            "--scene-fps"
        } else {
            "output.scene_fps"
        };
        spec.state_every = self.state_every.unwrap_or(spec.state_every);
        spec.scene_fps = self.scene_fps.unwrap_or(spec.scene_fps);
        let duration = sc.warmup + sc.measure;
        let frames = spec.scene_fps * duration;
        if frames > MAX_SCENE_FRAMES {
            return Err(LogError::Spec {
                reason: format!(
                    "{fps_field} = {} makes {frames:.3e} frames of /scene over warmup + measure = {duration:?}, more than {MAX_SCENE_FRAMES:e}; lower it (0 for no /scene)",
                    spec.scene_fps
                ),
            });
        }
        spec.scene_particles = self.scene_particles.or(spec.scene_particles);
        spec.collisions |= self.collisions;
        spec.compression = self.compression.unwrap_or(spec.compression);
        Ok(Some(spec))
    }
}

/// Where a recorder of the run (`app::run::Tap`) sends what it takes from it.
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
    /// Whether the sink has all it wants, so that the run may stop (a recorder then stops the run).
    fn done(&self) -> bool {
        false
    }
}

/// When a recorder takes states, collisions and frames: the part of a [`LogSpec`] that a replay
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
