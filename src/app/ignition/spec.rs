//! The critical-point protocol file (RON) and the errors a user can make in it.
//!
//! ```ron
//! Critical(
//!     // A DSMC scenario; its warmup, measure and initial_temperature are replaced per run.
//!     base: (method: DSMC, particles: 1000, volume_fraction: 0.001, shear_rate: 1.0,
//!            drag_time: Some(10.0), initial_temperature: 0.0, seed: 1,
//!            warmup: 0.0, measure: 1.0),
//!     seeds: 16,                 // runs per ensemble: seeds seed, seed+1, ...
//!     sample_interval: 5.0,      // how often the temperature is looked at (time units of
//!                                // the base scenario, as are the observation times)
//!     observation_times: [300.0, 1000.0, 3000.0], // each defines its own critical point;
//!                                                 // runs are watched until the longest
//!     bisection_steps: 4,        // halvings of the bracket found on the grid
//!     // Ignition from rest at a fixed St: volume fractions ascending.
//!     upper: [(stokes: 10.0, particles: [1000, 10000], volume_fractions: [5e-4, 1e-3, 2e-3])],
//!     // Quenching from a large variance at a fixed phi: Stokes numbers ascending; a case may
//!     // give its own `seeds`.
//!     lower: [(volume_fraction: 1e-3, particles: [1000], stokes: [4.0, 4.5, 5.0, 5.5],
//!              seeds: Some(4))],
//!     // A case may also give its own `observation_times`. The figure drawn: `Diagram`
//!     // (figure 9, the default) or `Limit` (against N and t_obs).
//!     figure: Diagram,
//! )
//! ```
//!
//! Every run's scenario goes through the scenario reader with its changes as overrides, so a
//! wrong base field or an unphysical grid value is reported as the scenario reader reports it.

use std::path::Path;

use ron::value::RawValue;
use serde::Deserialize;

use crate::physics::RADIUS;
use crate::scenario::{Method, Scenario, ScenarioError};
use crate::theory::{Coefficients, ignited};

use super::Direction;
use crate::theory::ST_IGNITED_FLOOR;

/// Ignition from rest at one Stokes number.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Upper {
    /// The Stokes number.
    pub stokes: f64,
    /// Particle numbers, each its own ensembles and critical points.
    pub particles: Vec<usize>,
    /// The grid of volume fractions, ascending.
    pub volume_fractions: Vec<f64>,
    /// Runs per ensemble for this case, instead of the protocol's `seeds`.
    #[serde(default)]
    pub seeds: Option<u64>,
    /// Observation times for this case, instead of the protocol's (its runs are watched until
    /// the longest of them).
    #[serde(default)]
    pub observation_times: Option<Vec<f64>>,
}

/// Quenching from a large variance at one volume fraction.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Lower {
    /// The volume fraction.
    pub volume_fraction: f64,
    /// Particle numbers.
    pub particles: Vec<usize>,
    /// The grid of Stokes numbers, ascending.
    pub stokes: Vec<f64>,
    /// Runs per ensemble for this case, instead of the protocol's `seeds`.
    #[serde(default)]
    pub seeds: Option<u64>,
    /// Observation times for this case, instead of the protocol's.
    #[serde(default)]
    pub observation_times: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Critical")]
struct File<'a> {
    #[serde(borrow)]
    base: &'a RawValue,
    seeds: u64,
    sample_interval: f64,
    observation_times: Vec<f64>,
    #[serde(default = "four")]
    bisection_steps: usize,
    #[serde(default)]
    upper: Vec<Upper>,
    #[serde(default)]
    lower: Vec<Lower>,
    #[serde(default)]
    figure: Figure,
}

/// Which figure the results are drawn as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum Figure {
    /// The paper's figure 9: the critical points in the `(phi, St)` plane
    /// ([`crate::app::figures::critical`]).
    #[default]
    Diagram,
    /// The upper critical point against the particle number and the observation time, towards
    /// the Boltzmann limit ([`crate::app::figures::limit`]).
    Limit,
}

