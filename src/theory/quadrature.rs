//! Gauss–Legendre rules and integrals over the unit sphere, for the shear-induced collision
//! integral (4.6) and for checking the drag moments (6.4) over velocity space.
//!
//! Directions are `k = (sin t cos f, sin t sin f, cos t)`; the rules use Gauss–Legendre in
//! `mu = cos t` (so `dk = dmu df`) and either Gauss–Legendre in `f` on sub-intervals or the
//! trapezoid rule over the whole circle (exact for trigonometric polynomials of low degree).

use std::f64::consts::PI;

/// Gauss–Legendre nodes and weights on `[-1, 1]` with `n >= 1` points (exact for polynomials
/// of degree `2n - 1`), by Newton's method on the Legendre polynomial `P_n`.
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    assert!(n >= 1, "a Gauss-Legendre rule needs at least one point");
    (0..n)
        .map(|i| {
            // Tricomi's estimate of the i-th root, then Newton to full precision.
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (p, d) = legendre(n, x);
                dp = d;
                let dx = p / d;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// `P_n(x)` and `P_n'(x)` by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let d = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

/// `integral over k in S^2 with f in one of `intervals` of g(k) dk`, with an `n`-point
/// Gauss–Legendre rule in `mu` and in `f` on each interval.
pub fn sphere_integral_on(g: impl Fn([f64; 3]) -> f64, n: usize, intervals: &[(f64, f64)]) -> f64 {
    let rule = gauss_legendre(n);
    let mut sum = 0.0;
    for &(f0, f1) in intervals {
        let (mid, half) = (0.5 * (f0 + f1), 0.5 * (f1 - f0));
        for &(u, wu) in &rule {
            let f = mid + half * u;
            let (sf, cf) = f.sin_cos();
            for &(mu, wm) in &rule {
                let s = (1.0 - mu * mu).sqrt();
                sum += wu * half * wm * g([s * cf, s * sf, mu]);
            }
        }
    }
    sum
}

/// Integral over the directions where the mean-shear approach speed `du.k = -2 k_x k_y`
/// (4.7) is positive, i.e. `k_x k_y < 0`: azimuths `(pi/2, pi)` and `(3pi/2, 2pi)`. Splitting at
/// the zeros of `du.k` keeps the integrand smooth on each piece, so the rule converges
/// exponentially instead of at the rate set by the kink of `max(du.k, 0)`.
pub fn shear_region_integral(g: impl Fn([f64; 3]) -> f64, n: usize) -> f64 {
    sphere_integral_on(g, n, &[(0.5 * PI, PI), (1.5 * PI, 2.0 * PI)])
}

/// Integral over the whole sphere: Gauss–Legendre in `mu` with `n` points, the trapezoid rule
/// with `2n` points in `f`.
pub fn full_sphere_integral(g: impl Fn([f64; 3]) -> f64, n: usize) -> f64 {
    let rule = gauss_legendre(n);
    let m = 2 * n;
    let wf = 2.0 * PI / m as f64;
    let mut sum = 0.0;
    for j in 0..m {
        let (sf, cf) = (j as f64 * wf).sin_cos();
        for &(mu, wm) in &rule {
            let s = (1.0 - mu * mu).sqrt();
            sum += wf * wm * g([s * cf, s * sf, mu]);
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_is_exact_to_its_degree() {
        let rule = gauss_legendre(6);
        for p in 0..=11 {
            let got: f64 = rule.iter().map(|(x, w)| w * x.powi(p)).sum();
            let want = if p % 2 == 0 {
                2.0 / (p as f64 + 1.0)
            } else {
                0.0
            };
            assert!((got - want).abs() < 1e-14, "x^{p}: {got} vs {want}");
        }
    }

    #[test]
    fn sphere_rules_integrate_known_moments() {
        // |S^2| = 4 pi, <k_x^2> = 1/3, <k_x^2 k_y^2> = 1/15.
        let area = full_sphere_integral(|_| 1.0, 8);
        assert!((area - 4.0 * PI).abs() < 1e-13);
        let kx2 = full_sphere_integral(|k| k[0] * k[0], 8);
        assert!((kx2 - 4.0 * PI / 3.0).abs() < 1e-13);
        let kxky = full_sphere_integral(|k| (k[0] * k[1]).powi(2), 8);
        assert!((kxky - 4.0 * PI / 15.0).abs() < 1e-13);
        // The shear region is half the sphere.
        let half = shear_region_integral(|_| 1.0, 8);
        assert!((half - 2.0 * PI).abs() < 1e-13);
    }
}
