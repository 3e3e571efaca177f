//! Cache hints on the grid (docs/performance.md, "Prefetching"): the cell entries and first
//! members a scan is about to read, asked for before any is needed so that their misses
//! overlap. A hint changes no value.

use super::{Grid, NIL, ONLY};

impl Grid {
    /// Ask for the entries of the cells of `runs` (flat `(first, end)`; a run is a few cells,
    /// so its ends cover it), then for `of[p]` of each cell's first member `p`, and for `p`'s
    /// successor link where it has one: hints that change no value, all issued before any is
    /// needed, so that their cache misses overlap.
    #[inline]
    pub fn warm_runs<T>(&self, runs: impl Iterator<Item = (u32, u32)> + Clone, of: &[T]) {
        self.warm_heads(runs.clone());
        for (first, end) in runs {
            for &head in self.heads(first, end) {
                if head != NIL {
                    let p = (head & !ONLY) as usize;
                    crate::prefetch(&of[p]);
                    if head & ONLY == 0 {
                        crate::prefetch(&self.next[p]);
                    }
                }
            }
        }
    }

    /// Ask for the entries and the occupancy bits of the cells of `runs` only (as
    /// [`Grid::warm_runs`] does first), for a scan that some other work still precedes.
    #[inline]
    pub fn warm_heads(&self, runs: impl Iterator<Item = (u32, u32)>) {
        for (first, end) in runs.filter(|(first, end)| first < end) {
            crate::prefetch(&self.head[first as usize]);
            crate::prefetch(&self.head[end as usize - 1]);
            crate::prefetch(&self.occupied[first as usize / 8]);
        }
    }

    /// Ask for `p`'s links to its cell neighbours, which a move out of its cell rewrites
    /// ([`Grid::remove`]) first of all.
    #[inline]
    pub fn warm_links(&self, p: usize) {
        crate::prefetch(&self.next[p]);
        crate::prefetch(&self.prev[p]);
    }

    /// Ask for the entries and occupancy bits that a move out of cell `c` across its face
    /// `(axis, dir)` rewrites: those of `c`, and those of the cell entered where that follows
    /// from the cells alone (not across a box face, nor into a streaming layer).
    #[inline]
    pub fn warm_transit(&self, c: usize, axis: u8, dir: i8) {
        let to = match self.layers() {
            None => self.across(c, axis, dir),
            Some(_) if axis != 1 => self.across_streaming(c, axis, dir, 0.0, 0.0),
            Some(_) => None,
        };
        for c in std::iter::once(c).chain(to) {
            crate::prefetch(&self.head[c]);
            crate::prefetch(&self.occupied[c / 8]);
        }
    }
}
