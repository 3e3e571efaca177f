//! `shearbox validate errors`: are the quoted standard errors as large as the scatter between
//! independent seeds? (docs/errors.md).
//!
//! Owns the calibration sweeps (one run per seed at each of three points, shipped in
//! `scenarios/validate/errors-*.ron`), the pass/fail rule, its false-alarm rate, and the
//! report. For each point and quantity it compares the spread of the runs' means with their
//! quoted errors through [`stats::calibrate`]; the same runs' errors by a fixed 20-block
//! jackknife ([`report::block_jackknife`]) are shown beside them as the contrast.
//!
//! **Rule.** The calibration fails when, at any point, the chi-square test of the z-scores of
//! `temperature`, `viscosity_ratio` or `n1` rejects at [`CHI2_LEVEL`], or when, for any of the
//! four quantities, the ratio of spread to quoted error pooled over the points
//! (`sqrt` of the mean of the squared ratios, weighted by degrees of freedom) leaves
//! [`RATIO_BAND`].
//!
//! **The test's null.** Each run's error is itself estimated, from a few dozen independent
//! samples, so even a perfect estimator gives z-scores with heavier tails than a normal law, and
//! `sum z^2` is not exactly chi-square: at the shipped run lengths the textbook test rejects a
//! perfect estimator of the temperature's error about 5 % of the time instead of 1 %. The
//! p-value of the rule is therefore taken from the statistic's distribution in [`NULL_TRIALS`]
//! synthetic calibrations of the same design ([`Design`]: runs, bins per run, the measured
//! correlation time), each quantity a Gaussian AR(1) series whose errors come from the same
//! estimator as the runs'. The textbook p-value is reported beside it.

use std::fmt::Write as _;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::Value;

use super::{Validation, sig};
use crate::app::run::{self, RunError};
use crate::app::sweep::{self, Sweep, SweepControl};
use crate::io::output::write_atomic;
use crate::measure::report;
use crate::measure::stats::{self, Calibration};

/// The calibration sweeps: name and file text.
pub const SWEEPS: [(&str, &str); 3] = [
    (
        "errors-md",
        include_str!("../../../scenarios/validate/errors-md.ron"),
    ),
    (
        "errors-dsmc-st10",
        include_str!("../../../scenarios/validate/errors-dsmc-st10.ron"),
    ),
    (
        "errors-dsmc-st50",
        include_str!("../../../scenarios/validate/errors-dsmc-st50.ron"),
    ),
];

/// The quantities calibrated, as named in `summary.json`.
pub const QUANTITIES: [&str; 4] = ["temperature", "viscosity_ratio", "n1", "n2"];

/// The quantities whose chi-square test can fail the calibration.
pub const JUDGED: [&str; 3] = ["temperature", "viscosity_ratio", "n1"];

/// Significance level of each chi-square test.
pub const CHI2_LEVEL: f64 = 0.01;

/// Allowed range of the pooled ratio of spread to quoted error.
pub const RATIO_BAND: (f64, f64) = (0.85, 1.18);

/// Block count of the contrasting fixed-block jackknife.
pub const CONTRAST_BLOCKS: usize = 20;

/// One run of a calibration: its summary, and the fixed-block jackknife's errors of its scalars
/// by name where its bins are at hand.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The run's `summary.json`.
    pub summary: Value,
    /// [`report::block_jackknife`] of its bins.
    pub contrast: Option<Vec<(&'static str, f64)>>,
}

/// One point's calibration of one quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// Point (sweep name).
    pub point: String,
    /// Quantity.
    pub quantity: &'static str,
    /// Mean over the runs.
    pub mean: f64,
    /// The calibration of the quoted errors.
    pub quoted: Calibration,
    /// The p-value of `quoted.chi2` under the design's [`Null`].
    pub p_design: f64,
    /// The design of this calibration.
    pub design: Design,
    /// The null distribution of its `chi2`.
    pub null: Null,
    /// The calibration of the fixed-block jackknife's errors on the same runs, where the runs'
    /// bins are at hand.
    pub contrast: Option<Calibration>,
    /// Mean correlation time over the runs, in time units.
    pub correlation_time: f64,
    /// Runs whose error the run itself marked as a lower bound.
    pub lower_bounds: usize,
}

