//! The ignited state with the nonlinear drag law `f_D = 1 + 0.15 Re_p^(2/3)` (6.2): the paper's
//! section 6, (6.3)–(6.5e); docs/physics.md §7–§8.
//!
//! The drag term of the balance becomes `(2/St) <f_D C_i C_j>` (6.3), evaluated over the
//! truncated Hermite distribution (3.6) as (6.4):
//! `<f_D P_ij> = P_ij + lambda [p delta_ij + kappa (P_ij - p delta_ij)]`,
//! `lambda = alpha Re^(2/3) T^(1/3)`, `alpha = 2^(1/3) 11 Gamma(5/6) / (36 sqrt(pi)) = 0.2452`.
//! `Re` is the factor multiplying `|C|` in `Re_p` in paper units, `Re = 9 St (rho_f/rho_p)`
//! (docs/physics.md §7; the paper prints `rho_p/rho_f`). Collisions are those of (3.14).
//!
//! The anisotropy factor `kappa`: the paper prints `34/15` in (6.4) and uses it consistently in
//! (6.5a–e) (the `19/15` of (6.5e) is `kappa - 1`). Averaging `|C|^(2/3) C_i C_j` over (3.6) gives
//! `kappa = (m + 5)/5` for `|C|^m`, i.e. `17/15` for `m = 2/3` — half the printed excess over the
//! isotropic part. It is docs/physics.md §9 item 6; `Rederived` uses `17/15`, `Published` `34/15`,
//! and `tests/theory.rs` checks `17/15` by quadrature over velocity space.
//!
//! In `y = T^(1/6)`, `lambda = L y^2` and `omega = phi sqrt(T)/sqrt(pi) = W y^3`, so (6.5e),
//! `6 (1+lambda) Q^2 - St^2 [(24/5) St omega + (kappa-1) lambda - (72/35)(omega/St)(1+lambda)^2] = 0`
//! with `Q = 1 + (24/5) St omega + kappa lambda`, is a polynomial of degree 8 in `y`, whose
//! positive roots [`super::poly`] brackets without skipping any.

use std::f64::consts::PI;

use super::{Coefficients, Stress, TheoryError, check_phi, check_st, ignited, poly};

/// `Gamma(5/6)`.
const GAMMA_5_6: f64 = 1.128_787_029_908_126;

/// `alpha = 2^(1/3) 11 Gamma(5/6) / (36 sqrt(pi))` of (6.4), about 0.245.
pub fn alpha() -> f64 {
    2.0_f64.cbrt() * 11.0 * GAMMA_5_6 / (36.0 * PI.sqrt())
}

/// The factor of `|C|` in the particle Reynolds number in paper units,
/// `Re = 9 St / (rho_p/rho_f)` (docs/physics.md §7), for density ratio `rho_p/rho_f`.
pub fn reynolds(st: f64, density_ratio: f64) -> f64 {
    9.0 * st / density_ratio
}

/// `lambda = alpha Re^(2/3) T^(1/3)` of (6.4).
pub fn lambda(st: f64, density_ratio: f64, t: f64) -> f64 {
    alpha() * reynolds(st, density_ratio).powf(2.0 / 3.0) * t.cbrt()
}

/// The anisotropy factor `kappa` of (6.4): `Published` `34/15` as printed, `Rederived` `17/15`
/// (module doc).
pub fn anisotropy(coeffs: Coefficients) -> f64 {
    match coeffs {
        Coefficients::Published => 34.0 / 15.0,
        Coefficients::Rederived => 17.0 / 15.0,
    }
}

/// `<f_D P_ij>` of (6.4) at stress `p`.
pub fn drag_moment(st: f64, density_ratio: f64, coeffs: Coefficients, p: &Stress) -> Stress {
    let t = p.temperature();
    let l = lambda(st, density_ratio, t);
    let k = anisotropy(coeffs) * l;
    Stress {
        xx: p.xx + l * t + k * (p.xx - t),
        yy: p.yy + l * t + k * (p.yy - t),
        zz: p.zz + l * t + k * (p.zz - t),
        xy: p.xy + k * p.xy,
    }
}

