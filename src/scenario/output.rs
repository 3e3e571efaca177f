//! The scenario's optional `output` section: an MCAP log of the run, as `shearbox run --mcap`
//! writes it (see [`crate::io::log::LogSpec`]), and the checks that give its fields the same
//! one-line messages as the scenario's own.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::*;

/// Default of `state_every` (and of `shearbox run --state-every`).
pub const DEFAULT_STATE_EVERY: u64 = 1000;
/// Default of `scene_fps` (and of `shearbox run --scene-fps`).
pub const DEFAULT_SCENE_FPS: f64 = 10.0;

/// Chunk compression of a log, done on the writer thread. At N = 10^4 with a state every 1000
/// collisions and 10 frames per time unit, zstd (level 1) writes 121 MB for 228 MB of messages
/// and is 85% of the writer thread's work; lz4 is faster and compresses less.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Compress {
    /// zstd, level 1.
    #[default]
    Zstd,
    /// lz4.
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// An MCAP log written by every run of the scenario; every field but `mcap` has the default of
/// the corresponding `shearbox run` flag, and the flags override the fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// The log file; a relative path is taken relative to the run's `--out` folder.
    pub mcap: PathBuf,
    /// A `/state` after every this many collisions (0: only the first and the last).
    #[serde(default = "default_state_every")]
    pub state_every: u64,
    /// `/scene` frames per unit of simulated time, finite and >= 0 (0: no `/scene`).
    #[serde(default = "default_scene_fps")]
    pub scene_fps: f64,
    /// Particles shown in `/scene` (the first ones); `None` shows all.
    #[serde(default)]
    pub scene_particles: Option<usize>,
    /// Log every collision on `/collisions`.
    #[serde(default)]
    pub collisions: bool,
    /// Chunk compression: `Zstd`, `Lz4` or `None`.
    #[serde(default)]
    pub compression: Compress,
}

fn default_state_every() -> u64 {
    DEFAULT_STATE_EVERY
}

fn default_scene_fps() -> f64 {
    DEFAULT_SCENE_FPS
}

impl Output {
    /// A section logging to `mcap` with every other field at its default.
    pub fn new(mcap: impl Into<PathBuf>) -> Self {
        Output {
            mcap: mcap.into(),
            state_every: default_state_every(),
            scene_fps: default_scene_fps(),
            scene_particles: None,
            collisions: false,
            compression: Compress::default(),
        }
    }

    pub(super) fn validate(&self, method: Method) -> Result<(), ScenarioError> {
        if method == Method::DSMC {
            return Err(ScenarioError::NotForMethod {
                field: "output",
                method,
                fix: "DSMC has no positions to log; remove it (or set output: None), or use method: MD",
            });
        }
        if self.mcap.as_os_str().is_empty() {
            return Err(ScenarioError::OutOfRange {
                field: "output.mcap",
                value: "\"\"".to_owned(),
                allowed: "a file name, e.g. \"run.mcap\"".to_owned(),
            });
        }
        let fps = self.scene_fps;
        require(
            "output.scene_fps",
            fps,
            fps.is_finite() && fps >= 0.0,
            "finite and >= 0 (0 = no /scene)",
        )
    }
}

/// What the user may write for a field of `output`, for error messages; in declaration order.
pub(super) const OUTPUT_FIELDS: [FieldSpec; 6] = [
    FieldSpec {
        name: "mcap",
        expects: "a file name in quotes",
        example: "\"run.mcap\"",
    },
    FieldSpec {
        name: "state_every",
        expects: "a whole number >= 0",
        example: "1000",
    },
    FieldSpec {
        name: "scene_fps",
        expects: "a number >= 0",
        example: "10.0",
    },
    FieldSpec {
        name: "scene_particles",
        expects: "a whole number, Some(number) or None",
        example: "None",
    },
    FieldSpec {
        name: "collisions",
        expects: "true or false",
        example: "false",
    },
    FieldSpec {
        name: "compression",
        expects: "Zstd, Lz4 or None",
        example: "Zstd",
    },
];

/// Check the fields of an `output` value written as `value` (a slice of the text that `locate`
/// turns positions of into locations): unknown, repeated or missing fields and values of the
/// wrong type, each named with its place. A value that is not a struct at all (`None`, or a
/// mistake) is left to the scenario's own deserialization to accept or report.
pub(super) fn check_output<'a>(
    value: &'a str,
    locate: impl Fn(&'a str) -> Location,
) -> Result<(), ScenarioError> {
    let value = value.trim();
    let inner = match value.strip_prefix("Some") {
        Some(rest) if rest.trim_start().starts_with('(') && rest.ends_with(')') => {
            let rest = rest.trim_start();
            &rest[1..rest.len() - 1]
        }
        _ => value,
    };
    let Ok(pairs) = raw_pairs(inner, "Output") else {
        return Ok(());
    };
    let mut seen: Vec<&str> = Vec::new();
    for (key, raw) in &pairs {
        let Some(spec) = OUTPUT_FIELDS.iter().find(|s| s.name == *key) else {
            return Err(ScenarioError::UnknownOutputField {
                at: locate(key),
                found: one_line(key),
                suggestion: closest(key, &OUTPUT_FIELDS),
            });
        };
        if seen.contains(key) {
            return Err(ScenarioError::DuplicateField {
                at: locate(key),
                field: spec.name,
            });
        }
        seen.push(key);
        let options = ron_options();
        let typed = match spec.name {
            "mcap" => options.from_str::<PathBuf>(raw).map(drop),
            "state_every" => options.from_str::<u64>(raw).map(drop),
            "scene_fps" => options.from_str::<f64>(raw).map(drop),
            "scene_particles" => options.from_str::<Option<usize>>(raw).map(drop),
            "collisions" => options.from_str::<bool>(raw).map(drop),
            _ => options.from_str::<Compress>(raw).map(drop),
        };
        if let Err(e) = typed {
            return Err(ScenarioError::OutputWrongType {
                at: locate(raw),
                field: spec.name,
                problem: one_line(&e.code.to_string()),
                expects: spec.expects,
                example: spec.example,
            });
        }
    }
    if !seen.contains(&"mcap") {
        return Err(ScenarioError::OutputWithoutFile { at: locate(value) });
    }
    Ok(())
}
