//! Ignition and quenching as first passages of the temperature, and the critical points of the
//! paper's figure 9 located from them (the paper's section 5; docs/physics.md §8).
//!
//! Near the upper critical point the quenched state of a finite homogeneous system is only
//! metastable: a rare chain of collisions among its few fast particles can ignite the whole
//! system after a random delay, more often the more particles there are. So "the state reached
//! from zero variance" is not a property of `(St, phi)` alone. This module measures it as a
//! distribution: the time at which a DSMC run's granular temperature first crosses
//! [`threshold`] (upwards from rest: ignition; downwards from a large variance: quenching),
//! over seeds, at each particle number. A critical point is then defined by a stated criterion
//! ([`protocol`]): the volume fraction (or Stokes number) at which half the runs have crossed
//! by the observation time, i.e. where the median first-passage time equals the observation
//! time.
//!
//! What lives where: [`spec`] reads the protocol file, [`protocol`] runs the ensembles and
//! bisections and writes the tables.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::run::{self, RunError};
use crate::scenario::Scenario;
use crate::theory::{Coefficients, ignited, quenched};

pub mod protocol;
pub mod spec;

/// The Stokes number at which the ignited moment theory is evaluated when the scenario's is
/// below its existence limit `sqrt(171/7) = 4.94` (docs/physics.md §8).
pub const ST_IGNITED_FLOOR: f64 = 5.0;

/// The temperature (in units of `(gamma a)^2`) that separates the two states at `(st, phi)`:
/// the geometric mean of the quenched asymptote's `T` ((4.11), re-derived) and the ignited
/// moment theory's `T` ((3.20c), at `max(st, ST_IGNITED_FLOOR)`). The two states are many
/// decades apart (at `St = 10`, `phi = 10^-3`: `T = 0.053` and `2.9e5`, threshold 123), and a
/// run that crosses it in either direction completes the jump within a few drag times, so the
/// passage time hardly depends on where between them the line is drawn.
pub fn threshold(st: f64, phi: f64) -> f64 {
    let q = quenched::stress(st, phi, Coefficients::Rederived).temperature();
    let i = ignited::state(st.max(ST_IGNITED_FLOOR), phi, Coefficients::Rederived)
        .map_or(f64::NAN, |s| s.t);
    (q * i).sqrt()
}

/// [`threshold`] for a scenario, in its own units (`(shear_rate a)^2`); `None` without shear
/// and drag.
pub fn scenario_threshold(sc: &Scenario) -> Option<f64> {
    let st = sc.stokes()?;
    Some(threshold(st, sc.volume_fraction) * (sc.shear_rate * run::RADIUS).powi(2))
}

/// Which way a first passage crosses the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Direction {
    /// From below (a run from rest igniting).
    Up,
    /// From above (a run from a large variance quenching).
    Down,
}

/// One run's first passage.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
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
}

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
    let mut time = None;
    while sim.now() < until {
        let next = (sim.now() + sample).min(until);
        if !sim.run_until(next, |_| !stop.load(Ordering::Relaxed)) {
            return Ok(None);
        }
        if across(sim.temperature()) {
            time = Some(sim.now());
            break;
        }
    }
    Ok(Some(Passage {
        seed: sc.seed,
        time,
        observed: time.unwrap_or(until),
        collisions: sim.counters().collisions,
        wall_seconds: started.elapsed().as_secs_f64(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_lies_between_the_states() {
        // The quenched (4.11) temperature at St = 10, phi = 10^-3 as figure 3's table prints it,
        // (0.15479 + 2.5869e-3 + 6.4672e-4) / 3, and the ignited one from docs/physics.md §8:
        // sqrt(T) = 5 sqrt(pi) St Theta / (144 phi) with Theta(10) = 0.87158.
        let ignited = (5.0 * std::f64::consts::PI.sqrt() * 10.0 * 0.87158 / 0.144).powi(2);
        let expected = (0.158_023_62 / 3.0 * ignited).sqrt();
        let t = threshold(10.0, 1e-3);
        assert!((t / expected - 1.0).abs() < 1e-4, "{t} against {expected}");
        // Across the protocol's range the line stays at least a decade from both states.
        for (st, phi) in [(4.0, 1e-3), (7.0, 1e-2), (20.0, 1e-4), (6.0, 3e-2)] {
            let q = quenched::stress(st, phi, Coefficients::Rederived).temperature();
            let i = ignited::state(st.max(ST_IGNITED_FLOOR), phi, Coefficients::Rederived)
                .unwrap()
                .t;
            let t = threshold(st, phi);
            assert!(
                t > 10.0 * q && 10.0 * t < i,
                "St = {st}, phi = {phi}: {q} < {t} < {i}"
            );
        }
    }
}
