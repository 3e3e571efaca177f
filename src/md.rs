//! The event-driven molecular dynamics loop (PHYSICS.md §2–5).
//!
//! Owns the system state and the order of events. Design after Smallenburg's EDMD (§11): every
//! particle holds exactly one pending event (its earliest known collision, cell transit, or
//! recheck) in the calendar; particles are stored at their own last-update times and propagated
//! by the exact flight map only when they take part in an event. Whenever a particle's event fires
//! (valid or stale) it is re-predicted against its whole neighbourhood, and a pair is skipped when
//! its contact could only come after the partner's own pending event (the partner will find it
//! then). A collision event is valid only if the partner has not collided since the prediction.
//!
//! Stored states change only at collisions, at box-face crossings and at bin closes, so the run is
//! a pure function of the scenario and seed.

use crate::Vec3;
use crate::boundary::SlidingBrick;
use crate::cells::{Exit, Grid};
use crate::collision::{approach_speed, collide};
use crate::observe::{Bin, Observer};
use crate::predict::{Contact, contact, contact_any_x_image};
use crate::scheduler::{Calendar, DefaultCalendar};
use crate::trajectory::Flow;

/// One sphere, stored at its own last-update time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// Position at time `t` (inside the primary box up to rounding).
    pub r: Vec3,
    /// Peculiar velocity `C = v - gamma y e_x` at time `t`.
    pub c: Vec3,
    /// Time of the stored state.
    pub t: f64,
    /// Collisions so far: a prediction made against this particle is valid while it is unchanged.
    pub collisions: u32,
}

/// A particle's pending event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pending {
    /// Contact with `partner`, valid while the partner's collision count equals `stamp`.
    Collision {
        /// The other particle.
        partner: u32,
        /// The partner's collision count at prediction.
        stamp: u32,
    },
    /// Leaves its cell through face `(axis, dir)`.
    Transit {
        /// 0 = x, 1 = y, 2 = z.
        axis: u8,
        /// +1 upper face, -1 lower face.
        dir: i8,
    },
    /// Re-predict (end of the prediction horizon, or a search left undecided).
    Recheck,
    /// Nothing pending (e.g. a particle at rest in a quiescent gas).
    Idle,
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
    },
    /// A virtual event (transit, recheck, or a stale prediction).
    Virtual {
        /// Time.
        t: f64,
    },
}

/// Event counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// All events popped from the calendar.
    pub events: u64,
    /// Collisions executed.
    pub collisions: u64,
    /// Cell transits (box-face crossings included).
    pub transits: u64,
    /// Rechecks (horizon ends and undecided searches).
    pub rechecks: u64,
    /// Collision predictions invalidated before they fired.
    pub stale: u64,
    /// Predicted contacts found not approaching when executed (rounding), skipped.
    pub grazes: u64,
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

/// The MD system and its event calendar.
pub struct Simulation {
    setup: Setup,
    particles: Vec<Particle>,
    grid: Grid,
    pending: Vec<(f64, Pending)>,
    calendar: DefaultCalendar,
    now: f64,
    horizon: f64,
    observer: Observer,
    counters: Counters,
}

impl Simulation {
    /// A system at time `t0` with the given states (all stored at `t0`, inside the box).
    pub fn new(setup: Setup, states: Vec<(Vec3, Vec3)>, t0: f64) -> Self {
        let n = states.len();
        let mut grid = Grid::new(&setup.bx, setup.cells, n);
        let particles: Vec<Particle> = states
            .into_iter()
            .map(|(r, c)| Particle {
                r,
                c,
                t: t0,
                collisions: 0,
            })
            .collect();
        for (p, q) in particles.iter().enumerate() {
            let c = grid.flat(grid.locate(&q.r));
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
        let mut sim = Simulation {
            setup,
            particles,
            grid,
            pending: vec![(f64::INFINITY, Pending::Idle); n],
            calendar: DefaultCalendar::with_slots(n),
            now: t0,
            horizon,
            observer: Observer::new(setup.flow, t0, energy),
            counters: Counters::default(),
        };
        for p in 0..n {
            sim.predict(p);
        }
        sim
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

    /// Stored particle states (each at its own time; see [`Simulation::state_at`]).
    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    /// Time of the next pending event.
    pub fn next_time(&mut self) -> Option<f64> {
        self.calendar.peek().map(|(_, t)| t)
    }

    /// Position and peculiar velocity of particle `p` at time `t` (not before its stored time).
    #[inline]
    pub fn state_at(&self, p: usize, t: f64) -> (Vec3, Vec3) {
        let q = &self.particles[p];
        self.setup.flow.advance(&q.r, &q.c, t - q.t)
    }

    /// Positions of all particles at the current time.
    pub fn positions(&self) -> Vec<Vec3> {
        (0..self.particles.len())
            .map(|p| self.state_at(p, self.now).0)
            .collect()
    }

    /// Peculiar kinetic energy `sum C^2 / 2` at the current time.
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.particles.len())
            .map(|p| 0.5 * self.state_at(p, self.now).1.norm_squared())
            .sum()
    }

    /// Bring particle `p`'s stored state to `t`, recording its flight.
    #[inline]
    fn advance(&mut self, p: usize, t: f64) {
        let q = &mut self.particles[p];
        let dt = t - q.t;
        if dt > 0.0 {
            self.observer.flight(&q.c, dt);
            let (r, c) = self.setup.flow.advance(&q.r, &q.c, dt);
            q.r = r;
            q.c = c;
            q.t = t;
        }
    }

