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
}
