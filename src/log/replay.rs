//! Reading a log back and verifying it (`shearbox replay`).
//!
//! Verification has three parts:
//! - the checks of the log against itself (module `checks`): every `/state` in the scenario's
//!   box, in order and free of overlap deeper than [`run::OVERLAP_TOLERANCE`] (independent
//!   parry audit); every logged collision in contact at its time through its image, with the
//!   collision rule's impulse; the summary's energy identity recomputed from the logged bins;
//! - the collision counters of successive states grow, and by exactly the number of
//!   `/collisions` messages between them when collisions were logged;
//! - the run is re-simulated with the logged schedule from its first state (an exact engine
//!   snapshot; for a log that is not a continuation it must be the scenario's initial state),
//!   and every state and collision it produces must equal the logged bytes bit for bit.
//!
//! A file cut short (a killed writer) is read up to its last complete chunk; the replay says so.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use mcap::read::{ChunkFlattener, Options};
use mcap::records::Record;

use super::checks::{
    AUDIT_BATCH, CONTACT_TOLERANCE, Contacts, audit_all, check_state, check_summary,
};
use super::{LogError, Schedule, Sink, Tap};
use super::{encode, read};
use crate::md::{Setup, Snapshot};
use crate::run::{self, Control, Resumed};
use crate::scenario::Scenario;

/// What a replay does besides reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Re-simulate the run and compare it with the log bit for bit.
    pub resimulate: bool,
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
    /// States and collisions the re-simulation reproduced, if run.
    pub reproduced: Option<(usize, u64)>,
    /// Why reading stopped before the end of the file, if it did.
    pub truncated: Option<String>,
    /// File size in bytes.
    pub file_bytes: u64,
    /// Seconds spent reading, decoding and auditing.
    pub read_seconds: f64,
    /// Of those, seconds spent in the overlap audit.
    pub audit_seconds: f64,
    /// Seconds spent re-simulating.
    pub resimulate_seconds: f64,
}

/// Read and verify the log at `path`.
pub fn replay(path: &Path, options: ReplayOptions) -> Result<Replay, LogError> {
    let shown = path.display().to_string();
    let buf = std::fs::read(path).map_err(|e| LogError::Read {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    if !buf.starts_with(mcap::MAGIC) {
        return Err(LogError::Read {
            path: shown,
            reason: "not an MCAP file (no MCAP magic at the start)".into(),
        });
    }
    let started = Instant::now();
    let mut found = scan(&buf, &shown)?;
    found.file_bytes = buf.len() as u64;
    found.read_seconds = started.elapsed().as_secs_f64();
    if options.resimulate {
        let started = Instant::now();
        found.reproduced = Some(resimulate(&buf, &found)?);
        found.resimulate_seconds = started.elapsed().as_secs_f64();
    }
    Ok(found)
}

/// Records of the file in order, chunks unpacked, stopping at the first unreadable record.
pub(super) fn records(buf: &[u8]) -> impl Iterator<Item = Result<Record<'_>, String>> {
    let options = Options::IgnoreEndMagic | Options::ValidateChunkCrcs;
    let reader =
        ChunkFlattener::new_with_options(buf, options).expect("the reader takes any buffer");
    let mut failed = false;
    reader.map_while(move |r| {
        if failed {
            return None;
        }
        failed = r.is_err();
        Some(r.map_err(|e| e.to_string()))
    })
}

/// Payloads of channel `id`, in order, up to the first unreadable record.
fn payloads(buf: &[u8], id: u16) -> impl Iterator<Item = Vec<u8>> + '_ {
    records(buf)
        .map_while(Result::ok)
        .filter_map(move |r| match r {
            Record::Message { header, data } if header.channel_id == id => Some(data.into_owned()),
            _ => None,
        })
}