impl Check {
    /// Whether this check fails the calibration (only [`JUDGED`] quantities can).
    pub fn rejects(&self) -> bool {
        JUDGED.contains(&self.quantity) && (self.p_design.is_nan() || self.p_design < CHI2_LEVEL)
    }
}

/// A quantity's ratio pooled over the points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pooled {
    /// Quantity.
    pub quantity: &'static str,
    /// `sqrt(mean over points of ratio^2)`.
    pub ratio: f64,
    /// 95 % interval (chi-square with the summed degrees of freedom).
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

impl Pooled {
    /// Whether the pooled ratio lies in [`RATIO_BAND`].
    pub fn within(&self) -> bool {
        (RATIO_BAND.0..=RATIO_BAND.1).contains(&self.ratio)
    }
}

/// The calibration of one point's runs, each measured in `bins` bins of `bin` time units; `rng` draws the nulls.
pub fn check_point(
    point: &str,
    runs: &[Run],
    bins: usize,
    bin: f64,
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<Check> {
    QUANTITIES
        .iter()
        .map(|&quantity| {
            let get = |s: &Value, key: &str| s[key].as_f64().unwrap_or(f64::NAN);
            let means: Vec<f64> = runs.iter().map(|r| get(&r.summary, quantity)).collect();
            let errors: Vec<f64> = runs
                .iter()
                .map(|r| get(&r.summary, &format!("{quantity}_stderr")))
                .collect();
            let contrast: Option<Vec<f64>> = runs
                .iter()
                .map(|r| {
                    r.contrast
                        .as_ref()
                        .and_then(|c| c.iter().find(|(n, _)| *n == quantity).map(|(_, e)| *e))
                })
                .collect();
            let analysis = |s: &Value, key: &str| s["errors"][quantity][key].clone();
            let correlation_time = runs
                .iter()
                .map(|r| {
                    analysis(&r.summary, "correlation_time")
                        .as_f64()
                        .unwrap_or(f64::NAN)
                })
                .sum::<f64>()
                / runs.len() as f64;
            // The null sums over the least window the runs' own errors did (see
            // `report::estimate`: at least four floors for the slow observables).
            let window = runs
                .iter()
                .map(|r| analysis(&r.summary, "window").as_f64().unwrap_or(0.0) / bin)
                .fold(f64::INFINITY, f64::min)
                .round() as usize;
            let design = Design {
                runs: runs.len(),
                bins,
                tau: correlation_time / bin,
                window,
            };
            let null = Null::of(&design, NULL_TRIALS, rng);
            let quoted = stats::calibrate(&means, &errors);
            Check {
                point: point.to_string(),
                quantity,
                mean: means.iter().sum::<f64>() / means.len() as f64,
                p_design: null.p_value(quoted.chi2),
                quoted,
                design,
                null,
                contrast: contrast.map(|c| stats::calibrate(&means, &c)),
                correlation_time,
                lower_bounds: runs
                    .iter()
                    .filter(|r| analysis(&r.summary, "lower_bound") == true)
                    .count(),
            }
        })
        .collect()
}

/// Each quantity's ratio pooled over the points of `checks`: the root of the mean of the squared
/// ratios weighted by their degrees of freedom, with the interval of a chi-square with their sum
/// (none for a quantity with no check).
pub fn pooled(checks: &[Check]) -> Vec<Pooled> {
    QUANTITIES
        .iter()
        .filter_map(|&quantity| {
            let of: Vec<&Check> = checks.iter().filter(|c| c.quantity == quantity).collect();
            let dof: f64 = of.iter().map(|c| (c.quoted.runs - 1) as f64).sum();
            let law = statrs::distribution::ChiSquared::new(dof).ok()?;
            use statrs::distribution::ContinuousCDF;
            let squares = of
                .iter()
                .map(|c| (c.quoted.runs - 1) as f64 * c.quoted.ratio.powi(2))
                .sum::<f64>()
                / dof;
            let ratio = squares.sqrt();
            Some(Pooled {
                quantity,
                ratio,
                low: ratio * (dof / law.inverse_cdf(0.975)).sqrt(),
                high: ratio * (dof / law.inverse_cdf(0.025)).sqrt(),
            })
        })
        .collect()
}

/// Whether the calibration passes: no judged chi-square test rejects and every pooled ratio
/// is in the band.
pub fn passes(checks: &[Check]) -> bool {
    !checks.is_empty()
        && !checks.iter().any(Check::rejects)
        && pooled(checks).iter().all(Pooled::within)
}

/// What a calibration of one quantity at one point looks like to the statistics: the runs,
/// the bins per run, the quantity's integrated correlation time in bins and the summation window
/// the runs used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Design {
    /// Runs.
    pub runs: usize,
    /// Bins per run.
    pub bins: usize,
    /// Integrated correlation time, in bins.
    pub tau: f64,
    /// The least window the runs' errors were summed over, in bins; the synthetic errors use at
    /// least this.
    pub window: usize,
}

