//! Running a sweep: points in parallel (rayon) or as a ramp, resumable, with one progress bar.
//!
//! Layout of the output folder:
//! - `sweep.csv`: one row per finished point (parameters, every summary value with its standard
//!   error, state), and `sweep.json` with the sweep file, version and counts;
//! - `points/<label>/summary.json` and `timeseries.csv`: the point's own results, its replicas
//!   reduced together;
//! - `points/<label>/replica-<k>.json`: what replica `k` measured (and, in a ramp, its final
//!   state and the scenarios of the points before it in its chain). A replica whose file is
//!   complete for the same scenario (in a ramp, after the same points) is not run again, so an
//!   interrupted sweep resumes where it stopped.
//!
//! Parallel runs are ordered by expected cost, most expensive first, so the slowest point does
//! not start last; each replica is its own task. A ramp runs each replica of each chain of
//! points in order, chains and replicas in parallel.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::json;

use super::shard::{self, Shard};
use super::{Figure, Mode, Sweep, table};
use crate::app::pool::pool;
use crate::app::run::{self, Control, FinalState, Measurement, Progress, RunError, System};
use crate::io::output::{OutputError, write_atomic};
use crate::scenario::Scenario;

/// How a sweep is driven.
#[derive(Debug, Clone, Default)]
pub struct SweepControl {
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Show one progress bar for the whole sweep.
    pub progress: bool,
    /// Audit every run for overlaps (see [`Control::check`]).
    pub check: bool,
    /// Set from outside (Ctrl-C): running points stop and are not kept, finished ones are.
    pub stop: Arc<AtomicBool>,
    /// Which part of the work this call does.
    pub part: Part,
}

/// Which part of a sweep's work a call does.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Part {
    /// Every unfinished unit, then the results (`sweep.csv`, `sweep.json`, each point's summary)
    /// of the points finished.
    #[default]
    All,
    /// Only the units of one share, writing their replica files and nothing else; the
    /// shares of one folder run side by side.
    Shard(Shard),
    /// No runs: the results, written only if every unit is finished.
    Collect,
}

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// Points whose every replica is finished, with their reduced summaries.
    pub finished: Vec<(usize, serde_json::Value)>,
    /// Replica runs done in this call.
    pub ran: usize,
    /// Replica runs found finished on disk and skipped.
    pub skipped: usize,
    /// Points in the sweep.
    pub points: usize,
    /// Wall-clock seconds of this call.
    pub wall_seconds: f64,
    /// Files written at the top of the output folder.
    pub files: Vec<PathBuf>,
    /// Why points are unfinished when no stop was requested: the first run that stopped before
    /// its end, and its warning (empty if every point is finished).
    pub unfinished: String,
}

/// One replica's record on disk.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ReplicaFile {
    scenario: Scenario,
    measurement: Measurement,
    final_state: Option<FinalState>,
    /// In a ramp, the scenarios of the points before this one in its chain, which fix the state
    /// it started from (a run is a function of its scenario and its start).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    after: Vec<Scenario>,
}

/// One replica of one point.
#[derive(Debug, Clone)]
struct Task {
    point: usize,
    replica: usize,
    scenario: Scenario,
    /// [`ReplicaFile::after`].
    after: Vec<Scenario>,
    path: PathBuf,
}

impl Task {
    /// The stored record, if it is a finished run of this very scenario from the same start.
    fn finished(&self) -> Option<ReplicaFile> {
        let file = read_replica(&self.path)?;
        (file.scenario == self.scenario && file.after == self.after && !file.measurement.partial)
            .then_some(file)
    }
}

/// A replica file, if it reads; one written by an older build may record scenario fields that
/// were retired since ([`crate::scenario::RETIRED`]), which are dropped.
fn read_replica(path: &Path) -> Option<ReplicaFile> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut value: serde_json::Value = serde_json::from_str(&text).ok()?;
    if let Some(scenario) = value["scenario"].as_object_mut() {
        for (field, _) in crate::scenario::RETIRED {
            scenario.remove(field);
        }
    }
    serde_json::from_value(value).ok()
}

/// The measurements of a finished point's replicas, from its folder `points/<label>`, in replica
/// order (a missing or unreadable replica file ends the list).
pub fn replica_measurements(point_dir: &Path) -> Vec<Measurement> {
    replica_runs(point_dir)
        .into_iter()
        .map(|(_, m)| m)
        .collect()
}

