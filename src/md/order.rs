//! Storage order: which slot of the engine's arrays holds which particle (docs/design.md,
//! "Storage order").
//!
//! A neighbour scan reads the particles of up to 27 cells. Stored in the order they were
//! created, those are scattered over the whole state, and once the state outgrows the cache
//! (N of about 10^5 and more) each is a memory access of its own. Every
//! [`RENUMBER_EVENTS_PER_PARTICLE`] events per particle the slots are relabelled cell by cell,
//! in flat cell order and each cell's members in scanning order, so that the particles of one
//! x-run of cells are neighbours in memory, and so are their cell-list links. A system is also
//! relabelled when it is built or restored, since it is created in random order.
//!
//! Contract: relabelling changes no result. It moves no particle and keeps every cell's
//! scanning order, so every event sees the same pairs in the same order. The calendar knows
//! particles, not slots, so events at equal times (common: every particle capped by the same
//! horizon rechecks at one time, and both members of a pair often predict the same contact)
//! come in particle order whatever the storage. Every sum over particles runs in particle
//! order ([`Simulation::close_bin`]). A run relabelled at any events is bit for bit the run
//! that never is (tests/reorder.rs).

use super::{Interaction, Simulation};
use crate::md::cells::NIL;
use crate::md::memory;

/// Events per particle between two relabellings. A relabelling is one pass over the cells and
/// the arrays; at this spacing the relabelling and the calendar's particle keys together add
/// 0.6–1.6% to the instructions per collision at N = 10^4 (docs/performance.md).
pub const RENUMBER_EVENTS_PER_PARTICLE: u64 = 8;

impl Simulation {
    /// Events between two relabellings.
    pub(super) fn renumber_period(&self) -> u64 {
        RENUMBER_EVENTS_PER_PARTICLE * self.particles.len().max(1) as u64
    }

    /// Relabel the slots in cell order now (see the module's contract: nothing observable
    /// changes). The engine does this by itself every few events per particle.
    pub fn renumber(&mut self) {
        self.renumber_at = self.counters.events + self.renumber_period();
        let n = self.particles.len();
        let old_of: Vec<u32> = (0..self.grid.dims().iter().product::<usize>())
            .flat_map(|c| self.grid.members(c).map(|p| p as u32))
            .collect();
        let mut new_of = vec![NIL; n];
        for (k, &p) in old_of.iter().enumerate() {
            new_of[p as usize] = k as u32;
        }
        self.grid.relabel(&old_of, &new_of);
        permute(&mut self.particles, &old_of);
        permute(&mut self.collisions, &old_of);
        permute(&mut self.ids, &old_of);
        permute(&mut self.plans, &old_of);
        for plan in &mut self.plans {
            if let Interaction::Collision { partner, .. } = &mut plan.contact {
                *partner = new_of[*partner as usize];
            }
        }
        for (k, &id) in self.ids.iter().enumerate() {
            self.slots[id as usize] = k as u32;
        }
    }
}

/// `v` rearranged so that slot `k` holds what slot `old_of[k]` held.
fn permute<T: Copy>(v: &mut Vec<T>, old_of: &[u32]) {
    *v = memory::collected(old_of.len(), old_of.iter().map(|&p| v[p as usize]));
}
