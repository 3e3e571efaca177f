//! The re-simulation of `shearbox replay` alongside the reading.
//!
//! The reading hands each segment (module `segments`) to worker threads as soon as its two
//! states, and the collisions between them, are decoded, and goes on decompressing and checking
//! the rest of the file while they re-simulate it: on two cores the re-simulation of every
//! segment no longer waits for the whole file, nor reads its chunks a second time.
//!
//! Contracts:
//! - the segments re-simulated are those [`segments::takes`] takes of the whole log, as if
//!   chosen after the reading, and the report lists those that were. Which ones are last, and
//!   whether the very last is left out (a run stopped early, or a log cut before its end
//!   record whose last state may be a stopping point), is known only at the end of the file,
//!   so the two segments read last are held back until then; every earlier one is taken or
//!   dropped as soon as it is read;
//! - the outcome does not depend on the number of threads or on their timing: an error of the
//!   reading and the checks of the log against itself is the replay's error whatever the
//!   re-simulation found, then come the logged schedule and the initial state, then the first
//!   failing segment in log order. Every selected segment before that one is re-simulated;
//!   those after it are skipped;
//! - memory stays bounded whatever the size of the log: at most `threads` segments wait for a
//!   worker (the reading blocks while the queue is full), besides the ones being re-simulated
//!   and the two held back. Each state is copied once out of its chunk and shared by the two
//!   segments it ends and starts.

use std::collections::{BTreeMap, VecDeque};
use std::mem;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread;
use std::time::{Duration, Instant};

use super::segments::{self, Reproduced, Resimulate, Segment};
use super::verify::{Replay, ReplayOptions};
use crate::io::log::encode::{self, StateFrame};
use crate::io::log::{LogError, Schedule};
use crate::scenario::Scenario;

/// Read the log with `read`, which hands its states and collisions to the [`Feed`] it is given,
/// and re-simulate the segments `options` asks for alongside it. Sets the replay's
/// re-simulation and its times.
pub(super) fn read_and_resimulate(
    options: ReplayOptions,
    read: impl FnOnce(&mut Feed) -> Result<Replay, LogError>,
) -> Result<Replay, LogError> {
    let started = Instant::now();
    let shared = Shared::new();
    if options.resimulate == Resimulate::None {
        let mut found = read(&mut Feed::new(Resimulate::None, None, &shared))?;
        found.read_seconds = started.elapsed().as_secs_f64();
        return Ok(found);
    }
    let threads = crate::app::pool::threads(options.threads);
    let (queue, waiting) = sync_channel(threads);
    // Shared by the workers only: once they are all gone, a send fails instead of blocking.
    let waiting = Arc::new(Mutex::new(waiting));
    let (scanned, ending) = thread::scope(|s| {
        for _ in 0..threads {
            let waiting = Arc::clone(&waiting);
            let shared = &shared;
            s.spawn(move || work(shared, &waiting));
        }
        drop(waiting);
        let mut feed = Feed::new(options.resimulate, Some(queue), &shared);
        let scanned = read(&mut feed);
        let read_seconds = (started.elapsed() - feed.waited).as_secs_f64();
        match scanned {
            Ok(mut found) => {
                found.read_seconds = read_seconds;
                let ending = feed.finish(&found);
                if ending.is_err() {
                    shared.abandoned.store(true, Ordering::Relaxed);
                }
                (Ok(found), ending)
            }
            Err(e) => {
                shared.abandoned.store(true, Ordering::Relaxed);
                (Err(e), Ok(0))
            }
        }
    });
    let mut found = scanned?;
    let of = ending?;
    found.resimulate_seconds =
        Duration::from_nanos(shared.busy.load(Ordering::Relaxed)).as_secs_f64();
    let mut done = shared
        .done
        .into_inner()
        .expect("no worker panics holding the results");
    done.sort_by_key(|d| d.0);
    let mut collisions = 0;
    let mut segments = Vec::with_capacity(done.len());
    for (k, outcome) in done {
        collisions += outcome?;
        segments.push(k);
    }
    let starts = segments
        .iter()
        .enumerate()
        .filter(|&(i, &k)| i == 0 || segments[i - 1] + 1 != k)
        .count();
    found.reproduced = Some(Reproduced {
        selection: options.resimulate,
        states: segments.len() + starts,
        segments,
        of,
        collisions,
        threads,
    });
    Ok(found)
}