/// [`replica_measurements`] with the scenario each replica ran (its own seed).
pub fn replica_runs(point_dir: &Path) -> Vec<(Scenario, Measurement)> {
    (0..)
        .map_while(|k| read_replica(&point_dir.join(format!("replica-{k}.json"))))
        .map(|f| (f.scenario, f.measurement))
        .collect()
}

/// Expected collisions of a run, for the progress bar.
fn expected_collisions(sc: &Scenario) -> u64 {
    sc.expected_collisions() as u64
}

fn output_error(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |reason| RunError::Output {
        path: path.display().to_string(),
        reason,
    }
}

/// Run `sweep` into the folder `out`, skipping replicas already finished there.
///
/// Returns when every point is finished or `control.stop` was set; in both cases `sweep.csv`
/// lists the finished points. An engine failure in any run stops the sweep with that error.
pub fn run(sweep: &Sweep, out: &Path, control: &SweepControl) -> Result<SweepReport, RunError> {
    let started = Instant::now();
    // A share locks only its own record folder, so that the shares of one folder run side by
    // side; every unit's file is written atomically, and two tasks of one unit write the same
    // bytes (a run is a function of its scenario).
    let _lock = match control.part {
        Part::Shard(s) => {
            let folder = run::prepare_output(&out.join("shards").join(shard_name(s)))?;
            shard::claim_folder(out, &sweep.text, &sweep.origin, false)
                .map_err(OutputError::from)?;
            shard::claim_count(out, s).map_err(OutputError::from)?;
            folder
        }
        Part::All | Part::Collect => {
            if control.part == Part::Collect {
                shard::check_collectable(out, shard::SWEEP_RECORD).map_err(OutputError::from)?;
            }
            let folder = run::prepare_output(out)?;
            let replace = control.part == Part::All;
            if shard::claim_folder(out, &sweep.text, &sweep.origin, replace)
                .map_err(OutputError::from)?
            {
                // The earlier sweep's figures would stand beside this one's table; its point
                // folders stay, for a point of this sweep that ran the same scenario.
                for name in Figure::ALL.iter().flat_map(|f| f.files()) {
                    let path = out.join(name);
                    if path.is_file() {
                        std::fs::remove_file(&path).map_err(output_error(&path))?;
                    }
                }
            }
            folder
        }
    };
    let mut tasks: Vec<Task> = Vec::new();
    for (p, point) in sweep.points.iter().enumerate() {
        let dir = out.join("points").join(&point.label);
        std::fs::create_dir_all(&dir).map_err(output_error(&dir))?;
        for k in 0..sweep.replicas {
            let mut scenario = point.scenario.clone();
            scenario.seed = point.scenario.seed.wrapping_add(k as u64);
            let after = match (sweep.mode, sweep.starts_chain(p)) {
                (Mode::Ramp, false) => {
                    let before = &tasks[tasks.len() - sweep.replicas];
                    let mut after = before.after.clone();
                    after.push(before.scenario.clone());
                    after
                }
                _ => Vec::new(),
            };
            tasks.push(Task {
                point: p,
                replica: k,
                scenario,
                after,
                path: dir.join(format!("replica-{k}.json")),
            });
        }
    }
    let unit = |t: &Task| unit(sweep, t);
    let mine = this_part(sweep, &tasks, control.part);
    let records: Vec<Mutex<Option<ReplicaFile>>> =
        tasks.iter().map(|t| Mutex::new(t.finished())).collect();
    let skipped = records
        .iter()
        .zip(&mine)
        .filter(|(r, m)| {
            (**m || control.part == Part::Collect) && r.lock().expect("not poisoned").is_some()
        })
        .count();
    let total: u64 = tasks
        .iter()
        .zip(&records)
        .zip(&mine)
        .filter(|((_, r), m)| **m && r.lock().expect("not poisoned").is_none())
        .map(|((t, _), _)| expected_collisions(&t.scenario))
        .sum();
    let done = Arc::new(AtomicU64::new(0));
    let runs_done = AtomicUsize::new(0);
    let failure: Mutex<Option<RunError>> = Mutex::new(None);
    let cut_short: Mutex<Option<String>> = Mutex::new(None);
    let finished_all = AtomicBool::new(false);
    let (threads, pool) = pool(control.threads);
    let to_run = mine.iter().filter(|&&m| m).count()
        - if control.part == Part::Collect {
            0
        } else {
            skipped
        };
    let run_one = |i: usize, from: Option<FinalState>| -> Option<FinalState> {
        if control.stop.load(Ordering::Relaxed) {
            return None;
        }
        let task = &tasks[i];
        let c = Control {
            check: control.check,
            progress: Progress::Shared(done.clone()),
            stop: control.stop.clone(),
            stop_on_ignition: sweep.stop_on_ignition,
        };
        let result = (|| {
            let mut system = match &from {
                Some(state) => System::from_state(&task.scenario, state)?,
                None => System::build(&task.scenario)?,
            };
            let measurement = system.measure(&task.scenario, &c)?;
            let final_state = (sweep.mode == Mode::Ramp).then(|| system.final_state());
            let file = ReplicaFile {
                scenario: task.scenario.clone(),
                measurement,
                final_state,
                after: task.after.clone(),
            };
            if !file.measurement.partial {
                let text = serde_json::to_string(&file).expect("records are plain data");
                write_atomic(&task.path, text.as_bytes()).map_err(output_error(&task.path))?;
            }
            Ok::<_, RunError>(file)
        })();
        match result {
            Ok(file) if !file.measurement.partial => {
                let next = file.final_state.clone();
                *records[i].lock().expect("not poisoned") = Some(file);
                runs_done.fetch_add(1, Ordering::Relaxed);
                next
            }
            Ok(file) => {
                let why = file
                    .measurement
                    .warnings
                    .last()
                    .cloned()
                    .unwrap_or_default();
                let label = &sweep.points[task.point].label;
                cut_short
                    .lock()
                    .expect("not poisoned")
                    .get_or_insert_with(|| {
                        format!("point {label}, replica {}: {why}", task.replica)
                    });
                None
            }
            Err(e) => {
                control.stop.store(true, Ordering::Relaxed);
                failure.lock().expect("not poisoned").get_or_insert(e);
                None
            }
        }
    };
    std::thread::scope(|s| {
        s.spawn(|| {
            pool.scope_fifo(|scope| match sweep.mode {
                Mode::Parallel => {
                    let mut order: Vec<usize> = (0..tasks.len())
                        .filter(|&i| mine[i] && records[i].lock().expect("not poisoned").is_none())
                        .collect();
                    order.sort_by_key(|&i| {
                        std::cmp::Reverse(expected_collisions(&tasks[i].scenario))
                    });
                    for i in order {
                        let run_one = &run_one;
                        scope.spawn_fifo(move |_| {
                            run_one(i, None);
                        });
                    }
                }
                Mode::Ramp => {
                    let units = (0..sweep.chains() * sweep.replicas)
                        .filter(|&u| tasks.iter().zip(&mine).any(|(t, &m)| m && unit(t) == u));
                    for u in units {
                        let (run_one, tasks, records) = (&run_one, &tasks, &records);
                        scope.spawn_fifo(move |_| {
                            let mut state: Option<FinalState> = None;
                            for (i, t) in tasks.iter().enumerate().filter(|(_, t)| unit(t) == u) {
                                let stored = records[i].lock().expect("not poisoned").clone();
                                let fresh = sweep.starts_chain(t.point);
                                state = match stored {
                                    Some(file) => file.final_state,
                                    None if fresh => run_one(i, None),
                                    None if state.is_some() => run_one(i, state),
                                    None => None,
                                };
                                if state.is_none() {
                                    break;
                                }
                            }
                        });
                    }
                }
            });
            finished_all.store(true, Ordering::Relaxed);
        });
        if control.progress {
            let bar = indicatif::ProgressBar::new(total.max(1));
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {wide_bar} {msg}, ETA {eta}",
                )
                .expect("valid template"),
            );
            while !finished_all.load(Ordering::Relaxed) {
                let d = done.load(Ordering::Relaxed);
                bar.set_length(total.max(d));
                bar.set_position(d);
                let rate = d as f64 / started.elapsed().as_secs_f64();
                bar.set_message(format!(
                    "{} of {to_run} runs, {rate:.3e} collisions/s",
                    runs_done.load(Ordering::Relaxed)
                ));
                std::thread::sleep(Duration::from_millis(200));
            }
            bar.finish_and_clear();
        }
    });
    if let Some(e) = failure.into_inner().expect("not poisoned") {
        return Err(e);
    }
    let records: Vec<Option<ReplicaFile>> = records
        .into_iter()
        .map(|r| r.into_inner().expect("not poisoned"))
        .collect();
    let missing = records.iter().filter(|r| r.is_none()).count();
    let unfinished = cut_short
        .into_inner()
        .expect("not poisoned")
        .unwrap_or_default();
    let ran = runs_done.into_inner();
    let complete_points = |p: usize| {
        tasks
            .iter()
            .zip(&records)
            .filter(|(t, r)| t.point == p && r.is_some())
            .count()
            == sweep.replicas
    };
    if let Part::Shard(s) = control.part {
        // A share writes its replica files only: the results are written by the collecting
        // step, once, when every share is done.
        let record = json!({
            "version": env!("CARGO_PKG_VERSION"),
            "shard": s.to_string(),
            "runs": mine.iter().filter(|&&m| m).count(),
            "ran": ran,
            "found_done": skipped,
            "unfinished_in_folder": missing,
            "wall_seconds": started.elapsed().as_secs_f64(),
            "threads": threads,
        });
        let text = serde_json::to_string_pretty(&record).expect("plain JSON");
        let mut folder = _lock;
        let files = folder.commit(&[("shard.json", text.as_bytes())], &[])?;
        return Ok(SweepReport {
            finished: Vec::new(),
            ran,
            skipped,
            points: (0..sweep.points.len())
                .filter(|&p| complete_points(p))
                .count(),
            wall_seconds: started.elapsed().as_secs_f64(),
            files,
            unfinished,
        });
    }
    if control.part == Part::Collect && missing > 0 {
        return Ok(SweepReport {
            finished: Vec::new(),
            ran: 0,
            skipped,
            points: sweep.points.len(),
            wall_seconds: started.elapsed().as_secs_f64(),
            files: Vec::new(),
            unfinished: format!(
                "{missing} of {} runs are not finished yet (a share still running, stopped or failed; resubmit it), so nothing was collected",
                tasks.len()
            ),
        });
    }
    let mut finished = Vec::new();
    for (p, point) in sweep.points.iter().enumerate() {
        let runs: Vec<Measurement> = tasks
            .iter()
            .zip(&records)
            .filter(|(t, _)| t.point == p)
            .filter_map(|(_, r)| r.as_ref().map(|f| f.measurement.clone()))
            .collect();
        if runs.len() < sweep.replicas {
            continue;
        }
        let outcome = run::summarize_any(&point.scenario, &runs);
        let dir = out.join("points").join(&point.label);
        run::write_outcome(&mut crate::io::output::Folder::open(&dir)?, &outcome)?;
        finished.push((p, outcome.summary));
    }
    let csv_path = out.join("sweep.csv");
    write_atomic(&csv_path, table::csv(sweep, &finished).as_bytes())
        .map_err(output_error(&csv_path))?;
    let json_path = out.join("sweep.json");
    let meta = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "sweep": sweep.text,
        "points": sweep.points.len(),
        "replicas": sweep.replicas,
        "figure": sweep.figure,
        "finished_points": finished.len(),
        "complete": finished.len() == sweep.points.len(),
        "wall_seconds": started.elapsed().as_secs_f64(),
        "threads": threads,
        "peak_memory_bytes": run::peak_memory(),
    });
    let text = serde_json::to_string_pretty(&meta).expect("plain JSON");
    write_atomic(&json_path, text.as_bytes()).map_err(output_error(&json_path))?;
    Ok(SweepReport {
        finished,
        ran,
        skipped,
        points: sweep.points.len(),
        wall_seconds: started.elapsed().as_secs_f64(),
        files: vec![csv_path, json_path],
        unfinished,
    })
}

/// The unit of work a task belongs to: a replica of its chain (in a parallel sweep every point
/// is a chain of its own), numbered chain by chain.
fn unit(sweep: &Sweep, t: &Task) -> usize {
    sweep.points[t.point].chain * sweep.replicas + t.replica
}

/// The record folder of a share, under `shards/`.
fn shard_name(s: Shard) -> String {
    format!("{}-of-{}", s.index, s.count)
}

/// Which tasks this call runs: all, none (collecting), or those of one share's units (a
/// replica of a point in a parallel sweep, a replica of a chain in a ramp), dealt by expected
/// collisions.
fn this_part(sweep: &Sweep, tasks: &[Task], part: Part) -> Vec<bool> {
    match part {
        Part::All => vec![true; tasks.len()],
        Part::Collect => vec![false; tasks.len()],
        Part::Shard(s) => {
            let mut costs = vec![0.0; sweep.chains() * sweep.replicas];
            for t in tasks {
                costs[unit(sweep, t)] += t.scenario.expected_collisions();
            }
            let share = shard::assign(&costs, s.count);
            tasks
                .iter()
                .map(|t| share[unit(sweep, t)] == s.index)
                .collect()
        }
    }
}
