//! Error analysis of time series of simulation observables.
//!
//! This module owns the step from a recorded series to a quoted number: a mean with a
//! standard error that accounts for time correlation, a steady-state test, and ratios of
//! observables. The engine records each observable as bin means over equal, consecutive
//! time bins. Nothing makes the bins longer than the correlation time, so neighbouring bins
//! are correlated and the naive standard error is too small; every error here therefore
//! comes from Flyvbjerg–Petersen blocking (H. Flyvbjerg and H. G. Petersen, J. Chem. Phys.
//! 91, 461 (1989)).
//!
//! # Contract
//!
//! * Input series are equally weighted and in time order (blocking averages neighbours).
//! * A series too short to estimate an error gives `stderr = NaN` rather than a made-up
//!   number; non-finite inputs propagate as NaN.

/// A mean with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// Mean of all points of the series (or the ratio, for [`ratio`]).
    pub mean: f64,
    /// Standard error of `mean`, from the blocking level chosen by [`blocked`].
    pub stderr: f64,
    /// Number of blocks at the chosen level: at least [`MIN_BLOCKS`] unless the series itself
    /// is shorter. Without a plateau this is the coarsest level's count, so a value close to
    /// [`MIN_BLOCKS`] warns of a series too short for its correlation time (the error is then
    /// an underestimate).
    pub blocks: usize,
}

/// Fewest blocks an error estimate is ever taken from: with fewer, the estimate of the
/// error itself is uncertain by more than 40 %.
pub const MIN_BLOCKS: usize = 4;

/// Drift threshold of [`is_steady`], in standard errors of the difference of half means.
pub const DRIFT_SIGMAS: f64 = 3.0;

/// Mean and standard error of the mean of a correlated series by Flyvbjerg–Petersen
/// blocking.
///
/// Level 0 is the series itself; level `k + 1` averages neighbouring pairs of level `k`
/// (an odd last element is dropped). At each level with `m` blocks the naive standard
/// error `s_k = sqrt(sum (x - mean_k)^2 / (m (m - 1)))` is an estimate of the true one that
/// rises with `k` until the blocks are longer than the correlation time, and its own
/// uncertainty is `s_k / sqrt(2 (m - 1))`.
///
/// **Plateau rule:** the result is `s_k` at the first level `k >= 1` that has at least
/// [`MIN_BLOCKS`] blocks and rose over the level below by no more than its own uncertainty,
/// `s_k - s_{k-1} <= s_k / sqrt(2 (m - 1))`. Without such a level the coarsest level with
/// at least [`MIN_BLOCKS`] blocks is used. Series of 4 to 7 points only have level 0, and
/// shorter series give `stderr = NaN` (with `blocks` = their length).
///
/// The mean is always that of all points, not of the truncated blocks.
pub fn blocked(series: &[f64]) -> Estimate {
    let mean = series.iter().sum::<f64>() / series.len() as f64;
    if series.len() < MIN_BLOCKS {
        return Estimate {
            mean,
            stderr: f64::NAN,
            blocks: series.len(),
        };
    }
    let mut level = series.to_vec();
    let mut below = naive_stderr(&level);
    while level.len() / 2 >= MIN_BLOCKS {
        // In place: block k of the new level only reads blocks 2k and 2k + 1 of the old one.
        let half = level.len() / 2;
        for k in 0..half {
            level[k] = 0.5 * (level[2 * k] + level[2 * k + 1]);
        }
        level.truncate(half);
        let stderr = naive_stderr(&level);
        let uncertainty = stderr / (2.0 * (level.len() - 1) as f64).sqrt();
        if stderr - below <= uncertainty {
            return Estimate {
                mean,
                stderr,
                blocks: level.len(),
            };
        }
        below = stderr;
    }
    Estimate {
        mean,
        stderr: below,
        blocks: level.len(),
    }
}

/// Steady-state test: `true` if the series shows no significant drift.
///
/// **Rule:** split the series into equal first and second halves (an odd middle point
/// belongs to neither), take the [`blocked`] estimate of each, and call the series steady
/// iff `|mean_2 - mean_1| <= DRIFT_SIGMAS * sqrt(stderr_1^2 + stderr_2^2)` with
/// [`DRIFT_SIGMAS`] = 3. The halves are treated as independent, which holds once each is
/// much longer than the correlation time. A stationary series fails nominally 0.3 % of the
/// time; because the errors are themselves estimated, about 1 % was measured on stationary
/// AR(1) series of 2^14 points. A linear ramp of total rise `A` is caught once `A/2` exceeds
/// about three combined errors.
///
/// Series shorter than 8 points cannot be judged (the halves have no error estimate) and
/// return `false`, as do series containing NaN.
pub fn is_steady(series: &[f64]) -> bool {
    let half = series.len() / 2;
    let first = blocked(&series[..half]);
    let second = blocked(&series[series.len() - half..]);
    (second.mean - first.mean).abs() <= DRIFT_SIGMAS * first.stderr.hypot(second.stderr)
}

