//! Reading a log back and verifying it (`shearbox replay`).
//!
//! Verification has three parts:
//! - the checks of the log against itself (module `checks`): every `/state` in the scenario's
//!   box, in order and free of overlap deeper than [`crate::md::audit::OVERLAP_TOLERANCE`] (independent
//!   parry audit); every logged collision in contact at its time through its image, with the
//!   collision rule's impulse; the summary's energy identity recomputed from the logged bins;
//! - the collision counters of successive states grow, and by exactly the number of
//!   `/collisions` messages between them when collisions were logged;
//! - the run is re-simulated with the logged schedule segment by segment, from each logged
//!   state (an exact engine snapshot) to the next, and the states and collisions it produces
//!   must equal the logged bytes bit for bit; by default a sample of the segments, on request
//!   all or none ([`Resimulate`], module `segments`), re-simulated while the file is still
//!   being read (module `pipeline`). For a log that is not a continuation the first state must
//!   be the scenario's initial state.
//!
//! A file cut short (a killed writer) is read up to its last complete chunk; the replay says so,
//! and says what is missing or damaged in the summary section, footer and magic after a data
//! section read in full (module `tail`).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use mcap::records::Record;

use super::checks::{
    AUDIT_BATCH, CONTACT_TOLERANCE, Contacts, audit_all, check_state, check_summary,
};
use super::pipeline::{self, Feed};
use super::segments::{Reproduced, Resimulate};
use crate::app::run;
use crate::io::log::read::{self, Fault};
use crate::io::log::{LogError, encode};
use crate::scenario::Scenario;

/// What a replay does besides reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReplayOptions {
    /// Which segments of the run to re-simulate and compare with the log bit for bit.
    pub resimulate: Resimulate,
    /// Threads of the re-simulation (`None`: every core).
    pub threads: Option<usize>,
}

/// One channel as found in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSummary {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages read.
    pub messages: u64,
    /// Payload bytes read.
    pub bytes: u64,
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// The scenario of the logged run.
    pub scenario: Scenario,
    /// The run metadata record.
    pub metadata: BTreeMap<String, String>,
    /// The end record, absent if the writer never finished.
    pub end: Option<BTreeMap<String, String>>,
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelSummary>,
    /// Simulated time of the first and last state.
    pub span: (f64, f64),
    /// States read (all audited for overlap).
    pub states: usize,
    /// Collisions counted by the last state.
    pub collisions: u64,
    /// Logged collisions found in contact at their logged time through their logged image and
    /// with the collision rule's impulse, and all logged collisions after the first state (see
    /// [`CONTACT_TOLERANCE`]).
    pub contacts: (u64, u64),
    /// Bins on `/observables` from which the summary's energy identity was recomputed and found
    /// equal to the one in the end record (none for a log without a complete end record).
    pub energy: Option<usize>,
    /// What the re-simulation reproduced, if run.
    pub reproduced: Option<Reproduced>,
    /// Why reading stopped before the end of the file, if it did, or what is missing or
    /// damaged after its data section.
    pub truncated: Option<String>,
    /// Whether the data section (every record up to the data-end record) was read in full:
    /// then `truncated` is about the summary section, footer or magic after it.
    pub data_complete: bool,
    /// File size in bytes.
    pub file_bytes: u64,
    /// Seconds spent reading, decoding and auditing, less the waits for the re-simulation to
    /// take the segments read (the two share the cores).
    pub read_seconds: f64,
    /// Of those, seconds spent in the overlap audit.
    pub audit_seconds: f64,
    /// Seconds the re-simulated segments took, added up over the threads (wall clock, alongside
    /// the reading).
    pub resimulate_seconds: f64,
}

/// Read and verify the log at `path`.
pub fn replay(path: &Path, options: ReplayOptions) -> Result<Replay, LogError> {
    let shown = path.display().to_string();
    let (mut file, file_bytes) = read::open(path)?;
    let mut found = pipeline::read_and_resimulate(options, |feed| scan(&mut file, &shown, feed))
        .map_err(|e| e.in_file(path))?;
    found.file_bytes = file_bytes;
    Ok(found)
}