/// Everything on the right of the balance (2.7) when its left keeps only `(2/St) P`: the
/// collisions (3.14) minus the drag in excess of Stokes's, `-(2/St)(<f_D P> - P)`, for
/// [`super::balance::solve`].
pub fn balance_source(
    st: f64,
    phi: f64,
    density_ratio: f64,
    coeffs: Coefficients,
    p: &Stress,
) -> Stress {
    ignited::collision_source(phi, p)
        - (drag_moment(st, density_ratio, coeffs, p) - *p) * (2.0 / st)
}

/// One steady state of (6.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonlinearState {
    /// Granular temperature.
    pub t: f64,
    /// `lambda` of (6.4) at that temperature.
    pub lambda: f64,
    /// The stress tensor (6.5a–d).
    pub stress: Stress,
}

/// The coefficients of (6.5e) as a polynomial in `y = T^(1/6)`, lowest degree first.
pub fn polynomial(st: f64, phi: f64, density_ratio: f64, coeffs: Coefficients) -> Vec<f64> {
    let kappa = anisotropy(coeffs);
    let l = alpha() * reynolds(st, density_ratio).powf(2.0 / 3.0);
    let w = phi / PI.sqrt();
    let one_plus_lambda = [1.0, 0.0, l];
    let q = [1.0, 0.0, kappa * l, 24.0 / 5.0 * st * w];
    let left = poly::mul(&poly::mul(&one_plus_lambda, &q), &q);
    let squared = poly::mul(&one_plus_lambda, &one_plus_lambda);
    let bracket = poly::add_scaled(
        &[0.0, 0.0, (kappa - 1.0) * l, 24.0 / 5.0 * st * w],
        -72.0 / 35.0 * w / st,
        &poly::mul(&[0.0, 0.0, 0.0, 1.0], &squared),
    );
    poly::add_scaled(&poly::mul(&[6.0], &left), -st * st, &bracket)
}

/// The steady states of (6.5), ascending in `T`: with two, the first is unstable and the second
/// the ignited state of figs 10, 12, 13; none where the ignited state cannot be sustained (small
/// `phi`, where nonlinear drag quenches it). `Coefficients` selects `kappa` (module doc).
///
/// Errors: [`TheoryError::OutOfRange`] for `St` or `rho_p/rho_f` not positive and finite, or
/// `phi` outside `(0, 0.6)`.
pub fn states(
    st: f64,
    phi: f64,
    density_ratio: f64,
    coeffs: Coefficients,
) -> Result<Vec<NonlinearState>, TheoryError> {
    check_st(st)?;
    check_phi(phi)?;
    if !(density_ratio.is_finite() && density_ratio > 0.0) {
        return Err(TheoryError::OutOfRange {
            name: "rho_p/rho_f",
            value: density_ratio,
            allowed: "positive and finite",
        });
    }
    let kappa = anisotropy(coeffs);
    Ok(
        poly::positive_roots(&polynomial(st, phi, density_ratio, coeffs))
            .into_iter()
            .map(|y| {
                let t = y.powi(6);
                let l = lambda(st, density_ratio, t);
                let omega = phi * t.sqrt() / PI.sqrt();
                let q = 1.0 + 24.0 / 5.0 * st * omega + kappa * l;
                let m = 72.0 / 35.0 * omega / st * (1.0 + l).powi(2);
                let stress = Stress {
                    xx: t + (2.0 * (1.0 + l) - m) * t / q,
                    yy: t - (1.0 + l + m) * t / q,
                    zz: t - (1.0 + l - 2.0 * m) * t / q,
                    xy: -3.0 / st * (1.0 + l) * t,
                };
                NonlinearState {
                    t,
                    lambda: l,
                    stress,
                }
            })
            .collect(),
    )
}
