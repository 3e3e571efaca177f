//! Error analysis of time series of simulation observables (docs/errors.md).
//!
//! This module owns the step from recorded series to a quoted number: a mean with a standard
//! error that accounts for time correlation, the correlation time behind it, a steady-state
//! test, and the calibration statistics that check quoted errors against the scatter of
//! independent runs.
//!
//! The engine records each observable as bin means over equal, consecutive time bins. Nothing
//! makes a bin longer than the correlation time (the temperature of a sheared suspension
//! relaxes over several drag times), so neighbouring bins are correlated and any error that
//! treats a fixed number of blocks as independent is too small by a factor that grows with the
//! correlation time. Every error here is instead the variance of the mean from the summed
//! autocorrelation function, with the summation window chosen from the data by U. Wolff's
//! rule ("Monte Carlo errors with less errors", Comput. Phys. Commun. 156, 143 (2004)).
//!
//! # Contract
//!
//! * Input series are equally weighted and in time order; independent runs of the same
//!   process (replicas) come as separate series and are combined as independent.
//! * A series too short to estimate an error gives `stderr = NaN` rather than a made-up
//!   number; non-finite inputs propagate as NaN.
//! * Every estimate says whether it can be trusted ([`Estimate::trusted`]): an error from a
//!   window rule that did not settle, or from runs shorter than [`MIN_CORRELATION_TIMES`]
//!   correlation times, is a lower bound.

use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Wolff's window parameter `S`: the guess `tau_W = S tau_exp` of the exponential
/// autocorrelation time that balances the truncation bias of the window against its noise.
/// 1.5 is the value Wolff recommends; results are insensitive to it between 1 and 2.
pub const WINDOW_S: f64 = 1.5;

/// Fewest integrated correlation times each run must hold for its error to be trusted: with
/// fewer, the error of the error exceeds about 30 % and the window's truncation and the
/// subtracted mean bias it low.
pub const MIN_CORRELATION_TIMES: f64 = 20.0;

/// Drift threshold of [`is_steady`], in standard errors of the difference of half means.
pub const DRIFT_SIGMAS: f64 = 3.0;

/// Series longer than this are first averaged in blocks of a power of two, which keeps the cost of
/// the autocorrelation sums bounded and changes the variance of the mean by nothing once a
/// pair is much shorter than the correlation time (and by little otherwise).
const MAX_POINTS: usize = 1 << 13;

/// A mean with its standard error and the correlation analysis behind it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Mean of all points of all series.
    pub mean: f64,
    /// Standard error of `mean`.
    pub stderr: f64,
    /// Integrated autocorrelation time `tau_int = C / (2 Gamma(0))`, in points of the input
    /// series: 1/2 for independent points, and the variance of the mean is `2 tau_int` times the
    /// naive one.
    pub tau: f64,
    /// Summation window `W`, in points of the input series.
    pub window: usize,
    /// Points in all series.
    pub points: usize,
    /// Points of the shortest series.
    pub shortest: usize,
    /// Whether the window rule settled before half the shortest series.
    pub settled: bool,
    /// A correlation time known from outside the data to be a lower bound on the true one, in
    /// points (0 when none is known; see [`Estimate::with_floor`]).
    pub floor: f64,
}

impl Estimate {
    /// Effective number of independent points, `N / (2 tau_int)`.
    pub fn independent_samples(&self) -> f64 {
        self.points as f64 / (2.0 * self.tau)
    }

    /// Integrated correlation times the shortest series holds, counted in the larger of `tau`
    /// and the [`Estimate::floor`].
    pub fn correlation_times(&self) -> f64 {
        self.shortest as f64 / self.tau.max(self.floor)
    }

    /// This estimate, knowing that the true correlation time is at least `floor` points. A
    /// series only a few true correlation times long hides its slow decay (the subtracted mean
    /// takes it out, and the window rule settles early on a `tau` far too small), so the floor,
    /// not the estimate, then says whether the series is long enough.
    pub fn with_floor(self, floor: f64) -> Self {
        Estimate { floor, ..self }
    }

