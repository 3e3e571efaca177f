//! A critical-point protocol split between independent tasks (`shearbox critical --shard K/N`,
//! docs/cluster.md).
//!
//! The tasks share an output folder and nothing else. Each run's passage is a file,
//! `runs/<ensemble>/seed-<k>.json`, written whole (temporary file, then rename). A task works
//! through the stages of [`super::plan`]: it reads which runs of the current stage are finished,
//! deals the stage's runs to the `N` shares by expected cost ([`crate::app::sweep::shard::assign`]:
//! every task computes the same deal, since a stage is a function of the protocol file), runs
//! the unfinished runs of its own share, and then the unfinished runs of the other shares, in
//! the opposite order (so that it meets an owner still at work on at most its last run). So no
//! task waits for another: a task that was killed or never started delays nothing, and its runs
//! are done by whichever task gets there first. Two tasks that do the same run write the same
//! bytes. When a task finds no stage left, it ends; `--collect` then writes the tables from the
//! run files, the same tables the single-process `shearbox critical` writes.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

use rayon::prelude::*;

use super::Passage;
use super::plan::{Key, plan};
use super::protocol::{Control, Ensemble, Outcome, ProtocolError, ensemble, run_one, write};
use super::spec::Spec;
use crate::app::sweep::shard::{
    Record, Shard, assign, check_collectable, claim_count, claim_record, imbalance, record,
};

/// The file in a protocol's folder that records the protocol its runs belong to.
pub const PROTOCOL_FILE: &str = "protocol.ron";

/// How a protocol's folder records its protocol file (see [`Record`]).
const PROTOCOL_RECORD: Record = ("protocol", PROTOCOL_FILE, "critical.json");

/// Where the passage of run `seed` of ensemble `key` is kept.
fn unit_path(out: &Path, key: &Key, seed: u64) -> PathBuf {
    out.join("runs")
        .join(key.label())
        .join(format!("seed-{seed}.json"))
}

fn read_unit(out: &Path, key: &Key, seed: u64) -> Option<Passage> {
    let text = std::fs::read_to_string(unit_path(out, key, seed)).ok()?;
    serde_json::from_str(&text).ok()
}

fn write_unit(out: &Path, key: &Key, seed: u64, p: &Passage) -> Result<(), ProtocolError> {
    let path = unit_path(out, key, seed);
    let io = |reason| ProtocolError::Output {
        path: path.display().to_string(),
        reason,
    };
    std::fs::create_dir_all(path.parent().expect("in a folder")).map_err(io)?;
    let text = serde_json::to_string(p).expect("plain JSON");
    record(&path, text.as_bytes()).map_err(io)
}

/// How far the run files in a folder take the protocol.
pub struct Progress {
    /// The ensembles of the finished stages, in the order the single process finds them.
    pub known: Vec<Ensemble>,
    /// The current stage's number (0 first).
    pub stage: usize,
    /// The current stage's runs, as `(ensemble, seed, finished)`; empty when no stage is left.
    pub runs: Vec<(Key, u64, bool)>,
    /// The finished searches' critical points.
    pub critical: Vec<super::protocol::Critical>,
}

/// Read the run files of `out` stage by stage, up to the first stage with unfinished runs.
pub fn progress(spec: &Spec, out: &Path) -> Result<Progress, ProtocolError> {
    let mut known = Vec::new();
    let mut stage = 0;
    loop {
        let next = plan(spec, &known);
        let runs: Vec<(Key, u64, bool)> = next
            .needed
            .iter()
            .flat_map(|k| (0..k.seeds).map(move |s| (*k, s)))
            .map(|(k, s)| (k, s, read_unit(out, &k, s).is_some()))
            .collect();
        if runs.is_empty() || runs.iter().any(|r| !r.2) {
            return Ok(Progress {
                known,
                stage,
                runs,
                critical: next.critical,
            });
        }
        for k in &next.needed {
            let passages = (0..k.seeds)
                .map(|s| read_unit(out, k, s).expect("checked above"))
                .collect();
            known.push(ensemble(spec, k, passages)?);
        }
        stage += 1;
    }
}

/// What one share did.
#[derive(Debug, Clone, PartialEq)]
pub struct ShareReport {
    /// Runs this task did.
    pub ran: usize,
    /// Stages it went through.
    pub stages: usize,
    /// Whether it was stopped before the protocol's end.
    pub stopped: bool,
    /// Per stage it dealt: the largest share's expected cost over the mean share's, and the
    /// mean share's cost (the same for every task).
    pub balance: Vec<(f64, f64)>,
}

impl ShareReport {
    /// The deal's balance over the whole protocol: the sum over stages of the largest share's
    /// expected cost over the sum of the mean's (1: perfect; a stage's largest share sets how
    /// long the stage takes when no task takes over another's runs).
    /// `None` if it dealt no stage.
    pub fn overall_balance(&self) -> Option<f64> {
        let (worst, mean) = self
            .balance
            .iter()
            .fold((0.0, 0.0), |(w, m), (r, c)| (w + r * c, m + c));
        (mean > 0.0).then(|| worst / mean)
    }
}

