//! [`Blocks`]: the event calendar of short time blocks (Smallenburg's EDMD, docs/physics.md §11).
//!
//! Time is cut into blocks of equal width. Only the block being served is ordered, in a small
//! binary heap; each later block within one turn of a ring is an unsorted list, and anything
//! further ahead waits in an overflow list that is redistributed as the ring turns. Scheduling
//! is then one push onto a short list, and the heap being sifted holds a handful of entries
//! instead of one per particle. The block width is tuned to the event rate, so that a block
//! holds a few events; the order served never depends on it (see [`Blocks`]).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::ring::Ring;
use super::{Calendar, Entry, Stamps, Time, debug_check_time};
use crate::md::memory::PREFETCH_FROM;

/// Served events per block the width is tuned for, and the band outside which it is re-tuned.
const PER_BLOCK: f64 = 2.0;
const RETUNE_BELOW: f64 = 0.5;
const RETUNE_ABOVE: f64 = 8.0;

/// How many blocks ahead of the served one the walks ahead of the drains may go.
const SCOUT_BLOCKS: u64 = 4;

/// Calendar of short time blocks with lazy deletion through per-slot stamps (as [`super::LazyHeap`]).
///
/// Order: an entry's block is `floor(time / width)` computed as `(time * (1 / width)) as u64`,
/// which is monotone in `time`; so every entry of a later block is strictly later than every
/// entry of the block being served, and serving the served block's heap in `Entry` order and
/// then moving on gives exactly the total order of `(time, slot)`. The width only decides how
/// the work is split, never the order.
#[derive(Clone, Debug)]
pub struct Blocks {
    width: f64,
    inverse: f64,
    /// Absolute index of the block being served; every entry of a block up to it is in `near`.
    current: u64,
    near: BinaryHeap<Reverse<Entry>>,
    /// List `b % len` holds the entries of block `b` for `current < b < current + len`.
    ring: Ring,
    /// Entries of blocks `current + ring.len()` and later, brought into the ring when `current`
    /// passes a multiple of its length.
    far: Vec<Entry>,
    /// Smallest block in `far` (`u64::MAX` if none).
    far_min: u64,
    /// Generation per slot (see [`Stamps`]).
    stamps: Stamps,
    /// Entries held anywhere, stale ones included.
    stored: usize,
    tuned: bool,
    /// Whether to ask ahead for the next blocks' nodes and stamps: only where the calendar
    /// outgrows the cache (see [`crate::md::memory`]); below, the hints only add instructions.
    ahead: bool,
    /// Where the two walks ahead of the drains stand, one through the even blocks and one
    /// through the odd: a block after the served one, and the next node of its list to read
    /// (see [`Blocks::scout`]).
    scouts: [(u64, u32); 2],
    /// The slot of the entry each walk read at the last pop (`u32::MAX` if none).
    scouted: [u32; 2],
    /// Blocks moved on to and events served since the width was last checked.
    advanced: u64,
    served: u64,
}

impl Blocks {
    #[inline]
    fn block(&self, time: Time) -> u64 {
        self.block_of(time.get())
    }

    /// The block of `time`, as of its encoded [`Time`] (whose `get` is `time` again).
    #[inline]
    fn block_of(&self, time: f64) -> u64 {
        // Saturating: times beyond 2^64 blocks all land in the last block (in `far`); NaN and
        // negative times in block 0.
        (time * self.inverse) as u64
    }

    #[inline]
    fn live(&self, e: &Entry) -> bool {
        self.stamps.live(e.slot, e.stamp)
    }

    /// File `e` under its block.
    #[inline]
    fn place(&mut self, e: Entry) {
        self.place_in(self.block(e.time), e);
    }

    /// File `e` under block `b`, its block.
    #[inline(always)]
    fn place_in(&mut self, b: u64, e: Entry) {
        if b <= self.current {
            self.near.push(Reverse(e));
        } else if b - self.current < self.ring.len() as u64 {
            self.ring.push(b, e);
        } else {
            self.far_min = self.far_min.min(b);
            self.far.push(e);
        }
    }

    /// Move the overflow entries that now fall within the ring's turn into it.
    fn redistribute(&mut self) {
        let far = std::mem::take(&mut self.far);
        self.far_min = u64::MAX;
        for e in far {
            if self.live(&e) {
                self.place(e);
            } else {
                self.stored -= 1;
            }
        }
    }

