//! The event-driven molecular dynamics loop (docs/physics.md §2–5).
//!
//! Owns the system state and the order of events. Design after Smallenburg's EDMD (§11): every
//! particle has one slot in the calendar, at the earliest of its [`Plan`]: best known contact,
//! next cell transit, and horizon. Particles are stored at their own last-update times and
//! propagated by the exact flight map only when they take part in an event.
//!
//! Two kinds of prediction keep the plan complete:
//! - a *full* prediction scans the whole neighbourhood; it happens after a collision, when a
//!   contact prediction turns out stale, at the horizon, and after a box-face crossing;
//! - after an interior cell transit only the cells that have just become neighbours are scanned,
//!   and at a row shift only the cells that enter the upper rows.
//!
//! The horizon is at most half an image cycle, and under drag and shear also at most the time to
//! cover `HORIZON_SPACINGS` mean spacings at the particle's peculiar speed.
//!
//! A pair is skipped when its contact could only come after either particle's next full
//! prediction (that one will find it then), so the windows searched stay short. A contact is
//! valid only if the partner has not collided since it was predicted.
//!
//! Stored states change only at collisions, at box-face crossings and at bin closes, so the run is
//! a pure function of the scenario and seed.
//!
//! The parts, after DynamO's split of an event-driven engine:
//! - interactions: [`screen`] (which pairs may touch), [`predict`] (when two spheres touch, by
//!   [`root`] finding on the drag-relaxed paths) and the collision rule of
//!   [`crate::physics::collision`];
//! - globals: [`cells`] (neighbourhoods and cell transits in the sliding brick; under shear the
//!   cell layers stream with the mean flow, and their row shifts are served before any particle
//!   event at the same time);
//! - the calendar: [`scheduler`];
//! - the check: [`audit`] (overlaps, with parry, sharing no code with the engine).

use crate::md::cells::{Exit, Grid, Neighbourhood, Patch};
use crate::md::scheduler::{Calendar, DefaultCalendar};
use crate::measure::observe::{Bin, Observer};
use crate::physics::boundary::SlidingBrick;
use crate::physics::collision::{approach_speed, collide};
use crate::physics::trajectory::{Drag, Flow};
use crate::{Vec3, min_num};

/// Under drag and shear, a particle is fully predicted again at the latest after covering this
/// many mean interparticle spacings at its peculiar speed. Hot systems (high St) otherwise search
/// contact windows up to half an image cycle long, in which straight lines from many neighbours
/// come close long after the particle's next collision: each such pair costs a root search that a
/// shorter window rejects. At St = 50 (N = 1000) 5, 10 and 20 spacings give 56.4k, 55.3k and 57.2k
/// instructions per collision against 66.0k for the cap alone; at St = 10 the cap still rules
/// for nearly every particle.
const HORIZON_SPACINGS: f64 = 10.0;

mod ahead;
pub mod audit;
pub mod cells;
mod counters;
mod memory;
mod order;
mod pass;
pub mod predict;
pub mod root;
mod run;
pub mod scheduler;
pub mod screen;
mod snapshot;
pub use counters::Counters;
use pass::Scope;
pub use snapshot::{Snapshot, SnapshotError};

/// One sphere, stored at its own last-update time.
///
/// Exactly one cache line: the neighbour scan reads a partner's state and its next full
/// prediction time together, in random order, and this keeps that to one memory access.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(64))]
pub struct Particle {
    /// Position at time `t` (inside the primary box up to rounding).
    pub r: Vec3,
    /// Peculiar velocity `C = v - gamma y e_x` at time `t`.
    pub c: Vec3,
    /// Time of the stored state.
    pub t: f64,
    /// Copy of [`Plan::full_at`] of this particle's plan.
    full_at: f64,
}

/// The best contact found for a particle since its last full prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Interaction {
    /// Contact with `partner`, valid while the partner's collision count equals `stamp`.
    Collision {
        /// The other particle.
        partner: u32,
        /// The partner's collision count at prediction.
        stamp: u32,
    },
    /// A contact search left undecided: predict afresh then.
    Recheck,
    /// No contact known.
    Nothing,
}

