//! Parameter sweeps: many scenarios from one base.
//!
//! Owns the sweep file (RON), its expansion into points, and the errors a user can make in it.
//! A sweep is a base scenario plus, per point, fields that replace the base's: an explicit list
//! (`points`) or every combination of listed values (`grid`). Each field change goes through
//! the scenario reader's own override path, so a mistyped or ill-typed field in a sweep is
//! reported exactly as it would be on the command line. Running is in [`exec`].
//!
//! ```ron
//! Sweep(
//!     base: (method: MD, particles: 1000, volume_fraction: 0.01, shear_rate: 1.0,
//!            drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1,
//!            warmup: 20.0, measure: 100.0),
//!     grid: { "drag_time": [5.0, 10.0, 20.0] },
//!     start: Theory,   // or AsGiven (default)
//!     mode: Parallel,  // or Ramp: each point starts from the previous point's final state
//!                      // (particles, shear_rate and method fixed; volume_fraction too for MD),
//!                      // except a point that sets initial_temperature, which starts a new chain
//!     replicas: 1,     // independent runs per point (seeds seed, seed+1, ...), reduced together
//!     figure: Some(Rheology), // which figure to draw (see figures::Figure); default: figures
//!                             // 1-2 when the Stokes number varies
//!     stop_on_ignition: false, // DSMC: end a run when it ignites (quenched-state figures)
//! )
//! ```

use std::path::Path;

use ron::value::RawValue;
use serde::{Deserialize, Serialize};

use crate::io::input::{FileError, UniqueMap, masked_base, parse_ron, read_file};

use crate::scenario::{Method, Scenario, ScenarioError};
use crate::theory::{Coefficients, ignited, nonlinear};

pub mod exec;
pub mod shard;
mod table;

pub use exec::{Part, SweepControl, SweepReport, run};
pub use table::{COLUMNS, csv, row};

/// Which figure a sweep draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
pub enum Figure {
    /// Figures 1–2: `mu_p/mu_p*`, `N1`, `N2` against St ([`crate::app::figures::rheology`]).
    Rheology,
    /// Figure 3: quenched stresses against phi ([`crate::app::figures::quenched::against_phi`]).
    QuenchedPhi,
    /// Figure 4: quenched stresses against St ([`crate::app::figures::quenched::against_stokes`]).
    QuenchedStokes,
    /// Figures 5–6: the quenched state's marginal distributions ([`crate::app::figures::distributions::draw`]).
    Distributions,
    /// Figure 7: T against phi from rest and from a large variance ([`crate::app::figures::states::against_phi`]).
    TemperaturePhi,
    /// Figure 8: T against St along a ramp up and down ([`crate::app::figures::states::against_stokes`]).
    TemperatureStokes,
    /// Figures 10–13: nonlinear drag, a ramp in phi up and down with independent starts
    /// ([`crate::app::figures::nonlinear::draw`]).
    Nonlinear,
    /// Figure 14: the ignited `f_x` beside its Hermite expansion ([`crate::app::figures::hermite::draw`]).
    Hermite,
}

impl Figure {
    /// Every figure a sweep can draw.
    pub const ALL: [Figure; 8] = [
        Figure::Rheology,
        Figure::QuenchedPhi,
        Figure::QuenchedStokes,
        Figure::Distributions,
        Figure::TemperaturePhi,
        Figure::TemperatureStokes,
        Figure::Nonlinear,
        Figure::Hermite,
    ];

    /// The names of the files drawing this figure writes into its folder.
    pub fn files(self) -> &'static [&'static str] {
        match self {
            Figure::Rheology => &["fig1.png", "fig1.svg", "fig2.png", "fig2.svg", "fig1-2.md"],
            Figure::QuenchedPhi => &["fig3.png", "fig3.svg", "fig3.md"],
            Figure::QuenchedStokes => &["fig4.png", "fig4.svg", "fig4.md"],
            Figure::Distributions => &["fig5.png", "fig5.svg", "fig6.png", "fig6.svg", "fig5-6.md"],
            Figure::TemperaturePhi => &["fig7.png", "fig7.svg", "fig7.md"],
            Figure::TemperatureStokes => &["fig8.png", "fig8.svg", "fig8.md"],
            Figure::Nonlinear => &[
                "fig10.png",
                "fig10.svg",
                "fig11.png",
                "fig11.svg",
                "fig12.png",
                "fig12.svg",
                "fig13.png",
                "fig13.svg",
                "fig10-13.md",
            ],
            Figure::Hermite => &["fig14.png", "fig14.svg", "fig14.md"],
        }
    }
}

