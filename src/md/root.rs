//! First root of a smooth function by safe steps from a curvature bound (docs/physics.md §3, §11).
//!
//! Owns the one numeric root finder of the engine, used for pair contacts and for x-cell transits
//! when drag and shear act together (no closed form exists then). Contract: given `f(t0) >= 0`
//! (or `f(t0) <= 0` while `f` is rising, i.e. a pair that has just separated) and, at every
//! sampled `t`, a floor `K <= inf f''` over `[t, t_end]` (of either sign), the function cannot
//! vanish before `t + u` where `u` is the smallest positive root of the worst-case quadratic
//! `f + f' u + K u^2 / 2 = 0`. Stepping by `u` therefore never skips a root, however grazing, and
//! converges onto a transversal root from the safe side: quadratically for the floor
//! `K = -sup |f''|`, and faster for a floor `f''(t)` less a bound on the third derivative times
//! the span, whose steps err by the order of their cube. The iteration is capped;
//! when the cap is hit the caller gets [`Root::Undecided`] with a time before which no root exists,
//! to be rechecked as a virtual event rather than guessed.

/// One evaluation of the function being searched.
#[derive(Debug, Clone, Copy)]
pub struct Sample<B: Fn(f64) -> f64> {
    /// `f(t)`.
    pub value: f64,
    /// `f'(t)`.
    pub slope: f64,
    /// `curvature_floor(span)` is a lower bound on `f''` over `[t, t + span]` (positive where
    /// `f` is known to be convex there).
    pub curvature_floor: B,
}

/// Outcome of a first-root search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Root {
    /// `f` reaches zero (falling) at this time; no earlier root in the window.
    At(f64),
    /// No root in the window.
    None,
    /// The iteration cap was reached: no root before this time, the rest is undecided.
    Undecided(f64),
}

/// Iteration cap: transversal roots need ~10-30 steps. It is reached by near-tangent passes,
/// whose steps shrink geometrically around the minimum; those are rechecked, not guessed.
const MAX_STEPS: usize = 400;

/// Steps after which the curvature floor is tightened locally: transversal roots converge
/// before this, so the common case pays nothing for it.
const TIGHTEN_AFTER: usize = 12;

/// Relative step below which the safe iterate is taken as the root (its distance to the true
/// root is then of the order of the step squared).
const CONVERGED: f64 = 1e-14;

/// Earliest `t` in `[t0, t_end]` where `f(t) = 0` with `f` falling, by safe curvature-bounded steps.
///
/// Steps use the floor over the rest of the window. Past `TIGHTEN_AFTER` steps (a near-tangent
/// pass, where steps shrink) the floor is also tightened over a span a few steps long while that
/// lengthens the step: the floor over a long window can lie below the local `f''` by orders of
/// magnitude, which would crawl past shallow minima.
///
/// Always inlined: each caller's closures then fold into the search (the cell exit's, inlined
/// into two kinds of exit, would otherwise be called out of line).
#[inline(always)]
pub fn first_root<B: Fn(f64) -> f64>(
    mut sample: impl FnMut(f64) -> Sample<B>,
    t0: f64,
    t_end: f64,
) -> Root {
    let mut t = t0;
    for step in 0..MAX_STEPS {
        let s = sample(t);
        if s.value <= 0.0 && s.slope < 0.0 {
            return Root::At(t);
        }
        // A slightly negative value with a rising slope is a pair that has just separated
        // (rounding at contact): search from where it is clear again.
        let h = s.value.max(0.0);
        let rest = t_end - t;
        let mut u = safe_step(h, s.slope, (s.curvature_floor)(rest));
        for _ in 0..if step < TIGHTEN_AFTER { 0 } else { 4 } {
            let span = 4.0 * u;
            if span.partial_cmp(&rest) != Some(std::cmp::Ordering::Less) {
                break;
            }
            // Valid: the tighter floor holds on [t, t + span] and the step stays inside it.
            let v = safe_step(h, s.slope, (s.curvature_floor)(span)).min(span);
            if v <= u {
                break;
            }
            u = v;
        }
        if !(u.is_finite()) {
            return Root::None;
        }
        let next = t + u;
        if next > t_end {
            return Root::None;
        }
        if u <= CONVERGED * t.abs().max(t_end - t0).max(f64::MIN_POSITIVE) && s.slope < 0.0 {
            return Root::At(next);
        }
        if next == t {
            // Rising from exactly zero with no curvature bound left to advance by.
            return Root::Undecided(t);
        }
        t = next;
    }
    Root::Undecided(t)
}