    /// Whether the error can be trusted: the window settled and every series holds at least
    /// [`MIN_CORRELATION_TIMES`] correlation times. Otherwise it is a lower bound.
    pub fn trusted(&self) -> bool {
        self.settled && self.correlation_times() >= MIN_CORRELATION_TIMES && self.stderr.is_finite()
    }

    /// By how much every series should be lengthened for the error to be trusted (at least 1).
    /// Without a settled window the correlation time is itself a lower bound, so this is too.
    pub fn lengthen_by(&self) -> f64 {
        let times = MIN_CORRELATION_TIMES / self.correlation_times();
        if self.settled {
            times.max(1.0)
        } else {
            times.max(2.0)
        }
    }
}

/// Mean and correlation-aware standard error of one or more independent series of one
/// stationary process, by the autocorrelation ("Gamma") method with Wolff's window.
///
/// With `delta` the deviations from the mean over all `N` points of the `R` series, the
/// autocovariance at lag `t` is `Gamma(t) = sum over series of sum_i delta_i delta_{i+t} /
/// (N - R t)` (pairs never span two series), `tau_int(W) = 1/2 + sum_{t=1}^{W}
/// Gamma(t)/Gamma(0)` and `C(W) = 2 tau_int(W) Gamma(0)`.
///
/// **Window rule:** `W` is the first lag with `exp(-W/tau_W) < tau_W / sqrt(W N)`, where
/// `tau_W = S / ln((2 tau_int(W) + 1)/(2 tau_int(W) - 1))` with `S` = [`WINDOW_S`] (and
/// `tau_W` = 0, so `W` stops, once `tau_int(W) <= 1/2`): the truncation bias `exp(-W/tau)`
/// has fallen below the statistical error of the sum. Lags go no further than half the
/// shortest series; if the rule has not settled by then, that lag is used and
/// [`Estimate::settled`] is false.
///
/// The mean's own subtraction takes about `C/N` off every lag, so the raw sum is
/// `C (1 - (2W + 1)/N)` and is divided by that factor (Wolff's bias correction, to all orders
/// in `(2W + 1)/N`). Then `stderr = sqrt(C / N)`, and `tau` is the `tau_int` that gives this
/// variance of the mean from the input's own variance. A window that sums to `C <= 0` (noise
/// in an anticorrelated or far too short series) gives `stderr = NaN`, not settled.
///
/// Series longer than 8192 points are first averaged in blocks of `2^k` points, the least
/// `k` that brings the longest within 8192 (the up to `2^k - 1` points after a series' last
/// block are left out of the correlation analysis, never out of the mean); `tau` and `window`
/// are still given in points of the input. All series are coarsened alike, so the longest
/// decides. Fewer than 4 points in all give `stderr = NaN`.
pub fn autocorrelated(series: &[&[f64]]) -> Estimate {
    windowed(series, 0)
}

