//! What the engine asks the memory for ahead of reading it, in systems of
//! [`PREFETCH_FROM`] particles and more (docs/performance.md, "Prefetching").
//!
//! At N = 10^6 every event reads the state at a few random places, each a wait on memory of its
//! own: the next event's particle while this event is served, and a scan's cells and first
//! members before its first pair (`md::pass`), can be asked for early. A prefetch is a hint:
//! it never changes a value, so results do not depend on it.

use super::Simulation;
use super::pass::Scope;
use crate::md::memory::PREFETCH_FROM;
use crate::md::scheduler::Calendar;
use crate::prefetch;

impl Simulation {
    /// Whether the state outgrows the cache, so that reads known ahead are prefetched: below
    /// [`PREFETCH_FROM`] particles the hints would only add instructions.
    #[inline]
    pub(super) fn prefetching(&self) -> bool {
        self.particles.len() >= PREFETCH_FROM
    }

    /// Ask for the state, plan, cell and identity of the particle whose event is most likely
    /// next, so that they arrive while the current event is served.
    #[inline]
    pub(super) fn warm_upcoming(&self) {
        if self.prefetching()
            && let Some(next) = self.calendar.upcoming()
        {
            let p = self.slots[next] as usize;
            prefetch(&self.particles[p]);
            prefetch(&self.plans[p]);
            prefetch(&self.grid.cells()[p]);
            prefetch(&self.ids[p]);
        }
    }

    /// Ask for the cell entries that a scan of `scope` from cell `cell` will read, ahead of the
    /// work that precedes it (the move into the cell, the transit's prediction, the collision
    /// rule). Interior cells and patches only; under shear a whole neighbourhood is a patch
    /// first computed by [`Simulation::warm_hoods`].
    #[inline]
    pub(super) fn warm_scope(&self, cell: usize, scope: Scope) {
        if !self.prefetching() {
            return;
        }
        let grid = &self.grid;
        let only = match scope {
            Scope::Full => None,
            Scope::Layer(axis, dir) => Some((axis, dir)),
            Scope::Patch => {
                let patch = &self.patch;
                grid.warm_heads((0..patch.zrows()).flat_map(|m| {
                    let o = patch.offset(m);
                    patch
                        .runs()
                        .iter()
                        .map(move |&(first, end)| (first + o, end + o))
                }));
                return;
            }
            Scope::Hood => {
                grid.warm_heads(self.hood.runs().iter().map(|nb| (nb.first, nb.end)));
                return;
            }
        };
        if let Some(b) = grid.interior(cell, only) {
            grid.warm_heads((0..3).flat_map(|i| (0..b.inners()).map(move |j| b.run(i, j))));
        }
    }

    /// Ask for the cell entries of the whole neighbourhoods of `p` and `q`, which a collision
    /// between them scans once the collision rule has been applied. Under shear this leaves
    /// the patch buffer to the scans to fill again.
    #[inline]
    pub(super) fn warm_hoods(&mut self, p: usize, q: usize) {
        if !self.prefetching() {
            return;
        }
        for cell in [self.grid.cell_of(p), self.grid.cell_of(q)] {
            if self.grid.layers().is_none() {
                self.warm_scope(cell, Scope::Full);
            } else if self.grid.patch(cell, &mut self.patch) {
                self.warm_scope(cell, Scope::Patch);
            }
        }
    }
}