/// The reading and the checks of the log against itself, handing its states and collisions on
/// to `feed` in order.
fn scan(file: &mut impl Read, shown: &str, feed: &mut Feed) -> Result<Replay, LogError> {
    let foreign = |reason: String| LogError::Foreign {
        path: shown.to_string(),
        reason,
    };
    let mut schemas = BTreeMap::new();
    let mut channels: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
    let (mut metadata, mut end) = (None, None);
    let mut scenario: Option<Scenario> = None;
    let (mut states, mut span, mut last) = (0usize, (f64::NAN, f64::NAN), None::<(f64, u64)>);
    let mut collisions_since = 0u64;
    let mut audit_seconds = 0.0;
    let mut pending = Vec::with_capacity(AUDIT_BATCH);
    let mut bins = Vec::new();
    let mut contacts: Option<Contacts> = None;
    let fault = read::each_record(file, |record| {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                // The summary section repeats every channel record after the messages.
                let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.entry(c.id).or_insert(ChannelSummary {
                    topic: c.topic,
                    schema,
                    messages: 0,
                    bytes: 0,
                });
            }
            Record::Metadata(m) if m.name == crate::io::log::RUN_METADATA => {
                let text = m.metadata.get("scenario").cloned().unwrap_or_default();
                let sc = Scenario::from_recorded(&text, "the log's metadata")
                    .and_then(|s| s.validate().map(|()| s))
                    .map_err(|e| foreign(format!("its scenario does not read back: {e}")))?;
                scenario = Some(sc);
                metadata = Some(m.metadata);
            }
            Record::Metadata(m) if m.name == crate::io::log::END_METADATA => end = Some(m.metadata),
            Record::Message { header, data } => {
                if scenario.is_none() {
                    let on = match channels.get(&header.channel_id) {
                        Some(ch) => ch.topic.clone(),
                        None => format!(
                            "channel {}, which no channel record defines,",
                            header.channel_id
                        ),
                    };
                    return Err(foreign(format!(
                        "a message on {on} before the shearbox metadata record"
                    )));
                }
                let Some(ch) = channels.get_mut(&header.channel_id) else {
                    return Err(LogError::Corrupt {
                        path: None,
                        reason: format!(
                            "a message on channel {}, which no channel record before it defines",
                            header.channel_id
                        ),
                    });
                };
                ch.messages += 1;
                ch.bytes += data.len() as u64;
                let (is_state, is_collision) = (
                    ch.topic == crate::io::log::STATE_TOPIC,
                    ch.topic == crate::io::log::COLLISION_TOPIC,
                );
                if is_collision {
                    let collision = encode::decode_collision(&data)?;
                    collisions_since += 1;
                    if let Some(contacts) = &mut contacts {
                        contacts.check(&collision)?;
                    }
                    feed.collision(&data);
                }
                if ch.topic == crate::io::log::OBSERVABLES_TOPIC {
                    bins.push(super::resume::exact_bin(&data)?);
                }
                if is_state {
                    let Some(sc) = &scenario else {
                        return Err(foreign(
                            "a /state message before the shearbox metadata record".into(),
                        ));
                    };
                    let frame = encode::decode_state(&data)?;
                    check_state(&frame, sc, states, last)?;
                    if let Some((_, before)) = last {
                        let logged = has_collisions(&channels);
                        if logged && frame.collisions - before != collisions_since {
                            return Err(LogError::Mismatch {
                                reason: format!(
                                    "state {states} at t = {} counts {} collisions since the previous state, the collision log has {collisions_since}",
                                    frame.time,
                                    frame.collisions - before
                                ),
                            });
                        }
                    }
                    collisions_since = 0;
                    let checked = contacts.as_ref().map_or((0, 0), |c| c.checked);
                    contacts = Some(Contacts::new(run::setup(sc), frame.clone(), checked));
                    if states == 0 {
                        span.0 = frame.time;
                    }
                    span.1 = frame.time;
                    last = Some((frame.time, frame.collisions));
                    let metadata = metadata.as_ref().expect("read with the scenario");
                    feed.state(&data, &frame, sc, metadata);
                    pending.push((states, frame));
                    states += 1;
                    if pending.len() == AUDIT_BATCH {
                        audit_seconds += audit_all(&mut pending, sc)?;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    })?;
    if let Some(sc) = &scenario {
        audit_seconds += audit_all(&mut pending, sc)?;
    }
    let topics = || {
        let t: Vec<&str> = channels.values().map(|c| c.topic.as_str()).collect();
        if t.is_empty() {
            "none".to_string()
        } else {
            t.join(", ")
        }
    };
    let lacking = |missing: &str| {
        let detail = format!(" (topics: {})", topics());
        Fault::lacking(fault.as_ref(), shown, missing, &detail)
    };
    let (Some(metadata), Some(scenario)) = (metadata, scenario) else {
        return Err(lacking("no \"shearbox\" metadata record"));
    };
    if !channels
        .values()
        .any(|c| c.topic == crate::io::log::STATE_TOPIC)
    {
        return Err(lacking("no /state channel"));
    }
    let data_complete = fault.as_ref().is_none_or(|f| f.data_complete);
    if states == 0 {
        return Err(match data_complete {
            false => lacking("no complete /state message"),
            true => LogError::Corrupt {
                path: None,
                reason: "the /state channel has no messages".into(),
            },
        });
    }
    let energy = check_summary(&scenario, bins, end.as_ref())?;
    let found = Replay {
        contacts: contacts.map_or((0, 0), |c| c.checked),
        energy,
        scenario,
        metadata,
        end,
        channels,
        span,
        states,
        collisions: last.map_or(0, |l| l.1),
        reproduced: None,
        truncated: fault.map(|f| f.why),
        data_complete,
        file_bytes: 0,
        read_seconds: 0.0,
        audit_seconds,
        resimulate_seconds: 0.0,
    };
    Ok(found)
}

fn has_collisions(channels: &BTreeMap<u16, ChannelSummary>) -> bool {
    channels
        .values()
        .any(|c| c.topic == crate::io::log::COLLISION_TOPIC)
}

impl std::fmt::Display for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sc = &self.scenario;
        let status = match (&self.truncated, &self.end) {
            (Some(_), _) if self.data_complete => {
                "its data section is complete, its end is cut or damaged".to_string()
            }
            (Some(_), _) => "truncated (the writer did not finish)".to_string(),
            (None, Some(e)) if e.get("error").is_some_and(|x| !x.is_empty()) => {
                format!("complete, run failed: {}", e["error"])
            }
            (None, Some(e)) if e.get("partial").is_some_and(|p| p == "true") => {
                "complete, run stopped early".into()
            }
            _ => "complete".into(),
        };
        let mb = |b: u64| b as f64 / 1e6;
        writeln!(
            f,
            "log: {:.2} MB, shearbox {}, seed {}, N = {}, phi = {}, St = {}; {status}",
            mb(self.file_bytes),
            self.metadata.get("version").map_or("?", String::as_str),
            sc.seed,
            sc.particles,
            sc.volume_fraction,
            sc.stokes().map_or("none".into(), |s| s.to_string()),
        )?;
        writeln!(f, "channels:")?;
        for c in self.channels.values() {
            writeln!(
                f,
                "  {:<13} {:<22} {:>9} messages {:>10.2} MB",
                c.topic,
                c.schema,
                c.messages,
                mb(c.bytes)
            )?;
        }
        writeln!(
            f,
            "time span of /state: t = {} .. {}; {} collisions by the last state",
            self.span.0, self.span.1, self.collisions
        )?;
        writeln!(
            f,
            "overlap audit (parry): {} states, none deeper than {:e} radii",
            self.states,
            crate::md::audit::OVERLAP_TOLERANCE
        )?;
        if has_collisions(&self.channels) {
            writeln!(
                f,
                "collision log: matches the collision counts of the states"
            )?;
        }
        if has_collisions(&self.channels) {
            writeln!(
                f,
                "contacts: {} of {} logged collisions checked touching (to {:e} radii) through their logged image, with the collision rule's impulse, by a flight from the state before; the others' particles had collided since",
                self.contacts.0, self.contacts.1, CONTACT_TOLERANCE
            )?;
        }
        match self.energy {
            Some(bins) => writeln!(
                f,
                "energy identity: recomputed from the {bins} logged bins, equal to the run's summary"
            )?,
            None => writeln!(
                f,
                "energy identity: not checked (no summary in the log's end record)"
            )?,
        }
        let reading = (self.read_seconds - self.audit_seconds).max(1e-9);
        writeln!(
            f,
            "read: {:.2} MB in {:.3} s: {:.0} MB/s reading and decoding, {:.0} MB/s with the audit ({:.3} s)",
            mb(self.file_bytes),
            self.read_seconds,
            mb(self.file_bytes) / reading,
            mb(self.file_bytes) / self.read_seconds.max(1e-9),
            self.audit_seconds
        )?;
        match &self.reproduced {
            Some(r) => writeln!(
                f,
                "{}",
                r.line(has_collisions(&self.channels), self.resimulate_seconds)
            ),
            None => writeln!(
                f,
                "re-simulation: skipped; --resimulate sample or all to re-simulate"
            ),
        }
    }
}
