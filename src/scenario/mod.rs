//! The user's input: scenario files (RON), `field=value` command-line
//! overrides, and their validation.
//!
//! Everything the user types reaches the simulation through this module, so
//! it is the only place that has to explain mistakes. Every
//! [`ScenarioError`] displays as one line that names the file (with line and
//! column where known) or the override, names the field, and says how to fix
//! it.
//!
//! Units throughout: length = particle radius `a`, time = `1/shear_rate` of
//! the reference shear flow, mass = particle mass.
//!
//! Reading works in two passes. The first pass splits the file into
//! `field: value` pairs, keeping each value's raw RON text and its position,
//! so that unknown or duplicated fields are reported with a suggestion and
//! overrides can replace single values (a generic `ron::Value` cannot hold
//! the enum `MD`). The second pass rebuilds the RON text, one value per line,
//! and deserializes it with serde, which keeps serde's defaults as the single
//! source of truth; a failing line tells which field had the wrong type.

use std::fmt;
use std::path::Path;

use crate::physics::RADIUS;

use ron::extensions::Extensions;
use ron::value::RawValue;
use serde::de::{Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

/// How the suspension is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    /// Exact event-driven molecular dynamics of every particle.
    MD,
    /// Direct simulation Monte Carlo of the homogeneous shear flow
    /// ([`crate::dsmc`]): velocities only, no positions.
    DSMC,
}

/// One simulation run as the user describes it.
///
/// A `Scenario` obtained from [`Scenario::load`] has passed
/// [`Scenario::validate`]; one built by hand or read with
/// [`Scenario::from_ron_str`] has not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Simulation method.
    pub method: Method,
    /// Number of particles in the periodic box, at least 2 (in MD, enough for a box side of two
    /// diameters).
    pub particles: usize,
    /// Solid volume fraction `phi`, in (0, 0.6).
    pub volume_fraction: f64,
    /// Shear rate `gamma` of the gas, finite and >= 0; 0 means no shear.
    pub shear_rate: f64,
    /// Stokes drag relaxation time `tau_v`, finite and > 0; `None` means no drag.
    pub drag_time: Option<f64>,
    /// Initial granular temperature relative to the gas velocity, finite and
    /// >= 0; 0 starts every particle at the local gas velocity.
    pub initial_temperature: f64,
    /// Seed of the random-number generator.
    pub seed: u64,
    /// Time simulated before measuring starts, finite and >= 0.
    pub warmup: f64,
    /// Time over which averages are taken, finite and > 0.
    pub measure: f64,
    /// Coefficient of restitution `e`, in (0, 1]; 1 is elastic.
    #[serde(default = "default_restitution")]
    pub restitution: f64,
    /// Time between samples, in (0, measure]; `None` means `measure / 200`
    /// (see [`Scenario::effective_sample_interval`]).
    #[serde(default)]
    pub sample_interval: Option<f64>,
    /// Stop after this many events even if `measure` is not reached; `None`
    /// means no limit, and `Some(0)` is rejected.
    #[serde(default)]
    pub max_events: Option<u64>,
    /// DSMC only: the time step, finite and > 0; `None` means automatic
    /// ([`crate::dsmc::step`]). Must be `None` for MD, which has no step.
    #[serde(default)]
    pub time_step: Option<f64>,
    /// DSMC only: multiply the collision rate by the Carnahan–Starling contact
    /// value `g(sigma)` (the Enskog correction, to compare with MD at finite
    /// `phi`). Must be `false` for MD, where it is part of the dynamics.
    #[serde(default)]
    pub enskog: bool,
    /// DSMC only: the nonlinear drag law `f_D = 1 + 0.15 Re_p^(2/3)` (docs/physics.md §7) with this
    /// particle-to-gas density ratio `rho_p/rho_f`, finite and > 0; `None` means linear Stokes
    /// drag. Needs `drag_time`.
    #[serde(default)]
    pub nonlinear_drag: Option<f64>,
    /// MD: also sample the marginal velocity distributions at every measured bin end, into
    /// `distribution.csv` as DSMC always does. Off by default because a run resumed from a log
    /// cannot rebuild the histograms of its part before the resume; `false` is not written out,
    /// so that results and logs without it read in builds that predate it.
    #[serde(default, skip_serializing_if = "is_false")]
    pub velocity_distribution: bool,
    /// MD only: log every run of the scenario to an MCAP file, as `shearbox run --mcap` does;
    /// `None` writes no log (unless `--mcap` asks for one), and is not written out, so that
    /// logs and results of runs without it read in builds that predate it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<Output>,
}