/// A particle's pending events; its calendar time is the earliest of the three.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Time of `contact`.
    pub contact_t: f64,
    /// Best known contact.
    pub contact: Interaction,
    /// Time of the next cell transit (infinite if none).
    pub transit_t: f64,
    /// Axis (0 = x, 1 = y, 2 = z) and direction (+1, -1) of that transit.
    pub transit: (u8, i8),
    /// Time of the next forced full prediction.
    pub horizon_t: f64,
}

impl Plan {
    const EMPTY: Plan = Plan {
        contact_t: f64::INFINITY,
        contact: Interaction::Nothing,
        transit_t: f64::INFINITY,
        transit: (0, 0),
        horizon_t: f64::INFINITY,
    };

    /// When this particle will next be fully predicted.
    #[inline]
    pub fn full_at(&self) -> f64 {
        min_num(self.contact_t, self.horizon_t)
    }

    /// When this particle's next event is.
    #[inline]
    pub fn next(&self) -> f64 {
        min_num(self.full_at(), self.transit_t)
    }

    /// The transit search's outcome: the next transit, or none before its horizon.
    #[inline(always)]
    fn take_exit(&mut self, exit: Exit) {
        match exit {
            Exit::Transit(tr) => {
                self.transit_t = tr.time;
                self.transit = (tr.axis, tr.dir);
            }
            Exit::NotBefore(u) => {
                self.transit_t = f64::INFINITY;
                self.horizon_t = self.horizon_t.min(u);
            }
        }
    }
}

/// The longest distance a particle's horizon covers at its peculiar speed: `HORIZON_SPACINGS`
/// mean spacings of `n` particles under drag and shear, infinite otherwise.
fn horizon_reach(setup: &Setup, n: usize) -> f64 {
    if setup.bx.shear != 0.0 && setup.flow.drag != Drag::None {
        HORIZON_SPACINGS * (setup.bx.volume() / n.max(1) as f64).cbrt()
    } else {
        f64::INFINITY
    }
}

/// What one call of [`Simulation::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// Particles `i` and `j` collided.
    Collision {
        /// Time.
        t: f64,
        /// First particle.
        i: usize,
        /// Second particle.
        j: usize,
        /// Label `n` of the image of `j` that `i` hit: its centre is `r_j + T(n)` with
        /// `T(n) = (ny delta + nx Lx, ny Ly, nz Lz)` at time `t` (see [`SlidingBrick::image`]).
        image: [i32; 3],
        /// Momentum change of `i` (unit mass); `j` received `-dp`.
        dp: Vec3,
    },
    /// A virtual event (transit, recheck, or a stale prediction).
    Virtual {
        /// Time.
        t: f64,
    },
}

/// Physical and numerical setup of an MD system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// Imposed flow and drag.
    pub flow: Flow,
    /// Periodic box.
    pub bx: SlidingBrick,
    /// Sphere diameter.
    pub sigma: f64,
    /// Restitution coefficient.
    pub restitution: f64,
    /// Cells per axis.
    pub cells: [usize; 3],
}

impl Setup {
    /// The state `dt` after `(r, c)`: the exact flight, and under shear `x` brought back into
    /// the box, since streaming cells slide across the box's x faces and crossing one is then
    /// no event (see [`cells`]).
    #[inline]
    pub fn state_after(&self, r: &Vec3, c: &Vec3, dt: f64) -> (Vec3, Vec3) {
        let (mut r, c) = self.flow.advance(r, c, dt);
        self.wrap_x(&mut r);
        (r, c)
    }

    /// Under shear, `r.x` brought into the box (see [`Setup::state_after`]).
    #[inline(always)]
    fn wrap_x(&self, r: &mut Vec3) {
        let lx = self.bx.l.x;
        if self.bx.shear != 0.0 && !(-0.5 * lx..0.5 * lx).contains(&r.x) {
            r.x -= ((r.x + 0.5 * lx) / lx).floor() * lx;
        }
    }
}

