//! Ignition and quenching as first passages of the temperature, and the critical points of the
//! paper's figure 9 located from them (the paper's section 5; docs/physics.md §8).
//!
//! Near the upper critical point the quenched state of a finite homogeneous system is only
//! metastable: a rare chain of collisions among its few fast particles can ignite the whole
//! system after a random delay, more often the more particles there are. So "the state reached
//! from zero variance" is not a property of `(St, phi)` alone. This module measures it as a
//! distribution: the time at which a DSMC run's granular temperature first crosses
//! [`crate::theory::threshold`] (upwards from rest: ignition; downwards from a large variance: quenching),
//! over seeds, at each particle number. A critical point is then defined by a stated criterion
//! ([`protocol`]): the volume fraction (or Stokes number) at which half the runs have crossed
//! by the observation time, i.e. where the median first-passage time equals the observation
//! time.
//!
//! What lives where: [`spec`] reads the protocol file, [`plan`] replays its searches against the
//! ensembles known so far to find the next stage, [`protocol`] runs the stages in one process
//! and writes the tables, and [`shard`] runs them as shares of a cluster's tasks.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::app::run::{self, RunError};
use crate::scenario::Scenario;

pub mod plan;
pub mod protocol;
pub mod shard;
pub mod spec;

/// Which way a first passage crosses the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Direction {
    /// From below (a run from rest igniting).
    Up,
    /// From above (a run from a large variance quenching).
    Down,
}

/// One run's first passage.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Passage {
    /// Seed of the run.
    pub seed: u64,
    /// The sample time at which the temperature was first seen across the threshold; `None`
    /// if it was not by `observed`.
    pub time: Option<f64>,
    /// How long the run was watched.
    pub observed: f64,
    /// Collisions executed.
    pub collisions: u64,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// The state the run sat in before crossing, from the looks after [`SETTLE`] drag times:
    /// the mean temperature and the median of the largest peculiar speed `max |C|` (`None` if
    /// the run crossed before).
    pub before: Option<Settled>,
}

/// The state a run sat in before its passage ([`Passage::before`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settled {
    /// Mean temperature.
    pub temperature: f64,
    /// Median of `max |C|` over the looks.
    pub max_speed: f64,
}

/// Drag times after which a run from rest has formed its quenched state (the paper's
/// figure 7: the temperature settles within a few drag times).
pub const SETTLE: f64 = 5.0;

/// Run DSMC scenario `sc` from its initial state, looking at the temperature every `sample`
/// time units, until it is across `level` in direction `dir` or `until` is reached (or `stop` is
/// set, which returns `None`).
pub fn first_passage(
    sc: &Scenario,
    level: f64,
    dir: Direction,
    sample: f64,
    until: f64,
    stop: &AtomicBool,
) -> Result<Option<Passage>, RunError> {
    let started = Instant::now();
    let (mut sim, _) = run::fresh_dsmc(sc)?;
    let across = |t: f64| match dir {
        Direction::Up => t > level,
        Direction::Down => t < level,
    };
    let settled = SETTLE * sc.drag_time.unwrap_or(0.0);
    let (mut temps, mut speeds) = (Vec::new(), Vec::new());
    let mut time = None;
    while sim.now() < until {
        let next = (sim.now() + sample).min(until);
        // Checked here as well: a look's span can be shorter than the engine's polling period.
        let going = || !stop.load(Ordering::Relaxed);
        if !going() || !sim.run_until(next, |_| going()) {
            return Ok(None);
        }
        let t = sim.temperature();
        if across(t) {
            time = Some(sim.now());
            break;
        }
        if sim.now() >= settled {
            temps.push(t);
            speeds.push(sim.max_speed());
        }
    }
    let before = (!temps.is_empty()).then(|| {
        speeds.sort_by(f64::total_cmp);
        Settled {
            temperature: temps.iter().sum::<f64>() / temps.len() as f64,
            max_speed: speeds[(speeds.len() - 1) / 2],
        }
    });
    Ok(Some(Passage {
        seed: sc.seed,
        time,
        observed: time.unwrap_or(until),
        collisions: sim.counters().collisions,
        wall_seconds: started.elapsed().as_secs_f64(),
        before,
    }))
}