impl Design {
    /// A calibration of synthetic runs: Gaussian AR(1) series of the design's correlation time,
    /// their errors by [`stats::autocorrelated`], as the runs' are.
    pub fn synthetic(&self, rng: &mut Xoshiro256PlusPlus) -> Calibration {
        let rho = ((self.tau - 0.5) / (self.tau + 0.5)).max(0.0);
        let (means, errors): (Vec<f64>, Vec<f64>) = (0..self.runs)
            .map(|_| {
                let series = ar1(rho, self.bins, rng);
                let e = stats::windowed(&[&series], self.window);
                (e.mean, e.stderr)
            })
            .unzip();
        stats::calibrate(&means, &errors)
    }
}

/// Synthetic calibrations per null distribution.
pub const NULL_TRIALS: usize = 2000;

/// The distribution of `chi2` for errors that are right but estimated, as a design gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Null {
    sorted: Vec<f64>,
}

impl Null {
    /// `trials` synthetic calibrations of `design`.
    pub fn of(design: &Design, trials: usize, rng: &mut Xoshiro256PlusPlus) -> Self {
        let mut sorted: Vec<f64> = (0..trials)
            .map(|_| design.synthetic(rng).chi2)
            .filter(|c| c.is_finite())
            .collect();
        sorted.sort_by(f64::total_cmp);
        Null { sorted }
    }

    /// Probability of a `chi2` at least this large, `(k + 1)/(trials + 1)` with `k` the
    /// synthetic ones that are; NaN for a NaN `chi2`.
    pub fn p_value(&self, chi2: f64) -> f64 {
        if chi2.is_nan() {
            return f64::NAN;
        }
        let below = self.sorted.partition_point(|&x| x < chi2);
        (self.sorted.len() - below + 1) as f64 / (self.sorted.len() + 1) as f64
    }
}

/// How often an estimator that is right fails the whole rule with the design of `checks`: the
/// fraction of `trials` synthetic campaigns (every check replaced by [`Design::synthetic`],
/// judged against the same nulls) that fail. Quantities are drawn independently, which
/// overstates the rate a little where the real ones are correlated.
pub fn false_alarm_rate(checks: &[Check], trials: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
    let mut failed = 0;
    for _ in 0..trials {
        let synthetic: Vec<Check> = checks
            .iter()
            .map(|c| {
                let quoted = c.design.synthetic(rng);
                Check {
                    p_design: c.null.p_value(quoted.chi2),
                    quoted,
                    contrast: None,
                    ..c.clone()
                }
            })
            .collect();
        failed += usize::from(!passes(&synthetic));
    }
    failed as f64 / trials as f64
}