/// The MD system and its event calendar.
pub struct Simulation {
    setup: Setup,
    particles: Vec<Particle>,
    grid: Grid,
    plans: Vec<Plan>,
    /// Collisions per particle: a contact predicted with a partner is valid while the partner's
    /// count is unchanged.
    collisions: Vec<u32>,
    calendar: DefaultCalendar,
    now: f64,
    horizon: f64,
    /// Under drag and shear, a particle's horizon is also at most this distance over its
    /// peculiar speed (see [`Simulation::predict_full`]); infinite otherwise.
    horizon_reach: f64,
    observer: Observer,
    counters: Counters,
    /// Buffers for the neighbourhood of the cell being scanned, as a list or as a patch.
    hood: Neighbourhood,
    patch: Patch,
    /// Buffer for a cell's members during a row shift.
    shift_members: Vec<usize>,
    /// Slots the calendar's look ahead read at the previous event (see `md::ahead`).
    scouted: [u32; 2],
    /// Time of the next row shift (infinite without shear). Not in the calendar: it is served
    /// before any particle event at or after its time, so that a state between events at time
    /// `t` has carried out exactly the shifts due at or before `t`, the count
    /// [`cells::Layers::new`] restores.
    shift_at: f64,
    /// Storage order (see [`order`]): the particle stored in each slot, and the slot of each
    /// particle. The engine's arrays are indexed by slot; the calendar and everything shown
    /// outside are indexed by particle.
    ids: Vec<u32>,
    slots: Vec<u32>,
    /// Event count at which storage is next put in cell order.
    renumber_at: u64,
}

impl Simulation {
    /// A system at time `t0` with the given states (all stored at `t0`, inside the box).
    pub fn new(setup: Setup, states: Vec<(Vec3, Vec3)>, t0: f64) -> Self {
        let n = states.len();
        let mut grid = Grid::new(&setup.bx, setup.cells, setup.sigma, n, t0);
        let particles = memory::collected(
            n,
            states.into_iter().map(|(r, c)| Particle {
                r,
                c,
                t: t0,
                full_at: f64::INFINITY,
            }),
        );
        for (p, q) in particles.iter().enumerate() {
            let c = grid.flat(grid.locate(&q.r, t0));
            grid.insert(p, c);
        }
        let energy = particles.iter().map(|p| 0.5 * p.c.norm_squared()).sum();
        // Across the sliding faces one image cycle takes Lx / (gamma Ly); half of it keeps the
        // x-image search to a couple of images and the curvature bounds tight.
        let horizon = if setup.bx.shear != 0.0 {
            0.5 * setup.bx.l.x / (setup.bx.shear.abs() * setup.bx.l.y)
        } else {
            f64::INFINITY
        };
        let horizon_reach = horizon_reach(&setup, n);
        let mut sim = Simulation {
            setup,
            particles,
            grid,
            plans: memory::filled(n, Plan::EMPTY),
            collisions: memory::filled(n, 0),
            calendar: DefaultCalendar::with_slots(n),
            now: t0,
            horizon,
            horizon_reach,
            observer: Observer::new(setup.flow, t0, energy),
            counters: Counters::default(),
            hood: Neighbourhood::default(),
            patch: Patch::default(),
            shift_members: Vec::new(),
            scouted: [cells::NIL; 2],
            shift_at: f64::INFINITY,
            ids: memory::collected(n, 0..n as u32),
            slots: memory::collected(n, 0..n as u32),
            renumber_at: 0,
        };
        // Particles are created in random order: storing them cell by cell from the start gives
        // the events before the first periodic relabelling the locality that relabelling keeps.
        // The first predictions still run in particle order, since which of a pair's two scans
        // finds its contact (and so the contact time's last bit) depends on that order.
        sim.renumber();
        for id in 0..n {
            sim.predict_full(sim.slots[id] as usize);
        }
        sim.schedule_row_shift();
        sim
    }

    /// Under shear, note when the next row shift (docs/physics.md §4) is due.
    fn schedule_row_shift(&mut self) {
        self.shift_at = self
            .grid
            .layers()
            .map_or(f64::INFINITY, |layers| layers.next_shift());
    }

    /// Setup the system was built with.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    /// Current time.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Event counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether the system has no particles.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// Stored state of particle `id`: position, peculiar velocity, and the time they are
    /// stored at (its own; see [`Simulation::state_at`]).
    #[inline]
    pub fn stored(&self, id: usize) -> (Vec3, Vec3, f64) {
        let q = &self.particles[self.slots[id] as usize];
        (q.r, q.c, q.t)
    }