/// How a point's initial temperature is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
pub enum Start {
    /// As the point's scenario says.
    #[default]
    AsGiven,
    /// The ignited moment theory's temperature at the point's Stokes number and volume fraction
    /// (docs/physics.md §8), where that state exists; otherwise as given.
    Theory,
}

/// How the points are run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
pub enum Mode {
    /// Independently, in parallel.
    #[default]
    Parallel,
    /// In order, each point continuing from the previous point's final state (hysteresis). A
    /// point that sets `initial_temperature` instead starts afresh from it and begins a new
    /// chain; chains (and replicas) run in parallel, the points of a chain in order.
    Ramp,
}

/// A sweep file as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Sweep")]
struct SweepFile<'a> {
    #[serde(borrow)]
    base: &'a RawValue,
    #[serde(default, borrow)]
    points: Option<Vec<UniqueMap<&'a RawValue>>>,
    #[serde(default, borrow)]
    grid: Option<UniqueMap<Vec<&'a RawValue>>>,
    #[serde(default)]
    start: Start,
    #[serde(default)]
    mode: Mode,
    #[serde(default = "one")]
    replicas: usize,
    #[serde(default)]
    figure: Option<Figure>,
    #[serde(default)]
    stop_on_ignition: bool,
}

fn one() -> usize {
    1
}

/// One point of a sweep: its name, the fields it changes, and its scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Folder name: the point's index and the fields it changes.
    pub label: String,
    /// The `field=value` changes applied to the base, as written.
    pub changes: Vec<(String, String)>,
    /// The point's scenario (validated; `start` already applied).
    pub scenario: Scenario,
    /// The chain the point belongs to, counted from 0 in run order: in a ramp, a chain is the
    /// points that continue one another ([`Mode::Ramp`]); in a parallel sweep every point is a
    /// chain of its own.
    pub chain: usize,
}

/// A parsed, validated sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Points in run order.
    pub points: Vec<Point>,
    /// Fields varied across the sweep (the CSV's parameter columns), in order.
    pub varied: Vec<String>,
    /// How points run.
    pub mode: Mode,
    /// Runs per point.
    pub replicas: usize,
    /// The figure the sweep draws; `None`: figures 1–2 when the Stokes number varies.
    pub figure: Option<Figure>,
    /// End each DSMC run when it ignites (see [`crate::app::run::Control::stop_on_ignition`]).
    pub stop_on_ignition: bool,
    /// The sweep file's text, echoed into the results.
    pub text: String,
    /// Where the text came from (the file's path), for messages.
    pub origin: String,
}

/// Everything that can be wrong with a sweep file. Displays as one line naming the file and the
/// field or point.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The file cannot be read or is not valid RON.
    #[error(transparent)]
    File(#[from] FileError),
    /// Neither `points` nor `grid`, or both.
    #[error(
        "{path}: give exactly one of `points: [{{\"field\": value, ...}}, ...]` or `grid: {{\"field\": [values], ...}}`"
    )]
    PointsOrGrid {
        /// File.
        path: String,
    },
    /// A list or grid that yields no point.
    #[error("{path}: the sweep has no points; {what} is empty")]
    Empty {
        /// File.
        path: String,
        /// Which list is empty.
        what: String,
    },
    /// `replicas` out of range.
    #[error("{path}: field `replicas` = {value} must be in 1..=64")]
    Replicas {
        /// File.
        path: String,
        /// Value found.
        value: usize,
    },
    /// The base scenario is wrong.
    #[error("{0}")]
    Base(Box<ScenarioError>),
    /// A point's changes make a wrong scenario.
    #[error("{path}: point {index} ({changes}): {source}")]
    Point {
        /// File.
        path: String,
        /// 0-based point index.
        index: usize,
        /// The point's changes.
        changes: String,
        /// What is wrong.
        source: Box<ScenarioError>,
    },
    /// `stop_on_ignition` for points it cannot apply to.
    #[error(
        "{path}: `stop_on_ignition: true` needs every point to be method: DSMC with shear and drag (ignition is judged against the theory's states); drop it or change the points"
    )]
    StopOnIgnition {
        /// File.
        path: String,
    },
    /// A ramp varies a field that a continuation cannot change.
    #[error(
        "{path}: a Ramp continues each point from the previous state, so it cannot vary `{field}` (DSMC ramps may vary volume_fraction); use mode: Parallel"
    )]
    RampField {
        /// File.
        path: String,
        /// Field.
        field: String,
    },
}

