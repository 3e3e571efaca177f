//! Splitting a sweep's work between independent tasks (`--shard K/N`, docs/cluster.md): which
//! units a share runs, and the checks that keep every task of one output folder on the same
//! sweep file and the same number of shares.
//!
//! A unit is what must run in one process: one replica of one point in a parallel sweep, one
//! replica of a whole chain of points in a ramp (each point continues from the previous one's
//! final state). Units are dealt to shares by expected cost, largest first, each to the share
//! with the least cost so far (ties to the lowest index); the assignment depends on the sweep
//! file alone, so every task computes the same one without talking to the others.

use std::path::Path;
use std::str::FromStr;

/// The file in a sweep's folder that records the sweep file its results belong to.
pub const SWEEP_FILE: &str = "sweep.ron";
/// The file in a sweep's folder that records how many shares its tasks split it into.
pub const SHARDS_FILE: &str = "shards.json";

/// One share of a sweep: the `index`-th of `count`, `0 <= index < count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which share, from 0 (Slurm's `$SLURM_ARRAY_TASK_ID` of an array `0-(count-1)`).
    pub index: usize,
    /// How many shares.
    pub count: usize,
}

/// A shard spec or a folder that cannot be used; one line, the user's to fix.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// Not `K/N` with whole numbers `0 <= K < N`.
    #[error(
        "--shard {given}: {why}; write K/N with whole numbers 0 <= K < N, e.g. --shard 0/4 for the first of four shares"
    )]
    Spec {
        /// What was given.
        given: String,
        /// What is wrong with it.
        why: &'static str,
    },
    /// The folder holds results of another sweep or protocol file.
    #[error(
        "{dir} holds the results of another {kind} file (its {record} differs from {file}); choose another --out, or remove that folder to start over"
    )]
    OtherSweep {
        /// The folder.
        dir: String,
        /// The file given now.
        file: String,
        /// What kind of file: `sweep` or `protocol`.
        kind: &'static str,
        /// The record file in the folder.
        record: &'static str,
    },
    /// A collect step into a folder that records no sweep or protocol: no share ran there.
    #[error(
        "{dir} holds no {kind} to collect (no {record}); run the {kind}'s shares into it first"
    )]
    Unclaimed {
        /// The folder.
        dir: String,
        /// What kind of file: `sweep` or `protocol`.
        kind: &'static str,
        /// The record file it lacks.
        record: &'static str,
    },
    /// Tasks of one folder disagree on the number of shares.
    #[error(
        "{dir} is split into {recorded} shares ({SHARDS_FILE}), not {given}; give every task of one folder the same N"
    )]
    Count {
        /// The folder.
        dir: String,
        /// The count on record.
        recorded: usize,
        /// The count given now.
        given: usize,
    },
    /// A record file cannot be read or written.
    #[error("{path}: {reason}; check the folder and its permissions")]
    Io {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

impl From<ShardError> for crate::io::output::OutputError {
    fn from(e: ShardError) -> Self {
        crate::io::output::OutputError::Claimed {
            message: e.to_string(),
        }
    }
}

impl FromStr for Shard {
    type Err = ShardError;

    fn from_str(text: &str) -> Result<Self, ShardError> {
        let fail = |why| ShardError::Spec {
            given: text.to_owned(),
            why,
        };
        let (k, n) = text.split_once('/').ok_or_else(|| fail("no '/'"))?;
        let parse = |s: &str| s.trim().parse::<usize>();
        let (Ok(index), Ok(count)) = (parse(k), parse(n)) else {
            return Err(fail("K and N must be whole numbers >= 0"));
        };
        if count == 0 {
            return Err(fail("N must be at least 1"));
        }
        if index >= count {
            return Err(fail("K must be below N (shares are numbered from 0)"));
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The share of each unit of cost `costs[u]`, among `count` shares: largest cost first, each to
/// the share with the least cost so far, ties to the lowest unit and share indices.
pub fn assign(costs: &[f64], count: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| costs[b].total_cmp(&costs[a]).then(a.cmp(&b)));
    let mut load = vec![0.0f64; count];
    let mut share = vec![0; costs.len()];
    for u in order {
        let least = (0..count)
            .min_by(|&a, &b| load[a].total_cmp(&load[b]).then(a.cmp(&b)))
            .expect("at least one share");
        load[least] += costs[u];
        share[u] = least;
    }
    share
}

/// The largest share's cost over the mean share's (1: perfect balance).
pub fn imbalance(costs: &[f64], share: &[usize], count: usize) -> f64 {
    let mut load = vec![0.0f64; count];
    for (c, &s) in costs.iter().zip(share) {
        load[s] += c;
    }
    let mean = load.iter().sum::<f64>() / count as f64;
    load.iter().cloned().fold(0.0, f64::max) / mean
}

/// Write a file whole, as the other tasks of a folder may do at the same moment: each
/// writes its own temporary file (named by its process) and renames it into place, so the
/// record is always one writer's whole text.
pub fn record(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let tmp = path.with_file_name(format!(".{name}.{}.partial", std::process::id()));
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .inspect_err(|_| drop(std::fs::remove_file(&tmp)))
}

/// How a folder records the input file its results belong to: `(kind, record, results)`, the
/// kind (`sweep`), the record file (`sweep.ron`) and the results file whose `kind` field holds
/// the text in a folder written before records existed (`sweep.json`).
pub type Record = (&'static str, &'static str, &'static str);

/// A sweep folder's [`Record`].
pub const SWEEP_RECORD: Record = ("sweep", SWEEP_FILE, "sweep.json");

/// The text of the input file `dir` records, if it records one.
fn recorded(dir: &Path, (kind, name, results): Record) -> Option<String> {
    std::fs::read_to_string(dir.join(name)).ok().or_else(|| {
        let meta = std::fs::read_to_string(dir.join(results)).ok()?;
        let value: serde_json::Value = serde_json::from_str(&meta).ok()?;
        value[kind].as_str().map(str::to_owned)
    })
}

/// Refuse to collect from `dir` unless it records an input file (some share ran there), before
/// anything is created.
pub fn check_collectable(dir: &Path, record: Record) -> Result<(), ShardError> {
    match recorded(dir, record) {
        Some(_) => Ok(()),
        None => Err(ShardError::Unclaimed {
            dir: dir.display().to_string(),
            kind: record.0,
            record: record.1,
        }),
    }
}

/// Check that `dir` holds results of the sweep file `text` (shown as `file`) or none, and
/// record it there if it holds none yet; with `replace`, record it in any case (a plain sweep
/// may follow an edited file: it reruns the points that changed, and a split of the old file
/// is forgotten). A folder written before the record existed is recognised by the sweep text
/// in its `sweep.json`. Returns whether the folder held another sweep's results, which this
/// one now takes over.
pub fn claim_folder(dir: &Path, text: &str, file: &str, replace: bool) -> Result<bool, ShardError> {
    claim_record(dir, SWEEP_RECORD, text, file, replace)
}

/// [`claim_folder`] for any kind of file, recorded as `record` says. Returns whether the folder
/// held another record, replaced (only with `replace`).
pub fn claim_record(
    dir: &Path,
    record: Record,
    text: &str,
    file: &str,
    replace: bool,
) -> Result<bool, ShardError> {
    let (kind, name, _) = record;
    let path = dir.join(name);
    let other = || ShardError::OtherSweep {
        dir: dir.display().to_string(),
        file: file.to_owned(),
        kind,
        record: name,
    };
    let write = |path: &Path| {
        self::record(path, text.as_bytes()).map_err(|e| ShardError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    };
    let recorded = recorded(dir, record);
    match recorded {
        Some(recorded) if recorded != text && replace => {
            let _ = std::fs::remove_file(dir.join(SHARDS_FILE));
            write(&path).map(|()| true)
        }
        Some(recorded) if recorded != text => Err(other()),
        Some(_) if path.exists() => Ok(false),
        _ => write(&path).map(|()| false),
    }
}

/// Check that the tasks of `dir` split it into `shard.count` shares, recording the count if it
/// is the first task.
pub fn claim_count(dir: &Path, shard: Shard) -> Result<(), ShardError> {
    let path = dir.join(SHARDS_FILE);
    let io = |e: std::io::Error| ShardError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    if let Ok(text) = std::fs::read_to_string(&path) {
        let recorded = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v["shares"].as_u64())
            .ok_or_else(|| ShardError::Io {
                path: path.display().to_string(),
                reason: "not a shard record; remove it".to_owned(),
            })? as usize;
        if recorded != shard.count {
            return Err(ShardError::Count {
                dir: dir.display().to_string(),
                recorded,
                given: shard.count,
            });
        }
        return Ok(());
    }
    let text = serde_json::json!({ "shares": shard.count }).to_string();
    record(&path, text.as_bytes()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_is_read_or_refused_in_one_line() {
        assert_eq!("3/4".parse(), Ok(Shard { index: 3, count: 4 }));
        assert_eq!("0/1".parse(), Ok(Shard { index: 0, count: 1 }));
        for bad in ["4/4", "-1/3", "a/b", "1", "0/0", "1/2/3", ""] {
            let e = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("--shard {bad}:")) && !e.contains('\n'),
                "{e}"
            );
        }
    }

    #[test]
    fn shares_are_balanced_and_cover_every_unit_once() {
        // A skewed cost list: a few large units among many small ones.
        let costs: Vec<f64> = (0..200).map(|i| 1.0 + ((i * 37) % 101) as f64).collect();
        let share = assign(&costs, 16);
        assert_eq!(share.len(), costs.len());
        assert!(share.iter().all(|&s| s < 16));
        let r = imbalance(&costs, &share, 16);
        assert!((1.0..1.05).contains(&r), "imbalance {r}");
        assert_eq!(
            assign(&costs, 16),
            share,
            "the assignment is a function of the costs"
        );
        // One share takes everything.
        assert!(assign(&costs, 1).iter().all(|&s| s == 0));
    }

    #[test]
    fn a_folder_keeps_its_sweep_and_its_count() {
        let dir = std::env::temp_dir().join(format!("shearbox-shard-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert!(!claim_folder(&dir, "(a)", "a.ron", false).unwrap());
        assert!(!claim_folder(&dir, "(a)", "a.ron", false).unwrap());
        let e = claim_folder(&dir, "(b)", "b.ron", false).unwrap_err();
        assert!(matches!(e, ShardError::OtherSweep { .. }), "{e}");
        claim_count(&dir, Shard { index: 1, count: 3 }).unwrap();
        claim_count(&dir, Shard { index: 2, count: 3 }).unwrap();
        let e = claim_count(&dir, Shard { index: 0, count: 4 }).unwrap_err();
        assert!(e.to_string().contains("3 shares"), "{e}");
        // A plain sweep of an edited file takes the folder over, with a fresh split.
        assert!(claim_folder(&dir, "(b)", "b.ron", true).unwrap());
        assert!(!claim_folder(&dir, "(b)", "b.ron", false).unwrap());
        claim_count(&dir, Shard { index: 0, count: 4 }).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