    /// Every live entry, the structure emptied.
    fn take_live(&mut self) -> Vec<Entry> {
        let mut all: Vec<Entry> = std::mem::take(&mut self.near)
            .into_iter()
            .map(|Reverse(e)| e)
            .collect();
        self.ring.take_all(&mut all);
        all.append(&mut self.far);
        all.retain(|e| self.stamps.live(e.slot, e.stamp));
        self.far_min = u64::MAX;
        all
    }

    /// Re-file every live entry with blocks of `width`, dropping the stale ones.
    fn rebuild(&mut self, width: f64) {
        let all = self.take_live();
        if width.is_finite() && width > 0.0 && (1.0 / width).is_finite() {
            self.width = width;
            self.inverse = 1.0 / width;
        }
        self.current = all.iter().map(|e| self.block(e.time)).min().unwrap_or(0);
        self.stored = all.len();
        for e in all {
            self.place(e);
        }
        self.advanced = 0;
        self.served = 0;
    }

    /// A width giving about `PER_BLOCK` events a block, from the pending times: `n` events
    /// spread over a mean lead `m` come at a rate of about `n / m`.
    fn tune(&mut self) {
        self.tuned = true;
        let live = self.take_live();
        let lo = live
            .iter()
            .map(|e| e.time.get())
            .fold(f64::INFINITY, f64::min);
        let lead = live.iter().map(|e| e.time.get() - lo).sum::<f64>() / live.len().max(1) as f64;
        let width = if lead > 0.0 {
            PER_BLOCK * lead / live.len() as f64
        } else {
            self.width
        };
        self.stored = live.len();
        self.far = live;
        self.rebuild(width);
    }

    /// Drops stale entries off the served heap, moving on through the blocks as it empties, and
    /// returns the live minimum, if any.
    #[inline(always)]
    fn live_top(&mut self) -> Option<Entry> {
        // Most pops find a live entry on top: that much is inlined, the rest is not.
        if self.tuned
            && let Some(&Reverse(top)) = self.near.peek()
            && self.live(&top)
        {
            return Some(top);
        }
        self.live_top_on()
    }

    /// [`Blocks::live_top`] past a stale or missing top.
    #[inline(never)]
    fn live_top_on(&mut self) -> Option<Entry> {
        if !self.tuned {
            self.tune();
        }
        loop {
            while let Some(&Reverse(top)) = self.near.peek() {
                if self.live(&top) {
                    return Some(top);
                }
                self.near.pop();
                self.stored -= 1;
            }
            if self.ring.held() == 0 {
                if self.far.is_empty() {
                    return None;
                }
                // Nothing within a turn: jump to the first overflow block.
                self.current = self.far_min;
                self.redistribute();
                continue;
            }
            self.current += 1;
            self.advanced += 1;
            let mask = self.ring.len() as u64 - 1;
            // Once a turn: every overflow block comes within a turn of some multiple of the
            // ring's length before it is reached.
            if self.current & mask == 0 && self.current + mask >= self.far_min {
                self.redistribute();
            }
            let (near, stamps, stored) = (&mut self.near, &self.stamps, &mut self.stored);
            self.ring.drain(self.current, |e| {
                if stamps.live(e.slot, e.stamp) {
                    near.push(Reverse(e));
                } else {
                    *stored -= 1;
                }
            });
            if self.ahead {
                self.ring.warm(self.current + 2);
            }
            if self.advanced == self.ring.len() as u64 {
                let density = self.served as f64 / self.advanced as f64;
                if !(RETUNE_BELOW..=RETUNE_ABOVE).contains(&density) {
                    let width = self.width * PER_BLOCK / density.max(1.0 / self.advanced as f64);
                    self.rebuild(width);
                } else {
                    self.advanced = 0;
                    self.served = 0;
                }
            }
        }
    }

    /// Walk the lists of the next blocks, one node per event served on each of two walks,
    /// asking for each node's successor and stamp: a list's nodes lie anywhere in the arena, and
    /// a walk all at once when its block comes up waits on each in turn; spread over the events
    /// before, each step finds its node asked for an event ago. Two walks, through the even and
    /// the odd blocks, keep up with blocks that hold stale entries besides their live ones, and
    /// neither waits on the other.
    #[inline]
    fn scout(&mut self) {
        self.scouted = [u32::MAX; 2];
        for (parity, scout) in (0u64..).zip(&mut self.scouts) {
            let (b, at) = *scout;
            if b <= self.current {
                let b = self.current + 1 + ((self.current + 1 + parity) & 1);
                *scout = (b, self.ring.warm(b));
            } else if let Some((e, next)) = self.ring.step(at) {
                self.stamps.warm(e.slot);
                self.scouted[parity as usize] = e.slot;
                scout.1 = next;
            } else if b + 2 <= self.current + SCOUT_BLOCKS {
                *scout = (b + 2, self.ring.warm(b + 2));
            }
        }
    }

