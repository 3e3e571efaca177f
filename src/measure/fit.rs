//! Straight-line fits by ordinary least squares, with the standard errors of the slope and the
//! intercept from the residual scatter (the points' own errors are not assumed known).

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
}