/// Stationary AR(1) `x_t = rho x_{t-1} + e_t` with unit-variance noise, from its stationary law.
fn ar1(rho: f64, n: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
    let mut x: f64 = rng.sample::<f64, _>(StandardNormal) / (1.0 - rho * rho).sqrt();
    (0..n)
        .map(|_| {
            let current = x;
            x = rho * x + rng.sample::<f64, _>(StandardNormal);
            current
        })
        .collect()
}

/// Run the calibration into `out` (one sub-folder per sweep) and write `errors.md` there.
pub fn errors(out: &Path, control: &SweepControl) -> Result<Validation, RunError> {
    let mut checks = Vec::new();
    let mut scenarios = Vec::new();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut complete = true;
    for (name, text) in SWEEPS {
        let spec = Sweep::from_ron_str(text, &format!("scenarios/validate/{name}.ron"))
            .expect("the shipped calibration sweeps are valid (a test reads them)");
        let dir = out.join(name);
        let found = sweep::run(&spec, &dir, control)?;
        complete &= found.finished.len() == spec.points.len();
        if control.stop.load(std::sync::atomic::Ordering::Relaxed) {
            complete = false;
            break;
        }
        let runs: Vec<Run> = found
            .finished
            .iter()
            .map(|(i, summary)| {
                let point = &spec.points[*i];
                let sc = &point.scenario;
                let measured =
                    sweep::exec::replica_measurements(&dir.join("points").join(&point.label));
                let contrast = measured.first().map(|m| {
                    let bins: Vec<_> = m.bins.iter().filter(|b| !b.warmup).map(|b| b.bin).collect();
                    report::block_jackknife(
                        &bins,
                        sc.particles,
                        &run::flow(sc),
                        sc.volume_fraction,
                        CONTRAST_BLOCKS,
                    )
                });
                Run {
                    summary: summary.clone(),
                    contrast,
                }
            })
            .collect();
        if runs.len() < 3 {
            complete = false;
            continue;
        }
        let sc = &spec.points[0].scenario;
        let bins = (sc.measure / sc.effective_sample_interval()).round() as usize;
        let point = check_point(name, &runs, bins, sc.measure / bins as f64, &mut rng);
        scenarios.push((name, spec.points[0].scenario.clone()));
        checks.extend(point);
    }
    let passed = complete && passes(&checks);
    let false_alarms = (!checks.is_empty()).then(|| false_alarm_rate(&checks, 1000, &mut rng));
    let markdown = markdown(&checks, &scenarios, false_alarms, complete);
    let path = out.join("errors.md");
    write_atomic(&path, markdown.as_bytes()).map_err(|reason| RunError::Output {
        path: path.display().to_string(),
        reason,
    })?;
    Ok(Validation {
        markdown,
        passed,
        complete,
        files: vec![path],
    })
}