    /// After `slot`'s stamp wrapped: drop its buried entries by slot (see [`Stamps`]).
    fn drop_slot(&mut self, slot: usize) {
        let mut all = self.take_live();
        all.retain(|e| e.slot as usize != slot);
        self.stored = all.len();
        self.far = all;
        let width = self.width;
        self.rebuild(width);
    }
}

impl Calendar for Blocks {
    fn with_slots(slots: usize) -> Self {
        assert!(
            u32::try_from(slots).is_ok(),
            "Blocks stores slots as u32; {slots} slots do not fit"
        );
        Self {
            width: 1.0,
            inverse: 1.0,
            current: 0,
            near: BinaryHeap::new(),
            ring: Ring::new(slots.max(1).next_power_of_two(), slots),
            far: Vec::new(),
            far_min: u64::MAX,
            stamps: Stamps::new(slots),
            stored: 0,
            tuned: false,
            ahead: slots >= PREFETCH_FROM,
            scouts: [(0, u32::MAX); 2],
            scouted: [u32::MAX; 2],
            advanced: 0,
            served: 0,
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
            self.drop_slot(slot);
        }
        self.place_in(
            self.block_of(time),
            Entry {
                time: Time::new(time),
                // Lossless: `with_slots` checked that every slot fits in `u32`.
                slot: slot as u32,
                stamp,
            },
        );
        self.stored += 1;
        // As in `LazyHeap`: a sweep after >= 3 * slots stale entries bounds memory at
        // amortised O(1) per schedule.
        if self.stored > self.stamps.pending + 3 * self.stamps.slots() {
            let width = self.width;
            self.rebuild(width);
        }
    }

    fn cancel(&mut self, slot: usize) {
        if self.stamps.end(slot) == Some(true) {
            self.drop_slot(slot);
        }
    }

    fn pop(&mut self) -> Option<(usize, f64)> {
        let top = self.live_top()?;
        if self.ahead {
            self.scout();
        }
        self.near.pop();
        self.stored -= 1;
        self.served += 1;
        if self.stamps.end(top.slot as usize) == Some(true) {
            self.drop_slot(top.slot as usize);
        }
        if self.ahead {
            // Move on to the next live entry now rather than at the next pop, so that
            // `upcoming(0)` names it while this event is served: with a couple of events a
            // block the served heap is often empty here, and the hints would have nothing to
            // ask for. The order served is the same (see `Blocks`).
            self.live_top();
        }
        Some((top.slot as usize, top.time.get()))
    }

    fn peek(&mut self) -> Option<(usize, f64)> {
        self.live_top().map(|e| (e.slot as usize, e.time.get()))
    }

    fn upcoming(&self, k: usize) -> Option<usize> {
        // The heap's first level after its top holds the earliest of the rest.
        self.near
            .as_slice()
            .get(k)
            .map(|Reverse(e)| e.slot as usize)
    }

    fn warm(&self, time: f64) {
        if !self.ahead {
            return;
        }
        // NaN, negative and far times fall outside the ring.
        let b = self.block_of(time);
        if b > self.current && b - self.current < self.ring.len() as u64 {
            self.ring.warm_push(b);
        }
    }

    fn scouted(&self, k: usize) -> Option<usize> {
        self.scouted
            .get(k)
            .filter(|&&s| s != u32::MAX)
            .map(|&s| s as usize)
    }

    fn len(&self) -> usize {
        self.stamps.pending
    }

    fn heap_bytes(&self) -> usize {
        let entry = std::mem::size_of::<Entry>();
        self.near.capacity() * entry
            + self.ring.heap_bytes()
            + self.far.capacity() * entry
            + self.stamps.bytes()
    }
}

