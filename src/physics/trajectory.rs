//! Exact free flight under linear Stokes drag toward a simple shear flow (docs/physics.md §2).
//!
//! Owns the closed-form propagator shared by every method (MD and DSMC) and by pair and
//! cell-transit prediction. A particle carries its position `r` and peculiar velocity
//! `C = v - gamma y e_x`; over a flight of duration `t` the map `(r0, C0) -> (r, C)` is affine, so
//! the same [`Coefficients`] propagate a single particle or the separation of a pair
//! (including image pairs across the sliding boundary).
//!
//! With `s = t / tau`, `E1 = 1 - e^-s` and `F(s) = s (1 + e^-s) - 2 (1 - e^-s)`:
//! ```text
//! x = x0 + gamma y0 t + tau E1 Cx0 + gamma tau^2 F Cy0      Cx = e^-s (Cx0 - gamma t Cy0)
//! y = y0 + tau E1 Cy0                                       Cy = e^-s Cy0
//! z = z0 + tau E1 Cz0                                       Cz = e^-s Cz0
//! ```
//! The no-drag limit (`tau = inf`: straight lines, `v` constant) is implemented as its own branch
//! rather than approached numerically; the no-shear limit is simply `gamma = 0`.

use crate::{Vec3, min_num};

/// Drag law between collisions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drag {
    /// Ballistic flight: `dv/dt = 0`.
    None,
    /// Linear Stokes drag `dv/dt = -(v - u(r)) / tau` with relaxation time `tau > 0`.
    Linear {
        /// Relaxation time.
        tau: f64,
    },
}

/// The imposed flow and drag law: everything free flight depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flow {
    /// Shear rate `gamma` of `u = gamma y e_x` (0 = quiescent gas).
    pub shear: f64,
    /// Drag law.
    pub drag: Drag,
}

/// Below this `s = t/tau` the closed form of `F` loses more than ~1e-11 relative to cancellation,
/// so the Taylor series is used instead; with the terms kept (to `s^10`) its relative error there
/// is below 1e-15.
const F_SERIES_BELOW: f64 = 0.05;

/// `F(s) = s (1 + e^-s) - 2 (1 - e^-s)`, accurate for all `s >= 0`.
pub fn f_shear(s: f64) -> f64 {
    f_shear_with(s, neg_exp_m1(s))
}

/// `e^-s - 1` for `s >= 0`. Below `s = 0.05`, the threshold of `F`'s series, where nearly
/// every flight of the engine falls (a flight is short against `tau`), by its series to `s^9`,
/// whose rest is below `6e-19` of the sum: `-s + s^2 Q(s)`, with `Q` (a small correction,
/// `|s Q| < 0.026`) in Estrin's form so that its products overlap; within one unit in the last
/// place of the library's `exp_m1`, inline and without its call.
#[inline]
pub fn neg_exp_m1(s: f64) -> f64 {
    if s >= F_SERIES_BELOW {
        return (-s).exp_m1();
    }
    // Products by folded reciprocals: a quotient by a constant stays a division.
    let s2 = s * s;
    let low = (0.5 - s * (1.0 / 6.0)) + s2 * (1.0 / 24.0 - s * (1.0 / 120.0));
    let high = (1.0 / 720.0 - s * (1.0 / 5040.0)) + s2 * (1.0 / 40320.0 - s * (1.0 / 362_880.0));
    s * (s * (low + s2 * s2 * high) - 1.0)
}

/// `F(s)` given `em1 = e^-s - 1`, so that the flight map evaluates one exponential.
#[inline]
fn f_shear_with(s: f64, em1: f64) -> f64 {
    if s < F_SERIES_BELOW {
        // sum_n (-1)^n (2 - n) s^n / n! for n = 3..=10, Horner form.
        let s3 = s * s * s;
        s3 * (1.0 / 6.0
            + s * (-1.0 / 12.0
                + s * (1.0 / 40.0
                    + s * (-1.0 / 180.0
                        + s * (1.0 / 1008.0
                            + s * (-1.0 / 6720.0 + s * (1.0 / 51840.0 - s * (1.0 / 453600.0))))))))
    } else {
        s * (2.0 + em1) + 2.0 * em1
    }
}