fn four() -> usize {
    4
}

/// A parsed, validated protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// The file's text, echoed into the results.
    pub text: String,
    origin: String,
    base: String,
    /// The base scenario.
    pub scenario: Scenario,
    /// Runs per ensemble.
    pub seeds: u64,
    /// Time between looks at the temperature.
    pub sample_interval: f64,
    /// Observation times, ascending.
    pub observation_times: Vec<f64>,
    /// Bisection steps after the grid.
    pub bisection_steps: usize,
    /// Ignition cases.
    pub upper: Vec<Upper>,
    /// Quenching cases.
    pub lower: Vec<Lower>,
    /// The figure drawn from the results.
    pub figure: Figure,
}

/// Everything that can be wrong with a protocol file; displays as one line naming the file and
/// the field.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The file cannot be read or is not valid RON.
    #[error(transparent)]
    File(#[from] crate::io::input::FileError),
    /// A field out of range.
    #[error("{path}: field `{field}` {problem}")]
    Field {
        /// File.
        path: String,
        /// Field.
        field: String,
        /// What is wrong and how to fix it.
        problem: String,
    },
    /// The base scenario, or one run's scenario, is wrong.
    #[error("{0}")]
    Scenario(Box<ScenarioError>),
}

impl Spec {
    /// Read and validate the protocol file at `path`.
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let shown = path.display().to_string();
        Self::from_ron_str(&crate::io::input::read_file(path, "protocol")?, &shown)
    }

    /// Parse and validate protocol text; `origin` names it in messages.
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, SpecError> {
        let file: File<'_> = crate::io::input::parse_ron(text, origin)?;
        let field = |field: &str, problem: &str| SpecError::Field {
            path: origin.to_owned(),
            field: field.to_owned(),
            problem: problem.to_owned(),
        };
        let base = crate::io::input::masked_base(text, file.base.get_ron());
        let scenario = Scenario::from_ron_with(&base, origin, &[])
            .map_err(|e| SpecError::Scenario(Box::new(e)))?;
        if scenario.method != Method::DSMC {
            return Err(field(
                "base.method",
                "must be DSMC: ignition is a property of the homogeneous DSMC system here",
            ));
        }
        if scenario.shear_rate <= 0.0 || scenario.drag_time.is_none() {
            return Err(field(
                "base",
                "needs shear_rate > 0 and a drag_time: the Stokes number is what the protocol varies",
            ));
        }
        let case_seeds = file.upper.iter().map(|u| u.seeds);
        let case_seeds = case_seeds.chain(file.lower.iter().map(|l| l.seeds));
        if std::iter::once(Some(file.seeds))
            .chain(case_seeds)
            .flatten()
            .any(|n| !(1..=1024).contains(&n))
        {
            return Err(field(
                "seeds",
                "must be in 1..=1024 (for the protocol and every case)",
            ));
        }
        let lists = std::iter::once(("observation_times".to_owned(), &file.observation_times))
            .chain(file.upper.iter().enumerate().filter_map(|(k, u)| {
                let t = u.observation_times.as_ref()?;
                Some((format!("upper[{k}].observation_times"), t))
            }))
            .chain(file.lower.iter().enumerate().filter_map(|(k, l)| {
                let t = l.observation_times.as_ref()?;
                Some((format!("lower[{k}].observation_times"), t))
            }));
        for (name, times) in lists {
            if times.is_empty()
                || times.iter().any(|t| !(t.is_finite() && *t > 0.0))
                || times.windows(2).any(|w| w[0] >= w[1])
            {
                return Err(field(
                    &name,
                    "must be positive, finite and strictly ascending, e.g. [300.0, 1000.0]",
                ));
            }
            if !(file.sample_interval > 0.0 && file.sample_interval <= times[0]) {
                return Err(field(
                    "sample_interval",
                    &format!("must be positive and no longer than the shortest of `{name}`"),
                ));
            }
        }
        if file.bisection_steps > 20 {
            return Err(field("bisection_steps", "must be at most 20"));
        }
        if file.upper.is_empty() && file.lower.is_empty() {
            return Err(field(
                "upper",
                "and `lower` are both empty: give at least one case",
            ));
        }
        let ascending = |v: &[f64]| !v.is_empty() && v.windows(2).all(|w| w[0] < w[1]);
        for (k, u) in file.upper.iter().enumerate() {
            if !ascending(&u.volume_fractions) {
                return Err(field(
                    &format!("upper[{k}].volume_fractions"),
                    "must be non-empty and strictly ascending",
                ));
            }
            if u.particles.is_empty() {
                return Err(field(&format!("upper[{k}].particles"), "is empty"));
            }
        }
        for (k, l) in file.lower.iter().enumerate() {
            if !ascending(&l.stokes) {
                return Err(field(
                    &format!("lower[{k}].stokes"),
                    "must be non-empty and strictly ascending",
                ));
            }
            if l.particles.is_empty() {
                return Err(field(&format!("lower[{k}].particles"), "is empty"));
            }
        }
        let spec = Spec {
            text: text.to_owned(),
            origin: origin.to_owned(),
            base,
            scenario,
            seeds: file.seeds,
            sample_interval: file.sample_interval,
            observation_times: file.observation_times,
            bisection_steps: file.bisection_steps,
            upper: file.upper,
            lower: file.lower,
            figure: file.figure,
        };
        // Every grid value must make a valid scenario; bisection stays inside the grid's range.
        for u in &spec.upper {
            let watch = watch(spec.times(&u.observation_times));
            for &n in &u.particles {
                for &phi in &u.volume_fractions {
                    spec.run(Direction::Up, u.stokes, phi, n, 0, watch)?;
                }
            }
        }
        for l in &spec.lower {
            let watch = watch(spec.times(&l.observation_times));
            for &n in &l.particles {
                for &st in &l.stokes {
                    spec.run(Direction::Down, st, l.volume_fraction, n, 0, watch)?;
                }
            }
        }
        Ok(spec)
    }

    /// Where the protocol was read from, as shown in messages.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// A case's observation times: its own, or the protocol's.
    pub fn times<'a>(&'a self, own: &'a Option<Vec<f64>>) -> &'a [f64] {
        own.as_deref().unwrap_or(&self.observation_times)
    }

    /// The scenario of run `k` (seed `base seed + k`) at `(st, phi)` with `n` particles, watched
    /// until `watch`: from
    /// rest for [`Direction::Up`], and for [`Direction::Down`] from twice the ignited moment
    /// theory's temperature at `max(st, ST_IGNITED_FLOOR)` (above the ignited state wherever it
    /// exists, and a large variance where it does not).
    pub fn run(
        &self,
        dir: Direction,
        st: f64,
        phi: f64,
        n: usize,
        k: u64,
        watch: f64,
    ) -> Result<Scenario, SpecError> {
        let gamma = self.scenario.shear_rate;
        let t0 = match dir {
            Direction::Up => 0.0,
            Direction::Down => {
                ignited::state(st.max(ST_IGNITED_FLOOR), phi, Coefficients::Rederived)
                    .map_or(0.0, |s| 2.0 * s.t * (gamma * RADIUS).powi(2))
            }
        };
        let overrides = [
            format!("drag_time=Some({:?})", st / gamma),
            format!("volume_fraction={phi:?}"),
            format!("particles={n}"),
            format!("seed={}", self.scenario.seed.wrapping_add(k)),
            format!("initial_temperature={t0:?}"),
            "warmup=0.0".to_owned(),
            format!("measure={watch:?}"),
        ];
        Scenario::from_ron_with(&self.base, &self.origin, &overrides)
            .map_err(|e| SpecError::Scenario(Box::new(e)))
    }
}

/// The longest of a list of observation times: how long a run that has not crossed is watched.
pub fn watch(times: &[f64]) -> f64 {
    *times.last().expect("validated non-empty")
}
