//! What the engine asks the memory for ahead of reading it, in systems of
//! [`PREFETCH_FROM`] particles and more (docs/performance.md, "Prefetching").
//!
//! At N = 10^6 every event reads the state at a few random places, each a wait on memory of its
//! own: the next event's particle while this event is served, and a scan's cells and first
//! members before its first pair (`md::pass`), can be asked for early. A prefetch is a hint:
//! it never changes a value, so results do not depend on it.

use super::Simulation;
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
}
