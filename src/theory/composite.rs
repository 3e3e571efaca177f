//! The composite theory of section 5: variance-driven and shear-induced collisions added (5.1),
//! the quartic (5.5)–(5.6) for `xi = sqrt(T)`, its positive roots (quenched, unstable, ignited;
//! figs 7–8), the critical points where two of them merge (5.13)–(5.21; fig 9) and the
//! asymptotic forms (5.8), (5.10), (5.12), (5.17), (5.21). docs/physics.md §8, §9 item 3.
//!
//! The collision model is `Q(P) = -nu (P - p I) + S` ((5.2) without the `P_xy^2` term, plus the
//! quenched sources `S` of [`super::quenched`]). With `eta = 24 / (5 sqrt(pi))`,
//! `beta = eta St phi` and `A = 1 + beta xi` (5.4), the balance gives (5.3),
//! `P_yy = (beta xi^3 + St S_yy / 2) / A`, `P_xy = (St / 2)(S_xy - P_yy) / A`, …, and its trace
//! `P_xy + 3T/St = tr(S)/2` closes it into `g(xi) = a xi^4 + b xi^3 + c xi^2 + d xi + e = 0` with
//!
//! `a = -6 beta^2`, `b = beta (St^2 - 12)`, `c = St tr(S) beta^2 - 6`,
//! `d = beta (2 St tr(S) - St^2 S_xy)`, `e = St^3 S_yy / 2 - St^2 S_xy + St tr(S)`.
//!
//! With the printed sources (4.8)–(4.9) these are exactly the printed (5.6); with the re-derived
//! ones every source term doubles (docs/physics.md §9 item 3). The variance part of the printed
//! (5.3a) reads `eta xi St^3 phi / A^3` where the balance gives half that; it does not enter `g`,
//! and [`stress`] follows the balance.

use std::f64::consts::PI;

use super::{Coefficients, Stress, TheoryError, check_phi, check_st, poly, quenched};

/// `eta = 24 / (5 sqrt(pi))` of (5.3)–(5.4).
pub fn eta() -> f64 {
    24.0 / (5.0 * PI.sqrt())
}

/// The coefficients `[e, d, c, b, a]` of `g` (lowest degree first), built from the sources of
/// [`quenched::sources`] as in the module doc; `Published` reproduces the printed (5.6).
pub fn quartic(st: f64, phi: f64, coeffs: Coefficients) -> [f64; 5] {
    let s = quenched::sources(phi, coeffs);
    let tr = s.xx + s.yy + s.zz;
    let beta = eta() * st * phi;
    [
        st.powi(3) * s.yy / 2.0 - st * st * s.xy + st * tr,
        beta * (2.0 * st * tr - st * st * s.xy),
        st * tr * beta * beta - 6.0,
        beta * (st * st - 12.0),
        -6.0 * beta * beta,
    ]
}

/// The distinct positive roots `xi = sqrt(T)` of `g`, ascending: three (quenched, unstable,
/// ignited) in the region of multiple states, one outside it.
pub fn positive_roots(st: f64, phi: f64, coeffs: Coefficients) -> Vec<f64> {
    poly::positive_roots(&quartic(st, phi, coeffs))
}

/// The roots of `g` sorted into the paper's three states, as `xi = sqrt(T)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Branches {
    /// The quenched state, `T = O(St^3 phi)` (5.8).
    pub quenched: Option<f64>,
    /// The unstable state between them, `sqrt(T) = O(St^3 phi)^(-1)` (5.10).
    pub unstable: Option<f64>,
    /// The ignited state, `sqrt(T) = O(St / phi)` (5.12).
    pub ignited: Option<f64>,
}

