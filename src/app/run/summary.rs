//! Reducing measured runs to `summary.json` and `timeseries.csv` (docs/physics.md §5).
//!
//! Owns the one place where bins become the numbers a user reads. Several independent runs of
//! the same scenario (replicas with different seeds) reduce together: each replica's bins are one
//! time series of the error analysis, the replicas independent of each other, and their counters
//! add.

use serde_json::json;

use super::Measurement;
use crate::dsmc;
use crate::md::{Counters, Setup};
use crate::measure::marginal::Marginals;
use crate::measure::observe::Bin;
use crate::measure::report::{self, Moments, TIMESERIES_HEADER, estimate, matrix};
use crate::measure::stats;
use crate::physics::trajectory::Flow;
use crate::scenario::{Method, Scenario};

/// Everything a finished (or stopped) run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// `summary.json` content.
    pub summary: serde_json::Value,
    /// `timeseries.csv` content.
    pub timeseries: String,
    /// `distribution.csv` content, where velocities were sampled.
    pub distribution: Option<String>,
}

impl Outcome {
    /// Whether a run stopped by itself because it could not go on (a stall or a pile-up; not
    /// `max_events`, which the user asked for).
    pub fn stopped_by_itself(&self) -> bool {
        matches!(
            self.summary["stopped_by"].as_str(),
            Some("stalled" | "pile_up")
        )
    }

    /// Whether the run stopped before the scenario's end.
    pub fn partial(&self) -> bool {
        self.summary["partial"] == true
    }

    /// What a run tells its user: each warning (a long DSMC step, a majorant violation, a drift
    /// between the halves of the measurement) as `warning: ...`, then, always last, the result
    /// line: the temperature, the collisions and the rate.
    pub fn report_lines(&self) -> Vec<String> {
        let s = &self.summary;
        let mut lines: Vec<String> = s["warnings"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|w| format!("warning: {}", w.as_str().unwrap_or_default()))
            .collect();
        if s["steady"] == false {
            lines.push(format!(
                "warning: the temperature differs between the two halves of the measurement (steady = false, warmup = {}); lengthen warmup or measure",
                s["warmup_used"]
            ));
        }
        let early = if s["partial"] == true {
            "stopped early (partial): "
        } else {
            ""
        };
        lines.push(format!(
            "{early}T = {} ± {}, collisions = {}, {:.3e} collisions/s",
            s["temperature"],
            s["temperature_stderr"],
            s["collisions"],
            s["collisions_per_second"].as_f64().unwrap_or(0.0),
        ));
        lines
    }
}

/// The shortest time over which a steady state's temperature can decorrelate: half the drag
/// time under linear drag (see [`report::estimate`]); none is known otherwise (no drag, or the
/// nonlinear law, whose drag is faster for fast particles).
fn correlation_floor(sc: &Scenario) -> f64 {
    match (sc.drag_time, sc.nonlinear_drag) {
        (Some(tau), None) => tau / 2.0,
        _ => 0.0,
    }
}

/// Names of the stress components in `errors`, in [`crate::measure::observe::Sym`] order.
const COMPONENTS: [&str; 6] = ["xx", "xy", "xz", "yy", "yz", "zz"];

