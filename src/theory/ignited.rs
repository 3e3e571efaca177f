//! The ignited state with linear (Stokes) drag: variance-driven collisions only, the paper's
//! section 3 (3.14)–(3.31), docs/physics.md §8.
//!
//! The collision model is the truncated-Hermite source (3.14):
//! `Q(P) = -nu [(P - p I) + zeta P_xy^2 / (21 T)]`, `nu = 48 phi sqrt(T) / (5 sqrt(pi))`,
//! `zeta_xx = zeta_yy = 1`, `zeta_zz = -2`, `zeta_xy = 0`. With it the balance (2.7) has the
//! closed-form stable root (3.20c)–(3.20d). The stress tensor is derived here from the balance
//! itself: `P_xy = -3T/St` is the trace of (2.7) (the energy identity (2.8)), `P_yy` follows from
//! the `xy` component, and `N1`, `N2` from the differences of the normal components. The printed
//! (3.15)–(3.17) agree with this; the printed (3.18) does not (docs/physics.md §9 item 2) and the
//! printed (3.22b) lacks a factor `Theta` (§9 item 1).

use std::f64::consts::PI;

use super::{Coefficients, Stress, TheoryError, balance, check_phi, check_st, collision_frequency};

/// The smallest Stokes number with an ignited state, `sqrt(171/7) = 4.9425` (3.31).
pub fn st_min() -> f64 {
    (171.0_f64 / 7.0).sqrt()
}

/// The variance-driven collisional source (3.14) at stress `p` for volume fraction `phi`.
pub fn collision_source(phi: f64, p: &Stress) -> Stress {
    let t = p.temperature();
    let nu = collision_frequency(phi, t);
    let q = p.xy * p.xy / (21.0 * t);
    Stress {
        xx: -nu * (p.xx - t + q),
        yy: -nu * (p.yy - t + q),
        zz: -nu * (p.zz - t - 2.0 * q),
        xy: -nu * p.xy,
    }
}

/// `Theta(St) = mu_p/mu_p*` of the ignited (stable) root,
/// `[(St^2 - 87/7) + sqrt((St^2 - 87/7)^2 - 144)] / (2 St^2)` (3.20d).
///
/// Errors: [`TheoryError::NotIgnited`] below [`st_min`]; [`TheoryError::OutOfRange`] for a
/// Stokes number that is not positive and finite.
pub fn theta(st: f64) -> Result<f64, TheoryError> {
    theta_roots(st).map(|(_, stable)| stable)
}

/// `Theta` of the unstable root (3.20b), `[(St^2 - 87/7) - sqrt(...)] / (2 St^2)`; same errors as
/// [`theta`].
pub fn theta_unstable(st: f64) -> Result<f64, TheoryError> {
    theta_roots(st).map(|(unstable, _)| unstable)
}

/// `(unstable, stable)` roots of (3.19) as `Theta` values.
fn theta_roots(st: f64) -> Result<(f64, f64), TheoryError> {
    check_st(st)?;
    let s = st * st - 87.0 / 7.0;
    let disc = s * s - 144.0;
    if s <= 0.0 || disc < 0.0 {
        return Err(TheoryError::NotIgnited { st });
    }
    let root = disc.sqrt();
    Ok(((s - root) / (2.0 * st * st), (s + root) / (2.0 * st * st)))
}

/// `sqrt(T)` of a root with viscosity ratio `theta`: `5 sqrt(pi) St Theta / (144 phi)` (3.20c).
pub fn sqrt_t_of_theta(st: f64, phi: f64, theta: f64) -> f64 {
    5.0 * PI.sqrt() * st * theta / (144.0 * phi)
}

/// First normal stress difference `18 / (St^2 Theta + 6)` (3.22a).
pub fn n1(st: f64, theta: f64) -> f64 {
    18.0 / (st * st * theta + 6.0)
}