fn default_restitution() -> f64 {
    1.0
}

fn is_false(b: &bool) -> bool {
    !*b
}

mod error;
mod limits;
mod output;
mod parse;
#[cfg(test)]
mod tests;

use error::*;
pub use error::{Location, RETIRED, ScenarioError};
pub use limits::{ANNOUNCE_COLLISIONS, MAX_BINS, MAX_COLLISIONS};
pub use output::{Compress, DEFAULT_SCENE_FPS, DEFAULT_STATE_EVERY, Output};
use parse::*;

impl Scenario {
    /// Parses a scenario from RON text; `origin` names the text (usually the
    /// file path) in error messages.
    ///
    /// Accepts `drag_time: 10.0` as well as `Some(10.0)` for optional fields,
    /// and an optional `Scenario` name before the parentheses. Does not
    /// validate, so it reads back any [`Scenario::to_ron_string`] output; call
    /// [`Scenario::validate`] before simulating. Never panics.
    ///
    /// # Example
    ///
    /// ```
    /// use shearbox::scenario::{Method, Scenario};
    ///
    /// let text = "(method: DSMC, particles: 1000, volume_fraction: 0.01, shear_rate: 1.0,
    ///              drag_time: 10.0, initial_temperature: 0.0, seed: 7,
    ///              warmup: 10.0, measure: 100.0)";
    /// let sc = Scenario::from_ron_str(text, "quenched.ron").unwrap();
    /// sc.validate().unwrap();
    /// assert_eq!((sc.method, sc.stokes()), (Method::DSMC, Some(10.0)));
    ///
    /// // A mistyped field is named, with where it is and what was meant.
    /// let typo = text.replace("particles", "particle");
    /// let error = Scenario::from_ron_str(&typo, "quenched.ron").unwrap_err();
    /// assert!(error.to_string().contains("particle"));
    /// ```
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        parse(text, origin, &[], Retired::Reject)
    }

    /// Like [`Scenario::from_ron_str`] for the scenario a log or result file recorded, which
    /// may be older than this build: fields that were retired since ([`RETIRED`]) are dropped
    /// instead of rejected, so old logs still replay.
    pub fn from_recorded(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        parse(text, origin, &[], Retired::Drop)
    }

    /// Reads the scenario file at `path`, applies `overrides`, deserializes
    /// and validates.
    ///
    /// Each override is `field=value` with the value in RON syntax
    /// (`particles=500`, `method=MD`, `drag_time=5.0`, `drag_time=None`);
    /// it replaces the file's value or supplies a missing one, and the last
    /// override of a field wins. Overrides are checked (form, field name,
    /// RON syntax) before the file is read, since they are typed by hand too.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ScenarioError> {
        let checked = overrides
            .iter()
            .map(|text| parse_override(text))
            .collect::<Result<Vec<_>, _>>()?;
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map(crate::io::input::without_bom)
            .map_err(|reason| ScenarioError::Unreadable {
                path: one_line(&shown),
                reason,
            })?;
        let scenario = parse(&text, &shown, &checked, Retired::Reject)?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Like [`Scenario::load`] for scenario text already in memory (a sweep's base scenario):
    /// parses `text` (named `origin` in messages), applies `overrides`, and validates.
    pub fn from_ron_with(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Self, ScenarioError> {
        let checked = overrides
            .iter()
            .map(|text| parse_override(text))
            .collect::<Result<Vec<_>, _>>()?;
        let scenario = parse(text, origin, &checked, Retired::Reject)?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Checks every field against its allowed range (see the field docs) and
    /// returns the first violation in field order.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.particles < 2 {
            return Err(ScenarioError::TooFewParticles {
                particles: self.particles,
            });
        }
        let phi = self.volume_fraction;
        require(
            "volume_fraction",
            phi,
            phi > 0.0 && phi < 0.6,
            "in (0, 0.6)",
        )?;
        let gamma = self.shear_rate;
        require(
            "shear_rate",
            gamma,
            gamma.is_finite() && gamma >= 0.0,
            "finite and >= 0 (0 = no shear)",
        )?;
        if let Some(tau) = self.drag_time {
            require(
                "drag_time",
                tau,
                tau.is_finite() && tau > 0.0,
                "finite and > 0, or None for no drag",
            )?;
        }
        let temperature = self.initial_temperature;
        require(
            "initial_temperature",
            temperature,
            temperature.is_finite() && temperature >= 0.0,
            "finite and >= 0",
        )?;
        let warmup = self.warmup;
        require(
            "warmup",
            warmup,
            warmup.is_finite() && warmup >= 0.0,
            "finite and >= 0",
        )?;
        let measure = self.measure;
        require(
            "measure",
            measure,
            measure.is_finite() && measure > 0.0,
            "finite and > 0",
        )?;
        let e = self.restitution;
        require("restitution", e, e > 0.0 && e <= 1.0, "in (0, 1]")?;
        if let Some(interval) = self.sample_interval {
            require(
                "sample_interval",
                interval,
                interval > 0.0 && interval <= measure,
                format!("in (0, measure] = (0, {measure:?}], or None for measure/200"),
            )?;
        }
        if self.max_events == Some(0) {
            return Err(ScenarioError::OutOfRange {
                field: "max_events",
                value: "0".to_owned(),
                allowed: "at least 1, or None for no limit".to_owned(),
            });
        }
        if self.method == Method::MD {
            if self.time_step.is_some() {
                return Err(ScenarioError::NotForMethod {
                    field: "time_step",
                    method: self.method,
                    fix: "remove it (or set time_step: None), or use method: DSMC",
                });
            }
            if self.enskog {
                return Err(ScenarioError::NotForMethod {
                    field: "enskog",
                    method: self.method,
                    fix: "remove it: MD has the Enskog contact value built in",
                });
            }
        }
        if self.method == Method::MD && self.nonlinear_drag.is_some() {
            return Err(ScenarioError::NotForMethod {
                field: "nonlinear_drag",
                method: self.method,
                fix: "MD's exact flights need linear drag; remove it or use method: DSMC",
            });
        }
        if let Some(ratio) = self.nonlinear_drag {
            require(
                "nonlinear_drag",
                ratio,
                ratio.is_finite() && ratio > 0.0,
                "a density ratio rho_p/rho_f, finite and > 0, or None for linear drag",
            )?;
            if self.drag_time.is_none() {
                return Err(ScenarioError::OutOfRange {
                    field: "nonlinear_drag",
                    value: format!("{ratio:?}"),
                    allowed: "only with a drag_time; set drag_time: Some(...)".to_owned(),
                });
            }
        }
        if let Some(dt) = self.time_step {
            require(
                "time_step",
                dt,
                dt.is_finite() && dt > 0.0,
                "finite and > 0, or None for automatic",
            )?;
        }
        if let Some(output) = &self.output {
            output.validate(self.method)?;
        }
        self.check_limits()
    }

    /// The Stokes number `St = shear_rate * drag_time`; `None` unless both
    /// are positive (no shear or no drag).
    pub fn stokes(&self) -> Option<f64> {
        self.drag_time
            .filter(|&tau| tau > 0.0 && self.shear_rate > 0.0)
            .map(|tau| tau * self.shear_rate)
    }

    /// The temperature that separates the quenched and the ignited state at the scenario's
    /// Stokes number and volume fraction ([`crate::theory::threshold`]), in its own units
    /// (`(shear_rate a)^2`); `None` without shear and drag.
    pub fn ignition_threshold(&self) -> Option<f64> {
        let st = self.stokes()?;
        Some(
            crate::theory::threshold(st, self.volume_fraction) * (self.shear_rate * RADIUS).powi(2),
        )
    }

    /// The time between samples: `sample_interval`, or `measure / 200` when
    /// it is `None`.
    pub fn effective_sample_interval(&self) -> f64 {
        self.sample_interval.unwrap_or(self.measure / 200.0)
    }

    /// Pretty RON listing every field (defaults included), which
    /// [`Scenario::from_ron_str`] reads back to an equal `Scenario`.
    pub fn to_ron_string(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .expect("a Scenario has only plain fields, and writing to a String cannot fail")
    }
}
