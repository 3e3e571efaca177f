//! Driving one MD run from a scenario to its result files (issue 2, items 7–9).
//!
//! Owns the run protocol: build the system (box from `particles` and `volume_fraction`, cells,
//! initial state), warm up, measure in bins, optionally audit overlaps, show progress, stop
//! cleanly on request, and reduce and write the results. A run stopped early still writes a
//! summary of what it measured, marked `partial`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::json;

use crate::audit;
use crate::boundary::SlidingBrick;
use crate::cells::Grid;
use crate::init::{self, InitError};
use crate::md::{Record, Setup, Simulation};
use crate::observe::Bin;
use crate::report::{self, TIMESERIES_HEADER, estimate, matrix};
use crate::scenario::Scenario;
use crate::stats;
use crate::trajectory::{Drag, Flow};

/// Particle radius: the unit of length.
pub const RADIUS: f64 = 1.0;
/// Overlap deeper than this (in radii) stops an audited run.
pub const OVERLAP_TOLERANCE: f64 = 1e-9;
/// Cell width in mean interparticle spacings (never below a diameter). Measured at phi = 0.01,
/// St = 10, N = 10^4: 1.0 -> 1.6e4, 0.7 -> 3.3e4, 0.5 -> 3.4e4 collisions/s; narrower cells
/// trade fewer candidate pairs for more transits.
const CELL_WIDTH_PER_SPACING: f64 = 0.7;
/// Events between whole-system audits under `--check` (pairs are audited at every collision).
const AUDIT_EVERY: u64 = 20_000;

/// What can stop a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The initial state cannot be made.
    #[error(transparent)]
    Init(#[from] InitError),
    /// The output folder cannot be written.
    #[error("cannot write to output folder {path}: {reason}; choose another --out")]
    Output {
        /// Folder.
        path: String,
        /// OS reason.
        reason: std::io::Error,
    },
    /// The overlap audit found interpenetrating spheres: an engine defect, not a user error.
    #[error("overlap audit failed at event {event}, t = {time}: {overlap}")]
    Overlap {
        /// Event count.
        event: u64,
        /// Time.
        time: f64,
        /// What was found.
        overlap: audit::Overlap,
    },
}

impl RunError {
    /// Whether the user can fix this (exit code 2) rather than an internal failure (exit code 1).
    pub fn is_user_error(&self) -> bool {
        !matches!(self, RunError::Overlap { .. })
    }
}

/// How a run is driven.
#[derive(Debug, Clone, Default)]
pub struct Control {
    /// Audit with parry after every collision and every `AUDIT_EVERY` events.
    pub check: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Set from outside (Ctrl-C) to stop after the current event.
    pub stop: Arc<AtomicBool>,
}

/// Flow, box and cell grid of a scenario.
pub fn setup(sc: &Scenario) -> Setup {
    let sigma = 2.0 * RADIUS;
    let n = sc.particles as f64;
    let side = (n * 4.0 / 3.0 * std::f64::consts::PI * RADIUS.powi(3) / sc.volume_fraction).cbrt();
    let spacing = side / n.cbrt();
    let k = Grid::cells_for(side, sigma, CELL_WIDTH_PER_SPACING * spacing);
    Setup {
        flow: Flow {
            shear: sc.shear_rate,
            drag: match sc.drag_time {
                Some(tau) => Drag::Linear { tau },
                None => Drag::None,
            },
        },
        bx: SlidingBrick::cube(side, sc.shear_rate),
        sigma,
        restitution: sc.restitution,
        cells: [k; 3],
    }
}

/// The scenario's initial system.
pub fn build(sc: &Scenario) -> Result<Simulation, RunError> {
    let s = setup(sc);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(sc.seed);
    let r = init::positions(sc.particles, s.sigma, &s.bx, &mut rng)?;
    let c = init::velocities(sc.particles, sc.initial_temperature, &mut rng);
    Ok(Simulation::new(s, r.into_iter().zip(c).collect(), 0.0))
}

/// Everything a finished (or stopped) run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// `summary.json` content.
    pub summary: serde_json::Value,
    /// `timeseries.csv` content.
    pub timeseries: String,
}