/// The `errors` object of a summary (each observable's correlation time, independent samples,
/// summation window and whether its error is only a lower bound), and the warning that names
/// the lower bounds and how long to measure instead.
fn error_analysis(
    est: &report::Estimates,
    replicas: &[Vec<Bin>],
) -> (serde_json::Value, Option<String>) {
    let bin = est.bin_duration;
    let shortest = replicas
        .iter()
        .map(|r| r.iter().map(Bin::duration).sum::<f64>())
        .fold(f64::INFINITY, f64::min);
    let named = est
        .scalars
        .iter()
        .map(|(name, v)| ((*name).to_string(), *v))
        .chain(
            COMPONENTS
                .iter()
                .zip(&est.stress)
                .map(|(c, v)| (format!("stress_{c}"), *v)),
        );
    let mut errors = serde_json::Map::new();
    let mut untrusted: Vec<(String, stats::Estimate)> = Vec::new();
    for (name, v) in named {
        let a = v.analysis;
        if !v.mean.is_finite() {
            continue;
        }
        let lower_bound = !a.trusted();
        errors.insert(
            name.clone(),
            json!({
                "correlation_time": finite_or_null(a.tau * bin),
                "independent_samples": finite_or_null(a.independent_samples()),
                "window": a.window as f64 * bin,
                "correlation_times_per_run": finite_or_null(a.correlation_times()),
                "lower_bound": lower_bound,
            }),
        );
        if lower_bound {
            untrusted.push((name, a));
        }
    }
    let worst = untrusted
        .iter()
        .map(|(_, a)| a)
        .max_by(|a, b| a.lengthen_by().total_cmp(&b.lengthen_by()));
    let warning = worst.map(|a| {
        let names: Vec<&str> = untrusted.iter().map(|(n, _)| n.as_str()).collect();
        let why = if a.stderr.is_nan() {
            "too few bins to estimate an error".to_string()
        } else if a.settled && a.floor > a.tau {
            format!(
                "a run holds {:.1} times the drag's energy relaxation time tau_v/2 = {}, the least its correlation time can be, where {} are needed",
                (a.correlation_times() * 10.0).floor() / 10.0,
                significant(a.floor * bin),
                stats::MIN_CORRELATION_TIMES
            )
        } else if a.settled {
            format!(
                "a run holds {:.1} correlation times (tau = {} time units) where {} are needed",
                (a.correlation_times() * 10.0).floor() / 10.0,
                significant(a.tau * bin),
                stats::MIN_CORRELATION_TIMES
            )
        } else {
            "the autocorrelation sum did not settle within half a run".to_string()
        };
        format!(
            "the errors of {} are lower bounds: {why}; measure at least {} time units per run (now {})",
            names.join(", "),
            significant(round_up(shortest * a.lengthen_by())),
            significant(shortest)
        )
    });
    (serde_json::Value::Object(errors), warning)
}

/// `x` to three significant figures, without an exponent for everyday magnitudes.
fn significant(x: f64) -> String {
    let digits = (2 - x.abs().log10().floor() as i32).clamp(0, 12) as usize;
    format!("{x:.digits$}")
}

/// `x` rounded up to two significant figures (a measurement time to suggest).
fn round_up(x: f64) -> f64 {
    let unit = 10f64.powi(x.abs().log10().floor() as i32 - 1);
    (x / unit).ceil() * unit
}

/// Largest departure of the energy balance (dissipation over shear work) from 1 that a steady
/// sheared state is taken to show when it is also beyond three standard errors, and the
/// departure that no state near a steady one shows whatever its error.
const BALANCE_TOLERANCE: (f64, f64) = (0.2, 10.0);

/// The warning of a sheared run whose dissipation and shear work do not balance: a drifting
/// state, or a shear too weak against the noise for its stresses (and the viscosity, N1 and N2
/// made from them) to mean anything.
fn unbalanced(balance: report::Value) -> Option<String> {
    let off = (balance.mean - 1.0).abs();
    let (significant, absurd) = BALANCE_TOLERANCE;
    let off = off > significant.max(3.0 * balance.stderr) || off > absurd;
    (balance.mean.is_finite() && off).then(|| {
        let error = if balance.stderr.is_finite() {
            format!(" ± {:.1e}", balance.stderr)
        } else {
            " (no error estimate)".into()
        };
        format!(
            "energy_balance = {:.3e}{error}, where a steady state has 1: dissipation and shear work do not balance over the measurement, so the state drifts or the shear is too weak for its stresses to be measured; lengthen warmup and measure, or raise shear_rate",
            balance.mean
        )
    })
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        json!(x)
    } else {
        serde_json::Value::Null
    }
}

/// Reduce `runs` of MD scenario `sc` (built with `setup`). With more than one run, `seeds` in
/// the summary lists each run's seed and the time series holds every run's bins in turn.
pub fn summarize(sc: &Scenario, setup: &Setup, runs: &[Measurement]) -> Outcome {
    let geometry = json!({
        "box_side": setup.bx.l.x,
        "cells_per_side": setup.cells[0],
    });
    reduce(sc, &setup.flow, geometry, runs)
}

