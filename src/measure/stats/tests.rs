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

/// Exact integrated autocorrelation time of the AR(1), `1/2 + rho/(1 - rho)`.
fn ar1_tau(rho: f64) -> f64 {
    0.5 + rho / (1.0 - rho)
}

#[test]
fn stderr_and_tau_match_exact_ar1() {
    for rho in [0.0, 0.5, 0.9, 0.98] {
        let exact = ar1_exact_stderr(rho, N);
        let seeds = 0..16u64;
        let (mut ratio_sum, mut tau_sum) = (0.0, 0.0);
        for seed in seeds.clone() {
            let series = ar1(rho, N, &mut rng(seed));
            let estimate = autocorrelated(&[&series]);
            assert!(
                estimate.settled && estimate.trusted(),
                "rho {rho}: {estimate:?}"
            );
            assert!(estimate.mean.abs() < 5.0 * exact, "rho {rho}: {estimate:?}");
            ratio_sum += (estimate.stderr / exact).powi(2);
            tau_sum += estimate.tau;
        }
        let count = seeds.count() as f64;
        // Variances, not errors, average without bias; a fixed block count would give
        // ratios far below 1 at rho = 0.98 (blocks of 819 points against tau = 49.5).
        let ratio = (ratio_sum / count).sqrt();
        assert!(
            (ratio - 1.0).abs() < 0.1,
            "rho {rho}: estimated / exact stderr = {ratio:.3}"
        );
        let tau = tau_sum / count;
        assert!(
            (tau / ar1_tau(rho) - 1.0).abs() < 0.1,
            "rho {rho}: tau {tau:.2} against {:.2}",
            ar1_tau(rho)
        );
    }
}

#[test]
fn replicas_combine_as_independent() {
    // Eight short runs of the same process give the error of their grand mean, which is
    // that of one run of eight times the length up to the junctions.
    let rho = 0.9;
    let (runs, len) = (8, 2000);
    let mut z2 = 0.0;
    let trials = 200;
    for trial in 0..trials {
        let mut rng = rng(500 + trial);
        let series: Vec<Vec<f64>> = (0..runs).map(|_| ar1(rho, len, &mut rng)).collect();
        let refs: Vec<&[f64]> = series.iter().map(Vec::as_slice).collect();
        let estimate = autocorrelated(&refs);
        assert_eq!((estimate.points, estimate.shortest), (runs * len, len));
        z2 += (estimate.mean / estimate.stderr).powi(2);
    }
    // The grand means scatter as their quoted errors say (mean z^2 is 1 within 0.1, the
    // noise of 200 trials being 0.1 at 1 sigma only for a much worse estimator).
    let z2 = z2 / trials as f64;
    assert!((z2 - 1.0).abs() < 0.2, "mean z^2 = {z2:.3}");
    let exact = ar1_exact_stderr(rho, len) / (runs as f64).sqrt();
    let series: Vec<Vec<f64>> = (0..runs).map(|_| ar1(rho, len, &mut rng(9))).collect();
    let refs: Vec<&[f64]> = series.iter().map(Vec::as_slice).collect();
    let estimate = autocorrelated(&refs);
    assert!((estimate.stderr / exact - 1.0).abs() < 0.3, "{estimate:?}");
}

#[test]
fn long_series_are_coarsened_alike() {
    let rho = 0.95;
    let n = 5 * MAX_POINTS + 3;
    let series = ar1(rho, n, &mut rng(7));
    let estimate = autocorrelated(&[&series]);
    let exact = ar1_exact_stderr(rho, n);
    assert_eq!(estimate.points, n);
    assert!((estimate.stderr / exact - 1.0).abs() < 0.2, "{estimate:?}");
    assert!(
        (estimate.tau / ar1_tau(rho) - 1.0).abs() < 0.25,
        "{estimate:?}"
    );
}

#[test]
fn short_runs_are_lower_bounds() {
    // 200 points of tau = 49.5: four correlation times, far too few.
    let series = ar1(0.98, 200, &mut rng(11));
    let estimate = autocorrelated(&[&series]);
    assert!(!estimate.trusted(), "{estimate:?}");
    assert!(estimate.lengthen_by() > 1.0, "{estimate:?}");
    // A random walk has no plateau at any length.
    let mut walk = 0.0;
    let mut rng = rng(12);
    let series: Vec<f64> = (0..4000)
        .map(|_| {
            walk += normal(&mut rng);
            walk
        })
        .collect();
    let estimate = autocorrelated(&[&series]);
    assert!(!estimate.trusted(), "{estimate:?}");
    assert!(estimate.lengthen_by() > 1.0);
}

