//! Exact engine snapshots: everything a [`Simulation`] needs to continue bit for bit.
//!
//! A run's future depends on more than its particles' positions and velocities: each particle
//! is stored at its own last-update time, its pending [`Plan`] was predicted from earlier
//! states, cell members are scanned in insertion order, and the open observation bin holds
//! partial sums. A [`Snapshot`] keeps all of it, in particle order whatever the storage order
//! ([`super::order`]). The calendar is not stored: it orders events by time and then particle,
//! so rescheduling every plan rebuilds the same event order.

use crate::Vec3;
use crate::md::cells::{Grid, NIL};
use crate::md::memory;
use crate::md::scheduler::{Calendar, DefaultCalendar};
use crate::measure::observe::{Bin, Observer};

use super::{Counters, Interaction, Particle, Plan, Setup, Simulation};

/// A snapshot that does not describe a valid system for its setup.
#[derive(Debug, thiserror::Error)]
#[error("invalid engine snapshot: {0}")]
pub struct SnapshotError(String);

/// The complete engine state between two events.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    /// Current time.
    pub now: f64,
    /// Event counters.
    pub counters: Counters,
    /// The open observation bin.
    pub bin: Bin,
    /// Stored states: position, peculiar velocity and the time they are stored at.
    pub stored: Vec<(Vec3, Vec3, f64)>,
    /// Pending plans.
    pub plans: Vec<Plan>,
    /// Collisions per particle (the stamps contact predictions are checked against).
    pub collisions: Vec<u32>,
    /// Cell of each particle.
    pub cells: Vec<u32>,
    /// The member after each particle in its cell's scanning order ([`NIL`] after the last):
    /// the grid's own lists, copied as they are, so that a snapshot does not walk the cells
    /// ([`Snapshot::order`] does).
    pub next: Vec<u32>,
}

impl Snapshot {
    /// Every particle once, cell by cell, each cell's members in scanning order; an error if
    /// [`Snapshot::cells`] and [`Snapshot::next`] are not one list per cell holding every
    /// particle once.
    pub fn order(&self) -> Result<Vec<u32>, SnapshotError> {
        let n = self.cells.len();
        let bad = || SnapshotError("its cell lists do not hold every particle once".into());
        if self.next.len() != n {
            return Err(bad());
        }
        // A list starts at the one member no other member points to; with nobody pointed to
        // twice, the lists from those starts are disjoint, and miss exactly the particles
        // caught in cycles.
        let mut pointed = vec![false; n];
        for &q in &self.next {
            if q != NIL && (q as usize >= n || std::mem::replace(&mut pointed[q as usize], true)) {
                return Err(bad());
            }
        }
        let mut heads: Vec<(u32, u32)> = (0..n)
            .filter(|&p| !pointed[p])
            .map(|p| (self.cells[p], p as u32))
            .collect();
        heads.sort_unstable();
        if heads.windows(2).any(|w| w[0].0 == w[1].0) {
            return Err(bad());
        }
        let mut order = Vec::with_capacity(n);
        for (c, mut p) in heads {
            while p != NIL {
                if self.cells[p as usize] != c {
                    return Err(bad());
                }
                order.push(p);
                p = self.next[p as usize];
            }
        }
        if order.len() == n {
            Ok(order)
        } else {
            Err(bad())
        }
    }

    /// The [`Snapshot::next`] of cell lists that hold, cell by cell, the particles of `order`
    /// whose cells are `cells`; `None` if `order` names a particle `cells` does not have.
    pub fn successors(order: &[u32], cells: &[u32]) -> Option<Vec<u32>> {
        if order.iter().any(|&p| p as usize >= cells.len()) {
            return None;
        }
        let mut next = vec![NIL; cells.len()];
        for w in order.windows(2) {
            if cells[w[0] as usize] == cells[w[1] as usize] {
                next[w[0] as usize] = w[1];
            }
        }
        Some(next)
    }
}

impl Simulation {
    /// The complete state, to be continued with [`Simulation::restore`]; valid between events.
    pub fn snapshot(&self) -> Snapshot {
        let mut snap = Snapshot::default();
        self.snapshot_into(&mut snap);
        snap
    }