/// [`autocorrelated`] with a window of at least `min_window` points (but no more than a
/// quarter of the shortest series), for a series whose slowest decay is known to be longer than the data
/// alone may show (see [`crate::measure::report::estimate`]). [`Estimate::settled`] still says whether
/// its own rule settled.
pub fn windowed(series: &[&[f64]], min_window: usize) -> Estimate {
    let points: usize = series.iter().map(|s| s.len()).sum();
    let shortest = series.iter().map(|s| s.len()).min().unwrap_or(0);
    let mean = series.iter().flat_map(|s| s.iter()).sum::<f64>() / points as f64;
    let unknown = Estimate {
        mean,
        stderr: f64::NAN,
        tau: f64::NAN,
        window: 0,
        points,
        shortest,
        settled: false,
        floor: 0.0,
    };
    if points < 4 || !mean.is_finite() {
        return unknown;
    }
    let longest = series.iter().map(|s| s.len()).max().unwrap_or(0);
    let mut factor = 1;
    while longest / factor > MAX_POINTS {
        factor *= 2;
    }
    let coarse: Vec<Vec<f64>> = series
        .iter()
        .map(|s| {
            s.chunks_exact(factor)
                .map(|c| c.iter().sum::<f64>() / factor as f64)
                .collect()
        })
        .collect();
    let n: usize = coarse.iter().map(Vec::len).sum();
    let deviations: Vec<Vec<f64>> = coarse
        .iter()
        .map(|s| s.iter().map(|x| x - mean).collect())
        .collect();
    let gamma = |t: usize| -> f64 {
        let sum: f64 = deviations
            .iter()
            .filter(|d| d.len() > t)
            .map(|d| d.iter().zip(&d[t..]).map(|(a, b)| a * b).sum::<f64>())
            .sum();
        let pairs: usize = deviations.iter().map(|d| d.len().saturating_sub(t)).sum();
        sum / pairs as f64
    };
    let gamma0 = gamma(0);
    if gamma0 == 0.0 {
        return Estimate {
            stderr: 0.0,
            tau: 0.5,
            settled: true,
            ..unknown
        };
    }
    let max_window = coarse.iter().map(Vec::len).min().unwrap_or(0) / 2;
    let (mut window, mut sum, mut settled) = (0, 0.0, false);
    let nf = n as f64;
    for w in 1..=max_window {
        sum += gamma(w);
        window = w;
        let tau = 0.5 + sum / gamma0;
        if tau <= 0.5 {
            settled = true;
            break;
        }
        let tau_w = WINDOW_S / ((2.0 * tau + 1.0) / (2.0 * tau - 1.0)).ln();
        if (-(w as f64) / tau_w).exp() < tau_w / (w as f64 * nf).sqrt() {
            settled = true;
            break;
        }
    }
    // A forced window stays within a quarter of the shortest series, where the mean's bias
    // correction below is still small.
    let at_least = min_window.div_ceil(factor).min(max_window / 2);
    while window < at_least {
        window += 1;
        sum += gamma(window);
    }
    // Subtracting the mean takes about C/N off every lag, so the raw sum is C (1 - (2W + 1)/N).
    let c = (gamma0 + 2.0 * sum) / (1.0 - (2 * window + 1) as f64 / nf);
    if c.is_nan() || c <= 0.0 {
        // Noise, not a variance: the window sums to nothing.
        return Estimate {
            window: window * factor,
            ..unknown
        };
    }
    let variance = c / nf;
    // In points of the input: the tau that gives the same variance of the mean from the
    // input's own variance (the same as the coarse one's when nothing was coarsened).
    let input_variance = series
        .iter()
        .flat_map(|s| s.iter())
        .map(|x| (x - mean).powi(2))
        .sum::<f64>()
        / points as f64
        + variance;
    let tau = variance * points as f64 / (2.0 * input_variance);
    Estimate {
        mean,
        stderr: variance.sqrt(),
        tau,
        window: window * factor,
        points,
        shortest,
        settled,
        floor: 0.0,
    }
}

/// Steady-state test: `true` if the series shows no significant drift.
///
/// **Rule:** split the series into equal first and second halves (an odd middle point belongs
/// to neither), take the [`autocorrelated`] estimate of each, and call the series steady iff
/// `|mean_2 - mean_1| <= DRIFT_SIGMAS * sqrt(stderr_1^2 + stderr_2^2)` with [`DRIFT_SIGMAS`]
/// = 3. The halves are treated as independent, which holds once each is much longer than the
/// correlation time. A linear ramp of total rise `A` is caught once `A/2` exceeds about three
/// combined errors.
///
/// Series shorter than 8 points cannot be judged and return `false`, as do series containing
/// NaN.
pub fn is_steady(series: &[f64]) -> bool {
    let half = series.len() / 2;
    let first = autocorrelated(&[&series[..half]]);
    let second = autocorrelated(&[&series[series.len() - half..]]);
    half >= 4
        && (second.mean - first.mean).abs() <= DRIFT_SIGMAS * first.stderr.hypot(second.stderr)
}