#[test]
fn a_minimum_window_catches_a_slow_tail() {
    // White noise plus a slow AR(1) carrying a tenth of the variance: the own window stops
    // on the white part and misses most of the tail, a window set by the slow process does
    // not. Exact: var of the mean = (0.9 + 0.1 (2 tau_slow)) / n for n >> tau_slow.
    let (n, rho) = (1 << 14, 0.98);
    let tau_slow = ar1_tau(rho);
    let exact = ((0.9 + 0.1 * 2.0 * tau_slow) / n as f64).sqrt();
    let (mut own, mut forced) = (0.0, 0.0);
    for seed in 0..16 {
        let mut rng = rng(300 + seed);
        let slow = ar1(rho, n, &mut rng);
        let scale = (0.1 * (1.0 - rho * rho)).sqrt();
        let series: Vec<f64> = slow
            .iter()
            .map(|s| 0.9f64.sqrt() * normal(&mut rng) + scale * s)
            .collect();
        own += autocorrelated(&[&series]).stderr.powi(2);
        let w = autocorrelated(&[&slow]).window;
        forced += windowed(&[&series], w).stderr.powi(2);
    }
    let (own, forced) = ((own / 16.0).sqrt() / exact, (forced / 16.0).sqrt() / exact);
    assert!(own < 0.85, "own window {own:.3} of the exact error");
    assert!(
        (forced - 1.0).abs() < 0.1,
        "slow window {forced:.3} of the exact error"
    );
}

#[test]
fn a_floor_unmasks_a_run_too_short_for_its_slow_decay() {
    // 200 points of tau = 49.5 (four of them) can look like 14 correlation times or more;
    // knowing tau >= 25 says it is too short.
    let series = ar1(0.98, 200, &mut rng(15));
    let estimate = autocorrelated(&[&series]);
    let floored = estimate.with_floor(25.0);
    assert!(
        floored.correlation_times() <= 8.0 && !floored.trusted(),
        "{floored:?}"
    );
    assert!(floored.lengthen_by() >= 2.5);
    // A floor below the estimate changes nothing.
    assert_eq!(estimate.with_floor(0.1).trusted(), estimate.trusted());
}

#[test]
fn short_and_degenerate_series() {
    let short = autocorrelated(&[&[1.0, 2.0, 6.0]]);
    assert_eq!((short.mean, short.points), (3.0, 3));
    assert!(short.stderr.is_nan() && !short.trusted());

    let constant = autocorrelated(&[&[2.5; 100]]);
    assert_eq!((constant.mean, constant.stderr), (2.5, 0.0));

    let nan = autocorrelated(&[&[1.0, f64::NAN, 2.0, 3.0, 4.0]]);
    assert!(nan.mean.is_nan() && nan.stderr.is_nan());

    // Independent points: the naive error, up to the bias correction of a window of 1.
    let mut rng = rng(13);
    let n = 10_000;
    let series: Vec<f64> = (0..n).map(|_| 5.0 + 2.0 * normal(&mut rng)).collect();
    let estimate = autocorrelated(&[&series]);
    let naive = 2.0 / (n as f64).sqrt();
    assert!((estimate.stderr / naive - 1.0).abs() < 0.05, "{estimate:?}");
    assert!(estimate.window <= 3 && (estimate.tau - 0.5).abs() < 0.05);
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
fn calibration_of_honest_and_dishonest_errors() {
    // 64 Gaussian means with their true errors: chi2 ~ chi2(63), ratio ~ 1.
    let mut rng = rng(14);
    let errors: Vec<f64> = (0..64).map(|i| 1.0 + 0.5 * (i % 3) as f64).collect();
    let means: Vec<f64> = errors.iter().map(|s| 10.0 + s * normal(&mut rng)).collect();
    let honest = calibrate(&means, &errors);
    assert!(honest.p_value > 0.01, "{honest:?}");
    assert!(honest.ratio_low < 1.0 * 1.2 && honest.ratio_high > 1.0 / 1.2);
    let halved: Vec<f64> = errors.iter().map(|s| s / 2.0).collect();
    let dishonest = calibrate(&means, &halved);
    assert!(dishonest.p_value < 1e-6, "{dishonest:?}");
    assert!((dishonest.ratio / honest.ratio - 2.0).abs() < 1e-12);
    assert!((dishonest.chi2 / honest.chi2 - 4.0).abs() < 1e-9);
}

#[test]
fn calibration_chi2_is_the_weighted_spread() {
    let means = [1.0, 2.0, 4.0, 3.0];
    let errors = [1.0, 0.5, 2.0, 1.0];
    let w: Vec<f64> = errors.iter().map(|s: &f64| 1.0 / (s * s)).collect();
    let xbar = means.iter().zip(&w).map(|(x, w)| x * w).sum::<f64>() / w.iter().sum::<f64>();
    let direct: f64 = means
        .iter()
        .zip(&errors)
        .map(|(x, s)| ((x - xbar) / s).powi(2))
        .sum();
    let c = calibrate(&means, &errors);
    assert!(
        (c.chi2 - direct).abs() < 1e-12,
        "{} against {direct}",
        c.chi2
    );
    // chi2(3) exceeds 7.815 with probability 0.05.
    let at = calibrate(&[0.0, 0.0, 0.0, 1.0], &[1.0; 4]);
    assert!((at.chi2 - 0.75).abs() < 1e-12);
    let law = ChiSquared::new(3.0).unwrap();
    assert!((1.0 - law.cdf(7.815) - 0.05).abs() < 1e-4);
}