impl Sweep {
    /// Whether point `index` begins its chain, so starts from its own initial state.
    pub fn starts_chain(&self, index: usize) -> bool {
        index == 0 || self.points[index - 1].chain != self.points[index].chain
    }

    /// Number of chains ([`Point::chain`]).
    pub fn chains(&self) -> usize {
        self.points.last().map_or(0, |p| p.chain + 1)
    }

    /// Read and validate the sweep file at `path`.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let shown = path.display().to_string();
        Self::from_ron_str(&read_file(path, "sweep")?, &shown)
    }

    /// Parse and validate sweep text; `origin` names it in messages.
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, SweepError> {
        let file: SweepFile<'_> = parse_ron(text, origin)?;
        if !(1..=64).contains(&file.replicas) {
            return Err(SweepError::Replicas {
                path: origin.to_owned(),
                value: file.replicas,
            });
        }
        let base = masked_base(text, file.base.get_ron());
        let combos = combinations(&file, origin)?;
        let mut varied: Vec<String> = Vec::new();
        for (field, _) in combos.iter().flatten() {
            if !varied.contains(field) {
                varied.push(field.clone());
            }
        }
        let parsed = Scenario::from_ron_with(&base, origin, &[]);
        let not_logged = |sc: &Scenario| match sc.output {
            // Points run in parallel and are skipped once done: one log file cannot follow them.
            Some(_) => Err(ScenarioError::NotInSweep {
                path: origin.to_owned(),
                field: "output",
            }),
            None => Ok(()),
        };
        parsed
            .and_then(|sc| not_logged(&sc))
            .map_err(|e| SweepError::Base(Box::new(e)))?;
        let mut points: Vec<Point> = Vec::with_capacity(combos.len());
        for (index, changes) in combos.into_iter().enumerate() {
            let overrides: Vec<String> = changes.iter().map(|(f, v)| format!("{f}={v}")).collect();
            let mut scenario =
                Scenario::from_ron_with(&base, origin, &overrides).map_err(|source| {
                    SweepError::Point {
                        path: origin.to_owned(),
                        index,
                        changes: overrides.join(", "),
                        source: Box::new(source),
                    }
                })?;
            not_logged(&scenario).map_err(|source| SweepError::Point {
                path: origin.to_owned(),
                index,
                changes: overrides.join(", "),
                source: Box::new(source),
            })?;
            if file.start == Start::Theory
                && let Some(theory) = theory_state(&scenario)
            {
                scenario.initial_temperature = theory.t * scenario.shear_rate.powi(2);
            }
            let chain = match (file.mode, points.last()) {
                (Mode::Parallel, _) => index,
                (Mode::Ramp, None) => 0,
                (Mode::Ramp, Some(last)) => {
                    let fresh = changes.iter().any(|(f, _)| f == "initial_temperature");
                    last.chain + usize::from(fresh)
                }
            };
            points.push(Point {
                label: label(index, &changes),
                changes,
                scenario,
                chain,
            });
        }
        if file.stop_on_ignition
            && points
                .iter()
                .any(|p| p.scenario.method != Method::DSMC || p.scenario.stokes().is_none())
        {
            return Err(SweepError::StopOnIgnition {
                path: origin.to_owned(),
            });
        }
        if file.mode == Mode::Ramp {
            // DSMC has no box: its volume fraction only sets the collision rate, so a ramp may
            // carry the velocities to another phi. MD's box side is fixed by phi and N.
            let all_dsmc = points.iter().all(|p| p.scenario.method == Method::DSMC);
            for field in ["particles", "volume_fraction", "shear_rate", "method"] {
                if field == "volume_fraction" && all_dsmc {
                    continue;
                }
                if varied.iter().any(|v| v == field) {
                    return Err(SweepError::RampField {
                        path: origin.to_owned(),
                        field: field.to_owned(),
                    });
                }
            }
        }
        Ok(Sweep {
            points,
            varied,
            mode: file.mode,
            replicas: file.replicas,
            figure: file.figure,
            stop_on_ignition: file.stop_on_ignition,
            text: text.to_owned(),
            origin: origin.to_owned(),
        })
    }
}