/// What the reading shares with the workers.
struct Shared {
    /// The scenario (with `max_events` lifted) and the schedule of the segments; set before
    /// the first segment is queued.
    plan: OnceLock<(Scenario, Schedule)>,
    /// The first segment found failing so far (`usize::MAX`: none).
    failed: AtomicUsize,
    /// Set when the replay fails whatever the segments do: those still queued are dropped.
    abandoned: AtomicBool,
    /// The outcome of every segment re-simulated.
    done: Mutex<Vec<(usize, Result<u64, LogError>)>>,
    /// Nanoseconds the workers spent re-simulating, added up.
    busy: AtomicU64,
}

impl Shared {
    fn new() -> Self {
        Shared {
            plan: OnceLock::new(),
            failed: AtomicUsize::new(usize::MAX),
            abandoned: AtomicBool::new(false),
            done: Mutex::new(Vec::new()),
            busy: AtomicU64::new(0),
        }
    }
}

/// A worker: re-simulates the queued segments until the queue closes.
fn work(shared: &Shared, waiting: &Mutex<Receiver<Segment>>) {
    loop {
        let next = waiting
            .lock()
            .expect("no worker panics holding the queue")
            .recv();
        let Ok(segment) = next else {
            return;
        };
        if shared.abandoned.load(Ordering::Relaxed)
            || segment.k > shared.failed.load(Ordering::Relaxed)
        {
            continue;
        }
        let (sc, schedule) = shared
            .plan
            .get()
            .expect("the plan is set before the first segment is queued");
        let started = Instant::now();
        let outcome = segments::check(sc, *schedule, &segment);
        let nanos = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
        shared.busy.fetch_add(nanos, Ordering::Relaxed);
        if outcome.is_err() {
            shared.failed.fetch_min(segment.k, Ordering::Relaxed);
        }
        shared
            .done
            .lock()
            .expect("no worker panics holding the results")
            .push((segment.k, outcome));
    }
}

/// The reading's end of the pipeline: takes the states and collisions in log order, makes them
/// into segments and queues those selected.
pub(super) struct Feed<'a> {
    selection: Resimulate,
    /// `None` when nothing is re-simulated, or nothing more can be.
    queue: Option<SyncSender<Segment>>,
    shared: &'a Shared,
    /// States read.
    states: usize,
    /// The last state read, and its time.
    last: Option<(Arc<Vec<u8>>, f64)>,
    /// State 0, for the check of the initial state.
    first: Option<Arc<Vec<u8>>>,
    /// The collisions since the last state.
    collisions: Vec<u8>,
    /// The segments read last, not yet taken or dropped: at most two.
    held: VecDeque<Segment>,
    /// Why the segments cannot be re-simulated, found at the first state.
    unplanned: Option<LogError>,
    /// The collision count of the last state read.
    counted: Option<u64>,
    /// Whether the last state read is one the run takes whatever comes after it: one on the
    /// schedule, or the one at the scenario's end. The last state of a log without its end
    /// record may be where the run was stopped, which no re-simulation reaches.
    last_is_taken: bool,
    /// Time spent waiting for room in the queue.
    waited: Duration,
}

impl<'a> Feed<'a> {
    fn new(selection: Resimulate, queue: Option<SyncSender<Segment>>, shared: &'a Shared) -> Self {
        Feed {
            selection,
            queue,
            shared,
            states: 0,
            last: None,
            first: None,
            collisions: Vec::new(),
            held: VecDeque::new(),
            unplanned: None,
            counted: None,
            last_is_taken: false,
            waited: Duration::ZERO,
        }
    }

