//! Event calendar of the EDMD engine.
//!
//! This module owns the ordering of future events and nothing else: it knows slots (particle
//! indices, plus a few extra indices the engine reserves for system events) and one pending
//! time per slot. What an event *is*, and whether it is still valid, stays with the engine.
//!
//! # Contract
//!
//! * Each slot in `0..slots` has at most one pending time; [`Calendar::schedule`] replaces it,
//!   and scheduling `+inf` is the same as [`Calendar::cancel`].
//! * [`Calendar::pop`] / [`Calendar::peek`] yield the earliest pending event, times compared by
//!   IEEE-754 total order, ties broken by the smaller slot. The result is a pure function of
//!   the call sequence: no hashing seeds, no dependence on insertion order, so runs are
//!   reproducible bit for bit.
//! * Every implementation returns the same pop sequence for the same calls (checked against a
//!   brute-force reference by the property tests below).
//!
//! # Implementations and the default
//!
//! * [`Blocks`]: Smallenburg's calendar of short time blocks; only the block being served is a
//!   heap, later blocks are unsorted lists (see its module).
//! * [`LazyHeap`]: a binary heap that never deletes in place. Rescheduling pushes a fresh entry
//!   and bumps the slot's generation stamp, which turns the old entry stale; stale entries are
//!   skipped when they surface and swept out once they exceed three per slot.
//! * [`IndexedQueue`]: an addressable heap (`priority_queue`) that updates a slot's one entry.
//!
//! [`DefaultCalendar`] is [`Blocks`]. In the engine at N = 10^4 it serves the same events as
//! [`LazyHeap`] with fewer instructions per collision (`valgrind --tool=callgrind`, the
//! README's differential method): 62.4k against 64.8k at phi = 0.01 and St = 10, 11.2k against
//! 11.7k for the ballistic gas at phi = 0.3, 36.7k against 38.8k at phi = 0.01. Each schedule
//! is a push onto a short list instead of a sift through a heap of one entry per particle, and
//! the heap that is sifted holds a few entries. It takes 40–65 bytes per particle in all (a head
//! per block of the ring, a 24-byte node per entry held, see `ring`; the stamps; the overflow
//! list).
//!
//! Between the two heaps, [`LazyHeap`] was the faster at both sizes in the EDMD "hold"
//! benchmark (`cargo bench --bench scheduler`: pop the earliest event, reschedule its slot and
//! two random partner slots). Time per hold, point estimates of 10 criterion runs each, on a
//! shared 2-core VM running at load ~4 (hence the spread; compare the implementations, not the
//! absolute values):
//!
//! | slots | `LazyHeap` median (best) | `IndexedQueue` median (best) |
//! |-------|--------------------------|------------------------------|
//! | 1e4   | 1.24 µs (0.80 µs)        | 1.28 µs (0.96 µs)            |
//! | 1e6   | 6.91 µs (4.68 µs)        | 8.60 µs (6.65 µs)            |
//!
//! At 1e6 the lazy heap is clearly ahead; at 1e4 it leads but within the noise. It does more
//! sifting (each rescheduled partner leaves a stale entry, about two extra pops per hold), yet
//! each sift step touches one contiguous array of 16-byte entries with an integer compare. The
//! indexed queue's heap holds indices, so every sift step reads priorities through the map's
//! entry array and rewrites a position table, on top of a hash lookup per update; those
//! scattered accesses dominate once the arrays no longer fit in cache.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

mod blocks;
mod indexed;
mod ring;
pub use blocks::Blocks;
pub use indexed::IndexedQueue;

/// Event calendar: at most one pending time per slot; earliest first, ties broken by smaller slot.
///
/// Slots are `0..slots` as given to [`Calendar::with_slots`]; every method that
/// takes a slot panics if it is out of range.
// The engine's contract fixes this trait's surface; emptiness is `len() == 0`.
#[allow(clippy::len_without_is_empty)]
pub trait Calendar {
    /// Creates an empty calendar for slots `0..slots`.
    fn with_slots(slots: usize) -> Self
    where
        Self: Sized;

    /// Set (replace) the pending time of `slot`. Times are finite f64 >= 0 or +inf (= nothing pending; may also just remove).
    ///
    /// Scheduling `+inf` leaves `slot` with nothing pending. NaN or negative
    /// times are a caller bug and trip a debug assertion.
    fn schedule(&mut self, slot: usize, time: f64);

    /// Remove any pending event of `slot`.
    ///
    /// A no-op if nothing is pending.
    fn cancel(&mut self, slot: usize);

    /// Remove and return the earliest (slot, time).
    ///
    /// Returns `None` when nothing is pending.
    fn pop(&mut self) -> Option<(usize, f64)>;

    /// Earliest pending without removing.
    ///
    /// Takes `&mut self` so lazy implementations may discard stale entries;
    /// the observable state is unchanged.
    fn peek(&mut self) -> Option<(usize, f64)>;