    /// Process the next event. `None` when nothing is pending at all.
    pub fn step(&mut self) -> Option<Record> {
        let (p, t) = self.calendar.pop()?;
        self.now = t;
        self.counters.events += 1;
        let (_, ev) = std::mem::replace(&mut self.pending[p], (f64::INFINITY, Pending::Idle));
        let record = match ev {
            Pending::Collision { partner, stamp } => {
                let q = partner as usize;
                if self.particles[q].collisions != stamp {
                    self.counters.stale += 1;
                    self.predict(p);
                    Record::Virtual { t }
                } else if self.collide(p, q) {
                    self.predict(p);
                    self.predict(q);
                    Record::Collision { t, i: p, j: q }
                } else {
                    self.counters.grazes += 1;
                    self.predict(p);
                    self.predict(q);
                    Record::Virtual { t }
                }
            }
            Pending::Transit { axis, dir } => {
                self.counters.transits += 1;
                let cell = self.grid.cell_of(p);
                let target = match self.grid.across(cell, axis, dir) {
                    Some(c) => c,
                    None => {
                        self.advance(p, t);
                        let mut r = self.particles[p].r;
                        self.setup.bx.cross(&mut r, axis, dir, t);
                        self.particles[p].r = r;
                        self.grid.flat(self.grid.locate(&r))
                    }
                };
                self.grid.relocate(p, target);
                self.predict(p);
                Record::Virtual { t }
            }
            Pending::Recheck | Pending::Idle => {
                self.counters.rechecks += 1;
                self.predict(p);
                Record::Virtual { t }
            }
        };
        Some(record)
    }

    /// Execute the contact of `p` and `q` now; `false` (nothing done) if they are not approaching.
    fn collide(&mut self, p: usize, q: usize) -> bool {
        let t = self.now;
        self.advance(p, t);
        self.advance(q, t);
        let bx = self.setup.bx;
        let d = self.particles[p].r - self.particles[q].r;
        let dr = d - bx.image(bx.nearest_image(&d, t), t);
        let k = -dr / dr.norm();
        let shear = self.setup.flow.shear;
        let (mut ci, mut cj) = (self.particles[p].c, self.particles[q].c);
        if approach_speed(&ci, &cj, &k, dr.y, shear) <= 0.0 {
            return false;
        }
        let before = 0.5 * (ci.norm_squared() + cj.norm_squared());
        let imp = collide(&mut ci, &mut cj, &k, dr.y, shear, self.setup.restitution);
        let after = 0.5 * (ci.norm_squared() + cj.norm_squared());
        self.observer.collision(&dr, &imp.dp, after - before);
        for (i, c) in [(p, ci), (q, cj)] {
            let s = &mut self.particles[i];
            s.c = c;
            s.collisions = s.collisions.wrapping_add(1);
        }
        self.counters.collisions += 1;
        true
    }

    /// Find `p`'s earliest event from now and put it in the calendar.
    fn predict(&mut self, p: usize) {
        let t = self.now;
        let setup = &self.setup;
        let me = &self.particles[p];
        let (rp, cp) = setup.flow.advance(&me.r, &me.c, t - me.t);
        let cell = self.grid.cell_of(p);
        let (mut best_t, mut best) =
            match self
                .grid
                .exit(&setup.flow, cell, (&me.r, &me.c, me.t), t, t + self.horizon)
            {
                Exit::Transit(tr) => (
                    tr.time,
                    Pending::Transit {
                        axis: tr.axis,
                        dir: tr.dir,
                    },
                ),
                Exit::NotBefore(u) if u.is_finite() => (u, Pending::Recheck),
                Exit::NotBefore(u) => (u, Pending::Idle),
            };
        let (particles, pending, grid) = (&self.particles, &self.pending, &self.grid);
        grid.neighbours(cell, |nb| {
            let shift = setup.bx.image(nb.image, t);
            for q in grid.members(nb.cell) {
                if q == p {
                    continue;
                }
                let end = best_t.min(pending[q].0);
                if end <= t {
                    continue;
                }
                let other = &particles[q];
                let (rq, cq) = setup.flow.advance(&other.r, &other.c, t - other.t);
                let dr = rp - rq - shift;
                let dc = cp - cq;
                let found = if nb.any_x_image {
                    contact_any_x_image(&setup.flow, &dr, &dc, setup.sigma, end - t, setup.bx.l.x)
                } else {
                    contact(&setup.flow, &dr, &dc, setup.sigma, end - t)
                };
                match found {
                    Contact::At(u) => {
                        best_t = t + u;
                        best = Pending::Collision {
                            partner: q as u32,
                            stamp: other.collisions,
                        };
                    }
                    Contact::Recheck(u) => {
                        best_t = t + u;
                        best = Pending::Recheck;
                    }
                    Contact::None => {}
                }
            }
        });
        self.pending[p] = (best_t, best);
        if best_t.is_finite() {
            self.calendar.schedule(p, best_t);
        } else {
            self.calendar.cancel(p);
        }
    }

    /// Process every event up to and including time `t`, then stand at `t`.
    /// `keep_going` is polled every few thousand events; returns `false` if it stopped the run early.
    pub fn run_until(&mut self, t: f64, mut keep_going: impl FnMut(&Self) -> bool) -> bool {
        let mut polled = 0u32;
        while let Some((_, next)) = self.calendar.peek() {
            if next > t {
                break;
            }
            self.step();
            polled += 1;
            if polled == 4096 {
                polled = 0;
                if !keep_going(self) {
                    return false;
                }
            }
        }
        self.now = t;
        true
    }

    /// Close the current observation bin at the current time: every particle's flight is recorded
    /// up to now and its stored state brought to now.
    pub fn close_bin(&mut self) -> Bin {
        let t = self.now;
        for p in 0..self.particles.len() {
            self.advance(p, t);
        }
        let energy = self
            .particles
            .iter()
            .map(|q| 0.5 * q.c.norm_squared())
            .sum();
        self.observer.close(t, energy)
    }
}