    /// Bytes of simulation state on the heap: particles, plans, cells and calendar.
    pub fn state_bytes(&self) -> usize {
        self.particles.capacity() * std::mem::size_of::<Particle>()
            + self.plans.capacity() * std::mem::size_of::<Plan>()
            + (self.collisions.capacity() + self.ids.capacity() + self.slots.capacity())
                * std::mem::size_of::<u32>()
            + self.grid.heap_bytes()
            + self.calendar.heap_bytes()
    }

    /// Time of the next pending event.
    pub fn next_time(&mut self) -> Option<f64> {
        let shift = self.shift_at;
        self.calendar.peek().map(|(_, t)| min_num(t, shift))
    }

    /// Position and peculiar velocity of particle `id` at time `t` (not before its stored time).
    #[inline]
    pub fn state_at(&self, id: usize, t: f64) -> (Vec3, Vec3) {
        let q = &self.particles[self.slots[id] as usize];
        self.setup.state_after(&q.r, &q.c, t - q.t)
    }

    /// Peculiar velocities of all particles at the current time.
    pub fn velocities(&self) -> Vec<Vec3> {
        (0..self.particles.len())
            .map(|p| self.state_at(p, self.now).1)
            .collect()
    }

    /// Positions of all particles at the current time.
    pub fn positions(&self) -> Vec<Vec3> {
        (0..self.particles.len())
            .map(|p| self.state_at(p, self.now).0)
            .collect()
    }

    /// Bring particle `p`'s stored state to `t`, recording its flight.
    #[inline]
    fn advance(&mut self, p: usize, t: f64) {
        let q = &mut self.particles[p];
        let dt = t - q.t;
        if dt > 0.0 {
            self.observer.flight(&q.c, dt);
            let (mut r, c) = self.setup.flow.advance(&q.r, &q.c, dt);
            self.setup.wrap_x(&mut r);
            q.r = r;
            q.c = c;
            q.t = t;
        }
    }

    /// Process the next event. `None` when nothing is pending at all.
    pub fn step(&mut self) -> Option<Record> {
        if self.counters.events >= self.renumber_at {
            self.renumber();
        }
        let (id, t) = self.calendar.pop()?;
        self.warm_upcoming();
        let record = self.serve(id, t);
        self.warm_partner();
        Some(record)
    }

    /// Serve the event of slot `id` at `t`, just taken from the calendar.
    fn serve(&mut self, id: usize, t: f64) -> Record {
        if t >= self.shift_at {
            // The row shift comes first: the particle's event goes back to wait for it.
            self.calendar.schedule(id, t);
            let t = self.shift_at;
            self.now = t;
            self.counters.events += 1;
            self.row_shift();
            return Record::Virtual { t };
        }
        let p = self.slots[id] as usize;
        self.now = t;
        self.counters.events += 1;
        let plan = self.plans[p];
        if plan.contact_t <= t {
            return match plan.contact {
                Interaction::Collision { partner, stamp } => {
                    let q = partner as usize;
                    if self.collisions[q] != stamp {
                        self.counters.stale += 1;
                        self.predict_full(p);
                        return Record::Virtual { t };
                    }
                    self.warm_hoods(p, q);
                    let done = self.collide(p, q);
                    self.predict_full(p);
                    self.predict_full(q);
                    match done {
                        Some((image, dp)) => Record::Collision {
                            t,
                            i: self.ids[p] as usize,
                            j: self.ids[q] as usize,
                            image,
                            dp,
                        },
                        None => {
                            self.counters.grazes += 1;
                            Record::Virtual { t }
                        }
                    }
                }
                Interaction::Recheck | Interaction::Nothing => {
                    self.counters.rechecks += 1;
                    self.predict_full(p);
                    Record::Virtual { t }
                }
            };
        }
        if plan.transit_t <= t {
            self.counters.transits += 1;
            let (axis, dir) = plan.transit;
            let cell = self.grid.cell_of(p);
            let target = if self.grid.layers().is_some() {
                self.across_streaming(p, cell, axis, dir)
            } else {
                self.grid.across(cell, axis, dir)
            };
            match target {
                Some(target) => self.cross_into(p, (cell, target), axis, dir),
                None => self.cross_box_face(p, cell, axis, dir),
            }
            return Record::Virtual { t };
        }
        self.counters.rechecks += 1;
        self.predict_full(p);
        Record::Virtual { t }
    }