    /// The next `/state` message, `data`, decoded as `frame`, of a log of `sc` with run
    /// `metadata`: checked by the reading so far as it goes.
    pub(super) fn state(
        &mut self,
        data: &[u8],
        frame: &StateFrame,
        sc: &Scenario,
        metadata: &BTreeMap<String, String>,
    ) {
        if self.queue.is_none() {
            return;
        }
        let time = frame.time;
        if self.states == 0 {
            match segments::schedule(metadata) {
                Ok(schedule) => {
                    let lifted = Scenario {
                        max_events: None,
                        ..sc.clone()
                    };
                    self.shared.plan.get_or_init(|| (lifted, schedule));
                }
                Err(e) => {
                    self.unplanned = Some(e);
                    self.queue = None;
                    return;
                }
            }
        }
        let every = self.shared.plan.get().map_or(0, |p| p.1.state_every);
        let scheduled = self.counted.is_some_and(|before| {
            every > 0 && frame.collisions.is_multiple_of(every) && frame.collisions > before
        });
        // Computed as the run computes its end.
        let at_end = encode::decode_origin(data).is_ok_and(|t| time == t + sc.warmup + sc.measure);
        self.last_is_taken = scheduled || at_end;
        self.counted = Some(frame.collisions);
        let state = Arc::new(data.to_vec());
        if self.states == 0 {
            self.first = Some(Arc::clone(&state));
        }
        let collisions = mem::take(&mut self.collisions);
        if let Some(from) = self.last.replace((Arc::clone(&state), time)) {
            self.held.push_back(Segment {
                k: self.states - 1,
                from,
                to: (state, time),
                collisions,
            });
        }
        self.states += 1;
        // With `states` read, the log has at least `states - 1` segments, and any such log
        // takes or drops segment `states - 4` and those before alike.
        if self.held.len() > 2 {
            let segment = self.held.pop_front().expect("three held");
            if segments::takes(self.selection, segment.k + 2, segment.k) {
                self.queue(segment);
            }
        }
    }

    /// The next `/collisions` message, `data` (checked to have the collision layout's size).
    pub(super) fn collision(&mut self, data: &[u8]) {
        if self.queue.is_some() && self.last.is_some() {
            self.collisions.extend_from_slice(data);
        }
    }

    fn queue(&mut self, segment: Segment) {
        if segment.k > self.shared.failed.load(Ordering::Relaxed) {
            return;
        }
        let Some(queue) = &self.queue else {
            return;
        };
        let started = Instant::now();
        // Only fails once every worker is gone (a panic, which the scope passes on).
        if queue.send(segment).is_err() {
            self.queue = None;
        }
        self.waited += started.elapsed();
    }

    /// Segments of the log `found`: its states less one, less the last if it may be the
    /// stopping point of a run stopped early (as its end record says, or as a log without one
    /// may be).
    fn segments_of(&self, found: &Replay) -> usize {
        let stopped = match &found.end {
            Some(end) => end.get("partial").is_some_and(|p| p == "true"),
            None => !self.last_is_taken,
        };
        found.states - 1 - usize::from(stopped && found.states > 1)
    }

    /// The reading of `found` is done: queue the segments held back that the selection takes,
    /// close the queue and check the initial state while the workers finish. Returns the
    /// number of segments of the log, or the error that comes before the segments', if any.
    fn finish(mut self, found: &Replay) -> Result<usize, LogError> {
        let of = self.segments_of(found);
        for segment in mem::take(&mut self.held) {
            if segments::takes(self.selection, of, segment.k) {
                self.queue(segment);
            }
        }
        self.queue = None;
        if let Some(e) = self.unplanned {
            return Err(e);
        }
        if !found.metadata.contains_key("resumed_from") {
            let (sc, _) = self.shared.plan.get().expect("a log has a state");
            segments::initial(sc, self.first.as_ref().expect("a log has a state"))?;
        }
        Ok(of)
    }
}
