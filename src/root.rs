//! First root of a smooth function by safe steps from a curvature bound (PHYSICS.md §3, §11).
//!
//! Owns the one numeric root finder of the engine, used for pair contacts and for x-cell transits
//! when drag and shear act together (no closed form exists then). Contract: given `f(t0) >= 0`
//! (or `f(t0) <= 0` while `f` is rising, i.e. a pair that has just separated) and, at every
//! sampled `t`, a bound `H >= sup |f''|` over `[t, t_end]`, the function cannot vanish before
//! `t + u` where `u` is the smallest positive root of the worst-case quadratic
//! `f + f' u - H u^2 / 2 = 0`. Stepping by `u` therefore never skips a root, however grazing, and
//! converges quadratically onto a transversal root from the safe side. The iteration is capped;
//! when the cap is hit the caller gets [`Root::Undecided`] with a time before which no root exists,
//! to be rechecked as a virtual event rather than guessed.

/// One evaluation of the function being searched.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// `f(t)`.
    pub value: f64,
    /// `f'(t)`.
    pub slope: f64,
    /// An upper bound on `|f''|` over `[t, t_end]`.
    pub curvature: f64,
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

/// Iteration cap: transversal roots need ~10-30 steps; this is reached only by roots that are
/// tangent to within rounding, which are then rechecked rather than guessed.
const MAX_STEPS: usize = 400;

/// Relative step below which the safe iterate is taken as the root (its distance to the true
/// root is then of the order of the step squared).
const CONVERGED: f64 = 1e-14;

/// Earliest `t` in `[t0, t_end]` where `f(t) = 0` with `f` falling, by safe curvature-bounded steps.
pub fn first_root(mut sample: impl FnMut(f64) -> Sample, t0: f64, t_end: f64) -> Root {
    let mut t = t0;
    for _ in 0..MAX_STEPS {
        let s = sample(t);
        if s.value <= 0.0 && s.slope < 0.0 {
            return Root::At(t);
        }
        // A slightly negative value with a rising slope is a pair that has just separated
        // (rounding at contact): search from where it is clear again.
        let h = s.value.max(0.0);
        let u = safe_step(h, s.slope, s.curvature);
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

/// Smallest positive root of `h + g u - H u^2 / 2` for `h >= 0`, in the form free of cancellation.
#[inline]
fn safe_step(h: f64, g: f64, curvature: f64) -> f64 {
    if curvature > 0.0 {
        let root = (g * g + 2.0 * curvature * h).sqrt();
        if g < 0.0 {
            2.0 * h / (root - g)
        } else {
            (g + root) / curvature
        }
    } else if g < 0.0 {
        h / -g
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cubic(a: f64, b: f64, c: f64, d: f64, t_end: f64) -> impl FnMut(f64) -> Sample {
        move |t: f64| {
            let m = (6.0 * a * t_end).abs() + (2.0 * b).abs() + (6.0 * a * t).abs();
            Sample {
                value: ((a * t + b) * t + c) * t + d,
                slope: (3.0 * a * t + 2.0 * b) * t + c,
                curvature: m,
            }
        }
    }

    #[test]
    fn finds_first_of_two_roots() {
        // (t - 1)(t - 2) = t^2 - 3t + 2: first root 1.
        match first_root(cubic(0.0, 1.0, -3.0, 2.0, 10.0), 0.0, 10.0) {
            Root::At(t) => assert!((t - 1.0).abs() < 1e-12, "{t}"),
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn grazing_root_not_skipped() {
        // (t - 1)^2 - 1e-12 dips below zero only on |t - 1| < 1e-6.
        match first_root(cubic(0.0, 1.0, -2.0, 1.0 - 1e-12, 5.0), 0.0, 5.0) {
            Root::At(t) => assert!((t - (1.0 - 1e-6)).abs() < 1e-10, "{t}"),
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn near_miss_reports_none() {
        match first_root(cubic(0.0, 1.0, -2.0, 1.0 + 1e-9, 5.0), 0.0, 5.0) {
            Root::None | Root::Undecided(_) => {}
            r => panic!("{r:?}"),
        }
    }

    #[test]
    fn starts_at_zero() {
        // f = t (t - 3) starts at zero and falls: contact now.
        assert_eq!(
            first_root(cubic(0.0, 1.0, -3.0, 0.0, 5.0), 0.0, 5.0),
            Root::At(0.0)
        );
        // f = t (t + 1) starts at zero and rises (a pair that just separated): no root ahead.
        assert_eq!(
            first_root(cubic(0.0, 1.0, 1.0, 0.0, 5.0), 0.0, 5.0),
            Root::None
        );
    }
}
