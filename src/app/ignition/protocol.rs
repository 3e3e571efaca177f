//! Running the critical-point protocol in one process: first-passage ensembles on the grid and
//! bisections of the brackets, stage by stage ([`super::plan`], every run of a stage in
//! parallel), and the result tables.
//!
//! The criterion, for observation time `t_obs` and particle number `N`:
//! - upper critical point `phi_c(St)`: the volume fraction at which half of the runs from rest
//!   have ignited by `t_obs` (the median ignition time equals `t_obs`). The grid is scanned
//!   upwards for the first point where at least half have ignited; the bracket it closes with the
//!   point below is halved `bisection_steps` times in `ln phi`;
//! - lower critical point `St_c1(phi)`: the Stokes number below which at least half of the runs
//!   from a large variance have quenched by `t_obs`, bisected in `St` the same way.
//!
//! Output folder:
//! - `runs.csv`: every run (case, parameters, seed, passage time or empty, time watched, and
//!   the mean temperature and median `max |C|` of the state it sat in before, [`super::Settled`]);
//! - `ensembles.csv`: per ensemble, the quartiles of the passage time (censored runs count as
//!   later than any) and the fraction crossed by each observation time;
//! - `critical.csv`: each critical point with its final bracket (empty where the grid does
//!   not bracket it, with the reason);
//! - `critical.json`: the protocol text, version, wall time, thread count, and whether the
//!   protocol was stopped early (then the tables hold what was finished).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde_json::json;

use super::plan::{self, Key};
use super::spec::{Spec, SpecError};
use super::{Direction, Passage, first_passage};
use crate::app::run::RunError;
use crate::io::output::write_atomic;
use crate::scenario::Scenario;

/// How the protocol is driven.
#[derive(Debug, Clone, Default)]
pub struct Control {
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Show a progress bar.
    pub progress: bool,
    /// Set from outside (Ctrl-C): the running ensemble is dropped, finished ones are written.
    pub stop: Arc<AtomicBool>,
}

/// Why the protocol failed.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The protocol file.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A run.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The output folder belongs to another protocol or another split.
    #[error("{0}")]
    Claimed(String),
    /// The output folder.
    #[error("cannot write {path}: {reason}; choose another --out")]
    Output {
        /// File.
        path: String,
        /// OS reason.
        reason: std::io::Error,
    },
}

impl ProtocolError {
    /// Whether the user can fix this (exit code 2) rather than an internal failure (1).
    pub fn is_user_error(&self) -> bool {
        match self {
            ProtocolError::Run(e) => e.is_user_error(),
            _ => true,
        }
    }
}

/// The first passages of one set of seeds at one parameter point.
#[derive(Debug, Clone, PartialEq)]
pub struct Ensemble {
    /// Ignition or quenching.
    pub dir: Direction,
    /// Stokes number.
    pub stokes: f64,
    /// Volume fraction.
    pub volume_fraction: f64,
    /// Particles.
    pub particles: usize,
    /// The temperature threshold used.
    pub level: f64,
    /// How long runs that had not crossed were watched.
    pub watched: f64,
    /// One per seed.
    pub passages: Vec<Passage>,
}

impl Ensemble {
    /// Fraction of runs that crossed by time `t`; `None` past the time they were watched.
    pub fn fraction_by(&self, t: f64) -> Option<f64> {
        if t > self.watched {
            return None;
        }
        let n = self
            .passages
            .iter()
            .filter(|p| p.time.is_some_and(|x| x <= t))
            .count();
        Some(n as f64 / self.passages.len() as f64)
    }

    /// The `q`-quantile of the passage time (the lower of the two middle runs for an even
    /// count's median), `None` if it falls among runs that had not crossed when watching ended.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        let mut t: Vec<f64> = self
            .passages
            .iter()
            .map(|p| p.time.unwrap_or(f64::INFINITY))
            .collect();
        t.sort_by(f64::total_cmp);
        let k = ((q * t.len() as f64).ceil() as usize).clamp(1, t.len()) - 1;
        Some(t[k]).filter(|x| x.is_finite())
    }
}

/// One critical point: at `fixed` (St for ignition, phi for quenching), with `particles`, for
/// `observation_time`.
#[derive(Debug, Clone, PartialEq)]
pub struct Critical {
    /// Which critical point.
    pub dir: Direction,
    /// The fixed parameter.
    pub fixed: f64,
    /// Particles.
    pub particles: usize,
    /// Observation time of the criterion.
    pub observation_time: f64,
    /// The final bracket `(below, above)` of the critical value, if the grid bracketed it.
    pub bracket: Option<(f64, f64)>,
    /// Why there is no bracket.
    pub note: &'static str,
}