/// Coefficients of the affine flight map for one duration `t` (see the module formula).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// `gamma t`: the shear advection of `y0` into `x` and of `Cy0` into `Cx`.
    pub shear_t: f64,
    /// `tau E1` (`t` without drag): displacement per unit initial peculiar velocity.
    pub reach: f64,
    /// `gamma tau^2 F(s)` (0 without drag): the x displacement per unit `Cy0`.
    pub shear_reach: f64,
    /// `e^-s` (1 without drag): decay of the peculiar velocity.
    pub decay: f64,
}

impl Coefficients {
    /// Position after the flight.
    #[inline]
    pub fn position(&self, r0: &Vec3, c0: &Vec3) -> Vec3 {
        Vec3::new(
            r0.x + self.shear_t * r0.y + self.reach * c0.x + self.shear_reach * c0.y,
            r0.y + self.reach * c0.y,
            r0.z + self.reach * c0.z,
        )
    }

    /// Peculiar velocity after the flight.
    #[inline]
    pub fn velocity(&self, c0: &Vec3) -> Vec3 {
        Vec3::new(
            self.decay * (c0.x - self.shear_t * c0.y),
            self.decay * c0.y,
            self.decay * c0.z,
        )
    }

    /// The peculiar velocity a flight started from, given where it ended: the inverse of
    /// [`Coefficients::velocity`], so that `velocity(&initial_velocity(&c)) == c` to rounding.
    #[inline]
    pub fn initial_velocity(&self, c: &Vec3) -> Vec3 {
        let (cy, cz) = (c.y / self.decay, c.z / self.decay);
        Vec3::new(c.x / self.decay + self.shear_t * cy, cy, cz)
    }
}

impl Flow {
    /// Coefficients of the flight map over duration `t >= 0`.
    #[inline]
    pub fn coefficients(&self, t: f64) -> Coefficients {
        let shear_t = self.shear * t;
        match self.drag {
            Drag::None => Coefficients {
                shear_t,
                reach: t,
                shear_reach: 0.0,
                decay: 1.0,
            },
            Drag::Linear { tau } => {
                let s = t / tau;
                let em1 = neg_exp_m1(s);
                Coefficients {
                    shear_t,
                    reach: -tau * em1,
                    shear_reach: self.shear * tau * tau * f_shear_with(s, em1),
                    // 1 + em1 would lose all relative accuracy once e^-s is tiny.
                    decay: if s < 0.5 { 1.0 + em1 } else { (-s).exp() },
                }
            }
        }
    }

    /// Peculiar velocity after a flight of `t` from `c0`: [`Coefficients::velocity`] without the
    /// displacement coefficients, for the callers that need no position.
    #[inline]
    pub fn velocity_after(&self, c0: &Vec3, t: f64) -> Vec3 {
        let decay = match self.drag {
            Drag::None => 1.0,
            Drag::Linear { tau } => (-t / tau).exp(),
        };
        let sheared = c0.x - self.shear * t * c0.y;
        Vec3::new(decay * sheared, decay * c0.y, decay * c0.z)
    }

    /// Propagate `(r0, C0)` by `t`; works for a particle or for a pair separation.
    #[inline(always)]
    pub fn advance(&self, r0: &Vec3, c0: &Vec3, t: f64) -> (Vec3, Vec3) {
        // The drag first: one integer compare decides for every flight under drag.
        if matches!(self.drag, Drag::None) && self.shear == 0.0 {
            // The general form's zero terms add exactly and its unit decay multiplies exactly:
            // the same bits, without the arithmetic.
            return (r0 + t * c0, *c0);
        }
        let k = self.coefficients(t);
        (k.position(r0, c0), k.velocity(c0))
    }

    /// Lab-frame velocity `v = C + gamma y e_x` at position `r` with peculiar velocity `c`.
    #[inline]
    pub fn lab_velocity(&self, r: &Vec3, c: &Vec3) -> Vec3 {
        Vec3::new(c.x + self.shear * r.y, c.y, c.z)
    }

    /// Drag relaxation rate `1/tau` (0 without drag).
    #[inline]
    pub fn drag_rate(&self) -> f64 {
        match self.drag {
            Drag::None => 0.0,
            Drag::Linear { tau } => 1.0 / tau,
        }
    }

