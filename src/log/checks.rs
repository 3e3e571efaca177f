//! Checks of a log's content against itself, without re-simulating: every state free of
//! overlap (parry audit, in parallel), states in order and in the scenario's box, logged
//! collisions in contact at their logged times, and the summary's energy identity recomputed
//! from the logged bins.

use std::collections::BTreeMap;
use std::time::Instant;

use rayon::prelude::*;

use super::LogError;
use super::encode::StateFrame;
use super::writer::SUMMARY_CHECKS;
use crate::audit;
use crate::md::Setup;
use crate::run::{self, Measurement, Phased, RADIUS};
use crate::scenario::Scenario;

/// How far from touching (in radii) a logged pair may be at its logged time, computed by one
/// exact flight from the state before it: far above the rounding of contact times, far below
/// the gaps of pairs that are not in contact.
pub const CONTACT_TOLERANCE: f64 = 1e-6;

/// Checks logged collisions against the state before them: a pair neither of whose particles
/// has collided since that state must touch at the logged time.
pub(super) struct Contacts {
    setup: Setup,
    frame: StateFrame,
    moved: Vec<bool>,
    /// Collisions checked in contact, and collisions seen.
    pub(super) checked: (u64, u64),
}

impl Contacts {
    pub(super) fn new(setup: Setup, frame: StateFrame, checked: (u64, u64)) -> Self {
        let moved = vec![false; frame.particles.len()];
        Contacts {
            setup,
            frame,
            moved,
            checked,
        }
    }

    pub(super) fn check(&mut self, t: f64, i: usize, j: usize) -> Result<(), LogError> {
        let n = self.moved.len();
        if i >= n || j >= n || i == j || t.is_nan() || t < self.frame.time {
            return Err(LogError::Mismatch {
                reason: format!(
                    "the collision of {i} and {j} at t = {t} is impossible after the state at t = {}",
                    self.frame.time
                ),
            });
        }
        self.checked.1 += 1;
        if !self.moved[i] && !self.moved[j] {
            let flight = |p: usize| {
                let (r, c) = self.frame.particles[p];
                self.setup.flow.advance(&r, &c, t - self.frame.time).0
            };
            let d = flight(i) - flight(j);
            let bx = self.setup.bx;
            let gap = (d - bx.image(bx.nearest_image(&d, t), t)).norm() - 2.0 * RADIUS;
            if gap.abs() > CONTACT_TOLERANCE {
                return Err(LogError::Mismatch {
                    reason: format!(
                        "particles {i} and {j}, logged colliding at t = {t}, are {gap} radii from contact then"
                    ),
                });
            }
            self.checked.0 += 1;
        }
        self.moved[i] = true;
        self.moved[j] = true;
        Ok(())
    }
}

/// Recompute from the logged `bins` the summary fields the end record repeats, and compare.
pub(super) fn check_summary(
    sc: &Scenario,
    bins: Vec<Phased>,
    end: Option<&BTreeMap<String, String>>,
) -> Result<Option<usize>, LogError> {
    let Some(end) = end.filter(|e| SUMMARY_CHECKS.iter().all(|k| e.contains_key(*k))) else {
        return Ok(None);
    };
    let count = bins.len();
    let m = Measurement::of_bins(sc.seed, bins, 0.0);
    let summary = run::summarize(sc, &run::setup(sc), &[m]).summary;
    for key in SUMMARY_CHECKS {
        let again = summary.get(key).map(|v| v.to_string()).unwrap_or_default();
        if again != end[key] {
            return Err(LogError::Mismatch {
                reason: format!(
                    "the run's summary has {key} = {}, the {count} bins on /observables give {again}",
                    end[key]
                ),
            });
        }
    }
    Ok(Some(count))
}

/// States audited for overlap at once, in parallel.
pub(super) const AUDIT_BATCH: usize = 16;

/// Audit the `pending` states (numbered) for overlap on every core, and empty the list; the
/// error is the first state's that fails. Returns the seconds it took.
pub(super) fn audit_all(
    pending: &mut Vec<(usize, StateFrame)>,
    sc: &Scenario,
) -> Result<f64, LogError> {
    let started = Instant::now();
    let l = run::setup(sc).bx.l;
    let failures: Vec<LogError> = pending
        .par_iter()
        .filter_map(|(k, frame)| {
            let positions: Vec<_> = frame.particles.iter().map(|p| p.0).collect();
            audit::check_all(&positions, &l, frame.offset, RADIUS, run::OVERLAP_TOLERANCE)
                .err()
                .map(|o| LogError::Mismatch {
                    reason: format!("state {k} at t = {}: {o}", frame.time),
                })
        })
        .collect();
    pending.clear();
    match failures.into_iter().next() {
        Some(e) => Err(e),
        None => Ok(started.elapsed().as_secs_f64()),
    }
}

/// A logged state fits the scenario's box and follows the previous one.
pub(super) fn check_state(
    frame: &StateFrame,
    sc: &Scenario,
    k: usize,
    last: Option<(f64, u64)>,
) -> Result<(), LogError> {
    let bad = |reason: String| LogError::Mismatch { reason };
    let bx = run::setup(sc).bx;
    if frame.particles.len() != sc.particles
        || frame.box_side != bx.l.x
        || frame.shear_rate != bx.shear
    {
        return Err(bad(format!(
            "state {k} has {} particles in a box of side {} at shear rate {}, the scenario {} in {} at {}",
            frame.particles.len(),
            frame.box_side,
            frame.shear_rate,
            sc.particles,
            bx.l.x,
            bx.shear
        )));
    }
    if frame.offset != bx.offset(frame.time) {
        return Err(bad(format!(
            "state {k} at t = {} has offset {}, the box gives {}",
            frame.time,
            frame.offset,
            bx.offset(frame.time)
        )));
    }
    if let Some((t, n)) = last
        && (frame.time < t || frame.collisions < n)
    {
        return Err(bad(format!(
            "state {k} (t = {}, {} collisions) comes before the previous one (t = {t}, {n} collisions)",
            frame.time, frame.collisions
        )));
    }
    Ok(())
}