/// Sort the positive roots into states. With three roots they are quenched, unstable, ignited in
/// ascending order. A lone root (outside the region of multiple states, or past its cusp, where
/// the two stable branches join continuously) is called ignited when variance-driven collisions
/// dominate `P_yy` in (5.3b), `beta xi^3 > St S_yy / 2` — the paper's own distinction between
/// the two terms of (5.3) — and quenched otherwise. (Two roots occur only at an exact tangency;
/// they are sorted the same way, the second of a kind taking the unstable slot.)
///
/// Errors: [`TheoryError::OutOfRange`] for `St` not positive and finite or `phi` outside `(0, 0.6)`.
pub fn branches(st: f64, phi: f64, coeffs: Coefficients) -> Result<Branches, TheoryError> {
    check_st(st)?;
    check_phi(phi)?;
    let roots = positive_roots(st, phi, coeffs);
    if let [q, u, i] = roots[..] {
        return Ok(Branches {
            quenched: Some(q),
            unstable: Some(u),
            ignited: Some(i),
        });
    }
    let beta = eta() * st * phi;
    let shear_part = st * quenched::sources(phi, coeffs).yy / 2.0;
    let mut b = Branches::default();
    for xi in roots {
        let slot = if beta * xi.powi(3) > shear_part {
            &mut b.ignited
        } else {
            &mut b.quenched
        };
        if slot.is_none() {
            *slot = Some(xi);
        } else {
            b.unstable = Some(xi);
        }
    }
    Ok(b)
}

/// The stress tensor (5.3) at temperature `xi^2`, from the balance with the composite model
/// (see the module doc for the printed (5.3a)).
pub fn stress(st: f64, phi: f64, xi: f64, coeffs: Coefficients) -> Stress {
    let s = quenched::sources(phi, coeffs);
    let beta = eta() * st * phi;
    let a = 1.0 + beta * xi;
    // nu T (St/2) = beta xi^3.
    let var = beta * xi.powi(3);
    let yy = (var + st * s.yy / 2.0) / a;
    let xy = st / 2.0 * (s.xy - yy) / a;
    Stress {
        xx: (var + st * (s.xx / 2.0 - xy)) / a,
        yy,
        zz: (var + st * s.zz / 2.0) / a,
        xy,
    }
}

/// The collision model of this section, `-nu (P - p I) + S`, for [`super::balance::solve`].
pub fn collision_source(phi: f64, coeffs: Coefficients, p: &Stress) -> Stress {
    let t = p.temperature();
    let nu = super::collision_frequency(phi, t);
    let s = quenched::sources(phi, coeffs);
    Stress {
        xx: -nu * (p.xx - t) + s.xx,
        yy: -nu * (p.yy - t) + s.yy,
        zz: -nu * (p.zz - t) + s.zz,
        xy: -nu * p.xy + s.xy,
    }
}

/// The leading-order roots for `phi << 1`, `St >> 1`, `St^3 phi << 1`, as `[xi_1, xi_2, xi_3]`:
/// (5.8) `T_1 = -e/c ~ St^3 S_yy / 12` (printed: `(1/3)(64/(315 pi)) St^3 phi`; re-derived twice
/// that), (5.10) `xi_2 = -c/b ~ (5 sqrt(pi)/4) / (St^3 phi)`, (5.12)
/// `xi_3 = -b/a ~ 5 sqrt(pi) St / (144 phi)`.
pub fn asymptotic_roots(st: f64, phi: f64, coeffs: Coefficients) -> [f64; 3] {
    let s_yy = quenched::sources(phi, coeffs).yy;
    [
        (st.powi(3) * s_yy / 12.0).sqrt(),
        5.0 * PI.sqrt() / (4.0 * st.powi(3) * phi),
        5.0 * PI.sqrt() * st / (144.0 * phi),
    ]
}

/// `St_c1 -> sqrt(24)` as `phi -> 0` (5.17), where the unstable and ignited roots merge.
pub fn st_c1_asymptote() -> f64 {
    24.0_f64.sqrt()
}

