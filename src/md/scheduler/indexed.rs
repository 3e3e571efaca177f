//! [`IndexedQueue`]: the addressable-heap calendar, one entry per pending slot updated in place
//! (the reference the other calendars are compared with in `md::scheduler`).

use std::cmp::Reverse;

use foldhash::fast::FixedState;
use priority_queue::PriorityQueue;

use super::{Calendar, Time, debug_check_time};

/// Priority of [`IndexedQueue`]: time, then slot, so ties go to the smaller
/// slot even though the queue itself knows nothing about item order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Key {
    time: Time,
    slot: usize,
}

/// Addressable heap (`priority_queue::PriorityQueue`) holding exactly one entry
/// per pending slot, updated in place.
///
/// Memory is always proportional to the number of pending slots; every
/// operation is O(log n) plus a hash lookup. Hashing uses foldhash's
/// [`FixedState`], so behaviour does not depend on a random seed.
#[derive(Clone, Debug)]
pub struct IndexedQueue {
    /// Max-queue, hence `Reverse` to pop the earliest key.
    queue: PriorityQueue<usize, Reverse<Key>, FixedState>,
    slots: usize,
}

impl IndexedQueue {
    fn check_slot(&self, slot: usize) {
        // The hash map would silently accept any index; keep the same panic
        // contract as `LazyHeap`, whose arrays are sized by `slots`.
        assert!(
            slot < self.slots,
            "slot {slot} out of range for {} slots",
            self.slots
        );
    }
}

impl Calendar for IndexedQueue {
    fn with_slots(slots: usize) -> Self {
        Self {
            queue: PriorityQueue::with_capacity_and_hasher(slots, FixedState::default()),
            slots,
        }
    }

    fn schedule(&mut self, slot: usize, time: f64) {
        self.check_slot(slot);
        debug_check_time(time);
        if time == f64::INFINITY {
            self.queue.remove(&slot);
            return;
        }
        // `push` on a present item changes its priority in place and sifts
        // in whichever direction is needed: one hash lookup, unlike
        // `change_priority` followed by a fallback `push`.
        self.queue.push(
            slot,
            Reverse(Key {
                time: Time::new(time),
                slot,
            }),
        );
    }

    fn cancel(&mut self, slot: usize) {
        self.check_slot(slot);
        self.queue.remove(&slot);
    }

    fn pop(&mut self) -> Option<(usize, f64)> {
        self.queue
            .pop()
            .map(|(slot, Reverse(key))| (slot, key.time.get()))
    }

    fn peek(&mut self) -> Option<(usize, f64)> {
        self.queue
            .peek()
            .map(|(&slot, Reverse(key))| (slot, key.time.get()))
    }

    fn len(&self) -> usize {
        self.queue.len()
    }

    fn heap_bytes(&self) -> usize {
        // Items and priorities, plus the queue's two index tables and the hash map's control bytes.
        self.queue.capacity()
            * (std::mem::size_of::<(usize, Reverse<Key>)>() + 2 * std::mem::size_of::<usize>() + 1)
    }
}
