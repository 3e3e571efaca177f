//! Running the critical-point protocol: first-passage ensembles on the grid, bisection of the
//! bracket each observation time's criterion finds, and the result tables.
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

use super::spec::{Spec, SpecError};
use super::{Direction, Passage, first_passage};
use crate::app::run::RunError;
use crate::io::output::write_atomic;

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

/// One case of the protocol: a fixed parameter, a grid of the other, and how the criterion
/// reads an ensemble.
struct Case<'a> {
    dir: Direction,
    /// St for ignition, phi for quenching.
    fixed: f64,
    /// phi for ignition, St for quenching, ascending.
    grid: &'a [f64],
    particles: &'a [usize],
    seeds: u64,
    /// Observation times, ascending.
    times: &'a [f64],
}

impl Case<'_> {
    /// `(St, phi)` at grid value `x`.
    fn at(&self, x: f64) -> (f64, f64) {
        match self.dir {
            Direction::Up => (self.fixed, x),
            Direction::Down => (x, self.fixed),
        }
    }

    /// Whether an ensemble lies past the critical point (upwards along the grid): at least half
    /// ignited by `t_obs`, or, going up in St from the quenching side, fewer than half quenched.
    fn past(&self, e: &Ensemble, t_obs: f64) -> bool {
        match self.dir {
            Direction::Up => e.fraction_by(t_obs) >= Some(0.5),
            Direction::Down => e.fraction_by(t_obs) < Some(0.5),
        }
    }

    /// The bisection's midpoint: geometric in phi, arithmetic in St.
    fn mid(&self, a: f64, b: f64) -> f64 {
        match self.dir {
            Direction::Up => (a * b).sqrt(),
            Direction::Down => 0.5 * (a + b),
        }
    }
}

struct Runner<'a> {
    spec: &'a Spec,
    ensembles: Vec<Ensemble>,
    done: AtomicUsize,
    stop: Arc<AtomicBool>,
    bar: Option<indicatif::ProgressBar>,
}

impl Runner<'_> {
    /// The ensemble at `(st, phi, n)`, run unless already known; `None` if stopped.
    fn ensemble(
        &mut self,
        dir: Direction,
        st: f64,
        phi: f64,
        n: usize,
        seeds: u64,
        watch: f64,
    ) -> Result<Option<&Ensemble>, ProtocolError> {
        let known = |e: &Ensemble| {
            e.dir == dir
                && e.stokes == st
                && e.volume_fraction == phi
                && e.particles == n
                && e.watched == watch
        };
        if let Some(k) = self.ensembles.iter().position(known) {
            return Ok(Some(&self.ensembles[k]));
        }
        let spec = self.spec;
        let scenarios = (0..seeds)
            .map(|k| spec.run(dir, st, phi, n, k, watch))
            .collect::<Result<Vec<_>, _>>()?;
        let level = scenarios[0]
            .ignition_threshold()
            .expect("validated: sheared, with drag");
        let passages: Vec<Option<Passage>> = scenarios
            .par_iter()
            .map(|sc| {
                let p = first_passage(sc, level, dir, spec.sample_interval, watch, &self.stop);
                let d = self.done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Some(b) = &self.bar {
                    b.set_position(d as u64);
                    b.set_message(format!("St = {st}, phi = {phi:e}, N = {n}"));
                }
                p
            })
            .collect::<Result<_, _>>()?;
        let Some(passages) = passages.into_iter().collect::<Option<Vec<_>>>() else {
            return Ok(None);
        };
        self.ensembles.push(Ensemble {
            dir,
            stokes: st,
            volume_fraction: phi,
            particles: n,
            level,
            watched: watch,
            passages,
        });
        Ok(self.ensembles.last())
    }

    /// The critical point of `case` with `n` particles for observation time `t_obs`; `None` if
    /// stopped.
    fn locate(
        &mut self,
        case: &Case<'_>,
        n: usize,
        t_obs: f64,
    ) -> Result<Option<Critical>, ProtocolError> {
        let (dir, seeds, grid) = (case.dir, case.seeds, case.grid);
        let watch = super::spec::watch(case.times);
        let mut first_past = None;
        for (k, &x) in grid.iter().enumerate() {
            let (st, phi) = case.at(x);
            let Some(e) = self.ensemble(dir, st, phi, n, seeds, watch)? else {
                return Ok(None);
            };
            if case.past(e, t_obs) {
                first_past = Some(k);
                break;
            }
        }
        let make = |bracket, note| Critical {
            dir,
            fixed: case.fixed,
            particles: n,
            observation_time: t_obs,
            bracket,
            note,
        };
        let k = match first_past {
            None => return Ok(Some(make(None, "beyond the grid's last value"))),
            Some(0) => return Ok(Some(make(None, "before the grid's first value"))),
            Some(k) => k,
        };
        let (mut lo, mut hi) = (grid[k - 1], grid[k]);
        for _ in 0..self.spec.bisection_steps {
            let m = case.mid(lo, hi);
            let (st, phi) = case.at(m);
            let Some(e) = self.ensemble(dir, st, phi, n, seeds, watch)? else {
                return Ok(None);
            };
            if case.past(e, t_obs) {
                hi = m;
            } else {
                lo = m;
            }
        }
        Ok(Some(make(Some((lo, hi)), "")))
    }
}

/// Run the protocol and write its tables into `out` (also when stopped early).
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
    let cases: Vec<Case<'_>> = spec
        .upper
        .iter()
        .map(|u| Case {
            dir: Direction::Up,
            fixed: u.stokes,
            grid: &u.volume_fractions,
            particles: &u.particles,
            seeds: u.seeds.unwrap_or(spec.seeds),
            times: spec.times(&u.observation_times),
        })
        .chain(spec.lower.iter().map(|l| Case {
            dir: Direction::Down,
            fixed: l.volume_fraction,
            grid: &l.stokes,
            particles: &l.particles,
            seeds: l.seeds.unwrap_or(spec.seeds),
            times: spec.times(&l.observation_times),
        }))
        .collect();
    // At most the whole grid and every bisection, per case and particle number.
    let estimate: usize = cases
        .iter()
        .map(|c| {
            let ensembles = c.grid.len() + c.times.len() * spec.bisection_steps;
            c.particles.len() * ensembles * c.seeds as usize
        })
        .sum();
    let bar = control.progress.then(|| {
        let b = indicatif::ProgressBar::new(estimate as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {pos}/~{len} runs, {per_sec}, ETA {eta}, {msg}",
            )
            .expect("valid template"),
        );
        b
    });
    let mut runner = Runner {
        spec,
        ensembles: Vec::new(),
        done: AtomicUsize::new(0),
        stop: control.stop.clone(),
        bar,
    };
    let mut critical = Vec::new();
    let mut partial = false;
    pool.install(|| -> Result<(), ProtocolError> {
        for case in &cases {
            for &n in case.particles {
                for &t_obs in case.times {
                    match runner.locate(case, n, t_obs)? {
                        Some(c) => critical.push(c),
                        None => {
                            partial = true;
                            return Ok(());
                        }
                    }
                }
            }
        }
        Ok(())
    })?;
    if let Some(b) = runner.bar.take() {
        b.finish_and_clear();
    }
    let outcome = Outcome {
        ensembles: runner.ensembles,
        critical,
        partial,
        wall_seconds: started.elapsed().as_secs_f64(),
        threads,
    };
    let files = write(spec, &outcome, out)?;
    Ok((outcome, files))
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

fn write(spec: &Spec, o: &Outcome, out: &Path) -> Result<Vec<PathBuf>, ProtocolError> {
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