/// The constant of (5.21), `St_c2^3 phi_c -> (32 / (eta^2 k))^(1/3)` as `phi -> 0`, where
/// `e ~ k St^3 phi`, `k = S_yy / (2 phi)`. `Published`: `(7875 pi^2 / 2304)^(1/3) = 3.231` as
/// printed; `Rederived`: `(7875 pi^2 / 4608)^(1/3) = 2.5646`.
pub fn st_c2_cubed_phi_asymptote(coeffs: Coefficients) -> f64 {
    let k = quenched::sources(1.0, coeffs).yy / 2.0;
    (32.0 / (eta() * eta() * k)).cbrt()
}

/// A double root of `g`: `g(xi) = g'(xi) = 0` at Stokes number `st`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalPoint {
    /// The critical Stokes number.
    pub st: f64,
    /// The double root `xi = sqrt(T)`.
    pub xi: f64,
}

/// Both ends of the region of multiple states at one volume fraction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CriticalPoints {
    /// `St_c1`: below it the ignited state is gone (unstable and ignited roots merge), (5.14)–(5.17).
    pub lower: CriticalPoint,
    /// `St_c2`: above it the quenched state is gone (quenched and unstable roots merge),
    /// (5.18)–(5.21).
    pub upper: CriticalPoint,
}

/// Points of the log-spaced Stokes-number scan for the region of three roots.
const SCAN: usize = 2000;

/// The critical Stokes numbers at volume fraction `phi` (fig 9), or `None` where `g` never has
/// three positive roots (beyond the cusp where the two critical branches meet, near
/// `phi = 0.02`). The region of three roots is located on a log-spaced scan of
/// `St in [1, 10 (100/phi)^(1/3)]` (2000 points; a region narrower than one step, just before the
/// cusp, is missed) and its ends are bisected to adjacent floating-point numbers, so `St` is
/// exact to rounding; `xi` is the root of `g'` where `|g|` is smallest relative to its terms.
///
/// Errors: [`TheoryError::OutOfRange`] for `phi` outside `(0, 0.6)`.
pub fn critical_points(
    phi: f64,
    coeffs: Coefficients,
) -> Result<Option<CriticalPoints>, TheoryError> {
    check_phi(phi)?;
    let three = |st: f64| positive_roots(st, phi, coeffs).len() == 3;
    let (lo, hi) = (1.0_f64, 10.0 * (100.0 / phi).cbrt());
    let at = |k: usize| lo * (hi / lo).powf(k as f64 / SCAN as f64);
    let Some(first) = (1..=SCAN).find(|&k| three(at(k))) else {
        return Ok(None);
    };
    let last = (first..=SCAN)
        .take_while(|&k| three(at(k)))
        .last()
        .unwrap_or(first);
    let point = |outside: f64, inside: f64| {
        let st = transition(outside, inside, three);
        CriticalPoint {
            st,
            xi: double_root(st, phi, coeffs),
        }
    };
    Ok(Some(CriticalPoints {
        lower: point(at(first - 1), at(first)),
        upper: point(at(last + 1), at(last)),
    }))
}

/// Bisect between `outside` (predicate false) and `inside` (true) down to adjacent floats.
fn transition(mut outside: f64, mut inside: f64, pred: impl Fn(f64) -> bool) -> f64 {
    loop {
        let m = 0.5 * (outside + inside);
        if m == outside || m == inside {
            return m;
        }
        if pred(m) {
            inside = m;
        } else {
            outside = m;
        }
    }
}

/// The positive critical point of `g` where `|g|` is smallest relative to the size of its terms:
/// at a tangency, the double root.
fn double_root(st: f64, phi: f64, coeffs: Coefficients) -> f64 {
    let g = quartic(st, phi, coeffs);
    let relative = |x: f64| {
        let terms: f64 = g
            .iter()
            .enumerate()
            .map(|(k, c)| (c * x.powi(k as i32)).abs())
            .sum();
        poly::eval(&g, x).abs() / terms
    };
    poly::positive_roots(&poly::derivative(&g))
        .into_iter()
        .min_by(|x, y| relative(*x).total_cmp(&relative(*y)))
        .unwrap_or(f64::NAN)
}
