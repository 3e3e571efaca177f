//! The quenched state: shear-induced collisions between particles that move with the gas, the
//! paper's section 4 (4.6)–(4.13), (4.21); docs/physics.md §8 and §9 items 3–4.
//!
//! With `f = n delta(C)` the collisional source of the second moments is (4.6),
//! `S_ij = (3 phi / pi) integral over du.k > 0 of (du.k)^3 k_i k_j dk`, `du.k = -2 k_x k_y` (4.7),
//! `k` from particle 1 to 2. The prefactor collects (2.11)–(2.14) in paper units: the `1/2` of
//! (2.11a), the `2 (du.k)^2 k_i k_j` of (2.10) at `w = 0`, the `4 a^2` of (2.11b) and `n = 3 phi /
//! (4 pi)` give `4 n = 3 phi / pi`.
//! Evaluated, it gives `S_xx = S_yy = 512 phi/(315 pi)`, `S_zz = 128 phi/(315 pi)`,
//! `S_xy = -16 phi/35`: twice the printed (4.8)–(4.9) (docs/physics.md §9 item 3). The balance
//! (2.7) with a constant source is linear: `(2/St) P_yy = S_yy`, `(2/St) P_zz = S_zz`,
//! `P_yy + (2/St) P_xy = S_xy`, `2 P_xy + (2/St) P_xx = S_xx`.

use std::f64::consts::PI;

use super::{Coefficients, Stress, TheoryError, check_phi, check_st, quadrature};

/// The shear-induced sources in closed form. `Rederived`: the values of the integral (4.6);
/// `Published`: (4.8)–(4.9) as printed, half of those (docs/physics.md §9 item 3).
pub fn sources(phi: f64, coeffs: Coefficients) -> Stress {
    let s = match coeffs {
        Coefficients::Published => 0.5,
        Coefficients::Rederived => 1.0,
    };
    Stress {
        xx: 512.0 * phi / (315.0 * PI),
        yy: 512.0 * phi / (315.0 * PI),
        zz: 128.0 * phi / (315.0 * PI),
        xy: -16.0 * phi / 35.0,
    } * s
}

/// One component `S_ij` (`i, j` in `0..3` for x, y, z) of the integral (4.6), by the
/// `n x n`-point rule of [`quadrature::shear_region_integral`] (exact in `cos(theta)` for
/// `n >= 5`, exponentially convergent in the azimuth).
pub fn source_by_quadrature(phi: f64, i: usize, j: usize, n: usize) -> f64 {
    3.0 * phi / PI
        * quadrature::shear_region_integral(
            |k| {
                let du_k = -2.0 * k[0] * k[1];
                du_k.powi(3) * k[i] * k[j]
            },
            n,
        )
}

/// The four non-zero sources by quadrature of (4.6) (see [`source_by_quadrature`]).
pub fn sources_by_quadrature(phi: f64, n: usize) -> Stress {
    Stress {
        xx: source_by_quadrature(phi, 0, 0, n),
        yy: source_by_quadrature(phi, 1, 1, n),
        zz: source_by_quadrature(phi, 2, 2, n),
        xy: source_by_quadrature(phi, 0, 1, n),
    }
}

/// Shear-induced collisions per particle per unit time, `n sigma^2 integral (du.k)^+ dk`, by
/// quadrature; the closed value is `(8/pi) phi` (docs/physics.md §6, §10).
pub fn collision_rate_by_quadrature(phi: f64, n: usize) -> f64 {
    3.0 * phi / PI * quadrature::shear_region_integral(|k| -2.0 * k[0] * k[1], n)
}

/// The quenched collision time (4.21), `tau_c = N / nu` with `nu` the system's collision rate
/// (paper units `1/gamma`). `Rederived`: `pi / (4 phi)`, from the rate `(8/pi) phi` per particle
/// and two particles per collision; `Published`: `pi / (2 phi)` as printed (docs/physics.md §9
/// item 3).
pub fn collision_time(phi: f64, coeffs: Coefficients) -> f64 {
    match coeffs {
        Coefficients::Published => PI / (2.0 * phi),
        Coefficients::Rederived => PI / (4.0 * phi),
    }
}