    /// [`Simulation::snapshot`] into `snap`, whatever it held, reusing its memory: a log takes
    /// a state every thousand collisions, and fresh megabytes each time cost page faults.
    pub fn snapshot_into(&self, snap: &mut Snapshot) {
        // In particle order, whatever the storage order (see `order`).
        let (grid, slots, ids) = (&self.grid, &self.slots, &self.ids);
        let id = |p: u32| if p == NIL { NIL } else { ids[p as usize] };
        snap.now = self.now;
        snap.counters = self.counters;
        snap.bin = *self.observer.current();
        snap.stored.clear();
        snap.stored.extend(slots.iter().map(|&p| {
            let q = &self.particles[p as usize];
            (q.r, q.c, q.t)
        }));
        snap.plans.clear();
        snap.plans.extend(slots.iter().map(|&p| {
            let mut plan = self.plans[p as usize];
            if let Interaction::Collision { partner, .. } = &mut plan.contact {
                *partner = id(*partner);
            }
            plan
        }));
        snap.collisions.clear();
        snap.collisions
            .extend(slots.iter().map(|&p| self.collisions[p as usize]));
        snap.cells.clear();
        snap.cells
            .extend(slots.iter().map(|&p| grid.cells()[p as usize]));
        snap.next.clear();
        snap.next
            .extend(slots.iter().map(|&p| id(grid.successors()[p as usize])));
    }

    /// The open bin as [`Simulation::close_bin`] would close it now, leaving the system as it
    /// is: a run stopped early reports its last bin and can still be continued bit for bit.
    pub fn peek_bin(&self) -> Bin {
        let t = self.now;
        let mut observer = self.observer.clone();
        let energy = self
            .slots
            .iter()
            .map(|&p| {
                let q = &self.particles[p as usize];
                let dt = t - q.t;
                let c = if dt > 0.0 {
                    observer.flight(&q.c, dt);
                    self.setup.flow.advance(&q.r, &q.c, dt).1
                } else {
                    q.c
                };
                0.5 * c.norm_squared()
            })
            .sum();
        observer.close(t, energy)
    }

    /// The system `snapshot` was taken of, with `setup` (the one it was built with). Its events,
    /// collisions and bins are bit for bit those of the system the snapshot was taken of.
    pub fn restore(setup: Setup, snapshot: Snapshot) -> Result<Self, SnapshotError> {
        let n = snapshot.stored.len();
        let mut grid = Grid::new(&setup.bx, setup.cells, setup.sigma, n, snapshot.now);
        let cells = setup.cells.iter().product::<usize>();
        check(&snapshot, n, cells)?;
        // Insertion puts a particle first in its cell, so inserting in reverse keeps the order.
        for &p in snapshot.order()?.iter().rev() {
            grid.insert(p as usize, snapshot.cells[p as usize] as usize);
        }
        let mut sim = Simulation::new(setup, Vec::new(), snapshot.now);
        // Built empty, so its horizon reach is that of one particle.
        sim.horizon_reach = super::horizon_reach(&setup, n);
        sim.particles = memory::collected(
            n,
            snapshot.stored.iter().map(|&(r, c, t)| Particle {
                r,
                c,
                t,
                full_at: f64::INFINITY,
            }),
        );
        sim.grid = grid;
        sim.plans = memory::collected(n, snapshot.plans);
        sim.collisions = memory::collected(n, snapshot.collisions);
        sim.calendar = DefaultCalendar::with_slots(n);
        sim.observer = Observer::resume(setup.flow, snapshot.bin);
        sim.counters = snapshot.counters;
        sim.ids = memory::collected(n, 0..n as u32);
        sim.slots = memory::collected(n, 0..n as u32);
        for p in 0..n {
            sim.reschedule(p);
        }
        // Stored in particle order; cell order gives the resumed events their locality at once.
        sim.renumber();
        sim.schedule_row_shift();
        Ok(sim)
    }
}