fn markdown(
    checks: &[Check],
    scenarios: &[(&str, crate::scenario::Scenario)],
    false_alarms: Option<f64>,
    complete: bool,
) -> String {
    let mut text = String::from(
        "# Error calibration\n\nProduced by `shearbox validate errors` (shearbox VERSION). Each point is run once per seed; \
         the spread (sample standard deviation) of the runs' means is compared with the root mean \
         square of the standard errors the runs quote. `ratio` is spread over quoted error (1 when \
         the errors are right) with its 95% interval; `chi2` is the sum of the squared leave-one-out \
         z-scores, weighted to be chi-square with runs − 1 degrees of freedom for honest errors, \
         `p` its probability under the design-matched null (each run's error is itself \
         estimated, which fattens the tails of the z-scores; see docs/errors.md) and \
         `p (chi2 law)` under the textbook chi-square law. `tau` is the mean correlation time \
         the runs report, `lower bounds` the runs that marked their error as one. `20 blocks` \
         is the same comparison for errors from a jackknife over 20 fixed blocks of the same \
         runs (its p under the chi-square law).\n\n",
    )
    .replace("VERSION", env!("CARGO_PKG_VERSION"));
    let _ = writeln!(
        text,
        "Fails when a chi-square test of {} rejects at p < {CHI2_LEVEL} at any point, or when a \
         ratio pooled over the points leaves [{}, {}].\n",
        JUDGED.join(", "),
        RATIO_BAND.0,
        RATIO_BAND.1
    );
    text.push_str(
        "| point | method | N | St | warmup | measure | runs |\n|---|---|---|---|---|---|---|\n",
    );
    for (name, sc) in scenarios {
        let runs = checks
            .iter()
            .find(|c| c.point == *name)
            .map_or(0, |c| c.quoted.runs);
        let _ = writeln!(
            text,
            "| {name} | {:?} | {} | {} | {} | {} | {runs} |",
            sc.method,
            sc.particles,
            sc.stokes().map_or("–".to_string(), |s| s.to_string()),
            sc.warmup,
            sc.measure
        );
    }
    text.push_str(
        "\n| point | quantity | mean | tau | spread | quoted | ratio [95%] | chi2 / dof | p | p (chi2 law) | max abs z | lower bounds | 20 blocks: ratio, p | |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in checks {
        let q = &c.quoted;
        let contrast = c.contrast.map_or("–".to_string(), |k| {
            format!("{:.2}, {}", k.ratio, p_value(k.p_value))
        });
        let _ = writeln!(
            text,
            "| {} | {} | {} | {:.3} | {} | {} | {:.2} [{:.2}, {:.2}] | {:.1} / {} | {} | {} | {:.2} | {} | {contrast} | {} |",
            c.point,
            c.quantity,
            sig(c.mean),
            c.correlation_time,
            sig(q.spread),
            sig(q.quoted),
            q.ratio,
            q.ratio_low,
            q.ratio_high,
            q.chi2,
            q.runs - 1,
            p_value(c.p_design),
            p_value(q.p_value),
            q.max_z,
            c.lower_bounds,
            if c.rejects() {
                "**rejects**"
            } else if JUDGED.contains(&c.quantity) {
                "ok"
            } else {
                "(not judged)"
            }
        );
    }
    text.push_str(
        "\nPooled over the points:\n\n| quantity | ratio [95%] | in band |\n|---|---|---|\n",
    );
    for p in pooled(checks) {
        let _ = writeln!(
            text,
            "| {} | {:.3} [{:.3}, {:.3}] | {} |",
            p.quantity,
            p.ratio,
            p.low,
            p.high,
            if p.within() { "yes" } else { "**no**" }
        );
    }
    if let Some(rate) = false_alarms {
        let _ = writeln!(
            text,
            "\nFalse-alarm rate: {:.1}% of 1000 synthetic calibrations with this design (the same \
             runs per point, bins per run and correlation times, each quantity an independent \
             Gaussian AR(1) series, errors by the same estimator) fail the rule; its {} chi-square \
             tests at the {CHI2_LEVEL} level alone account for about {:.0}%.",
            100.0 * rate,
            JUDGED.len() * scenarios.len(),
            100.0 * (1.0 - (1.0 - CHI2_LEVEL).powi((JUDGED.len() * scenarios.len()) as i32))
        );
    }
    let verdict = if !complete {
        "**Incomplete**: rerun the same command to finish."
    } else if passes(checks) {
        "**Passed.**"
    } else {
        "**Failed.**"
    };
    let _ = writeln!(text, "\n{verdict}");
    text
}

fn p_value(p: f64) -> String {
    if p < 1e-4 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

#[cfg(test)]
mod tests;