    /// Execute the contact of `p` and `q` now and return the image of `q` hit and the momentum
    /// change of `p`; `None` (nothing done) if they are not approaching.
    fn collide(&mut self, p: usize, q: usize) -> Option<([i32; 3], Vec3)> {
        let t = self.now;
        self.advance(p, t);
        self.advance(q, t);
        let bx = self.setup.bx;
        let d = self.particles[p].r - self.particles[q].r;
        let image = bx.nearest_image(&d, t);
        let dr = d - bx.image(image, t);
        let k = -dr / dr.norm();
        let shear = self.setup.flow.shear;
        let (mut ci, mut cj) = (self.particles[p].c, self.particles[q].c);
        if approach_speed(&ci, &cj, &k, dr.y, shear) <= 0.0 {
            return None;
        }
        let before = 0.5 * (ci.norm_squared() + cj.norm_squared());
        let imp = collide(&mut ci, &mut cj, &k, dr.y, shear, self.setup.restitution);
        let after = 0.5 * (ci.norm_squared() + cj.norm_squared());
        self.observer.collision(&dr, &imp.dp, after - before);
        for (i, c) in [(p, ci), (q, cj)] {
            self.particles[i].c = c;
            self.collisions[i] = self.collisions[i].wrapping_add(1);
        }
        self.counters.collisions += 1;
        Some((image, imp.dp))
    }

    /// Predict everything for `p` afresh: transit, horizon, and contacts over the whole
    /// neighbourhood.
    fn predict_full(&mut self, p: usize) {
        // Any finite horizon keeps the search complete (a pair's window ends at the first of its
        // two full predictions, and each of those scans the whole neighbourhood again); its
        // length only trades rechecks against wasted long searches. The stored peculiar speed
        // stands in for the current one: it is only a scale.
        let speed = self.particles[p].c.norm();
        let horizon = self.now + self.horizon.min(self.horizon_reach / speed);
        let plan = &mut self.plans[p];
        plan.horizon_t = horizon;
        plan.contact_t = f64::INFINITY;
        plan.contact = Interaction::Nothing;
        self.predict_transit(p);
        self.warm_schedule(p);
        self.scan(p, Scope::Full);
        self.reschedule(p);
    }

    /// Under shear, the cell that `p`, in cell `cell`, enters now across its face
    /// `(axis, dir)`; the one a streaming layer is entered at is found from the position.
    #[inline(never)]
    fn across_streaming(&self, p: usize, cell: usize, axis: u8, dir: i8) -> Option<usize> {
        let t = self.now;
        let x = if axis == 1 {
            let q = &self.particles[p];
            self.setup.state_after(&q.r, &q.c, t - q.t).0.x
        } else {
            0.0
        };
        self.grid.across_streaming(cell, axis, dir, x, t)
    }

    fn predict_transit(&mut self, p: usize) {
        let t = self.now;
        let me = &self.particles[p];
        let plan = &mut self.plans[p];
        let (grid, flow, cell) = (&self.grid, &self.setup.flow, self.grid.cell_of(p));
        let state = (&me.r, &me.c, me.t);
        // The free flight's exit is written from its own registers: merged with the others',
        // the axis and direction went through the stack as two bytes read back as one word,
        // which waits for both stores to land.
        if let Some(exit) = grid.free_exit(flow, cell, state, t, plan.horizon_t) {
            plan.take_exit(exit);
        } else {
            plan.take_exit(grid.exit(flow, cell, state, t, plan.horizon_t));
        }
    }

    fn reschedule(&mut self, p: usize) {
        self.particles[p].full_at = self.plans[p].full_at();
        let next = self.plans[p].next();
        let id = self.ids[p] as usize;
        if next.is_finite() {
            self.calendar.schedule(id, next);
        } else {
            self.calendar.cancel(id);
        }
    }

    /// Close the current observation bin at the current time: every particle's flight is recorded
    /// up to now and its stored state brought to now.
    /// Particles are visited in their own order, not storage order, so that the sums do not
    /// depend on where each is stored.
    pub fn close_bin(&mut self) -> Bin {
        let t = self.now;
        for id in 0..self.particles.len() {
            self.advance(self.slots[id] as usize, t);
        }
        let energy = self
            .slots
            .iter()
            .map(|&p| 0.5 * self.particles[p as usize].c.norm_squared())
            .sum();
        self.observer.close(t, energy)
    }
}