/// Smallest positive root of `h + g u + K u^2 / 2` for `h >= 0` and floor `K`, in the form free
/// of cancellation; infinite if there is none (a convex floor that stays positive).
#[inline]
fn safe_step(h: f64, g: f64, floor: f64) -> f64 {
    if floor < 0.0 {
        let curvature = -floor;
        let root = (g * g + 2.0 * curvature * h).sqrt();
        if g < 0.0 {
            2.0 * h / (root - g)
        } else {
            (g + root) / curvature
        }
    } else if g < 0.0 {
        let disc = g * g - 2.0 * floor * h;
        if disc < 0.0 {
            f64::INFINITY
        } else {
            2.0 * h / (disc.sqrt() - g)
        }
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `f = a t^3 + b t^2 + c t + d` sampled at `t`, with the floor `-sup |f''|`.
    fn cubic([a, b, c, d]: [f64; 4], t: f64) -> Sample<impl Fn(f64) -> f64> {
        Sample {
            value: ((a * t + b) * t + c) * t + d,
            slope: (3.0 * a * t + 2.0 * b) * t + c,
            curvature_floor: move |span: f64| {
                -((6.0 * a * (t + span)).abs().max((6.0 * a * t).abs()) + (2.0 * b).abs())
            },
        }
    }

    /// The cubic with its exact floor, the lesser `f''` at the ends of the span: positive
    /// where `f` is convex.
    fn cubic_exact([a, b, c, d]: [f64; 4], t: f64) -> Sample<impl Fn(f64) -> f64> {
        Sample {
            value: ((a * t + b) * t + c) * t + d,
            slope: (3.0 * a * t + 2.0 * b) * t + c,
            curvature_floor: move |span: f64| {
                (6.0 * a * t + 2.0 * b).min(6.0 * a * (t + span) + 2.0 * b)
            },
        }
    }

    #[test]
    fn finds_first_of_two_roots() {
        // (t - 1)(t - 2) = t^2 - 3t + 2: first root 1.
        match first_root(|t| cubic([0.0, 1.0, -3.0, 2.0], t), 0.0, 10.0) {
            Root::At(t) => assert!((t - 1.0).abs() < 1e-12, "{t}"),
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn grazing_root_not_skipped() {
        // (t - 1)^2 - 1e-12 dips below zero only on |t - 1| < 1e-6.
        match first_root(|t| cubic([0.0, 1.0, -2.0, 1.0 - 1e-12], t), 0.0, 5.0) {
            Root::At(t) => assert!((t - (1.0 - 1e-6)).abs() < 1e-10, "{t}"),
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn near_miss_reports_none() {
        match first_root(|t| cubic([0.0, 1.0, -2.0, 1.0 + 1e-9], t), 0.0, 5.0) {
            Root::None | Root::Undecided(_) => {}
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn loose_window_bound_does_not_stall_at_a_shallow_minimum() {
        // f = (t - 1)^2 + 1e-6, with a bound that is exact over short spans but grows with the
        // span, as the pair bounds do over long windows: the pass must be decided, not rechecked.
        let f = |t: f64| Sample {
            value: (t - 1.0) * (t - 1.0) + 1e-6,
            slope: 2.0 * (t - 1.0),
            curvature_floor: move |span: f64| -(2.0 + 1e4 * span),
        };
        assert_eq!(first_root(f, 0.0, 100.0), Root::None);
    }

    #[test]
    fn convex_floors_keep_first_roots_and_misses() {
        // Positive floors on convex stretches: the first root is found, not skipped; a grazing
        // root is found; a near miss stays a miss.
        match first_root(|t| cubic_exact([0.0, 1.0, -3.0, 2.0], t), 0.0, 10.0) {
            Root::At(t) => assert!((t - 1.0).abs() < 1e-12, "{t}"),
            r => panic!("{r:?}"),
        }
        match first_root(|t| cubic_exact([0.0, 1.0, -2.0, 1.0 - 1e-12], t), 0.0, 5.0) {
            Root::At(t) => assert!((t - (1.0 - 1e-6)).abs() < 1e-10, "{t}"),
            r => panic!("{r:?}"),
        }
        assert_eq!(
            first_root(|t| cubic_exact([0.0, 1.0, -2.0, 1.0 + 1e-9], t), 0.0, 5.0),
            Root::None
        );
        // (1 - t)(2 - t)(3 - t) = -t^3 + 6t^2 - 11t + 6: convex, then concave past t = 2;
        // first root 1.
        match first_root(|t| cubic_exact([-1.0, 6.0, -11.0, 6.0], t), 0.0, 10.0) {
            Root::At(t) => assert!((t - 1.0).abs() < 1e-12, "{t}"),
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn starts_at_zero() {
        // f = t (t - 3) starts at zero and falls: contact now.
        assert_eq!(
            first_root(|t| cubic([0.0, 1.0, -3.0, 0.0], t), 0.0, 5.0),
            Root::At(0.0)
        );
        // f = t (t + 1) starts at zero and rises (a pair that just separated): no root ahead.
        assert_eq!(
            first_root(|t| cubic([0.0, 1.0, 1.0, 0.0], t), 0.0, 5.0),
            Root::None
        );
    }
}
