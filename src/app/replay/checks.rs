//! Checks of a log's content against itself, without re-simulating: every state free of
//! overlap (parry audit, in parallel), states in order and in the scenario's box, logged
//! collisions in contact at their logged times, and the summary's energy identity recomputed
//! from the logged bins.

use std::collections::BTreeMap;
use std::time::Instant;

use rayon::prelude::*;

use crate::Vec3;
use crate::app::run::{self, Measurement};
use crate::io::log::LogError;
use crate::io::log::encode::{CollisionFrame, StateFrame};
use crate::io::log::writer::SUMMARY_CHECKS;
use crate::md::Setup;
use crate::md::audit;
use crate::measure::observe::Phased;
use crate::physics::RADIUS;
use crate::physics::boundary::SlidingBrick;
use crate::scenario::Scenario;

/// How far from touching (in radii) a logged pair may be at its logged time, computed by one
/// exact flight from the state before it: far above the rounding of contact times, far below
/// the gaps of pairs that are not in contact. A logged impulse may differ from the collision
/// rule's by this much relative to the pair's speed.
pub const CONTACT_TOLERANCE: f64 = 1e-6;

/// Checks logged collisions against the state before them: a pair neither of whose particles
/// has collided since that state must touch at the logged time, through the logged image, with
/// the impulse the collision rule gives.
pub(super) struct Contacts {
    setup: Setup,
    frame: StateFrame,
    moved: Vec<bool>,
    /// Collisions checked, and collisions seen.
    pub(super) checked: (u64, u64),
}

/// How close (absolute length) a flown position may come to a box face for its image label
/// to be taken as the engine's: the engine holds positions in the box only up to rounding.
const FACE_MARGIN: f64 = 1e-6;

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

    pub(super) fn check(&mut self, c: &CollisionFrame) -> Result<(), LogError> {
        let (t, i, j) = (c.t, c.i as usize, c.j as usize);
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
                self.setup.flow.advance(&r, &c, t - self.frame.time)
            };
            let ((ri, ci), (rj, cj)) = (flight(i), flight(j));
            let bx = self.setup.bx;
            let d = ri - rj;
            let nearest = bx.nearest_image(&d, t);
            let mismatch = |what: String| {
                Err(LogError::Mismatch {
                    reason: format!("particles {i} and {j}, logged colliding at t = {t}, {what}"),
                })
            };
            // The flight leaves the box where the engine wrapped the particles; the logged
            // image refers to the wrapped positions.
            if let (Some(li), Some(lj)) = (cell_label(&ri, &bx, t), cell_label(&rj, &bx, t)) {
                let image: [i32; 3] = std::array::from_fn(|a| c.image[a] + li[a] - lj[a]);
                if image != nearest {
                    return mismatch(format!(
                        "are logged through image {:?} of {j}, which is image {image:?} from the state before; they touch through {nearest:?}",
                        c.image
                    ));
                }
            }
            let dr = d - bx.image(nearest, t);
            let gap = dr.norm() - 2.0 * RADIUS;
            // Written so that a NaN fails.
            let touching = gap.abs() <= CONTACT_TOLERANCE;
            if !touching {
                return mismatch(format!("are {gap} radii from contact then"));
            }
            // docs/physics.md §3, written out again: the normal part of the full relative velocity
            // g (image included) is reversed and scaled by the restitution.
            let k = -dr / dr.norm();
            let g = ci - cj + Vec3::new(self.setup.flow.shear * dr.y, 0.0, 0.0);
            let rule = k * (-0.5 * (1.0 + self.setup.restitution) * g.dot(&k));
            let off = (c.dp - rule).norm();
            let obeys = off <= CONTACT_TOLERANCE * g.norm();
            if !obeys {
                return mismatch(format!(
                    "exchange dp = {:?}, the collision rule gives {:?} (off by {off:e})",
                    c.dp.as_slice(),
                    rule.as_slice()
                ));
            }
            self.checked.0 += 1;
        }
        self.moved[i] = true;
        self.moved[j] = true;
        Ok(())
    }
}

/// The lattice label `k` of the box copy holding `r` at time `t`, so that `r - T(k)` is in the
/// primary box; `None` if `r` is within [`FACE_MARGIN`] of a face, where the engine may hold it
/// on either side.
fn cell_label(r: &Vec3, bx: &SlidingBrick, t: f64) -> Option<[i32; 3]> {
    let label = |x: f64, len: f64| {
        let k = (x / len + 0.5).floor();
        let inside = x - k * len;
        (len / 2.0 - inside.abs() > FACE_MARGIN).then_some(k)
    };
    let ky = label(r.y, bx.l.y)?;
    let kx = label(r.x - ky * bx.offset(t), bx.l.x)?;
    let kz = label(r.z, bx.l.z)?;
    Some([kx as i32, ky as i32, kz as i32])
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
            audit::check_all(
                &positions,
                &l,
                frame.offset,
                RADIUS,
                audit::OVERLAP_TOLERANCE,
            )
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