impl Critical {
    /// The critical value: the bracket's geometric mean for `phi`, its midpoint for `St`.
    pub fn value(&self) -> Option<f64> {
        self.bracket.map(|(a, b)| match self.dir {
            Direction::Up => (a * b).sqrt(),
            Direction::Down => 0.5 * (a + b),
        })
    }

    /// `(St, phi)` of the critical point.
    pub fn point(&self) -> Option<(f64, f64)> {
        self.value().map(|v| match self.dir {
            Direction::Up => (self.fixed, v),
            Direction::Down => (v, self.fixed),
        })
    }
}

/// What the protocol produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Every ensemble run, in the order run.
    pub ensembles: Vec<Ensemble>,
    /// The critical points.
    pub critical: Vec<Critical>,
    /// Stopped before the end.
    pub partial: bool,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// Threads used.
    pub threads: usize,
}

/// Run the protocol stage by stage ([`super::plan`]) and write its tables into `out` (also when
/// stopped early: then the finished stages).
pub fn run(
    spec: &Spec,
    out: &Path,
    control: &Control,
) -> Result<(Outcome, Vec<PathBuf>), ProtocolError> {
    let started = Instant::now();
    let (threads, pool) = crate::app::pool::pool(control.threads);
    std::fs::create_dir_all(out).map_err(|reason| ProtocolError::Output {
        path: out.display().to_string(),
        reason,
    })?;
    let bar = control.progress.then(|| {
        let b = indicatif::ProgressBar::new(plan::most_runs(spec) as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/~{len} runs, {per_sec}, ETA {eta}, {msg}",
            )
            .expect("valid template"),
        );
        b
    });
    let done = AtomicUsize::new(0);
    let mut known: Vec<Ensemble> = Vec::new();
    let mut partial = false;
    let mut stage = 0;
    let critical = loop {
        let next = plan::plan(spec, &known);
        if next.needed.is_empty() {
            break next.critical;
        }
        if let Some(b) = &bar {
            b.set_message(format!("stage {stage}: {} ensembles", next.needed.len()));
        }
        let found = pool.install(|| {
            run_stage(spec, &next.needed, &control.stop, |_| {
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Some(b) = &bar {
                    b.set_position(d as u64);
                }
            })
        })?;
        match found {
            Some(ensembles) => known.extend(ensembles),
            None => {
                partial = true;
                break next.critical;
            }
        }
        stage += 1;
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let outcome = Outcome {
        ensembles: known,
        critical,
        partial,
        wall_seconds: started.elapsed().as_secs_f64(),
        threads,
    };
    let files = write(spec, &outcome, out)?;
    Ok((outcome, files))
}

/// The scenario of run `seed` of ensemble `key`, and the threshold it is judged by.
pub fn scenario(spec: &Spec, key: &Key, seed: u64) -> Result<(Scenario, f64), ProtocolError> {
    let sc = spec.run(
        key.dir,
        key.stokes,
        key.volume_fraction,
        key.particles,
        seed,
        key.watch,
    )?;
    let level = sc
        .ignition_threshold()
        .expect("validated: sheared, with drag");
    Ok((sc, level))
}

/// Run one run of ensemble `key`; `None` if stopped.
pub fn run_one(
    spec: &Spec,
    key: &Key,
    seed: u64,
    stop: &AtomicBool,
) -> Result<Option<Passage>, ProtocolError> {
    let (sc, level) = scenario(spec, key, seed)?;
    Ok(first_passage(
        &sc,
        level,
        key.dir,
        spec.sample_interval,
        key.watch,
        stop,
    )?)
}