/// Ratio `sum(a) / sum(b)` of two paired series (e.g. stress over temperature, bin by bin)
/// with its standard error.
///
/// The error uses the delta method: to first order in the fluctuations of the means, the
/// error of `R = mean(a) / mean(b)` is the mean of `z_t = (a_t - R b_t) / mean(b)`, so the
/// standard error of `R` is the [`blocked`] standard error of the series `z`. Blocking `z`
/// rather than `a` and `b` separately carries the time correlations of both observables
/// and their cross-correlation. `blocks` is that of `z`. Valid while the relative error of
/// `mean(b)` is small.
///
/// # Panics
///
/// If `a` and `b` differ in length.
pub fn ratio(a: &[f64], b: &[f64]) -> Estimate {
    assert_eq!(
        a.len(),
        b.len(),
        "ratio needs paired series of equal length"
    );
    let sum_b = b.iter().sum::<f64>();
    let r = a.iter().sum::<f64>() / sum_b;
    let mean_b = sum_b / b.len() as f64;
    let z: Vec<f64> = a.iter().zip(b).map(|(a, b)| (a - r * b) / mean_b).collect();
    let linearized = blocked(&z);
    Estimate {
        mean: r,
        ..linearized
    }
}

/// Standard error of the mean treating the points as independent (two-pass for accuracy).
fn naive_stderr(x: &[f64]) -> f64 {
    let m = x.len() as f64;
    let mean = x.iter().sum::<f64>() / m;
    let squares = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    (squares / (m * (m - 1.0))).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;

    const N: usize = 1 << 14;

    fn rng(seed: u64) -> Xoshiro256PlusPlus {
        Xoshiro256PlusPlus::seed_from_u64(seed)
    }

    fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
        rng.sample(StandardNormal)
    }

    /// Stationary AR(1), x_t = rho x_{t-1} + e_t with unit-variance noise, started in its
    /// stationary distribution so there is no transient.
    fn ar1(rho: f64, n: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        let mut x = normal(rng) / (1.0 - rho * rho).sqrt();
        (0..n)
            .map(|_| {
                let current = x;
                x = rho * x + normal(rng);
                current
            })
            .collect()
    }

    /// Exact standard error of the mean of n points of the AR(1) above:
    /// Var = var_x / n * (1 + 2 sum_{k<n} (1 - k/n) rho^k).
    fn ar1_exact_stderr(rho: f64, n: usize) -> f64 {
        let var_x = 1.0 / (1.0 - rho * rho);
        let mut rho_k = 1.0;
        let mut factor = 1.0;
        for k in 1..n {
            rho_k *= rho;
            factor += 2.0 * (1.0 - k as f64 / n as f64) * rho_k;
        }
        (var_x * factor / n as f64).sqrt()
    }

    #[test]
    fn blocked_stderr_matches_exact_ar1() {
        for rho in [0.0, 0.5, 0.9] {
            let exact = ar1_exact_stderr(rho, N);
            let seeds = 0..8u64;
            let mut ratio_sum = 0.0;
            for seed in seeds.clone() {
                let series = ar1(rho, N, &mut rng(seed));
                let estimate = blocked(&series);
                assert!(estimate.blocks >= MIN_BLOCKS);
                assert!(estimate.mean.abs() < 5.0 * exact, "rho {rho}: {estimate:?}");
                ratio_sum += estimate.stderr / exact;
            }
            let mean_ratio = ratio_sum / seeds.count() as f64;
            // Naive errors would give sqrt((1 - rho) / (1 + rho)), 0.23 at rho = 0.9.
            assert!(
                (mean_ratio - 1.0).abs() < 0.15,
                "rho {rho}: blocked / exact stderr = {mean_ratio:.3}"
            );
        }
    }

    #[test]
    fn iid_normal_series() {
        // Not a power of two, so blocking drops odd tails along the way.
        let n = 10_000;
        let mut ratio_sum = 0.0;
        for seed in 20..28 {
            let mut rng = rng(seed);
            let series: Vec<f64> = (0..n).map(|_| 5.0 + 2.0 * normal(&mut rng)).collect();
            let estimate = blocked(&series);
            let exact = 2.0 / (n as f64).sqrt();
            assert!((estimate.mean - 5.0).abs() < 4.0 * exact, "{estimate:?}");
            ratio_sum += estimate.stderr / exact;
        }
        let mean_ratio = ratio_sum / 8.0;
        assert!((mean_ratio - 1.0).abs() < 0.1, "ratio {mean_ratio:.3}");
    }

    #[test]
    fn short_and_degenerate_series() {
        let short = blocked(&[1.0, 2.0, 6.0]);
        assert_eq!((short.mean, short.blocks), (3.0, 3));
        assert!(short.stderr.is_nan());

        // Level 0 only: the naive error of four points.
        let four = blocked(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(four.blocks, 4);
        assert!((four.stderr - (5.0f64 / 12.0).sqrt()).abs() < 1e-15);

        let constant = blocked(&[2.5; 100]);
        assert_eq!((constant.mean, constant.stderr), (2.5, 0.0));

        // A random walk never plateaus; blocking must still stop at MIN_BLOCKS.
        let mut rng = rng(30);
        for len in MIN_BLOCKS..200 {
            let mut walk = 0.0;
            let series: Vec<f64> = (0..len)
                .map(|_| {
                    walk += normal(&mut rng);
                    walk
                })
                .collect();
            let estimate = blocked(&series);
            assert!(estimate.blocks >= MIN_BLOCKS, "len {len}: {estimate:?}");
            assert!(estimate.stderr.is_finite() && estimate.stderr > 0.0);
        }
    }

    #[test]
    fn stationary_series_are_steady() {
        for rho in [0.0, 0.5, 0.9] {
            // A 3-sigma test raises rare false alarms by design; allow one in ten.
            let steady = (40..50u64)
                .filter(|&seed| is_steady(&ar1(rho, N, &mut rng(seed))))
                .count();
            assert!(steady >= 9, "rho {rho}: only {steady}/10 steady");
        }
        assert!(is_steady(&[1.0; 8]));
        assert!(!is_steady(&[1.0; 7]), "too short to judge");
    }

    #[test]
    fn ramps_are_not_steady() {
        for rho in [0.5f64, 0.9] {
            let sigma_x = 1.0 / (1.0 - rho * rho).sqrt();
            // Rises of two stationary standard deviations, and of 30 standard errors of the
            // mean (a half-mean difference of 15 errors against a combined error of about 2).
            let rises = [2.0 * sigma_x, 30.0 * ar1_exact_stderr(rho, N)];
            for (seed, rise) in (60..70u64).zip(rises.iter().cycle()) {
                let ramp: Vec<f64> = ar1(rho, N, &mut rng(seed))
                    .iter()
                    .enumerate()
                    .map(|(t, x)| x + rise * t as f64 / N as f64)
                    .collect();
                assert!(!is_steady(&ramp), "rho {rho}, rise {rise:.3}, seed {seed}");
            }
        }
    }

    #[test]
    fn ratio_with_constant_denominator_is_a_scaled_mean() {
        let a = ar1(0.7, 5000, &mut rng(80));
        let b = vec![2.5; a.len()];
        let direct = blocked(&a);
        let r = ratio(&a, &b);
        assert!((r.mean - direct.mean / 2.5).abs() < 1e-15);
        assert!((r.stderr / (direct.stderr / 2.5) - 1.0).abs() < 1e-9);
        assert_eq!(r.blocks, direct.blocks);

        let proportional: Vec<f64> = b.iter().zip(&a).map(|(b, a)| 3.0 * (b + a)).collect();
        let denominator: Vec<f64> = b.iter().zip(&a).map(|(b, a)| b + a).collect();
        let exact = ratio(&proportional, &denominator);
        assert!((exact.mean - 3.0).abs() < 1e-12 && exact.stderr < 1e-12);
    }

    #[test]
    fn ratio_stderr_matches_ensemble_spread() {
        // Correlated numerator and denominator sharing one AR(1) component.
        let (n, runs, rho) = (1 << 12, 300, 0.8);
        let mut ratios = Vec::with_capacity(runs);
        let mut squared_errors = 0.0;
        for seed in 0..runs as u64 {
            let mut rng = rng(1000 + seed);
            let u = ar1(rho, n, &mut rng);
            let v = ar1(rho, n, &mut rng);
            let b: Vec<f64> = u.iter().map(|u| 2.0 + 0.3 * u).collect();
            let a: Vec<f64> = u
                .iter()
                .zip(&v)
                .map(|(u, v)| 1.0 + 0.4 * u + 0.3 * v)
                .collect();
            let estimate = ratio(&a, &b);
            ratios.push(estimate.mean);
            squared_errors += estimate.stderr.powi(2);
        }
        let mean = ratios.iter().sum::<f64>() / runs as f64;
        let spread =
            (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (runs - 1) as f64).sqrt();
        let typical_error = (squared_errors / runs as f64).sqrt();
        assert!((mean - 0.5).abs() < 4.0 * spread / (runs as f64).sqrt());
        // The spread itself is known to about 4 % with 300 runs.
        assert!(
            (typical_error / spread - 1.0).abs() < 0.15,
            "delta-method error {typical_error:.3e} vs ensemble spread {spread:.3e}"
        );
    }

    #[test]
    #[should_panic(expected = "equal length")]
    fn ratio_rejects_unpaired_series() {
        ratio(&[1.0, 2.0], &[1.0]);
    }
}