/// The balance (2.7) solved for a constant source `s` (the linear system of the module doc).
pub fn stress_from_sources(st: f64, s: &Stress) -> Stress {
    let yy = 0.5 * st * s.yy;
    let xy = 0.5 * st * (s.xy - yy);
    Stress {
        xx: 0.5 * st * (s.xx - 2.0 * xy),
        yy,
        zz: 0.5 * st * s.zz,
        xy,
    }
}

/// The quenched state at one `(St, phi)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuenchedState {
    /// The shear-induced sources used.
    pub sources: Stress,
    /// The particle stress.
    pub stress: Stress,
    /// Granular temperature `tr(P)/3`.
    pub t: f64,
    /// `mu_p/mu_p*` (3.21b) at that temperature.
    pub viscosity_ratio: f64,
    /// `N1 = (P_xx - P_yy)/p`.
    pub n1: f64,
    /// `N2 = (P_yy - P_zz)/p`.
    pub n2: f64,
    /// The collision time (4.21).
    pub collision_time: f64,
}

/// The quenched stress. `Rederived`: the balance with the sources of (4.6),
/// `P_xx = (128/(315 pi)) St^3 phi [1 + 9 pi/(16 St) + 2/St^2]`,
/// `P_yy = 4 P_zz = (256/(315 pi)) St phi`, `P_xy = -(128/(315 pi)) St^2 phi [1 + 9 pi/(16 St)]`.
/// `Published`: (4.11a–c) as printed — the same with half the sources, except that (4.11b)
/// `P_yy = 4 P_zz = (128/315) St phi` also lacks the `1/pi` that the balance gives
/// (docs/physics.md §9 items 3 and 4).
pub fn stress(st: f64, phi: f64, coeffs: Coefficients) -> Stress {
    match coeffs {
        Coefficients::Rederived => stress_from_sources(st, &sources(phi, coeffs)),
        Coefficients::Published => {
            let c = 64.0 / (315.0 * PI);
            let yy = 128.0 / 315.0 * st * phi;
            Stress {
                xx: c * st.powi(3) * phi * (1.0 + 9.0 * PI / (16.0 * st) + 2.0 / (st * st)),
                yy,
                zz: yy / 4.0,
                xy: -c * st * st * phi * (1.0 + 9.0 * PI / (16.0 * st)),
            }
        }
    }
}

/// The quenched state: [`stress`] and what follows from it.
///
/// Errors: [`TheoryError::OutOfRange`] for `St` not positive and finite or `phi` outside `(0, 0.6)`.
pub fn state(st: f64, phi: f64, coeffs: Coefficients) -> Result<QuenchedState, TheoryError> {
    check_st(st)?;
    check_phi(phi)?;
    let p = stress(st, phi, coeffs);
    Ok(QuenchedState {
        sources: sources(phi, coeffs),
        stress: p,
        t: p.temperature(),
        viscosity_ratio: p.viscosity_ratio(phi),
        n1: p.n1(),
        n2: p.n2(),
        collision_time: collision_time(phi, coeffs),
    })
}

/// The suspension's effective viscosity over the gas's, (4.13): the Einstein term plus the
/// particles' shear stress, `1 + (5/2) phi - (9/2) St phi P_xy` (the particle stress in units of
/// the gas viscosity, `rho_s gamma a^2 / mu = (9/2) St phi`). With `Published` this is (4.13) as
/// printed, `1 + (5/2) phi + ((32/(35 pi)) St^3 + (18/35) St^2) phi^2`; `Rederived` doubles the
/// `phi^2` term.
pub fn effective_viscosity(st: f64, phi: f64, coeffs: Coefficients) -> f64 {
    1.0 + 2.5 * phi - 4.5 * st * phi * stress(st, phi, coeffs).xy
}