    /// Guesses, with no work and possibly stale, for warming the cache: `0` at the slot served
    /// next, `1` and `2` at the two candidates for the one after it.
    fn upcoming(&self, _k: usize) -> Option<usize> {
        None
    }

    /// Slot `k < 2` of those its own look ahead read at the last pop: for warming the cache.
    fn scouted(&self, _k: usize) -> Option<usize> {
        None
    }

    /// Ask for what scheduling an event at `time` will write (a hint, for a schedule that
    /// other work still precedes; it changes nothing).
    fn warm(&self, _time: f64) {}

    /// Number of slots with a pending event.
    fn len(&self) -> usize;

    /// Bytes this calendar holds on the heap (its share of the memory per particle).
    fn heap_bytes(&self) -> usize;
}

/// The calendar the engine uses; chosen by benchmark (see the module docs).
pub type DefaultCalendar = Blocks;

/// Event time stored as its IEEE-754 total-order key.
///
/// Unsigned comparison of the key orders times exactly as [`f64::total_cmp`]
/// does, deterministic for every bit pattern, and is a single integer compare
/// inside the heap sifts that dominate both calendars.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Time(u64);

impl Time {
    const SIGN: u64 = 1 << 63;

    fn new(time: f64) -> Self {
        let bits = time.to_bits();
        // Negatives reverse order under their magnitude bits, so flip them
        // all; positives only need to sort above every negative.
        Self(if bits & Self::SIGN != 0 {
            !bits
        } else {
            bits | Self::SIGN
        })
    }

    fn get(self) -> f64 {
        f64::from_bits(if self.0 & Self::SIGN != 0 {
            self.0 & !Self::SIGN
        } else {
            !self.0
        })
    }
}

fn debug_check_time(time: f64) {
    // `>=` is false for NaN, so this rejects NaN as well as negatives.
    debug_assert!(time >= 0.0, "event time must be >= 0 or +inf, got {time}");
}

/// Heap entry of [`LazyHeap`]. Field order is the sort order: time, then slot;
/// the stamp only makes `Ord` total among entries of the same slot and time.
/// `u32` fields keep an entry at 16 bytes, which matters once the heap
/// outgrows the cache.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Entry {
    time: Time,
    slot: u32,
    stamp: u32,
}

/// Per-slot generation stamps: the lazy-deletion bookkeeping of [`LazyHeap`] and [`Blocks`].
///
/// A slot's stamp is odd while an event is pending, and that event's stored entry carries exactly
/// this stamp; every other stored entry of the slot is stale. Keeping "pending" in the parity
/// avoids a second per-slot array. Moving to a new generation can wrap the counter, after which
/// it revisits stamps that buried entries of the slot may carry: the owner must then drop the
/// slot's stored entries by slot, not by stamp (they are all stale, since the new entry is
/// stored only after the stamp moves).
#[derive(Clone, Debug)]
pub(crate) struct Stamps {
    of: Vec<u32>,
    pending: usize,
}

impl Stamps {
    fn new(slots: usize) -> Self {
        Stamps {
            of: crate::md::memory::filled(slots, 0),
            pending: 0,
        }
    }

    /// Whether an entry of `slot` with `stamp` is the slot's live one.
    #[inline]
    fn live(&self, slot: u32, stamp: u32) -> bool {
        self.of[slot as usize] == stamp
    }

    /// Ask for `slot`'s stamp, to be read soon (a hint that changes no value).
    #[inline]
    fn warm(&self, slot: u32) {
        if let Some(s) = self.of.get(slot as usize) {
            crate::prefetch(s);
        }
    }

    /// The stamp of a new event for `slot` (the next odd one: +1 from idle, +2 when replacing),
    /// and whether the counter wrapped.
    #[inline]
    fn renew(&mut self, slot: usize) -> (u32, bool) {
        let step = if self.of[slot].is_multiple_of(2) {
            self.pending += 1;
            1
        } else {
            2
        };
        self.advance(slot, step)
    }

    /// End `slot`'s pending event (popped or cancelled), if it has one: `Some(wrapped)`.
    #[inline]
    fn end(&mut self, slot: usize) -> Option<bool> {
        (self.of[slot] % 2 == 1).then(|| {
            self.pending -= 1;
            self.advance(slot, 1).1
        })
    }

    fn advance(&mut self, slot: usize, step: u32) -> (u32, bool) {
        // 2^32 is even, so wrapping keeps the pending parity.
        let (stamp, wrapped) = self.of[slot].overflowing_add(step);
        self.of[slot] = stamp;
        (stamp, wrapped)
    }

    fn slots(&self) -> usize {
        self.of.len()
    }

    fn bytes(&self) -> usize {
        self.of.capacity() * std::mem::size_of::<u32>()
    }
}

