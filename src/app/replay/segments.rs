//! The re-simulation of `shearbox replay`, segment by segment.
//!
//! Segment `k` of a log is its run from logged state `k` to state `k + 1`. Every `/state` is an
//! exact engine snapshot, so a segment is re-simulated on its own: state `k` is restored (and
//! must encode back to its own bytes), run with the logged schedule until the next state is
//! taken, and that state, and the `/collisions` between the two when they were logged, must
//! equal the logged bytes bit for bit. Whenever anything is re-simulated, the first state of a
//! log that is not a continuation must also be the scenario's initial state.
//!
//! Contracts:
//! - with every segment ([`Resimulate::All`]) this catches whatever re-simulating the whole run
//!   from its first state catches: if states `0..=k` are the run's and state `k + 1` (or a
//!   collision before it) is not, segment `k` finds it. A wrong state is found by the segment
//!   that ends on it; the segment starting from it restores it as it is;
//! - [`Resimulate::Sample`], the default, re-simulates the segments of [`sample`] (the first, the
//!   last and every [`SAMPLE_EVERY`]th), and so checks about a tenth of the states and
//!   collisions; the report says which;
//! - segments run on worker threads while the log is still being read (module `pipeline`);
//!   the outcome does not depend on the number of threads: a failure reports the first
//!   failing segment in log order, and every segment before it is done;
//! - a run stopped early (Ctrl-C, `max_events`) ends on a state that is not part of the
//!   scenario, so its last segment is not re-simulated. Segments run with `max_events` lifted,
//!   since the stop is polled at event counts that depend on where the run started, and it
//!   does not change the trajectory. A log cut before its end record does not say whether its
//!   run was stopped, so its last segment is re-simulated only if it ends on a state of the
//!   schedule or at the scenario's end.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::resume;
use crate::app::run::Tap;
use crate::app::run::{self, Control, Resumed};
use crate::io::log::{LogError, Schedule, Sink, encode};
use crate::md::{Setup, Snapshot};
use crate::scenario::Scenario;

/// Which segments a replay re-simulates (`replay --resimulate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Resimulate {
    /// The first, the last and every 10th segment (about a tenth of the run's cost).
    #[default]
    Sample,
    /// Every segment, on every core (about the run's cost, divided by the cores).
    All,
    /// None: only the checks of the log against itself (what --quick does).
    None,
}

/// Spacing of the segments of [`Resimulate::Sample`].
pub const SAMPLE_EVERY: usize = 10;

/// The segments that [`Resimulate::Sample`] re-simulates out of `segments`, in order: `0`,
/// every multiple of [`SAMPLE_EVERY`], and the last one.
///
/// A fixed share rather than a time budget, so that every replay of a log checks the same
/// segments whatever the machine and its load. The first segment starts from the run's
/// initial state, the last ends on its final state, and the ones between are spread evenly
/// over the run. A tenth costs a tenth of the run; with a state every 1000 collisions at
/// N = 10^4 that is a fraction of the time spent reading the log (README, "Replay").
pub fn sample(segments: usize) -> Vec<usize> {
    (0..segments)
        .filter(|&k| takes(Resimulate::Sample, segments, k))
        .collect()
}

/// What the re-simulation did.
#[derive(Debug, Clone, PartialEq)]
pub struct Reproduced {
    /// The selection asked for.
    pub selection: Resimulate,
    /// The segments re-simulated, in order.
    pub segments: Vec<usize>,
    /// Segments of the log: its states less one, less the stopping point of a run stopped early.
    pub of: usize,
    /// Logged states reproduced bit for bit (the ends of the segments re-simulated).
    pub states: usize,
    /// Logged collisions reproduced bit for bit.
    pub collisions: u64,
    /// Threads the segments ran on.
    pub threads: usize,
}

impl Reproduced {
    /// The report's line, `collisions` saying whether the log has them.
    pub(super) fn line(&self, collisions: bool, seconds: f64) -> String {
        let which = match self.selection {
            Resimulate::All => format!("all {} segments", self.of),
            _ => format!(
                "{} of {} segments (the first, the last and every {SAMPLE_EVERY}th)",
                self.segments.len(),
                self.of
            ),
        };
        let what = match collisions {
            true => format!("{} states and {} collisions", self.states, self.collisions),
            false => format!("{} states", self.states),
        };
        let hint = match self.selection {
            Resimulate::All => "",
            _ => "; --resimulate all for every one",
        };
        format!(
            "re-simulation: {which}, each from its logged state to the next: {what} reproduced bit for bit on {} thread{} alongside the reading ({seconds:.2} s of segments, added up){hint}",
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        )
    }
}

