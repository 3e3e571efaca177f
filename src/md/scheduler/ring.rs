//! The ring of [`super::Blocks`]: one unsorted list of entries per block, all lists threaded
//! through a single arena of nodes.
//!
//! A vector per block would put every non-empty list in its own small heap allocation: at
//! N = 10^6 a million of them, scattered over the heap's 4 KiB pages, some 170 bytes per
//! particle in all. Here a block is one `u32` head, and its entries are nodes of one array that
//! can sit on huge pages (see [`crate::md::memory`]): 40–65 bytes per particle, for the same
//! instructions per event (docs/performance.md, "Scaling with N"). Freed nodes are reused last
//! in first out, so the next push writes a line that is still cached.
//!
//! Contract: a list yields its entries in some order (the last pushed first); [`super::Blocks`]
//! orders them itself, so nothing served depends on that order.

use super::Entry;
use crate::md::memory;
use crate::prefetch;

/// End of a list, and of the free list.
const NIL: u32 = u32::MAX;

#[derive(Clone, Copy, Debug)]
struct Node {
    entry: Entry,
    next: u32,
}

/// `len` lists of entries (a power of two, indexed modulo `len`).
#[derive(Clone, Debug)]
pub(super) struct Ring {
    heads: Vec<u32>,
    nodes: Vec<Node>,
    /// First free node (`NIL` if none): freed nodes are chained through `next`.
    free: u32,
    /// Entries held in all lists.
    held: usize,
}

impl Ring {
    /// `len` empty lists (`len` a power of two), with room for `room` entries before the arena
    /// grows.
    pub(super) fn new(len: usize, room: usize) -> Self {
        debug_assert!(len.is_power_of_two());
        Ring {
            heads: memory::filled(len, NIL),
            nodes: memory::with_room(room),
            free: NIL,
            held: 0,
        }
    }

    /// Number of lists.
    #[inline]
    pub(super) fn len(&self) -> usize {
        self.heads.len()
    }

    /// Entries held in all lists.
    #[inline]
    pub(super) fn held(&self) -> usize {
        self.held
    }

    /// Add `entry` to list `b % len`.
    #[inline(always)]
    pub(super) fn push(&mut self, b: u64, entry: Entry) {
        let list = (b & (self.heads.len() as u64 - 1)) as usize;
        let node = Node {
            entry,
            next: self.heads[list],
        };
        // Once the arena has grown to what is held at most, a freed node always waits.
        let at = if self.free != NIL {
            let at = self.free;
            self.free = self.nodes[at as usize].next;
            self.nodes[at as usize] = node;
            at
        } else {
            self.grow(node)
        };
        self.heads[list] = at;
        self.held += 1;
    }

    /// `node` in a new node at the arena's end, its index returned.
    #[inline(never)]
    fn grow(&mut self, node: Node) -> u32 {
        let at = u32::try_from(self.nodes.len()).expect("fewer than 2^32 calendar entries");
        memory::push(&mut self.nodes, node);
        at
    }

    /// Ask for what [`Ring::push`] onto list `b % len` writes: the list's entry and the node
    /// it reuses (hints, see [`crate::prefetch`]).
    #[inline]
    pub(super) fn warm_push(&self, b: u64) {
        prefetch(&self.heads[(b & (self.heads.len() as u64 - 1)) as usize]);
        if let Some(node) = self.nodes.get(self.free as usize) {
            prefetch(node);
        }
    }

    /// Ask for the first node of list `b % len` (a hint, see [`crate::prefetch`]) and return it
    /// ([`NIL`] if the list is empty), to walk the list with [`Ring::step`]: a block about to be
    /// drained has its nodes anywhere in the arena.
    #[inline]
    pub(super) fn warm(&self, b: u64) -> u32 {
        let at = self.heads[(b & (self.heads.len() as u64 - 1)) as usize];
        if let Some(node) = self.nodes.get(at as usize) {
            prefetch(node);
        }
        at
    }

    /// Node `at`'s entry and the node after it, if `at` is a node, asking for that next node:
    /// one step of a walk ahead of a drain (a hint; a node reused meanwhile only misleads it).
    #[inline]
    pub(super) fn step(&self, at: u32) -> Option<(&Entry, u32)> {
        let node = self.nodes.get(at as usize)?;
        if let Some(next) = self.nodes.get(node.next as usize) {
            prefetch(next);
        }
        Some((&node.entry, node.next))
    }

    /// Empty list `b % len`, handing each of its entries to `f`.
    #[inline]
    pub(super) fn drain(&mut self, b: u64, mut f: impl FnMut(Entry)) {
        let list = (b & (self.heads.len() as u64 - 1)) as usize;
        let mut at = std::mem::replace(&mut self.heads[list], NIL);
        while at != NIL {
            let node = &mut self.nodes[at as usize];
            let (entry, next) = (node.entry, node.next);
            node.next = self.free;
            self.free = at;
            self.held -= 1;
            f(entry);
            at = next;
        }
    }

    /// Every entry of every list, appended to `out`; the ring is left empty.
    pub(super) fn take_all(&mut self, out: &mut Vec<Entry>) {
        for list in 0..self.heads.len() {
            let mut at = std::mem::replace(&mut self.heads[list], NIL);
            while at != NIL {
                let node = &self.nodes[at as usize];
                out.push(node.entry);
                at = node.next;
            }
        }
        self.nodes.clear();
        self.free = NIL;
        self.held = 0;
    }

    /// Bytes held on the heap.
    pub(super) fn heap_bytes(&self) -> usize {
        self.heads.capacity() * std::mem::size_of::<u32>()
            + self.nodes.capacity() * std::mem::size_of::<Node>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::md::scheduler::Time;

    fn entry(slot: u32) -> Entry {
        Entry {
            time: Time::new(slot as f64),
            slot,
            stamp: 1,
        }
    }

    /// Lists stay apart, drained nodes are reused, and `take_all` returns exactly what is held.
    #[test]
    fn lists_keep_their_entries_and_reuse_freed_nodes() {
        let mut ring = Ring::new(4, 0);
        for s in 0..12 {
            ring.push(u64::from(s), entry(s));
        }
        assert_eq!(ring.held(), 12);
        let mut got = Vec::new();
        ring.drain(5, |e| got.push(e.slot));
        got.sort_unstable();
        assert_eq!(got, [1, 5, 9]);
        let arena = ring.nodes.len();
        for s in 12..15 {
            ring.push(1, entry(s));
        }
        assert_eq!(ring.nodes.len(), arena, "freed nodes are reused");
        let mut all = Vec::new();
        ring.take_all(&mut all);
        let mut slots: Vec<u32> = all.iter().map(|e| e.slot).collect();
        slots.sort_unstable();
        assert_eq!(slots, [0, 2, 3, 4, 6, 7, 8, 10, 11, 12, 13, 14]);
        assert_eq!(ring.held(), 0);
        ring.drain(1, |_| panic!("the ring was emptied"));
    }
}