/// Every run of the ensembles `keys`, in parallel on the current pool; `None` if stopped.
/// `each` is called as each run ends.
fn run_stage(
    spec: &Spec,
    keys: &[Key],
    stop: &AtomicBool,
    each: impl Fn(&Passage) + Sync,
) -> Result<Option<Vec<Ensemble>>, ProtocolError> {
    let runs: Vec<(usize, u64)> = keys
        .iter()
        .enumerate()
        .flat_map(|(i, k)| (0..k.seeds).map(move |s| (i, s)))
        .collect();
    let passages: Vec<Option<Passage>> = runs
        .par_iter()
        .map(|&(i, s)| {
            let p = run_one(spec, &keys[i], s, stop)?;
            if let Some(p) = &p {
                each(p);
            }
            Ok(p)
        })
        .collect::<Result<_, ProtocolError>>()?;
    let Some(passages) = passages.into_iter().collect::<Option<Vec<_>>>() else {
        return Ok(None);
    };
    let mut passages = passages.into_iter();
    keys.iter()
        .map(|k| {
            let runs: Vec<Passage> = passages.by_ref().take(k.seeds as usize).collect();
            ensemble(spec, k, runs)
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// The ensemble of `key` from its runs, in seed order.
pub fn ensemble(spec: &Spec, key: &Key, passages: Vec<Passage>) -> Result<Ensemble, ProtocolError> {
    let (_, level) = scenario(spec, key, 0)?;
    Ok(Ensemble {
        dir: key.dir,
        stokes: key.stokes,
        volume_fraction: key.volume_fraction,
        particles: key.particles,
        level,
        watched: key.watch,
        passages,
    })
}

fn name(dir: Direction) -> &'static str {
    match dir {
        Direction::Up => "ignition",
        Direction::Down => "quenching",
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v}"))
}

/// Header of `critical.csv`.
pub const CRITICAL_HEADER: &str =
    "case,fixed,particles,observation_time,stokes,volume_fraction,below,above,st3_phi,note\n";

/// Every observation time of the protocol and its cases, ascending, each once.
fn every_time(spec: &Spec) -> Vec<f64> {
    let own = spec.upper.iter().map(|u| &u.observation_times);
    let own = own.chain(spec.lower.iter().map(|l| &l.observation_times));
    let mut times: Vec<f64> = own
        .flatten()
        .chain(std::iter::once(&spec.observation_times))
        .flatten()
        .copied()
        .collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    times
}

pub(super) fn write(spec: &Spec, o: &Outcome, out: &Path) -> Result<Vec<PathBuf>, ProtocolError> {
    let mut runs = String::from(
        "case,stokes,volume_fraction,particles,threshold,seed,passage_time,observed,collisions,wall_seconds,settled_temperature,settled_max_speed\n",
    );
    let mut ensembles = String::from(
        "case,stokes,volume_fraction,particles,threshold,seeds,crossed,first_quartile,median,third_quartile",
    );
    let times = every_time(spec);
    for t in &times {
        let _ = write!(ensembles, ",crossed_by_{t}");
    }
    ensembles.push('\n');
    for e in &o.ensembles {
        let case = name(e.dir);
        for p in &e.passages {
            let _ = writeln!(
                runs,
                "{case},{},{},{},{},{},{},{},{},{},{},{}",
                e.stokes,
                e.volume_fraction,
                e.particles,
                e.level,
                p.seed,
                opt(p.time),
                p.observed,
                p.collisions,
                p.wall_seconds,
                opt(p.before.map(|b| b.temperature)),
                opt(p.before.map(|b| b.max_speed))
            );
        }
        let crossed = e.passages.iter().filter(|p| p.time.is_some()).count();
        let _ = write!(
            ensembles,
            "{case},{},{},{},{},{},{crossed},{},{},{}",
            e.stokes,
            e.volume_fraction,
            e.particles,
            e.level,
            e.passages.len(),
            opt(e.quantile(0.25)),
            opt(e.quantile(0.5)),
            opt(e.quantile(0.75))
        );
        for &t in &times {
            let _ = write!(ensembles, ",{}", opt(e.fraction_by(t)));
        }
        ensembles.push('\n');
    }
    let mut critical = String::from(CRITICAL_HEADER);
    for c in &o.critical {
        let (st, phi) = c.point().map_or((None, None), |(s, p)| (Some(s), Some(p)));
        let _ = writeln!(
            critical,
            "{},{},{},{},{},{},{},{},{},{}",
            name(c.dir),
            c.fixed,
            c.particles,
            c.observation_time,
            opt(st),
            opt(phi),
            opt(c.bracket.map(|b| b.0)),
            opt(c.bracket.map(|b| b.1)),
            opt(c.point().map(|(s, p)| s.powi(3) * p)),
            c.note
        );
    }
    let meta = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "protocol": spec.text,
        "seed": spec.scenario.seed,
        "partial": o.partial,
        "ensembles": o.ensembles.len(),
        "runs": o.ensembles.iter().map(|e| e.passages.len()).sum::<usize>(),
        "wall_seconds": o.wall_seconds,
        "threads": o.threads,
        "peak_memory_bytes": crate::app::run::peak_memory(),
    });
    let meta = serde_json::to_string_pretty(&meta).expect("plain JSON");
    let mut files = Vec::new();
    for (file, text) in [
        ("runs.csv", runs),
        ("ensembles.csv", ensembles),
        ("critical.csv", critical),
        ("critical.json", meta),
    ] {
        let path = out.join(file);
        write_atomic(&path, text.as_bytes()).map_err(|reason| ProtocolError::Output {
            path: path.display().to_string(),
            reason,
        })?;
        files.push(path);
    }
    Ok(files)
}
