//! Continuing a logged run from its last state (`shearbox run --resume`).
//!
//! Every `/state` is an exact engine snapshot, and every closed bin is on `/observables` with
//! its exact sums, so a run can go on from its last logged state as if it had never stopped:
//! the continuation is event for event, bit for bit the uninterrupted run. It finishes the
//! scenario's warm-up and measurement, and its summary covers the whole run from its start
//! (its wall-clock figures only the continuation). A log cut short by a killed writer is read
//! up to its last complete chunk.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::Record;

use crate::app::run::{self, Control, Outcome, Resumed, RunError};
use crate::io::log::read::{self, Fault};
use crate::io::log::{LogError, LogSpec, encode};
use crate::md::{Simulation, Snapshot};
use crate::measure::observe::Phased;
use crate::scenario::Scenario;

/// What a log holds to continue its run.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// The logged run's scenario.
    pub scenario: Scenario,
    /// Time the run started.
    pub origin: f64,
    /// The last logged state.
    pub snapshot: Snapshot,
    /// Its message.
    pub state: Vec<u8>,
    /// Bins closed before that state.
    pub bins: Vec<Phased>,
    /// Why reading stopped before the end of the file, if it did.
    pub truncated: Option<String>,
}

impl Checkpoint {
    /// Read the last state of the log at `path`, and the bins before it.
    pub fn read(path: &Path) -> Result<Self, LogError> {
        Self::read_unnamed(path).map_err(|e| e.in_file(path))
    }

    fn read_unnamed(path: &Path) -> Result<Self, LogError> {
        let shown = path.display().to_string();
        let (mut file, _) = read::open(path)?;
        let (mut scenario, mut topics) = (None, BTreeMap::new());
        let (mut last, mut bins) = (None::<Vec<u8>>, Vec::new());
        let fault = read::each_record(&mut file, |record| {
            match record {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic);
                }
                Record::Metadata(m) if m.name == crate::io::log::RUN_METADATA => {
                    let text = m.metadata.get("scenario").cloned().unwrap_or_default();
                    let sc = Scenario::from_recorded(&text, "the log's metadata")
                        .and_then(|s| s.validate().map(|()| s))
                        .map_err(|e| LogError::Foreign {
                            path: shown.clone(),
                            reason: format!("its scenario does not read back: {e}"),
                        })?;
                    scenario = Some(sc);
                }
                Record::Message { header, data } => {
                    match topics.get(&header.channel_id).map(String::as_str) {
                        // Only the last state is kept, in one buffer.
                        Some(crate::io::log::STATE_TOPIC) => {
                            let kept = last.get_or_insert_with(Vec::new);
                            kept.clear();
                            kept.extend_from_slice(&data);
                        }
                        Some(crate::io::log::OBSERVABLES_TOPIC) => bins.push(exact_bin(&data)?),
                        _ => {}
                    }
                }
                _ => {}
            }
            Ok::<_, LogError>(())
        })?;
        let lacking = |missing, detail| Fault::lacking(fault.as_ref(), &shown, missing, detail);
        let scenario = scenario.ok_or_else(|| lacking("no \"shearbox\" metadata record", ""))?;
        let last = last.ok_or_else(|| lacking("no complete /state message", " to resume from"))?;
        let (origin, snapshot) = encode::decode_snapshot(&last)?;
        // Bins are logged as they close, in time order.
        bins.retain(|b: &Phased| b.bin.t1 <= snapshot.bin.t0);
        Ok(Checkpoint {
            scenario,
            origin,
            snapshot,
            state: last,
            bins,
            truncated: fault.map(|f| f.why),
        })
    }
}

/// The exact bin of an `/observables` message.
pub(super) fn exact_bin(data: &[u8]) -> Result<Phased, LogError> {
    #[derive(serde::Deserialize)]
    struct Message {
        exact: Phased,
    }
    serde_json::from_slice::<Message>(data)
        .map(|m| m.exact)
        .map_err(|e| LogError::Corrupt {
            path: None,
            reason: format!("an /observables message has no exact bin: {e}"),
        })
}