/// Whether `selection` takes segment `k` of a log of `of` segments. It is the same for every
/// `of` from `k + 2` on: only the last segment depends on where the log ends.
pub(super) fn takes(selection: Resimulate, of: usize, k: usize) -> bool {
    k < of
        && match selection {
            Resimulate::All => true,
            Resimulate::Sample => k.is_multiple_of(SAMPLE_EVERY) || k + 1 == of,
            Resimulate::None => false,
        }
}

/// The schedule the log was written with, from its run metadata.
pub(super) fn schedule(metadata: &BTreeMap<String, String>) -> Result<Schedule, LogError> {
    let get = |key: &str| {
        metadata.get(key).ok_or_else(|| LogError::Corrupt {
            path: None,
            reason: format!("the shearbox metadata record has no {key:?}"),
        })
    };
    let parse_err = |key: &str| LogError::Corrupt {
        path: None,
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

/// The first state of a log that is not a continuation must be the scenario's initial state.
pub(super) fn initial(sc: &Scenario, first: &[u8]) -> Result<(), LogError> {
    let initial = run::build(sc).map_err(|e| LogError::Mismatch {
        reason: format!("the logged scenario cannot be rebuilt: {e}"),
    })?;
    let mut expected = Vec::new();
    encode::encode_state(&initial, initial.now(), &mut expected);
    if expected != first {
        return Err(LogError::Mismatch {
            reason: format!(
                "the first state is not the scenario's initial state: {}",
                difference(&expected, first)
            ),
        });
    }
    Ok(())
}

/// A segment's logged messages, as the reading decoded them.
#[derive(Debug, Clone)]
pub(super) struct Segment {
    pub(super) k: usize,
    /// State `k`, and its time.
    pub(super) from: (Arc<Vec<u8>>, f64),
    /// State `k + 1`, and its time.
    pub(super) to: (Arc<Vec<u8>>, f64),
    /// The collisions logged between them, [`encode::COLLISION_BYTES`] each, end to end.
    pub(super) collisions: Vec<u8>,
}

impl Segment {
    /// Logged collision `i` of the segment.
    fn collision(&self, i: usize) -> Option<&[u8]> {
        let b = encode::COLLISION_BYTES;
        self.collisions.get(i * b..(i + 1) * b)
    }
}

/// Re-simulate `segment` of a run of `sc` logged on `schedule` (with `max_events` lifted) and
/// compare it with the log; returns the collisions compared. An error names the segment.
pub(super) fn check(sc: &Scenario, schedule: Schedule, segment: &Segment) -> Result<u64, LogError> {
    run_segment(sc, schedule, segment).map_err(|e| in_segment(e, segment))
}

fn run_segment(sc: &Scenario, schedule: Schedule, segment: &Segment) -> Result<u64, LogError> {
    let (origin, snapshot) = encode::decode_snapshot(&segment.from.0)?;
    let mut sim = resume::restore(sc, &snapshot)?;
    let from = Resumed {
        start: origin,
        bin_start: snapshot.bin.t0,
        bins: Vec::new(),
    };
    let sink = Expect {
        segment,
        matched: (0, 0),
        counted: snapshot.counters.collisions,
        buf: Vec::new(),
    };
    let mut tap = Tap::resumed(sink, schedule, origin);
    run::measure_resumed(sc, &mut sim, &Control::default(), Some(&mut tap), from).map_err(|e| {
        match e {
            run::RunError::Log(e) => e,
            other => LogError::Mismatch {
                reason: format!("the re-simulation failed: {other}"),
            },
        }
    })?;
    let sink = tap.close(&sim)?;
    if !sink.done() {
        return Err(LogError::Mismatch {
            reason: format!(
                "the re-simulation ended at t = {} after {} collisions without taking state {}",
                sim.now(),
                sim.counters().collisions,
                segment.k + 1
            ),
        });
    }
    Ok(sink.matched.1 as u64)
}

/// Say which segment an error is about.
fn in_segment(e: LogError, segment: &Segment) -> LogError {
    let within = |reason: String| {
        format!(
            "segment {} (t = {} .. {}): {reason}",
            segment.k, segment.from.1, segment.to.1
        )
    };
    match e {
        LogError::Mismatch { reason } => LogError::Mismatch {
            reason: within(reason),
        },
        LogError::Corrupt { path, reason } => LogError::Corrupt {
            path,
            reason: within(reason),
        },
        other => other,
    }
}

/// The [`Sink`] of a segment's re-simulation: compares what the run produces with the log.
struct Expect<'a> {
    segment: &'a Segment,
    /// Logged states matched (the segment's two ends) and collisions matched.
    matched: (usize, usize),
    /// Collisions of the run at the segment's start.
    counted: u64,
    /// Encoding buffer.
    buf: Vec<u8>,
}

impl Sink for Expect<'_> {
    fn state(&mut self, setup: &Setup, origin: f64, snapshot: Snapshot) -> Result<(), LogError> {
        if self.done() {
            return Ok(());
        }
        let (k, t) = (self.segment.k, snapshot.now);
        self.buf.clear();
        encode::encode_snapshot(setup, origin, &snapshot, &mut self.buf);
        let (logged, made) = (&self.segment, &self.buf);
        let differs = match self.matched.0 {
            0 if *logged.from.0 != *made => Some(format!(
                "state {k}, restored, does not encode back to itself: {}",
                difference(&logged.from.0, made)
            )),
            1 if *logged.to.0 != *made => Some(format!(
                "state {} at t = {t}: {}",
                k + 1,
                difference(&logged.to.0, made)
            )),
            _ => None,
        };
        if let Some(reason) = differs {
            return Err(LogError::Mismatch { reason });
        }
        self.matched.0 += 1;
        Ok(())
    }

    fn collision(&mut self, _t: f64, data: &[u8; encode::COLLISION_BYTES]) -> Result<(), LogError> {
        let n = self.counted + self.matched.1 as u64 + 1;
        match self.segment.collision(self.matched.1) {
            Some(logged) if logged == data => {
                self.matched.1 += 1;
                Ok(())
            }
            Some(logged) => Err(LogError::Mismatch {
                reason: format!(
                    "collision {n} of the run: re-simulated {:?}, logged {:?}",
                    encode::decode_collision(data)?,
                    encode::decode_collision(logged)?
                ),
            }),
            None => Err(LogError::Mismatch {
                reason: format!(
                    "collision {n} of the run, re-simulated {:?}, is not in the log before state {}",
                    encode::decode_collision(data)?,
                    self.segment.k + 1
                ),
            }),
        }
    }

    fn done(&self) -> bool {
        self.matched.0 >= 2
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sample_is_the_first_the_last_and_every_tenth_segment() {
        assert_eq!(sample(0), Vec::<usize>::new());
        assert_eq!(sample(1), vec![0]);
        assert_eq!(sample(2), vec![0, 1]);
        assert_eq!(sample(10), vec![0, 9]);
        assert_eq!(sample(11), vec![0, 10]);
        assert_eq!(sample(12), vec![0, 10, 11]);
        let s = sample(403);
        assert_eq!(s.len(), 42);
        assert_eq!(&s[..3], &[0, 10, 20]);
        assert_eq!(&s[s.len() - 2..], &[400, 402]);
        // About a tenth of any long log, and the same every time.
        for n in [100, 1000, 12345] {
            let k = sample(n).len();
            assert!(
                k >= n / SAMPLE_EVERY && k <= n / SAMPLE_EVERY + 2,
                "{n}: {k}"
            );
            assert_eq!(sample(n), sample(n));
        }
    }

    #[test]
    fn whether_a_segment_is_taken_depends_on_the_end_of_the_log_only_for_the_last_one() {
        // The replay decides on segment k when it has read k + 2 more segments (module
        // pipeline): any log that long takes it or not alike.
        for selection in [Resimulate::Sample, Resimulate::All, Resimulate::None] {
            for k in 0..45 {
                let early = takes(selection, k + 2, k);
                for of in k + 2..60 {
                    assert_eq!(takes(selection, of, k), early, "{selection:?} {k} of {of}");
                }
                assert!(!takes(selection, k, k), "past the end");
                assert_eq!(takes(selection, k + 1, k), selection != Resimulate::None);
            }
        }
    }
}