#[cfg(test)]
impl Blocks {
    /// Entries held, stale ones included (for the memory bound in the tests).
    pub(super) fn stored(&self) -> usize {
        self.stored
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::md::scheduler::LazyHeap;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// An event loop's use of the calendar through phases whose leads differ by decades, so
    /// that the overflow list, jumps over empty turns and re-tuning of the width all happen:
    /// `Blocks` must serve exactly the binary heap's sequence.
    #[test]
    fn serves_the_heap_order_through_overflow_jumps_and_retuning() {
        let slots = 300;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let (mut blocks, mut heap) = (Blocks::with_slots(slots), LazyHeap::with_slots(slots));
        for slot in 0..slots {
            let t = rng.random_range(0.0..1.0);
            blocks.schedule(slot, t);
            heap.schedule(slot, t);
        }
        let (mut jumps, mut widths) = (0, std::collections::BTreeSet::new());
        for (lo, hi) in [(-4.0, -2.0), (2.0, 4.0), (-6.0, 6.0), (-3.0, -1.0)] {
            for _ in 0..50_000 {
                let before = blocks.current;
                let got = blocks.pop();
                assert_eq!(got, heap.pop());
                let Some((slot, now)) = got else { break };
                jumps += usize::from(blocks.current > before + blocks.ring.len() as u64);
                widths.insert(blocks.width.to_bits());
                // The popped slot and a random partner are rescheduled, now and then cancelled.
                let partner = rng.random_range(0..slots);
                for s in [slot, partner] {
                    if rng.random_range(0..50) == 0 {
                        blocks.cancel(s);
                        heap.cancel(s);
                    } else {
                        let t = now + 10f64.powf(rng.random_range(lo..hi));
                        blocks.schedule(s, t);
                        heap.schedule(s, t);
                    }
                }
                assert_eq!(blocks.len(), heap.len());
                assert!(blocks.stored() <= 4 * slots);
            }
        }
        assert!(
            jumps > 0 && widths.len() > 2,
            "{jumps} jumps, {} widths",
            widths.len()
        );
    }

    /// With the look ahead on (a calendar of `PREFETCH_FROM` slots): still exactly the binary
    /// heap's sequence, every slot the walks report is a slot, the walks do read the next
    /// blocks' entries, and after every pop `upcoming(0)` names the slot served next if
    /// nothing is scheduled before it.
    #[test]
    fn the_look_ahead_reads_the_next_blocks_and_changes_nothing() {
        let slots = PREFETCH_FROM;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let (mut blocks, mut heap) = (Blocks::with_slots(slots), LazyHeap::with_slots(slots));
        assert!(blocks.ahead);
        // Leads as in the loop below, so that the width tuned at the start holds.
        let mut lead = move || 10f64.powf(rng.random_range(-6.0..-3.0));
        for slot in 0..slots {
            let t = lead();
            blocks.schedule(slot, t);
            heap.schedule(slot, t);
        }
        let (pops, mut read) = (200_000, 0);
        for _ in 0..pops {
            let got = blocks.pop();
            assert_eq!(got, heap.pop());
            let Some((slot, now)) = got else { break };
            let next = blocks.upcoming(0);
            assert_eq!(next, blocks.peek().map(|(s, _)| s), "after {got:?}");
            for k in 0..3 {
                if let Some(s) = blocks.scouted(k) {
                    assert!(k < 2 && s < slots, "walk {k} reported slot {s}");
                    read += 1;
                }
            }
            // A partner anywhere among the slots, as a neighbour is anywhere in the calendar.
            let partner = (slot * 7919 + 1) % slots;
            for s in [slot, partner] {
                let t = now + lead();
                blocks.schedule(s, t);
                heap.schedule(s, t);
            }
        }
        // Measured: about 1.5 per pop.
        assert!(read > pops, "{read} entries read ahead in {pops} pops");
    }

    #[test]
    fn survives_stamp_wraparound() {
        let mut blocks = Blocks::with_slots(1);
        blocks.schedule(0, 1.0);
        assert_eq!(blocks.pop(), Some((0, 1.0)));
        // Both in the block being served, so the stale one stays in its heap.
        blocks.schedule(0, 1.5);
        blocks.schedule(0, 1.2);
        assert_eq!(blocks.pop(), Some((0, 1.2)));
        // The stale entry (1.5, stamp 3) is still held. Jump the idle counter to just before
        // the wrap; after it the counter passes stamp 3 again, which must not revive that entry.
        assert_eq!(blocks.stored(), 1);
        blocks.stamps.of[0] = u32::MAX - 1;
        blocks.schedule(0, 7.0);
        blocks.schedule(0, 8.0);
        blocks.schedule(0, 9.0);
        assert_eq!(blocks.stamps.of[0], 3);
        assert_eq!(blocks.pop(), Some((0, 9.0)));
        assert_eq!(blocks.pop(), None);
    }
}
