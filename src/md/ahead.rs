//! What the engine asks the memory for ahead of reading it, in systems of
//! [`PREFETCH_FROM`] particles and more (docs/performance.md, "Prefetching").
//!
//! At N = 10^6 every event reads the state at a few random places, each a wait on memory of its
//! own. Asked for early: the next event's particle while this event is served, and its partner
//! once it is; a scan's cell entries before the move or collision that precedes it, and its
//! first members before its first pair (`md::pass`). A prefetch is a hint: it never changes a
//! value, so results do not depend on it.

use super::pass::Scope;
use super::{Interaction, Simulation};
use crate::md::cells::NIL;
use crate::md::memory::PREFETCH_FROM;
use crate::md::scheduler::Calendar;
use crate::{prefetch, prefetch_whole};

impl Simulation {
    /// Whether the state outgrows the cache, so that reads known ahead are prefetched: below
    /// [`PREFETCH_FROM`] particles the hints would only add instructions.
    #[inline]
    pub(super) fn prefetching(&self) -> bool {
        self.particles.len() >= PREFETCH_FROM
    }

    /// Ask for the state, plan, cell, cell links, identity and collision count of the particle
    /// whose event is most likely next, so that they arrive while the current event is served;
    /// for the storage slots of the two candidates for the event after it, which the next call
    /// reads; and for what the calendar's look ahead found.
    #[inline]
    pub(super) fn warm_upcoming(&mut self) {
        if !self.prefetching() {
            return;
        }
        if let Some(next) = self.calendar.upcoming(0) {
            let p = self.slots[next] as usize;
            prefetch(&self.particles[p]);
            prefetch_whole(&self.plans[p]);
            prefetch(&self.grid.cells()[p]);
            self.grid.warm_links(p);
            prefetch(&self.ids[p]);
            prefetch(&self.collisions[p]);
        }
        for k in [1, 2] {
            if let Some(id) = self.calendar.upcoming(k) {
                prefetch(&self.slots[id]);
            }
        }
        // The calendar's look ahead reads entries a block or two before they are served: their
        // storage slots are asked for now, and their states and plans at the next event.
        for k in 0..2 {
            if let Some(&p) = self.slots.get(self.scouted[k] as usize) {
                prefetch(&self.particles[p as usize]);
                prefetch_whole(&self.plans[p as usize]);
            }
            let id = self.calendar.scouted(k);
            if let Some(id) = id {
                prefetch(&self.slots[id]);
            }
            self.scouted[k] = id.map_or(NIL, |id| id as u32);
        }
    }

    /// Once an event is served: if the next one is most likely a transit, ask for the cell
    /// entries its move rewrites; if a collision, for its partner's state, plan, cell, identity
    /// and collision count. Its own plan was asked for when the event just served began.
    #[inline]
    pub(super) fn warm_partner(&self) {
        if !self.prefetching() {
            return;
        }
        let Some(next) = self.calendar.upcoming(0) else {
            return;
        };
        let p = self.slots[next] as usize;
        let plan = &self.plans[p];
        if plan.transit_t < plan.full_at() {
            let (axis, dir) = plan.transit;
            self.grid.warm_transit(self.grid.cell_of(p), axis, dir);
        }
        if plan.contact_t <= plan.next()
            && let Interaction::Collision { partner, .. } = plan.contact
        {
            let q = partner as usize;
            prefetch(&self.particles[q]);
            prefetch(&self.plans[q]);
            prefetch(&self.grid.cells()[q]);
            prefetch(&self.ids[q]);
            prefetch(&self.collisions[q]);
        }
    }

    /// Ask for what rescheduling `p` by its plan as it now stands will write, ahead of the scan
    /// that may still bring its event forward (it seldom moves it to another block).
    #[inline]
    pub(super) fn warm_schedule(&self, p: usize) {
        if self.prefetching() {
            self.calendar.warm(self.plans[p].next());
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
                grid.warm_heads(self.patch.every_run());
                return;
            }
            Scope::Hood => {
                grid.warm_heads(self.hood.runs().iter().map(|nb| (nb.first, nb.end)));
                return;
            }
        };
        if let Some(block) = grid.interior(cell, only) {
            grid.warm_heads(block.runs());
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