/// Reduce `runs` of DSMC scenario `sc`, as [`summarize`] does for MD, adding the DSMC counts.
pub(super) fn summarize_dsmc(sc: &Scenario, runs: &[Measurement]) -> Outcome {
    let mut counters = dsmc::Counters::default();
    for c in runs.iter().filter_map(|r| r.dsmc.as_ref()) {
        counters.add(c);
    }
    let wall: f64 = runs.iter().map(|r| r.wall_seconds).sum();
    let extra = json!({
        "dsmc": counters,
        "candidates_per_second": counters.candidates as f64 / wall,
        "collision_rate_factor": super::dsmc_params(sc).chi,
    });
    reduce(sc, &super::flow(sc), extra, runs)
}

/// The reduction shared by both methods; `extra` holds the method's own keys.
fn reduce(sc: &Scenario, flow: &Flow, extra: serde_json::Value, runs: &[Measurement]) -> Outcome {
    let n = sc.particles;
    let flow = *flow;
    // A replica stopped before its measurement began has nothing to add to the error analysis.
    let replicas: Vec<Vec<Bin>> = runs
        .iter()
        .map(|r| r.bins.iter().filter(|b| !b.warmup).map(|b| b.bin).collect())
        .filter(|bins: &Vec<Bin>| !bins.is_empty())
        .collect();
    let measured: Vec<Bin> = replicas.iter().flatten().copied().collect();
    let mut counters = Counters::default();
    for r in runs {
        counters.add(&r.counters);
    }
    let wall: f64 = runs.iter().map(|r| r.wall_seconds).sum();
    let peak = super::peak_memory();
    let state_bytes = runs.iter().map(|r| r.state_bytes).max().unwrap_or(0);
    // Sums start at +0.0: an empty `f64` sum is -0.0, which a summary would print as such.
    let mut summary = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "seed": sc.seed,
        "scenario": sc,
        "partial": runs.iter().any(|r| r.partial),
        "stopped_by": runs.iter().find_map(|r| r.stopped_by),
        "stokes": sc.stokes(),
        "events": counters.events,
        "collisions": counters.collisions,
        "counters": counters,
        "wall_seconds": wall,
        "events_per_second": counters.events as f64 / wall,
        "collisions_per_second": counters.collisions as f64 / wall,
        "simulated_time": runs.iter().map(|r| r.end - r.start).fold(0.0, |a, b| a + b),
        "warmup_used": runs.iter().map(|r| sc.warmup.min(r.end - r.start)).fold(f64::INFINITY, f64::min),
        "measured_time": measured.iter().map(Bin::duration).fold(0.0, |a, b| a + b),
        "peak_memory_bytes": peak,
        "state_bytes_per_particle": state_bytes as f64 / n as f64,
        "peak_memory_per_particle": peak.map(|m| m as f64 / n as f64),
    });
    let mut warnings: Vec<String> = runs.iter().flat_map(|r| r.warnings.clone()).collect();
    warnings.dedup();
    if let (Some(a), Some(b)) = (summary.as_object_mut(), extra.as_object()) {
        a.extend(b.clone());
    }
    if runs.len() > 1 {
        summary["replicas"] = json!(runs.len());
        summary["seeds"] = json!(runs.iter().map(|r| r.seed).collect::<Vec<_>>());
    }
    if !measured.is_empty() {
        let refs: Vec<&[Bin]> = replicas.iter().map(Vec::as_slice).collect();
        let est = estimate(&refs, n, &flow, sc.volume_fraction, correlation_floor(sc));
        let get = |name: &str| {
            est.scalars
                .iter()
                .find(|s| s.0 == name)
                .expect("known scalar")
                .1
        };
        // Drift is judged within each replica: replicas differ by noise, not by drift.
        let steady = runs.iter().all(|r| {
            let temps: Vec<f64> = r
                .bins
                .iter()
                .filter(|b| !b.warmup)
                .map(|b| Moments::of(&[&b.bin], n, &flow).temperature())
                .collect();
            temps.is_empty() || stats::is_steady(&temps)
        });
        let residual: f64 = measured.iter().map(|b| b.energy_residual(&flow)).sum();
        let scale: f64 = measured
            .iter()
            .map(|b| {
                b.shear_work(&flow).abs()
                    + b.dissipation(&flow)
                    + (b.energy_end - b.energy_start).abs()
            })
            .sum();
        let t = get("temperature");
        let state = match (flow.shear, sc.drag_time) {
            (0.0, _) => "equilibrium",
            (_, Some(tau)) if get("collision_rate").mean * tau < 1.0 => "quenched",
            _ => "ignited",
        };
        let extra = json!({
            "temperature": t.mean,
            "temperature_stderr": t.stderr,
            "stress": matrix(&est.all.total()),
            "stress_kinetic": matrix(&est.all.kinetic),
            "stress_collisional": matrix(&est.all.collisional),
            "stress_stderr": matrix(&est.stress.map(|v| v.stderr)).map(|r| r.map(finite_or_null)),
            "stress_kinetic_stderr": matrix(&est.kinetic.map(|v| v.stderr)).map(|r| r.map(finite_or_null)),
            "pressure": get("pressure").mean,
            "compressibility": get("compressibility").mean,
            "compressibility_stderr": get("compressibility").stderr,
            "collision_rate": get("collision_rate").mean,
            "collision_rate_stderr": get("collision_rate").stderr,
            "viscosity_ratio": finite_or_null(get("viscosity_ratio").mean),
            "viscosity_ratio_stderr": finite_or_null(get("viscosity_ratio").stderr),
            "n1": finite_or_null(get("n1").mean),
            "n1_stderr": finite_or_null(get("n1").stderr),
            "n2": finite_or_null(get("n2").mean),
            "n2_stderr": finite_or_null(get("n2").stderr),
            "energy_balance": finite_or_null(get("energy_balance").mean),
            "energy_balance_stderr": finite_or_null(get("energy_balance").stderr),
            "energy_identity_residual": if scale > 0.0 { residual / scale } else { 0.0 },
            "steady": steady,
            "state": state,
        });
        let (errors, lower_bounds) = error_analysis(&est, &replicas);
        summary["errors"] = errors;
        warnings.extend(lower_bounds);
        warnings.extend(unbalanced(get("energy_balance")));
        if let (Some(a), Some(b)) = (summary.as_object_mut(), extra.as_object()) {
            a.extend(b.clone());
        }
    }
    summary["warnings"] = json!(warnings);
    let mut timeseries = String::from(TIMESERIES_HEADER);
    for b in runs.iter().flat_map(|r| &r.bins) {
        timeseries.push_str(&report::timeseries_row(
            if b.warmup { "warmup" } else { "measure" },
            &b.bin,
            n,
            &flow,
        ));
    }
    // A run ended by its ignition measured the quenched state and then the jump; its velocity
    // samples are left out, so the distribution is that of runs which stayed quenched.
    let mut marginals: Option<Marginals> = None;
    let stayed: Vec<&Measurement> = runs.iter().filter(|r| r.ignited_at.is_none()).collect();
    for m in stayed.iter().filter_map(|r| r.marginals.as_ref()) {
        match &mut marginals {
            None => marginals = Some(m.clone()),
            // Replicas of one scenario share its bins.
            Some(all) => all.merge(m).expect("replicas of one scenario share bins"),
        }
    }
    if let Some(m) = &marginals {
        summary["distribution"] = m.tails();
        summary["distribution"]["runs"] = json!(stayed.len());
    }
    let ignited: Vec<f64> = runs.iter().filter_map(|r| r.ignited_at).collect();
    if !ignited.is_empty() {
        summary["ignited_at"] = json!(ignited);
        summary["state"] = json!("ignited");
    }
    Outcome {
        summary,
        timeseries,
        distribution: marginals.map(|m| m.csv()),
    }
}

/// Reduce runs of a scenario of either method.
pub fn summarize_any(sc: &Scenario, runs: &[Measurement]) -> Outcome {
    match sc.method {
        Method::MD => summarize(sc, &super::setup(sc), runs),
        Method::DSMC => summarize_dsmc(sc, runs),
    }
}