/// How the quoted errors of independent runs compare with their scatter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Runs.
    pub runs: usize,
    /// Sample standard deviation of the runs' means.
    pub spread: f64,
    /// Root mean square of the quoted standard errors.
    pub quoted: f64,
    /// `spread / quoted`: 1 for honest errors.
    pub ratio: f64,
    /// 95 % confidence interval of `ratio` (from the chi-square law of the spread).
    pub ratio_low: f64,
    /// Upper end of the interval.
    pub ratio_high: f64,
    /// `sum z_i^2 W_{-i} / W` over the leave-one-out z-scores (see [`calibrate`]);
    /// chi-square with `runs - 1` degrees of freedom for honest Gaussian errors.
    pub chi2: f64,
    /// Probability of a `chi2` at least this large for honest errors.
    pub p_value: f64,
    /// Largest `|z_i|`.
    pub max_z: f64,
}

/// Compare runs' `means` with their quoted `errors` (standard errors of independent runs of
/// one scenario).
///
/// Each run's z-score is its deviation from the weighted mean of the others, over the error of
/// that difference: `z_i = (x_i - xbar_{-i}) / sqrt(s_i^2 + 1/W_{-i})`, with weights
/// `w = 1/s^2`, `W_{-i}` the sum of the others' weights and `W` of all. Since
/// `z_i^2 W_{-i}/W = (x_i - xbar)^2 / s_i^2`, the statistic `chi2 = sum z_i^2 W_{-i}/W` is
/// exactly chi-square distributed with `runs - 1` degrees of freedom when the errors are right
/// and the means Gaussian. The ratio's interval treats the spread's square as chi-square with
/// `runs - 1` degrees of freedom and the quoted errors as exact.
///
/// A run whose mean or error is not finite, or whose error is not positive, has no place in
/// the comparison; if there is one, every statistic is NaN (and so fails any test).
///
/// # Panics
///
/// If the slices differ in length or hold fewer than 3 runs.
pub fn calibrate(means: &[f64], errors: &[f64]) -> Calibration {
    assert_eq!(means.len(), errors.len(), "one error per mean");
    let runs = means.len();
    assert!(runs >= 3, "a calibration needs at least 3 runs");
    if means
        .iter()
        .zip(errors)
        .any(|(x, s)| !(x.is_finite() && s.is_finite() && *s > 0.0))
    {
        return Calibration {
            runs,
            spread: f64::NAN,
            quoted: f64::NAN,
            ratio: f64::NAN,
            ratio_low: f64::NAN,
            ratio_high: f64::NAN,
            chi2: f64::NAN,
            p_value: f64::NAN,
            max_z: f64::NAN,
        };
    }
    let m = runs as f64;
    let mean = means.iter().sum::<f64>() / m;
    let spread = (means.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt();
    let quoted = (errors.iter().map(|s| s * s).sum::<f64>() / m).sqrt();
    let dof = m - 1.0;
    let law = ChiSquared::new(dof).expect("positive degrees of freedom");
    let ratio = spread / quoted;
    let weights: Vec<f64> = errors.iter().map(|s| 1.0 / (s * s)).collect();
    let total: f64 = weights.iter().sum();
    let weighted: f64 = means.iter().zip(&weights).map(|(x, w)| x * w).sum();
    let (mut chi2, mut max_z) = (0.0, 0.0f64);
    for ((x, s), w) in means.iter().zip(errors).zip(&weights) {
        let others = total - w;
        let others_mean = (weighted - x * w) / others;
        let z = (x - others_mean) / (s * s + 1.0 / others).sqrt();
        chi2 += z * z * others / total;
        max_z = max_z.max(z.abs());
    }
    Calibration {
        runs,
        spread,
        quoted,
        ratio,
        ratio_low: ratio * (dof / law.inverse_cdf(0.975)).sqrt(),
        ratio_high: ratio * (dof / law.inverse_cdf(0.025)).sqrt(),
        chi2,
        p_value: law.sf(chi2),
        max_z,
    }
}

#[cfg(test)]
mod tests;