    /// Bound on `|C(t)|` over `[0, window]` from `C0` (docs/physics.md §3): since
    /// `C(t) = e^-s (C0 - gamma t Cy0 e_x)` and `t e^-s <= min(t, tau/e)`,
    /// `|C(t)| <= |C0| + |gamma| min(window, tau/e) |Cy0|`. Finite for an infinite window
    /// whenever the shear term vanishes or drag caps it.
    #[inline]
    pub fn speed_bound(&self, c0: &Vec3, window: f64) -> f64 {
        if self.shear == 0.0 {
            return c0.norm();
        }
        let growth = match self.drag {
            Drag::None => window,
            Drag::Linear { tau } => min_num(window, tau * std::f64::consts::E.recip()),
        };
        c0.norm() + self.shear.abs() * growth * c0.y.abs()
    }

    /// Bound on the lab-frame acceleration `|dv/dt| = |C|/tau` over `[0, window]` from peculiar
    /// velocity `c` (zero without drag: then paths are straight).
    #[inline]
    pub fn acceleration_bound(&self, c: &Vec3, window: f64) -> f64 {
        match self.drag {
            Drag::None => 0.0,
            Drag::Linear { tau } => self.speed_bound(c, window) / tau,
        }
    }

    /// Bound on the displacement in y (or z) reachable from peculiar velocity component `cy` within
    /// `window`: `min(window, tau) |cy|` (the stopping distance caps it under drag).
    #[inline]
    pub fn reach_bound(&self, c: f64, window: f64) -> f64 {
        match self.drag {
            Drag::None => window * c.abs(),
            Drag::Linear { tau } => min_num(window, tau) * c.abs(),
        }
    }
}

/// The nonlinear drag factor `f_D = 1 + 0.15 Re_p^(2/3)` of docs/physics.md §7 for a particle of
/// peculiar speed `speed`, drag time `tau` and particle-to-gas density ratio `density_ratio`, with
/// `Re_p = 2 rho_f |C| a / mu = 9 tau |C| / (density_ratio a)` (lengths in radii).
#[inline]
pub fn nonlinear_drag_factor(tau: f64, density_ratio: f64, speed: f64) -> f64 {
    // DSMC takes two per particle and step; `exp(2/3 ln x)` costs half of `powf` or `cbrt` here
    // (to within 1e-15 of them), and is 0 at zero speed.
    let re = 9.0 * tau * speed / density_ratio;
    1.0 + 0.15 * (2.0 / 3.0 * re.ln()).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// How many doubles apart `a` and `b` of the same sign are.
    fn ulps(a: f64, b: f64) -> u64 {
        assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} and {b}");
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn the_series_exponential_is_the_library_one_to_an_ulp() {
        // Log-spaced over (1e-300, 0.05) and dense just below the switch to the library.
        let mut worst = 0;
        let mut s = 1e-300;
        while s < F_SERIES_BELOW {
            worst = worst.max(ulps(neg_exp_m1(s), (-s).exp_m1()));
            s *= 1.0001;
        }
        let mut s = F_SERIES_BELOW;
        for _ in 0..100_000 {
            s = s.next_down();
            worst = worst.max(ulps(neg_exp_m1(s), (-s).exp_m1()));
        }
        assert!(worst <= 1, "{worst} ulps from the library");
        assert_eq!(neg_exp_m1(0.0).to_bits(), (-0.0f64).exp_m1().to_bits());
        // Across the switch the two forms agree as closely.
        let (below, at) = (
            neg_exp_m1(F_SERIES_BELOW.next_down()),
            neg_exp_m1(F_SERIES_BELOW),
        );
        assert!(ulps(below, at) <= 2, "{below} then {at}");
    }

    #[test]
    fn initial_velocity_inverts_the_flight() {
        let c0 = Vec3::new(0.9, -2.3, 1.4);
        for (drag, t) in [
            (Drag::Linear { tau: 3.0 }, 0.01),
            (Drag::Linear { tau: 3.0 }, 2.5),
            (Drag::None, 1.7),
        ] {
            let k = Flow { shear: 1.3, drag }.coefficients(t);
            let back = k.initial_velocity(&k.velocity(&c0));
            assert!(
                (back - c0).norm() < 1e-14 * c0.norm(),
                "{drag:?} {t}: {back}"
            );
        }
    }
}