/// Binary heap with lazy deletion through per-slot generation stamps (`Stamps`).
///
/// `schedule` is one heap push and `cancel` is O(1); entries made stale by
/// either are discarded when they reach the top. When stale entries exceed
/// three per slot the heap is compacted, so it never holds more than
/// `4 * slots` entries.
///
/// [`Calendar::with_slots`] panics if `slots` exceeds `u32::MAX`.
#[derive(Clone, Debug)]
pub struct LazyHeap {
    heap: BinaryHeap<Reverse<Entry>>,
    stamps: Stamps,
}

impl LazyHeap {
    /// Drops stale entries off the top and returns the live minimum, if any.
    fn live_top(&mut self) -> Option<Entry> {
        while let Some(&Reverse(top)) = self.heap.peek() {
            if self.stamps.live(top.slot, top.stamp) {
                return Some(top);
            }
            self.heap.pop();
        }
        None
    }

    /// Removes every stale entry, and with `wrapped` every entry of that slot (see [`Stamps`]).
    fn compact(&mut self, wrapped: Option<usize>) {
        let stamps = &self.stamps;
        self.heap
            .retain(|Reverse(e)| Some(e.slot as usize) != wrapped && stamps.live(e.slot, e.stamp));
    }
}

impl Calendar for LazyHeap {
    fn with_slots(slots: usize) -> Self {
        assert!(
            u32::try_from(slots).is_ok(),
            "LazyHeap stores slots as u32; {slots} slots do not fit"
        );
        Self {
            heap: BinaryHeap::with_capacity(slots),
            stamps: Stamps::new(slots),
        }
    }

    fn schedule(&mut self, slot: usize, time: f64) {
        debug_check_time(time);
        if time == f64::INFINITY {
            self.cancel(slot);
            return;
        }
        let (stamp, wrapped) = self.stamps.renew(slot);
        if wrapped {
            self.compact(Some(slot));
        }
        self.heap.push(Reverse(Entry {
            time: Time::new(time),
            // Lossless: `with_slots` checked that every slot fits in `u32`.
            slot: slot as u32,
            stamp,
        }));
        // Only pushes grow the heap, so checking here bounds memory. A sweep
        // costs O(heap) and happens after >= 3 * slots stale entries piled
        // up, i.e. amortised O(1) per schedule.
        if self.heap.len() > self.stamps.pending + 3 * self.stamps.slots() {
            self.compact(None);
        }
    }

    fn cancel(&mut self, slot: usize) {
        if self.stamps.end(slot) == Some(true) {
            self.compact(Some(slot));
        }
    }

    fn pop(&mut self) -> Option<(usize, f64)> {
        let top = self.live_top()?;
        self.heap.pop();
        if self.stamps.end(top.slot as usize) == Some(true) {
            self.compact(Some(top.slot as usize));
        }
        Some((top.slot as usize, top.time.get()))
    }

    fn peek(&mut self) -> Option<(usize, f64)> {
        self.live_top().map(|e| (e.slot as usize, e.time.get()))
    }

    fn len(&self) -> usize {
        self.stamps.pending
    }