/// Lengths, indices and times that the engine relies on.
fn check(s: &Snapshot, n: usize, cells: usize) -> Result<(), SnapshotError> {
    let bad = |why: String| Err(SnapshotError(why));
    if [
        s.plans.len(),
        s.collisions.len(),
        s.cells.len(),
        s.next.len(),
    ] != [n; 4]
    {
        return bad(format!(
            "its per-particle lists do not all have {n} entries"
        ));
    }
    if u32::try_from(n).is_err() || !s.now.is_finite() || s.now < 0.0 {
        return bad(format!("{n} particles at time {}", s.now));
    }
    if let Some(c) = s.cells.iter().find(|&&c| c as usize >= cells) {
        return bad(format!("cell {c} of a grid of {cells}"));
    }
    for (p, (plan, stored)) in s.plans.iter().zip(&s.stored).enumerate() {
        let partner_ok = match plan.contact {
            Interaction::Collision { partner, .. } => (partner as usize) < n,
            _ => true,
        };
        let times = [plan.contact_t, plan.transit_t, plan.horizon_t];
        let (axis, dir) = plan.transit;
        if !partner_ok
            || times.iter().any(|t| t.is_nan() || *t < 0.0)
            || stored.2.is_nan()
            || stored.2 > s.now
            || axis > 2
            || !(-1..=1).contains(&dir)
        {
            return bad(format!(
                "particle {p} has an impossible plan or stored time"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::app::run;
    use crate::scenario::Scenario;

    use super::*;

    fn events(sim: &mut Simulation, count: usize) -> Vec<super::super::Record> {
        (0..count).map_while(|_| sim.step()).collect()
    }

    #[test]
    fn a_restored_system_continues_bit_for_bit() {
        let sc = Scenario::from_ron_str(
            "(method: MD, particles: 60, volume_fraction: 0.1, shear_rate: 1.0, drag_time: Some(5.0),
              initial_temperature: 10.0, seed: 3, warmup: 0.0, measure: 1.0)",
            "test",
        )
        .unwrap();
        let mut sim = run::build(&sc).unwrap();
        events(&mut sim, 3000);
        let snap = sim.snapshot();
        let cells = sim.grid.dims().iter().product::<usize>();
        let walked: Vec<u32> = (0..cells)
            .flat_map(|c| sim.grid.members(c).map(|p| sim.ids[p]))
            .collect();
        assert_eq!(snap.order().unwrap(), walked);
        let mut copy = Simulation::restore(*sim.setup(), snap.clone()).unwrap();
        assert_eq!(copy.snapshot(), snap);
        // Taken into a snapshot of another system (longer vectors, other values): the same.
        let mut reused = run::build(&Scenario {
            particles: 90,
            ..sc.clone()
        })
        .unwrap()
        .snapshot();
        sim.snapshot_into(&mut reused);
        assert_eq!(reused, snap);
        let (a, b) = (events(&mut sim, 5000), events(&mut copy, 5000));
        assert!(
            a.iter()
                .any(|r| matches!(r, super::super::Record::Collision { .. }))
        );
        assert_eq!(a, b);
        assert_eq!(sim.snapshot(), copy.snapshot());
        let peeked = copy.peek_bin();
        assert_eq!(copy.snapshot(), sim.snapshot());
        assert_eq!(sim.close_bin(), peeked);
        // Positions and velocities alone are not enough: a system rebuilt from them diverges.
        let mut rebuilt = run::build_from(&sc, &run::FinalState::of(&sim)).unwrap();
        let mut again = Simulation::restore(*sim.setup(), sim.snapshot()).unwrap();
        assert_ne!(events(&mut rebuilt, 5000), events(&mut again, 5000));
    }

    #[test]
    fn a_damaged_snapshot_is_refused() {
        let sc = Scenario::from_ron_str(
            "(method: MD, particles: 20, volume_fraction: 0.05, shear_rate: 1.0, drag_time: None,
              initial_temperature: 1.0, seed: 1, warmup: 0.0, measure: 1.0)",
            "test",
        )
        .unwrap();
        let sim = run::build(&sc).unwrap();
        let mut snap = sim.snapshot();
        // A list through particle 0 twice, or a cycle.
        snap.next[0] = 0;
        assert!(Simulation::restore(*sim.setup(), snap).is_err());
        let mut snap = sim.snapshot();
        let (a, b) = (snap.order().unwrap()[0], snap.order().unwrap()[1]);
        snap.next[b as usize] = a;
        assert!(Simulation::restore(*sim.setup(), snap).is_err());
        let mut snap = sim.snapshot();
        snap.cells[3] = u32::MAX;
        assert!(Simulation::restore(*sim.setup(), snap).is_err());
        let mut snap = sim.snapshot();
        snap.plans.pop();
        assert!(Simulation::restore(*sim.setup(), snap).is_err());
    }
}