fn scan(buf: &[u8], shown: &str) -> Result<Replay, LogError> {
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
    let truncated = read::each_record(buf, |record| {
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
            Record::Metadata(m) if m.name == super::RUN_METADATA => {
                let text = m.metadata.get("scenario").cloned().unwrap_or_default();
                let sc = Scenario::from_ron_str(&text, "the log's metadata")
                    .and_then(|s| s.validate().map(|()| s))
                    .map_err(|e| foreign(format!("its scenario does not read back: {e}")))?;
                scenario = Some(sc);
                metadata = Some(m.metadata);
            }
            Record::Metadata(m) if m.name == super::END_METADATA => end = Some(m.metadata),
            Record::Message { header, data } => {
                let Some(ch) = channels.get_mut(&header.channel_id) else {
                    return Err(LogError::Corrupt {
                        reason: format!("a message on unknown channel {}", header.channel_id),
                    });
                };
                ch.messages += 1;
                ch.bytes += data.len() as u64;
                let (is_state, is_collision) = (
                    ch.topic == super::STATE_TOPIC,
                    ch.topic == super::COLLISION_TOPIC,
                );
                if is_collision {
                    let collision = encode::decode_collision(&data)?;
                    collisions_since += 1;
                    if let Some(contacts) = &mut contacts {
                        contacts.check(&collision)?;
                    }
                }
                if ch.topic == super::OBSERVABLES_TOPIC {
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
    let (Some(metadata), Some(scenario)) = (metadata, scenario) else {
        return Err(foreign(format!(
            "no \"shearbox\" metadata record (topics: {})",
            topics()
        )));
    };
    if !channels.values().any(|c| c.topic == super::STATE_TOPIC) {
        return Err(foreign(format!("no /state channel (topics: {})", topics())));
    }
    if states == 0 {
        return Err(LogError::Corrupt {
            reason: match &truncated {
                Some(why) => {
                    format!("no complete /state message before the file breaks off ({why})")
                }
                None => "the /state channel has no messages".into(),
            },
        });
    }
    let energy = check_summary(&scenario, bins, end.as_ref())?;
    Ok(Replay {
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
        truncated,
        file_bytes: 0,
        read_seconds: 0.0,
        audit_seconds,
        resimulate_seconds: 0.0,
    })
}

fn has_collisions(channels: &BTreeMap<u16, ChannelSummary>) -> bool {
    channels.values().any(|c| c.topic == super::COLLISION_TOPIC)
}

/// The schedule the log was written with, from its metadata.
fn schedule(found: &Replay) -> Result<Schedule, LogError> {
    let get = |key: &str| {
        found.metadata.get(key).ok_or_else(|| LogError::Corrupt {
            reason: format!("the shearbox metadata record has no {key:?}"),
        })
    };
    let parse_err = |key: &str| LogError::Corrupt {
        reason: format!("the shearbox metadata field {key:?} does not parse"),
    };
    Ok(Schedule {
        state_every: get("state_every")?
            .parse()
            .map_err(|_| parse_err("state_every"))?,
        // Frames do not change the run, so the replay takes none.
        scene_fps: 0.0,
        collisions: get("collisions")?
            .parse()
            .map_err(|_| parse_err("collisions"))?,
    })
}

/// The [`Sink`] of a re-simulation: compares what the run produces with the log.
struct Expect<S, C> {
    states: S,
    collisions: C,
    /// States to compare: all, less the last of a run that was stopped early (its stopping
    /// point is not part of the scenario).
    wanted: usize,
    matched: (usize, u64),
    stop: Arc<AtomicBool>,
    /// Encoding buffer.
    buf: Vec<u8>,
}

impl<S: Iterator<Item = Vec<u8>>, C: Iterator<Item = Vec<u8>>> Expect<S, C> {
    /// Compare the re-simulation's next state, encoded as `data`, with the log's.
    fn compare(&mut self, t: f64, data: &[u8]) -> Result<(), LogError> {
        let k = self.matched.0;
        let Some(logged) = self.states.next() else {
            return Err(LogError::Corrupt {
                reason: format!("state {k} could be read once but not twice"),
            });
        };
        if logged != data {
            return Err(LogError::Mismatch {
                reason: format!("state {k} at t = {t}: {}", difference(&logged, data)),
            });
        }
        self.matched.0 += 1;
        if self.matched.0 == self.wanted {
            self.stop.store(true, Ordering::Relaxed);
        }
        Ok(())
    }
}

impl<S: Iterator<Item = Vec<u8>>, C: Iterator<Item = Vec<u8>>> Sink for Expect<S, C> {
    fn state(&mut self, setup: &Setup, origin: f64, snapshot: Snapshot) -> Result<(), LogError> {
        if self.matched.0 == self.wanted {
            return Ok(());
        }
        let t = snapshot.now;
        let mut made = std::mem::take(&mut self.buf);
        encode::encode_snapshot(setup, origin, &snapshot, &mut made);
        let compared = self.compare(t, &made);
        self.buf = made;
        compared
    }

    fn collision(&mut self, _t: f64, data: &[u8; encode::COLLISION_BYTES]) -> Result<(), LogError> {
        if self.matched.0 == self.wanted {
            return Ok(());
        }
        match self.collisions.next() {
            Some(logged) if logged == data => {
                self.matched.1 += 1;
                Ok(())
            }
            Some(logged) => Err(LogError::Mismatch {
                reason: format!(
                    "collision {} of the re-simulation {:?} differs from the logged {:?}",
                    self.matched.1,
                    encode::decode_collision(data)?,
                    encode::decode_collision(&logged)?
                ),
            }),
            // A truncated log ends its collisions early; its states bound what is compared.
            None => Ok(()),
        }
    }
}

/// Where a re-simulated state first differs from the logged one.
fn difference(logged: &[u8], made: &[u8]) -> String {
    let (Ok(a), Ok(b)) = (encode::decode_state(logged), encode::decode_state(made)) else {
        return "the logged state does not decode".into();
    };
    if a.time != b.time || a.collisions != b.collisions || a.events != b.events {
        return format!(
            "logged at t = {} after {} collisions and {} events, re-simulated at t = {} after {} and {}",
            a.time, a.collisions, a.events, b.time, b.collisions, b.events
        );
    }
    match a
        .particles
        .iter()
        .zip(&b.particles)
        .position(|(x, y)| x != y)
    {
        Some(p) => format!(
            "particle {p} is logged at r = {:?}, C = {:?}, re-simulated at r = {:?}, C = {:?}",
            a.particles[p].0.as_slice(),
            a.particles[p].1.as_slice(),
            b.particles[p].0.as_slice(),
            b.particles[p].1.as_slice()
        ),
        None => "the headers or engine sections differ".into(),
    }
}

/// Re-run the logged scenario with the logged schedule, comparing as it goes.
fn resimulate(buf: &[u8], found: &Replay) -> Result<(usize, u64), LogError> {
    let id = |topic: &str| {
        found
            .channels
            .iter()
            .find(|(_, c)| c.topic == topic)
            .map(|(&id, _)| id)
    };
    let state_id = id(super::STATE_TOPIC).expect("scan found /state");
    let schedule = schedule(found)?;
    let stopped_early = found
        .end
        .as_ref()
        .is_some_and(|e| e.get("partial").is_some_and(|p| p == "true"));
    let wanted = found.states - usize::from(stopped_early && found.states > 1);
    let control = Control::default();
    let collisions = id(super::COLLISION_TOPIC)
        .into_iter()
        .flat_map(|c| payloads(buf, c));
    let sink = Expect {
        states: payloads(buf, state_id),
        collisions,
        wanted,
        matched: (0, 0),
        stop: control.stop.clone(),
        buf: Vec::new(),
    };
    let sc = &found.scenario;
    let first = payloads(buf, state_id)
        .next()
        .expect("scan read a first state");
    let (origin, snapshot) = encode::decode_snapshot(&first)?;
    if !found.metadata.contains_key("resumed_from") {
        let initial = run::build(sc).map_err(|e| LogError::Mismatch {
            reason: format!("the logged scenario cannot be rebuilt: {e}"),
        })?;
        let mut expected = Vec::new();
        encode::encode_state(&initial, initial.now(), &mut expected);
        if expected != first {
            return Err(LogError::Mismatch {
                reason: format!(
                    "the first state is not the scenario's initial state: {}",
                    difference(&expected, &first)
                ),
            });
        }
    }
    let mut sim = super::resume::restore(sc, &snapshot)?;
    let from = Resumed {
        start: origin,
        bin_start: snapshot.bin.t0,
        bins: Vec::new(),
    };
    let mut tap = Tap::resumed(sink, schedule, origin);
    let unwrap = |e: run::RunError| match e {
        run::RunError::Log(e) => e,
        other => LogError::Mismatch {
            reason: format!("the re-simulation failed: {other}"),
        },
    };
    run::measure_resumed(sc, &mut sim, &control, Some(&mut tap), from).map_err(unwrap)?;
    let sink = tap.close(&sim)?;
    if sink.matched.0 < wanted {
        return Err(LogError::Mismatch {
            reason: format!(
                "the re-simulation ended at t = {} with {} of the {wanted} logged states",
                sim.now(),
                sink.matched.0
            ),
        });
    }
    Ok(sink.matched)
}

impl std::fmt::Display for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sc = &self.scenario;
        let status = match (&self.truncated, &self.end) {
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
            run::OVERLAP_TOLERANCE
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
        match self.reproduced {
            Some((states, collisions)) => writeln!(
                f,
                "re-simulation: {states} states{} reproduced bit for bit in {:.2} s",
                if has_collisions(&self.channels) {
                    format!(" and {collisions} collisions")
                } else {
                    String::new()
                },
                self.resimulate_seconds
            ),
            None => writeln!(f, "re-simulation: skipped"),
        }
    }
}
