//! The steady second-moment balance of simple shear, solved numerically for any collision model:
//!
//! `G.P + (G.P)^T + (2/St) P = Q(P)`   (paper (2.7) in paper units; docs/physics.md §8),
//!
//! with `G_ij = delta_ix delta_jy`, so the streaming term is `2 P_xy` in `xx`, `P_yy` in `xy` and
//! zero elsewhere. `Q(P)` is the collisional rate of change of `P` (and, for nonlinear drag, the
//! part of the drag beyond `(2/St) P`); `T = tr(P)/3` is whatever `Q` makes of it. The closed
//! forms of [`super::ignited`], [`super::quenched`], [`super::composite`] and
//! [`super::nonlinear`] are all checked against this solver, which knows none of them.

use nalgebra::{Matrix4, Vector4};

use super::{Stress, TheoryError};

/// The streaming term `G.P + (G.P)^T` of (2.7).
pub fn streaming(p: &Stress) -> Stress {
    Stress {
        xx: 2.0 * p.xy,
        yy: 0.0,
        zz: 0.0,
        xy: p.yy,
    }
}

/// The balance's residual `G.P + (G.P)^T + (2/St) P - Q(P)`; zero at a steady state.
pub fn residual(st: f64, p: &Stress, source: &impl Fn(&Stress) -> Stress) -> Stress {
    streaming(p) + *p * (2.0 / st) - source(p)
}

/// The residual relative to the size of the terms that cancel in it, so that rounding, not the
/// scale of `P`, sets its floor.
fn relative_residual(st: f64, p: &Stress, source: &impl Fn(&Stress) -> Stress) -> f64 {
    let r = residual(st, p, source).max_abs();
    let scale = p.max_abs() * (1.0 + 2.0 / st) + source(p).max_abs();
    if r.is_nan() { f64::INFINITY } else { r / scale }
}

/// Relative residual below which Newton's iterate counts as converged.
const CONVERGED: f64 = 1e-13;
/// Newton steps allowed before giving up.
const MAX_STEPS: usize = 200;

/// Solve the balance for `P` by damped Newton iteration from `guess`, with a central-difference
/// Jacobian (so `source` need only be continuous near the root). Converges to the steady state
/// nearest `guess` in Newton's sense; when the model has several (e.g. the quenched, unstable and
/// ignited states of section 5), the guess chooses. After convergence two more full steps polish
/// the iterate to the rounding floor, and the best iterate is returned.
///
/// Errors: [`TheoryError::NoConvergence`] when the relative residual does not fall below `1e-13`
/// within 200 steps (e.g. a guess attracted to `P = 0` or to no state at all).
pub fn solve(
    st: f64,
    source: impl Fn(&Stress) -> Stress,
    guess: Stress,
) -> Result<Stress, TheoryError> {
    let mut p = guess;
    let mut r = relative_residual(st, &p, &source);
    let mut best = (r, p);
    let mut polish = 0;
    for step in 0..MAX_STEPS {
        if r <= CONVERGED {
            polish += 1;
            if polish > 2 {
                return Ok(best.1);
            }
        }
        let delta = newton_step(st, &p, &source).ok_or(TheoryError::NoConvergence {
            iterations: step,
            residual: best.0,
        })?;
        // Backtrack until the residual falls; at the rounding floor accept the full step.
        let mut lambda = 1.0;
        let mut next = p + delta * lambda;
        let mut rn = relative_residual(st, &next, &source);
        while rn > r && rn > CONVERGED && lambda > 1e-6 {
            lambda *= 0.5;
            next = p + delta * lambda;
            rn = relative_residual(st, &next, &source);
        }
        p = next;
        r = rn;
        if r < best.0 {
            best = (r, p);
        }
    }
    if best.0 <= CONVERGED {
        Ok(best.1)
    } else {
        Err(TheoryError::NoConvergence {
            iterations: MAX_STEPS,
            residual: best.0,
        })
    }
}

/// The Newton step `-J^{-1} R` at `p`, or `None` when the Jacobian is singular or not finite.
fn newton_step(st: f64, p: &Stress, source: &impl Fn(&Stress) -> Stress) -> Option<Stress> {
    let u = p.to_array();
    let scale = p.max_abs();
    let h = 1e-6 * if scale > 0.0 { scale } else { 1.0 };
    let mut jac = Matrix4::zeros();
    for col in 0..4 {
        let (mut up, mut dn) = (u, u);
        up[col] += h;
        dn[col] -= h;
        let rp = residual(st, &Stress::from_array(up), source).to_array();
        let rd = residual(st, &Stress::from_array(dn), source).to_array();
        for row in 0..4 {
            jac[(row, col)] = (rp[row] - rd[row]) / (2.0 * h);
        }
    }
    let r = Vector4::from(residual(st, p, source).to_array());
    let d = jac.lu().solve(&(-r))?;
    d.iter()
        .all(|v| v.is_finite())
        .then(|| Stress::from_array([d[0], d[1], d[2], d[3]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_relaxation_has_the_hand_solution() {
        // Q = -P + S with constant S: (2/St + 1) P_yy = S_yy, and so on by hand.
        let st = 2.0;
        let s = Stress {
            xx: 1.0,
            yy: 2.0,
            zz: 3.0,
            xy: -0.5,
        };
        let p = solve(st, |p| s - *p, Stress::default()).unwrap();
        let k = 2.0 / st + 1.0;
        let yy = s.yy / k;
        let xy = (s.xy - yy) / k;
        let xx = (s.xx - 2.0 * xy) / k;
        assert!((p.yy - yy).abs() < 1e-14 && (p.xy - xy).abs() < 1e-14);
        assert!((p.xx - xx).abs() < 1e-14 && (p.zz - s.zz / k).abs() < 1e-14);
    }
}