    fn heap_bytes(&self) -> usize {
        self.heap.capacity() * std::mem::size_of::<Reverse<Entry>>() + self.stamps.bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Brute-force model of the contract: one optional time per slot, scanned.
    struct Reference(Vec<Option<f64>>);

    impl Reference {
        fn schedule(&mut self, slot: usize, time: f64) {
            self.0[slot] = (time != f64::INFINITY).then_some(time);
        }

        fn cancel(&mut self, slot: usize) {
            self.0[slot] = None;
        }

        fn peek(&self) -> Option<(usize, f64)> {
            self.0
                .iter()
                .enumerate()
                .filter_map(|(slot, t)| t.map(|t| (slot, t)))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        }

        fn pop(&mut self) -> Option<(usize, f64)> {
            let top = self.peek()?;
            self.0[top.0] = None;
            Some(top)
        }

        fn len(&self) -> usize {
            self.0.iter().filter(|t| t.is_some()).count()
        }
    }

    #[derive(Clone, Debug)]
    enum Op {
        Schedule(usize, f64),
        Cancel(usize),
        Pop,
        Peek,
    }

    fn time() -> impl Strategy<Value = f64> {
        prop_oneof![
            // A handful of exact values so ties (same time, different slots,
            // and re-scheduling a slot to its current time) are common.
            3 => (0u8..6).prop_map(|k| f64::from(k) * 0.25),
            3 => 0.0..1e6f64,
            1 => Just(f64::INFINITY),
        ]
    }

    fn ops() -> impl Strategy<Value = (usize, Vec<Op>)> {
        (1usize..=200).prop_flat_map(|slots| {
            let op = prop_oneof![
                5 => (0..slots, time()).prop_map(|(s, t)| Op::Schedule(s, t)),
                1 => (0..slots).prop_map(Op::Cancel),
                3 => Just(Op::Pop),
                1 => Just(Op::Peek),
            ];
            (Just(slots), prop::collection::vec(op, 0..800))
        })
    }

    /// Bitwise view so `-0.0` vs `0.0` or differing NaN payloads cannot hide.
    fn bits(event: Option<(usize, f64)>) -> Option<(usize, u64)> {
        event.map(|(slot, t)| (slot, t.to_bits()))
    }

    proptest! {
        #[test]
        fn every_calendar_matches_reference((slots, ops) in ops()) {
            let mut lazy = LazyHeap::with_slots(slots);
            let mut indexed = IndexedQueue::with_slots(slots);
            let mut blocks = Blocks::with_slots(slots);
            let mut reference = Reference(vec![None; slots]);

            for op in &ops {
                let (a, b, c, want) = match *op {
                    Op::Schedule(s, t) => {
                        lazy.schedule(s, t);
                        indexed.schedule(s, t);
                        blocks.schedule(s, t);
                        reference.schedule(s, t);
                        (None, None, None, None)
                    }
                    Op::Cancel(s) => {
                        lazy.cancel(s);
                        indexed.cancel(s);
                        blocks.cancel(s);
                        reference.cancel(s);
                        (None, None, None, None)
                    }
                    Op::Pop => (lazy.pop(), indexed.pop(), blocks.pop(), reference.pop()),
                    Op::Peek => (lazy.peek(), indexed.peek(), blocks.peek(), reference.peek()),
                };
                prop_assert_eq!(bits(a), bits(want), "LazyHeap after {:?}", op);
                prop_assert_eq!(bits(b), bits(want), "IndexedQueue after {:?}", op);
                prop_assert_eq!(bits(c), bits(want), "Blocks after {:?}", op);
                prop_assert_eq!(blocks.len(), reference.len());
                prop_assert!(blocks.stored() <= 4 * slots, "Blocks memory unbounded");
                prop_assert_eq!(lazy.len(), reference.len());
                prop_assert_eq!(indexed.len(), reference.len());
                prop_assert!(lazy.heap.len() <= 4 * slots, "LazyHeap memory unbounded");
            }

            loop {
                let want = reference.pop();
                prop_assert_eq!(bits(lazy.pop()), bits(want));
                prop_assert_eq!(bits(indexed.pop()), bits(want));
                prop_assert_eq!(bits(blocks.pop()), bits(want));
                if want.is_none() {
                    break;
                }
            }
        }
    }

    proptest! {
        #[test]
        fn time_key_is_total_cmp(a in any::<f64>(), b in any::<f64>()) {
            prop_assert_eq!(Time::new(a).cmp(&Time::new(b)), a.total_cmp(&b));
            prop_assert_eq!(Time::new(a).get().to_bits(), a.to_bits());
        }
    }

    #[test]
    fn lazy_heap_survives_stamp_wraparound() {
        let mut lazy = LazyHeap::with_slots(1);
        lazy.schedule(0, 5.0);
        lazy.schedule(0, 1.0);
        assert_eq!(lazy.pop(), Some((0, 1.0)));
        // A stale entry (5.0, stamp 1) is still buried in the heap. Jump the
        // idle counter to just before the wrap; after it, the counter passes
        // stamp 1 again, which must not revive that entry.
        assert_eq!(lazy.heap.len(), 1);
        lazy.stamps.of[0] = u32::MAX - 1;
        lazy.schedule(0, 7.0);
        lazy.schedule(0, 8.0);
        assert_eq!(lazy.stamps.of[0], 1);
        assert_eq!(lazy.pop(), Some((0, 8.0)));
        assert_eq!(lazy.pop(), None);
    }

    #[test]
    fn lazy_heap_compacts_under_repeated_rescheduling() {
        let slots = 8;
        let mut lazy = LazyHeap::with_slots(slots);
        for round in 0..1000u32 {
            for slot in 0..slots {
                lazy.schedule(slot, f64::from(round) + 0.5);
            }
            assert!(lazy.heap.len() <= 4 * slots);
        }
        assert_eq!(lazy.len(), slots);
        let drained: Vec<_> = std::iter::from_fn(|| lazy.pop()).collect();
        let want: Vec<_> = (0..slots).map(|s| (s, 999.5)).collect();
        assert_eq!(drained, want);
    }

    #[test]
    #[should_panic(expected = "out of range")]
    fn indexed_queue_rejects_out_of_range_slot() {
        IndexedQueue::with_slots(3).schedule(3, 1.0);
    }

    #[test]
    #[should_panic(expected = "out of bounds")]
    fn lazy_heap_rejects_out_of_range_slot() {
        LazyHeap::with_slots(3).schedule(3, 1.0);
    }
}