/// The ignited state of the moment theory at a point, in paper units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TheoryState {
    /// Granular temperature.
    pub t: f64,
    /// `mu_p/mu_p*`.
    pub viscosity_ratio: f64,
    /// First normal stress difference.
    pub n1: f64,
    /// Second normal stress difference.
    pub n2: f64,
}

/// The ignited moment theory (re-derived, docs/physics.md §8) at a scenario's Stokes number and
/// volume fraction, under its drag law (linear, or (6.5) for nonlinear drag: the hottest root),
/// if that state exists.
pub fn theory_state(sc: &Scenario) -> Option<TheoryState> {
    let st = sc.stokes()?;
    let phi = sc.volume_fraction;
    match sc.nonlinear_drag {
        None => {
            let s = ignited::state(st, phi, Coefficients::Rederived).ok()?;
            Some(TheoryState {
                t: s.t,
                viscosity_ratio: s.theta,
                n1: s.n1,
                n2: s.n2,
            })
        }
        Some(ratio) => {
            let states = nonlinear::states(st, phi, ratio, Coefficients::Rederived).ok()?;
            let s = states.last()?.stress;
            Some(TheoryState {
                t: s.temperature(),
                viscosity_ratio: s.viscosity_ratio(phi),
                n1: s.n1(),
                n2: s.n2(),
            })
        }
    }
}

/// Each point's `(field, raw value)` changes, in run order.
fn combinations(
    file: &SweepFile<'_>,
    origin: &str,
) -> Result<Vec<Vec<(String, String)>>, SweepError> {
    let empty = |what: &str| SweepError::Empty {
        path: origin.to_owned(),
        what: what.to_owned(),
    };
    match (&file.points, &file.grid) {
        (Some(points), None) => {
            if points.is_empty() {
                return Err(empty("`points`"));
            }
            Ok(points
                .iter()
                .map(|p| {
                    p.0.iter()
                        .map(|(f, v)| (f.clone(), v.get_ron().trim().to_owned()))
                        .collect()
                })
                .collect())
        }
        (None, Some(UniqueMap(grid))) => {
            if grid.is_empty() {
                return Err(empty("`grid`"));
            }
            let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
            for (field, values) in grid {
                if values.is_empty() {
                    return Err(empty(&format!("the grid's list for `{field}`")));
                }
                combos = combos
                    .into_iter()
                    .flat_map(|c| {
                        values.iter().map(move |v| {
                            let mut next = c.clone();
                            next.push((field.clone(), v.get_ron().trim().to_owned()));
                            next
                        })
                    })
                    .collect();
            }
            Ok(combos)
        }
        _ => Err(SweepError::PointsOrGrid {
            path: origin.to_owned(),
        }),
    }
}

/// A folder-safe name: zero-padded index, then the changes.
fn label(index: usize, changes: &[(String, String)]) -> String {
    let mut s = format!("{index:03}");
    for (f, v) in changes {
        s.push('_');
        s.push_str(f);
        s.push('=');
        s.push_str(v);
    }
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests;
