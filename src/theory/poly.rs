//! Real polynomials, lowest degree first, and their positive real roots.
//!
//! The theory's polynomials — the quartic (5.5) and the degree-8 form of (6.5e) — have roots
//! spread over many decades (the quenched root is `O(St^3 phi)^(1/2)`, the ignited one
//! `O(St/phi)`), so a companion-matrix eigensolver would lose the small ones. Instead every root
//! is bracketed between consecutive critical points (the roots of the derivative, found the same
//! way, recursively), where the polynomial is monotone; a sign change then holds exactly one root
//! and bisection — geometric while the bracket spans decades — cannot miss or skip it.

/// Evaluate `c[0] + c[1] x + c[2] x^2 + ...` by Horner's rule.
pub fn eval(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

/// The derivative's coefficients.
pub fn derivative(c: &[f64]) -> Vec<f64> {
    c.iter()
        .enumerate()
        .skip(1)
        .map(|(k, &ck)| k as f64 * ck)
        .collect()
}

/// The product of two polynomials.
pub fn mul(p: &[f64], q: &[f64]) -> Vec<f64> {
    if p.is_empty() || q.is_empty() {
        return Vec::new();
    }
    let mut r = vec![0.0; p.len() + q.len() - 1];
    for (i, &pi) in p.iter().enumerate() {
        for (j, &qj) in q.iter().enumerate() {
            r[i + j] += pi * qj;
        }
    }
    r
}

/// `p + s q`.
pub fn add_scaled(p: &[f64], s: f64, q: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; p.len().max(q.len())];
    for (k, v) in r.iter_mut().enumerate() {
        *v = p.get(k).copied().unwrap_or(0.0) + s * q.get(k).copied().unwrap_or(0.0);
    }
    r
}

/// `c` without its trailing zero coefficients.
fn trim(c: &[f64]) -> &[f64] {
    let n = c.iter().rposition(|&v| v != 0.0).map_or(0, |k| k + 1);
    &c[..n]
}

/// All distinct real roots in the open interval `(lo, hi)`, sorted. A root of even multiplicity
/// is found only if the polynomial vanishes exactly at a critical point (it has no sign change);
/// callers that need tangencies locate them through a parameter instead.
pub fn roots_in(c: &[f64], lo: f64, hi: f64) -> Vec<f64> {
    let c = trim(c);
    match c.len() {
        0 | 1 => return Vec::new(),
        2 => {
            let r = -c[0] / c[1];
            return if r > lo && r < hi {
                vec![r]
            } else {
                Vec::new()
            };
        }
        _ => {}
    }
    let mut points = vec![lo];
    points.extend(roots_in(&derivative(c), lo, hi));
    points.push(hi);
    let mut roots = Vec::new();
    for (k, w) in points.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let (fa, fb) = (eval(c, a), eval(c, b));
        // An exact zero at an interior critical point is a root in its own right.
        if k > 0 && fa == 0.0 {
            roots.push(a);
        }
        if fa != 0.0 && fb != 0.0 && (fa < 0.0) != (fb < 0.0) {
            roots.push(bisect(c, a, b, fa));
        }
    }
    roots
}

/// All distinct positive real roots, sorted (see [`roots_in`]).
pub fn positive_roots(c: &[f64]) -> Vec<f64> {
    let c = trim(c);
    let Some((&lead, rest)) = c.split_last() else {
        return Vec::new();
    };
    // Cauchy's bound: every root is smaller than 1 + max |c_k / c_n| in magnitude.
    let bound = 1.0 + rest.iter().fold(0.0_f64, |m, v| m.max((v / lead).abs()));
    roots_in(c, 0.0, bound * (1.0 + 1e-12))
}

/// The root in `(a, b)` of a polynomial monotone there with a sign change, to the last bit.
fn bisect(c: &[f64], mut a: f64, mut b: f64, mut fa: f64) -> f64 {
    loop {
        // Geometric midpoints while the bracket spans decades, so tiny roots cost no more than
        // large ones; arithmetic ones otherwise (and from a = 0).
        let m = if a > 0.0 && b > 4.0 * a {
            (a * b).sqrt()
        } else {
            0.5 * (a + b)
        };
        if m <= a || m >= b {
            return m;
        }
        let fm = eval(c, m);
        if fm == 0.0 {
            return m;
        }
        if (fm < 0.0) == (fa < 0.0) {
            a = m;
            fa = fm;
        } else {
            b = m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_roots_decades_apart() {
        // (x - 1e-9)(x - 1)(x - 1e7)(x + 3)
        let p = mul(
            &mul(&[-1e-9, 1.0], &[-1.0, 1.0]),
            &mul(&[-1e7, 1.0], &[3.0, 1.0]),
        );
        let r = positive_roots(&p);
        assert_eq!(r.len(), 3, "{r:?}");
        for (got, want) in r.iter().zip([1e-9, 1.0, 1e7]) {
            assert!((got / want - 1.0).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn close_pair_is_not_merged() {
        // Roots 1e-6 apart: rounding in p (~1e-15) moves each by ~1e-15 / |p'| = 1e-9.
        let p = mul(&[-2.0, 1.0], &[-(2.0 + 1e-6), 1.0]);
        let r = positive_roots(&p);
        assert_eq!(r.len(), 2, "{r:?}");
        assert!((r[1] - r[0] - 1e-6).abs() < 1e-8, "{r:?}");
    }

    #[test]
    fn no_positive_root() {
        assert!(positive_roots(&[1.0, 0.0, 1.0]).is_empty());
        assert!(positive_roots(&[2.0, 1.0]).is_empty());
        assert!(positive_roots(&[5.0]).is_empty());
    }
}