/// Continue the run logged in `from` (scenario `sc`, which must be the logged one up to its
/// `max_events` and `output`) to the end of the scenario, logging the continuation as `spec`
/// asks if given. Returns the whole run's outcome, the new log's path, and the checkpoint it
/// resumed from.
pub fn resume_run(
    sc: &Scenario,
    control: &Control,
    from: &Path,
    spec: Option<&LogSpec>,
) -> Result<(Outcome, Option<PathBuf>, Checkpoint), RunError> {
    if let Some(spec) = spec {
        // The new log is written as `<path>.partial`, which may be the log too (a killed
        // writer's).
        let log = std::fs::canonicalize(from).ok();
        let partial = crate::io::log::writer::partial_name(&spec.path);
        if [&spec.path, &partial]
            .iter()
            .any(|p| p.exists() && std::fs::canonicalize(p).ok() == log)
        {
            return Err(LogError::Resume {
                reason: format!(
                    "the new log {} (written as {} until finished) would overwrite {}, the log being continued; give --mcap NEW.mcap (or another output.mcap)",
                    spec.path.display(),
                    partial.display(),
                    from.display()
                ),
            }
            .into());
        }
    }
    if sc.velocity_distribution {
        return Err(LogError::Resume {
            reason: "a run with velocity_distribution: true cannot be resumed, because the log does not hold the histograms of its part before the resume; run the scenario whole, or set velocity_distribution: false".to_owned(),
        }
        .into());
    }
    let cp = Checkpoint::read(from)?;
    let differing = differing_fields(sc, &cp.scenario);
    if !differing.is_empty() {
        return Err(LogError::Resume {
            reason: format!(
                "{} was written by another scenario: {} (only max_events and output may differ); set them as in the log, or run afresh",
                from.display(),
                differing.join("; ")
            ),
        }
        .into());
    }
    let mut sim = restore(sc, &cp.snapshot)?;
    let mut again = Vec::new();
    encode::encode_state(&sim, cp.origin, &mut again);
    if again != cp.state {
        return Err(LogError::Mismatch {
            reason: format!(
                "the last state of {} does not describe the system it restores",
                from.display()
            ),
        }
        .into());
    }
    let resumed = Resumed {
        start: cp.origin,
        bin_start: cp.snapshot.bin.t0,
        bins: cp.bins.clone(),
    };
    match spec {
        Some(spec) => {
            spec.validate()?;
            let (outcome, path) =
                crate::app::run::record::drive(sc, &mut sim, control, spec, resumed, Some(from))?;
            Ok((outcome, Some(path), cp))
        }
        None => {
            let m = run::measure_resumed(sc, &mut sim, control, None, resumed)?;
            Ok((run::summarize(sc, sim.setup(), &[m]), None, cp))
        }
    }
}

/// The system of scenario `sc` restored from `snapshot`.
pub fn restore(sc: &Scenario, snapshot: &Snapshot) -> Result<Simulation, LogError> {
    Simulation::restore(run::setup(sc), snapshot.clone()).map_err(|e| LogError::Corrupt {
        path: None,
        reason: e.to_string(),
    })
}

/// The fields of `given` that differ from the log's scenario `logged`, as `field is value here and
/// value in the log`, leaving out those a resume may change (`max_events`, `output`).
fn differing_fields(given: &Scenario, logged: &Scenario) -> Vec<String> {
    let json = |s: &Scenario| serde_json::to_value(s).expect("a scenario is plain JSON");
    let (given, logged) = (json(given), json(logged));
    let (Some(given), Some(logged)) = (given.as_object(), logged.as_object()) else {
        return Vec::new();
    };
    given
        .iter()
        .filter(|(field, _)| !matches!(field.as_str(), "max_events" | "output"))
        .filter_map(|(field, value)| {
            let was = logged.get(field).unwrap_or(&serde_json::Value::Null);
            (value != was).then(|| format!("{field} is {value} here and {was} in the log"))
        })
        .collect()
}