/// Second normal stress difference. `Rederived`: `-(9/7) Theta / (St^2 Theta + 6)`, from the
/// `yy` and `zz` components of the balance, equivalently from the printed (3.16)–(3.17);
/// `Published`: (3.22b) as printed, `-(9/7) / (St^2 Theta + 6)`, without the factor `Theta`
/// (docs/physics.md §9 item 1).
pub fn n2(st: f64, theta: f64, coeffs: Coefficients) -> f64 {
    let factor = match coeffs {
        Coefficients::Published => 1.0,
        Coefficients::Rederived => theta,
    };
    -(9.0 / 7.0) * factor / (st * st * theta + 6.0)
}

/// The ignited state at one `(St, phi)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IgnitedState {
    /// `Theta = mu_p/mu_p*` (3.20d), (3.21a).
    pub theta: f64,
    /// Granular temperature `T` (3.20c).
    pub t: f64,
    /// The stress tensor, from the balance (always the re-derived one; see the module doc).
    pub stress: Stress,
    /// `N1` (3.22a).
    pub n1: f64,
    /// `N2`, re-derived or as printed in (3.22b), per the [`Coefficients`] asked for.
    pub n2: f64,
}

/// The ignited state by the closed forms. `P_xy = -3T/St` (energy identity), `P_yy` from the
/// `xy` component of (2.7), `P_xx = P_yy + N1 T`, `P_zz = P_yy - N2 T` (re-derived `N2`), so
/// `stress` satisfies the balance whatever `coeffs` is; only the reported `n2` follows `coeffs`.
///
/// Errors: as [`theta`], and [`TheoryError::OutOfRange`] for `phi` outside `(0, 0.6)`.
pub fn state(st: f64, phi: f64, coeffs: Coefficients) -> Result<IgnitedState, TheoryError> {
    check_phi(phi)?;
    let theta = theta(st)?;
    let t = sqrt_t_of_theta(st, phi, theta).powi(2);
    // nu St = St^2 Theta / 3 on the root, which makes the xy balance P_yy = -(2/St + nu) P_xy.
    let nu_st = st * st * theta / 3.0;
    let xy = -3.0 * t / st;
    let yy = -(2.0 + nu_st) / st * xy;
    let stress = Stress {
        xx: yy + n1(st, theta) * t,
        yy,
        zz: yy - n2(st, theta, Coefficients::Rederived) * t,
        xy,
    };
    Ok(IgnitedState {
        theta,
        t,
        stress,
        n1: n1(st, theta),
        n2: n2(st, theta, coeffs),
    })
}

/// The printed (3.18), `P_xy = -(12/5) St omega T / (1 + (24/5) St omega)` with
/// `omega = phi sqrt(T) / sqrt(pi)`, at the ignited `T`. Kept only to quantify the misprint: it
/// violates the energy identity `P_xy = -3T/St` (docs/physics.md §9 item 2); nothing else uses it.
pub fn shear_stress_printed(st: f64, phi: f64) -> Result<f64, TheoryError> {
    let s = state(st, phi, Coefficients::Rederived)?;
    let omega = phi * s.t.sqrt() / PI.sqrt();
    Ok(-(12.0 / 5.0) * st * omega * s.t / (1.0 + (24.0 / 5.0) * st * omega))
}

/// The ignited state by solving the balance (2.7) with the source (3.14) numerically, from the
/// isotropic `St -> inf` guess `sqrt(T) = 5 sqrt(pi) St / (144 phi)`, `P_xy = -3T/St` (the
/// leading order of (3.24); it lies above the ignited root, away from the unstable one). Knows
/// nothing of (3.19)–(3.22); used to check them.
///
/// Errors: out-of-range `St` or `phi`; [`TheoryError::NoConvergence`] if Newton fails (e.g. below
/// [`st_min`], where there is no ignited root to find).
pub fn numeric_stress(st: f64, phi: f64) -> Result<Stress, TheoryError> {
    check_st(st)?;
    check_phi(phi)?;
    let t0 = sqrt_t_of_theta(st, phi, 1.0).powi(2);
    let guess = Stress {
        xx: t0,
        yy: t0,
        zz: t0,
        xy: -3.0 * t0 / st,
    };
    balance::solve(st, |p| collision_source(phi, p), guess)
}