/// Check that `dir` can take the result files before any work is done.
pub fn prepare_output(dir: &Path) -> Result<(), RunError> {
    let fail = |reason| RunError::Output {
        path: dir.display().to_string(),
        reason,
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(".shearbox-write-test");
    std::fs::write(&probe, b"").map_err(fail)?;
    std::fs::remove_file(&probe).map_err(fail)
}

/// Write an outcome's files into `dir` (each atomically).
pub fn write_outcome(dir: &Path, out: &Outcome) -> Result<Vec<PathBuf>, RunError> {
    let fail = |reason| RunError::Output {
        path: dir.display().to_string(),
        reason,
    };
    let summary = dir.join("summary.json");
    let series = dir.join("timeseries.csv");
    let text = serde_json::to_string_pretty(&out.summary).expect("summary is plain JSON");
    report::write_atomic(&summary, text.as_bytes()).map_err(fail)?;
    report::write_atomic(&series, out.timeseries.as_bytes()).map_err(fail)?;
    Ok(vec![summary, series])
}

/// Run a scenario to completion (or until `control.stop`).
pub fn execute(sc: &Scenario, control: &Control) -> Result<Outcome, RunError> {
    let started = Instant::now();
    let mut sim = build(sc)?;
    let interval = sc.effective_sample_interval();
    let total = sc.warmup + sc.measure;
    let bar = control.progress.then(|| progress_bar(total));
    let mut bins: Vec<(bool, Bin)> = Vec::new();
    let mut partial = false;
    let mut t = 0.0;
    let mut audited = 0u64;
    if control.check {
        audit_all(&sim)?;
    }
    while t < total && !partial {
        // Bin edges fall on the warm-up end exactly, so no bin straddles it.
        let edge = if t < sc.warmup {
            (t + interval).min(sc.warmup)
        } else {
            (t + interval).min(total)
        };
        let keep_going = |s: &Simulation| {
            if let Some(b) = &bar {
                b.set_position((s.now() * 1000.0) as u64);
                let rate = s.counters().collisions as f64 / started.elapsed().as_secs_f64();
                b.set_message(format!(
                    "t = {:.2} of {total}, {rate:.3e} collisions/s",
                    s.now()
                ));
            }
            let under_limit = sc.max_events.is_none_or(|m| s.counters().events < m);
            under_limit && !control.stop.load(Ordering::Relaxed)
        };
        let completed = if control.check {
            run_audited(&mut sim, edge, &mut audited, keep_going)?
        } else {
            sim.run_until(edge, keep_going)
        };
        partial = !completed;
        let in_warmup = t < sc.warmup;
        let bin = sim.close_bin();
        if bin.duration() > 0.0 {
            bins.push((in_warmup, bin));
        }
        t = sim.now();
    }
    if control.check {
        audit_all(&sim)?;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(outcome(
        sc,
        &sim,
        &bins,
        partial,
        started.elapsed().as_secs_f64(),
    ))
}

/// Progress in simulated time (thousandths of a time unit, so short runs still move the bar).
fn progress_bar(total: f64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new((total * 1000.0) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {msg}, ETA {eta}",
        )
        .expect("valid template"),
    );
    bar
}

/// Like [`Simulation::run_until`], with a parry audit of every collision pair and periodic
/// whole-system audits.
fn run_audited(
    sim: &mut Simulation,
    t_end: f64,
    audited: &mut u64,
    mut keep_going: impl FnMut(&Simulation) -> bool,
) -> Result<bool, RunError> {
    while let Some(next) = sim.next_time() {
        if next > t_end {
            break;
        }
        if let Some(Record::Collision { t, i, j }) = sim.step() {
            let bx = sim.setup().bx;
            let (ri, rj) = (sim.state_at(i, t).0, sim.state_at(j, t).0);
            audit::check_pair(
                i,
                j,
                &ri,
                &rj,
                &bx.l,
                bx.offset(t),
                RADIUS,
                OVERLAP_TOLERANCE,
            )
            .map_err(overlap_at(sim))?;
        }
        *audited += 1;
        if *audited % AUDIT_EVERY == 0 {
            audit_all(sim)?;
            if !keep_going(sim) {
                return Ok(false);
            }
        }
    }
    Ok(sim.run_until(t_end, keep_going))
}

fn audit_all(sim: &Simulation) -> Result<(), RunError> {
    let bx = sim.setup().bx;
    let t = sim.now();
    audit::check_all(
        &sim.positions(),
        &bx.l,
        bx.offset(t),
        RADIUS,
        OVERLAP_TOLERANCE,
    )
    .map_err(overlap_at(sim))
}

/// Wrap an overlap found now into the error that stops the run.
fn overlap_at(sim: &Simulation) -> impl FnOnce(audit::Overlap) -> RunError {
    let (event, time) = (sim.counters().events, sim.now());
    move |overlap| RunError::Overlap {
        event,
        time,
        overlap,
    }
}

/// Peak resident memory of this process, from `/proc/self/status` (Linux), in bytes.
pub fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        json!(x)
    } else {
        serde_json::Value::Null
    }
}

fn outcome(
    sc: &Scenario,
    sim: &Simulation,
    bins: &[(bool, Bin)],
    partial: bool,
    wall: f64,
) -> Outcome {
    let n = sc.particles;
    let flow = sim.setup().flow;
    let measured: Vec<Bin> = bins.iter().filter(|b| !b.0).map(|b| b.1).collect();
    let counters = sim.counters();
    let peak = peak_memory();
    let mut summary = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "seed": sc.seed,
        "scenario": sc,
        "partial": partial,
        "stokes": sc.stokes(),
        "events": counters.events,
        "collisions": counters.collisions,
        "counters": counters,
        "wall_seconds": wall,
        "events_per_second": counters.events as f64 / wall,
        "collisions_per_second": counters.collisions as f64 / wall,
        "simulated_time": sim.now(),
        "warmup_used": sc.warmup.min(sim.now()),
        "measured_time": measured.iter().map(Bin::duration).sum::<f64>(),
        "box_side": sim.setup().bx.l.x,
        "cells_per_side": sim.setup().cells[0],
        "peak_memory_bytes": peak,
        "state_bytes_per_particle": sim.state_bytes() as f64 / n as f64,
        "peak_memory_per_particle": peak.map(|m| m as f64 / n as f64),
    });
    if !measured.is_empty() {
        let est = estimate(&measured, n, &flow, sc.volume_fraction, sc.blocks);
        let get = |name: &str| {
            est.scalars
                .iter()
                .find(|s| s.0 == name)
                .expect("known scalar")
                .1
        };
        let temps: Vec<f64> = measured
            .iter()
            .map(|b| report::Moments::of(&[b], n, &flow).temperature())
            .collect();
        let steady = stats::is_steady(&temps);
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
            "stress_stderr": matrix(&est.stress_stderr).map(|r| r.map(finite_or_null)),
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
            "blocks": est.blocks,
        });
        if let (Some(a), Some(b)) = (summary.as_object_mut(), extra.as_object()) {
            a.extend(b.clone());
        }
    }
    let mut timeseries = String::from(TIMESERIES_HEADER);
    for (warm, b) in bins {
        timeseries.push_str(&report::timeseries_row(
            if *warm { "warmup" } else { "measure" },
            b,
            n,
            &flow,
        ));
    }
    Outcome {
        summary,
        timeseries,
    }
}