/// Record the protocol and the share count in `out`, refusing a folder of another protocol or
/// another count.
fn claim(spec: &Spec, out: &Path, shard: Option<Shard>) -> Result<(), ProtocolError> {
    std::fs::create_dir_all(out).map_err(|reason| ProtocolError::Output {
        path: out.display().to_string(),
        reason,
    })?;
    claim_record(out, PROTOCOL_RECORD, &spec.text, spec.origin(), false)
        .map_err(|e| ProtocolError::Claimed(e.to_string()))?;
    if let Some(s) = shard {
        claim_count(out, s).map_err(|e| ProtocolError::Claimed(e.to_string()))?;
    }
    Ok(())
}

/// Run share `shard` of the protocol `spec` into `out`, stage by stage, until no stage is left
/// or `control.stop` is set.
pub fn run_share(
    spec: &Spec,
    out: &Path,
    shard: Shard,
    control: &Control,
) -> Result<ShareReport, ProtocolError> {
    claim(spec, out, Some(shard))?;
    let (_, pool) = crate::app::pool::pool(control.threads);
    let mut report = ShareReport {
        ran: 0,
        stages: 0,
        stopped: false,
        balance: Vec::new(),
    };
    loop {
        let now = progress(spec, out)?;
        if now.runs.is_empty() {
            return Ok(report);
        }
        let costs: Vec<f64> = now.runs.iter().map(|r| r.0.run_cost()).collect();
        let share = assign(&costs, shard.count);
        let mean = costs.iter().sum::<f64>() / shard.count as f64;
        report
            .balance
            .push((imbalance(&costs, &share, shard.count), mean));
        let open = |mine: bool| -> Vec<(Key, u64)> {
            now.runs
                .iter()
                .zip(&share)
                .filter(|(r, s)| !r.2 && (**s == shard.index) == mine)
                .map(|(r, _)| (r.0, r.1))
                .collect()
        };
        let mut others = open(false);
        others.reverse();
        for batch in [open(true), others] {
            let ran = pool.install(|| {
                batch
                    .par_iter()
                    .map(|(k, s)| {
                        if control.stop.load(Ordering::Relaxed) || read_unit(out, k, *s).is_some() {
                            return Ok(0);
                        }
                        match run_one(spec, k, *s, &control.stop)? {
                            Some(p) => write_unit(out, k, *s, &p).map(|()| 1),
                            None => Ok(0),
                        }
                    })
                    .sum::<Result<usize, ProtocolError>>()
            })?;
            report.ran += ran;
        }
        report.stages += 1;
        if control.stop.load(Ordering::Relaxed) {
            report.stopped = true;
            return Ok(report);
        }
    }
}

/// Write the tables of `out` from its run files if every stage is finished; otherwise the stage
/// and how many of its runs are unfinished.
pub fn collect(
    spec: &Spec,
    out: &Path,
    threads: usize,
) -> Result<Result<(Outcome, Vec<PathBuf>), String>, ProtocolError> {
    let started = Instant::now();
    check_collectable(out, PROTOCOL_RECORD).map_err(|e| ProtocolError::Claimed(e.to_string()))?;
    claim(spec, out, None)?;
    let now = progress(spec, out)?;
    if !now.runs.is_empty() {
        let open = now.runs.iter().filter(|r| !r.2).count();
        return Ok(Err(format!(
            "stage {} has {open} of {} runs unfinished; rerun the share tasks (they skip finished runs)",
            now.stage,
            now.runs.len()
        )));
    }
    let outcome = Outcome {
        ensembles: now.known,
        critical: now.critical,
        partial: false,
        wall_seconds: started.elapsed().as_secs_f64(),
        threads,
    };
    let files = write(spec, &outcome, out)?;
    Ok(Ok((outcome, files)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first stage of the shipped figure 9 protocol (every search's first grid point) is
    /// fixed by the file alone; over 16 tasks its shares are within 10% of the mean by expected
    /// cost.
    #[test]
    fn the_figure_9_protocol_splits_evenly_over_16_tasks() {
        let text = include_str!("../../../scenarios/fig9.ron");
        let spec = Spec::from_ron_str(text, "scenarios/fig9.ron").unwrap();
        let stage = plan(&spec, &[]);
        let costs: Vec<f64> = stage
            .needed
            .iter()
            .flat_map(|k| (0..k.seeds).map(move |_| k.run_cost()))
            .collect();
        assert!(costs.len() > 200, "{} runs", costs.len());
        let share = assign(&costs, 16);
        let r = imbalance(&costs, &share, 16);
        eprintln!("{} runs, largest share {r:.4} times the mean", costs.len());
        assert!(r < 1.1, "largest share {r} times the mean");
    }
}
