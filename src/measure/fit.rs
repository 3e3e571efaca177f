//! Straight-line and plane fits by ordinary least squares, with the standard errors of the
//! coefficients from the residual scatter (the points' own errors are not assumed known).

/// A fitted line `y = intercept + slope x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Slope.
    pub slope: f64,
    /// Intercept at `x = 0`.
    pub intercept: f64,
    /// Standard error of the slope (NaN with fewer than three points).
    pub slope_stderr: f64,
    /// Standard error of the intercept (NaN with fewer than three points).
    pub intercept_stderr: f64,
    /// Root-mean-square residual with `n - 2` degrees of freedom.
    pub residual: f64,
    /// Number of points.
    pub points: usize,
}

impl Line {
    /// The line's value at `x`.
    pub fn at(&self, x: f64) -> f64 {
        self.intercept + self.slope * x
    }
}

/// The least-squares line through `points`; `None` with fewer than two distinct `x`.
pub fn line(points: &[(f64, f64)]) -> Option<Line> {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (sxx, sxy) = points.iter().fold((0.0, 0.0), |(a, b), p| {
        (a + (p.0 - mx).powi(2), b + (p.0 - mx) * (p.1 - my))
    });
    if sxx.is_nan() || sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ss: f64 = points
        .iter()
        .map(|p| (p.1 - intercept - slope * p.0).powi(2))
        .sum();
    let var = if points.len() > 2 {
        ss / (n - 2.0)
    } else {
        f64::NAN
    };
    Some(Line {
        slope,
        intercept,
        slope_stderr: (var / sxx).sqrt(),
        intercept_stderr: (var * (1.0 / n + mx * mx / sxx)).sqrt(),
        residual: var.sqrt(),
        points: points.len(),
    })
}

/// A fitted plane `z = c[0] + c[1] x + c[2] y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Coefficients.
    pub c: [f64; 3],
    /// Their standard errors (NaN with fewer than four points).
    pub stderr: [f64; 3],
    /// Root-mean-square residual with `n - 3` degrees of freedom.
    pub residual: f64,
    /// Number of points.
    pub points: usize,
}

/// The least-squares plane through `(x, y, z)` points; `None` if `x`, `y` and 1 are not
/// independent over them.
pub fn plane(points: &[(f64, f64, f64)]) -> Option<Plane> {
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for &(x, y, z) in points {
        let r = nalgebra::Vector3::new(1.0, x, y);
        a += r * r.transpose();
        b += r * z;
    }
    let inv = a.try_inverse()?;
    let c = inv * b;
    let ss: f64 = points
        .iter()
        .map(|&(x, y, z)| (z - c[0] - c[1] * x - c[2] * y).powi(2))
        .sum();
    let n = points.len();
    let var = if n > 3 { ss / (n - 3) as f64 } else { f64::NAN };
    Some(Plane {
        c: [c[0], c[1], c[2]],
        stderr: [0, 1, 2].map(|i| (var * inv[(i, i)]).sqrt()),
        residual: var.sqrt(),
        points: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exact_line_is_recovered_with_zero_error() {
        let pts: Vec<(f64, f64)> = (0..6).map(|k| (k as f64, 2.0 - 0.5 * k as f64)).collect();
        let l = line(&pts).unwrap();
        assert!((l.slope + 0.5).abs() < 1e-14 && (l.intercept - 2.0).abs() < 1e-14);
        assert!(l.slope_stderr < 1e-14 && l.residual < 1e-14);
    }

    /// The slope's standard error against the scatter of slopes fitted to independent noisy
    /// copies of one line.
    #[test]
    fn the_slope_error_matches_the_scatter_of_independent_fits() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(4);
        let mut normal = || {
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let fits: Vec<Line> = (0..2000)
            .map(|_| {
                let pts: Vec<(f64, f64)> = (0..8)
                    .map(|k| (k as f64, 1.0 + 0.3 * k as f64 + 0.1 * normal()))
                    .collect();
                line(&pts).unwrap()
            })
            .collect();
        let m = fits.len() as f64;
        let mean = fits.iter().map(|f| f.slope).sum::<f64>() / m;
        let scatter = (fits.iter().map(|f| (f.slope - mean).powi(2)).sum::<f64>() / m).sqrt();
        let quoted = (fits.iter().map(|f| f.slope_stderr.powi(2)).sum::<f64>() / m).sqrt();
        assert!((mean - 0.3).abs() < 3.0 * scatter / m.sqrt());
        assert!(
            (quoted / scatter - 1.0).abs() < 0.05,
            "{quoted} vs {scatter}"
        );
    }

    #[test]
    fn a_plane_is_recovered_and_a_line_is_its_special_case() {
        let pts: Vec<(f64, f64, f64)> = (0..12)
            .map(|k| {
                let (x, y) = (k as f64, ((k * 7) % 5) as f64);
                (x, y, 0.5 - 0.2 * x + 1.5 * y)
            })
            .collect();
        let p = plane(&pts).unwrap();
        for (got, want) in p.c.iter().zip([0.5, -0.2, 1.5]) {
            assert!((got - want).abs() < 1e-12, "{:?}", p.c);
        }
        assert!(p.residual < 1e-12);
        // y all equal: x and y are not independent of the constant.
        let flat: Vec<(f64, f64, f64)> = (0..5).map(|k| (k as f64, 1.0, k as f64)).collect();
        assert!(plane(&flat).is_none());
    }
}
