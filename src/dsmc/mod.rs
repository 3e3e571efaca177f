//! Direct simulation Monte Carlo of homogeneous simple shear (docs/physics.md §6, the paper's §4).
//!
//! Owns the DSMC system: `N` peculiar velocities (no positions: the system is spatially
//! homogeneous and the mean shear enters each collision through its impact direction), advanced
//! in steps of `dt` split symmetrically into a half flight, the step's collisions, and a half
//! flight ([`step`]). Free flight is the exact linear-drag propagator of [`crate::physics::trajectory`],
//! applied to all particles at once through a common [`frame`]; collisions use the rule of
//! [`crate::physics::collision`] and are recorded by the same [`Observer`] as MD's, so kinetic and
//! collisional stress and the exact energy identity of §5 are measured identically.
//!
//! Collisions are Bird's no-time-counter scheme with a strict majorant. Per step,
//! `M = chi (N/2) n sigma^2 (4 pi) g_max dt` candidates (the fraction carried to the next step);
//! each picks two distinct particles `i`, `j` and a uniform unit vector `k` (from `i` to `j`),
//! forms `g = C_i - C_j + du` with `du = -gamma sigma k_y e_x`, and is accepted with probability
//! `max(g.k, 0) / g_max`. Candidates and acceptances come from two independent random streams,
//! so candidates are drawn ahead and their velocities fetched before they are needed
//! ([`draws`]). `g_max = 2 max|C| + |gamma| sigma / 2` bounds `|g.k|` because
//! `|du.k| = |gamma| sigma |k_x k_y| <= |gamma| sigma / 2`; `max|C|` is bounded by the frame after
//! the flight, and when a collision raises it the bound and the step's remaining candidates are
//! raised together, so the majorant stays true. A candidate with `g.k > g_max` would mean a defect:
//! it is counted in [`Counters::majorant_violations`] and reported, never silent. `chi` is 1 for
//! the Boltzmann equation, or the Carnahan–Starling contact value `g(sigma)` to compare with MD at
//! finite `phi` (`enskog: true`).
//!
//! Nonlinear drag (docs/physics.md §7) has no closed-form flight: each particle flies by the
//! second-order [`nonlinear_flight`], at O(N) per half step, and the drag dissipation is recorded
//! flight by flight so the energy identity still holds to rounding.

use rand::RngExt;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::Vec3;
use crate::measure::observe::{Bin, Observer, Sym, XX, YY, ZZ, flight_integral};
use crate::physics::collision::{approach_speed, collide};
use crate::physics::trajectory::{Drag, Flow, nonlinear_drag_factor};

pub mod draws;
pub mod frame;
pub mod step;

use draws::{Candidate, Candidates, acceptance_stream};
use frame::Frame;
use step::{SAFETY, Scales, WARN_ABOVE};

/// The frame's horizon spans about this many candidates per particle, so that its O(N) rebase
/// costs a few per cent of the candidates' work.
const CANDIDATES_PER_REBASE: f64 = 4.0;
/// Longest frame horizon, in shear times `gamma (t - t_ref)`: the inverse flight map's rounding
/// grows with it.
const MAX_SHEAR_AGE: f64 = 4.0;
/// Longest frame horizon in drag times (keeps `1/decay` far from overflow).
const MAX_DECAY_AGE: f64 = 20.0;
/// Steps between polls of the caller's stop condition.
const POLL_EVERY: u32 = 256;

/// What the DSMC of a scenario needs besides the velocities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Imposed flow and drag.
    pub flow: Flow,
    /// Solid volume fraction `phi` (sets the number density `n = 3 phi / (4 pi)` in radii).
    pub volume_fraction: f64,
    /// Sphere diameter.
    pub sigma: f64,
    /// Restitution coefficient.
    pub restitution: f64,
    /// Collision-rate factor `chi` (1 = Boltzmann; the contact value `g(sigma)` for Enskog).
    pub chi: f64,
    /// A fixed time step, or `None` for [`step::SAFETY`] times the shortest time scale.
    pub time_step: Option<f64>,
    /// The particle-to-gas density ratio of the nonlinear drag law (docs/physics.md §7), or `None`
    /// for linear Stokes drag.
    pub nonlinear_drag: Option<f64>,
}

impl Params {
    /// Number density in particles per cubed radius.
    pub fn density(&self) -> f64 {
        3.0 * self.volume_fraction / (4.0 * std::f64::consts::PI)
    }

    /// Time scales at temperature `t`. Under nonlinear drag the drag time is that of a
    /// particle at the thermal speed `sqrt(3 T)`, `tau / f_D`.
    pub fn scales(&self, t: f64) -> Scales {
        let tau = match (self.flow.drag, self.nonlinear_drag) {
            (Drag::None, _) => None,
            (Drag::Linear { tau }, None) => Some(tau),
            (Drag::Linear { tau }, Some(ratio)) => {
                Some(tau / nonlinear_drag_factor(tau, ratio, (3.0 * t.max(0.0)).sqrt()))
            }
        };
        Scales::at(t, self.volume_fraction, self.flow.shear, tau, self.chi)
    }
}

/// The Carnahan–Starling contact value `g(sigma) = (1 - phi/2) / (1 - phi)^3`.
pub fn contact_value(phi: f64) -> f64 {
    (1.0 - 0.5 * phi) / (1.0 - phi).powi(3)
}

/// Counts of one DSMC run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Time steps taken.
    pub steps: u64,
    /// Collision candidates drawn.
    pub candidates: u64,
    /// Candidates accepted (collisions).
    pub collisions: u64,
    /// Candidates whose `g.k` exceeded the majorant: must stay 0.
    pub majorant_violations: u64,
    /// Steps longer than the shortest time scale of the state they were taken in (a given
    /// `time_step` the run outgrew).
    pub long_steps: u64,
    /// Frame rebases (O(N) passes).
    pub rebases: u64,
    /// Shortest step used.
    pub min_step: f64,
    /// Longest step used.
    pub max_step: f64,
}

impl Counters {
    /// Add another run's counts (replicas of one sweep point).
    pub fn add(&mut self, o: &Counters) {
        let first = self.steps == 0;
        self.steps += o.steps;
        self.candidates += o.candidates;
        self.collisions += o.collisions;
        self.majorant_violations += o.majorant_violations;
        self.long_steps += o.long_steps;
        self.rebases += o.rebases;
        self.min_step = if first {
            o.min_step
        } else {
            self.min_step.min(o.min_step)
        };
        self.max_step = self.max_step.max(o.max_step);
    }
}

/// A DSMC time step that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "time_step = {dt:?} is longer than the {name} {scale:.4e} of the initial state; use at most {scale:.4e} (about {auto:.3e} is automatic: time_step=None)"
)]
pub struct TimeStepError {
    /// The step given.
    pub dt: f64,
    /// Which scale it exceeds.
    pub name: &'static str,
    /// That scale.
    pub scale: f64,
    /// The automatic step.
    pub auto: f64,
}

/// The DSMC system.
#[derive(Debug, Clone)]
pub struct Dsmc {
    params: Params,
    frame: Frame,
    now: f64,
    candidates: Candidates,
    /// Uniform numbers deciding which candidates collide.
    acceptance: Xoshiro256PlusPlus,
    observer: Observer,
    /// Candidates owed to the next step (NTC's fractional remainder).
    carry: f64,
    counters: Counters,
}

impl Dsmc {
    /// A system with peculiar velocities `c` at time `t`, its random stream seeded with `seed`.
    ///
    /// Refuses a given time step longer than the shortest time scale of this initial state;
    /// returns with it the warnings a user should see (a step longer than [`WARN_ABOVE`] of it).
    pub fn new(
        params: Params,
        c: Vec<Vec3>,
        t: f64,
        seed: u64,
    ) -> Result<(Self, Vec<String>), TimeStepError> {
        let n = c.len();
        let frame = Frame::new(params.flow, c, t, |speed| horizon(&params, speed));
        let k = frame.coefficients(t);
        let energy = frame.energy(&k);
        let sim = Dsmc {
            params,
            observer: Observer::new(params.flow, t, energy),
            frame,
            now: t,
            candidates: Candidates::new(seed, n),
            acceptance: acceptance_stream(seed),
            carry: 0.0,
            counters: Counters::default(),
        };
        let mut warnings = Vec::new();
        if let Some(dt) = params.time_step {
            let scales = params.scales(sim.temperature());
            let (scale, name) = (scales.shortest(), scales.shortest_name());
            if dt > scale {
                return Err(TimeStepError {
                    dt,
                    name,
                    scale,
                    auto: SAFETY * scale,
                });
            }
            if dt > WARN_ABOVE * scale {
                warnings.push(format!(
                    "time_step = {dt:?} is {:.2} of the {name} {scale:.4e}: expect a splitting error; the automatic step would be {:.3e}",
                    dt / scale,
                    SAFETY * scale
                ));
            }
        }
        Ok((sim, warnings))
    }

    /// Current time.
    pub fn now(&self) -> f64 {
        self.now
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.frame.len()
    }

    /// Whether the system is empty.
    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }

    /// Parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Counts so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Every peculiar velocity now.
    pub fn velocities(&self) -> Vec<Vec3> {
        self.frame.velocities(self.now)
    }

    /// Granular temperature `<C.C>/3` now.
    pub fn temperature(&self) -> f64 {
        let q = self.frame.second_moment(&self.frame.coefficients(self.now));
        (q[XX] + q[YY] + q[ZZ]) / (3.0 * self.len() as f64)
    }

    /// Bytes of heap state.
    pub fn state_bytes(&self) -> usize {
        self.frame.state_bytes()
    }

    /// The step length the next stretch uses: the given one, or the automatic one at the current
    /// temperature (`None`: nothing can change, so no steps are needed).
    fn step_length(&self) -> Option<f64> {
        let scales = self.params.scales(self.temperature());
        match self.params.time_step {
            Some(dt) => Some(dt),
            None => scales.automatic(),
        }
    }

    /// Advance to time `t` in equal steps no longer than the step length. `keep_going` is polled
    /// every few hundred steps; returns `false` if it stopped the run early, which leaves the
    /// system at the end of a whole step.
    pub fn run_until(&mut self, t: f64, mut keep_going: impl FnMut(&Self) -> bool) -> bool {
        let span = t - self.now;
        if span <= 0.0 {
            return true;
        }
        let Some(target) = self.step_length() else {
            self.fly(span);
            return true;
        };
        let steps = (span / target).ceil().max(1.0) as u64;
        let dt = span / steps as f64;
        let shortest = self.params.scales(self.temperature()).shortest();
        if self.counters.steps == 0 {
            self.counters.min_step = dt;
        }
        self.counters.min_step = self.counters.min_step.min(dt);
        self.counters.max_step = self.counters.max_step.max(dt);
        let start = self.now;
        for s in 0..steps {
            self.fly(0.5 * dt);
            self.collide_all(dt);
            // The step's end is placed exactly, so steps never drift off the requested end time.
            let end = if s + 1 == steps {
                t
            } else {
                start + (s + 1) as f64 * dt
            };
            self.fly(end - self.now);
            self.counters.steps += 1;
            if dt > shortest {
                self.counters.long_steps += 1;
            }
            if (s + 1) % POLL_EVERY as u64 == 0 && s + 1 < steps && !keep_going(self) {
                return false;
            }
        }
        true
    }

    /// Close the current observation bin now.
    pub fn close_bin(&mut self) -> Bin {
        self.rebase();
        let energy = self.frame.energy(&self.frame.coefficients(self.now));
        self.observer.close(self.now, energy)
    }

    fn rebase(&mut self) {
        let params = self.params;
        self.frame.rebase(self.now, |speed| horizon(&params, speed));
        self.counters.rebases += 1;
    }

    /// Free flight of every particle for `h`, with its stress integral: exact for linear drag,
    /// and by [`nonlinear_flight`] otherwise.
    fn fly(&mut self, h: f64) {
        if h <= 0.0 {
            return;
        }
        if let (Some(ratio), Drag::Linear { tau }) =
            (self.params.nonlinear_drag, self.params.flow.drag)
        {
            let (shear, params) = (self.params.flow.shear, self.params);
            let mut integral = [0.0; 6];
            let mut loss = 0.0;
            self.frame.advance_each(
                self.now,
                self.now + h,
                |c| {
                    let (c1, part, lost) = nonlinear_flight(shear, tau, ratio, c, h);
                    for (a, b) in integral.iter_mut().zip(part) {
                        *a += b;
                    }
                    loss += lost;
                    c1
                },
                |speed| horizon(&params, speed),
            );
            self.counters.rebases += 1;
            self.observer.nonlinear_flights(&integral, loss);
        } else {
            let k = self.frame.coefficients(self.now);
            self.observer
                .flight_of_moments(&self.frame.second_moment(&k), h);
        }
        self.now += h;
    }

    /// The collisions of one step of length `dt`, all at the current time.
    fn collide_all(&mut self, dt: f64) {
        let n = self.len();
        if n < 2 {
            return;
        }
        let p = self.params;
        let (gamma, sigma) = (p.flow.shear, p.sigma);
        let shear_term = 0.5 * gamma.abs() * sigma;
        // Candidates per unit majorant: chi (N/2) n sigma^2 (4 pi) dt.
        let per_g =
            p.chi * 0.5 * n as f64 * p.density() * sigma * sigma * 4.0 * std::f64::consts::PI * dt;
        if !self.frame.holds_at(self.now) {
            self.rebase();
        }
        let k = self.frame.coefficients(self.now);
        let mut g_max = 2.0 * self.frame.speed_bound(&k) + shear_term;
        if g_max <= 0.0 {
            return;
        }
        let mut budget = self.carry + per_g * g_max;
        while budget >= 1.0 {
            budget -= 1.0;
            self.counters.candidates += 1;
            let Candidate { i, j, k: kv } = self.candidates.next(&self.frame);
            let mut ci = self.frame.velocity(&k, i);
            let mut cj = self.frame.velocity(&k, j);
            let dy = -sigma * kv.y;
            let gk = approach_speed(&ci, &cj, &kv, dy, gamma);
            if gk <= 0.0 {
                continue;
            }
            if gk > g_max {
                self.counters.majorant_violations += 1;
            } else if self.acceptance.random::<f64>() * g_max >= gk {
                continue;
            }
            let before = ci.norm_squared() + cj.norm_squared();
            let imp = collide(&mut ci, &mut cj, &kv, dy, gamma, p.restitution);
            let after = ci.norm_squared() + cj.norm_squared();
            self.observer
                .collision(&(-sigma * kv), &imp.dp, 0.5 * (after - before));
            self.frame.set_velocity(&k, i, &ci);
            self.frame.set_velocity(&k, j, &cj);
            self.counters.collisions += 1;
            let raised = 2.0 * self.frame.speed_bound(&k) + shear_term;
            if raised > g_max {
                budget *= raised / g_max;
                g_max = raised;
            }
        }
        self.carry = budget;
    }
}

/// One flight of duration `h` from `c` under the nonlinear drag law `dC/dt = -f_D(|C|) C / tau
/// - gamma C_y e_x` (docs/physics.md §7), by the exponential midpoint rule: the drag factor is
/// frozen at its value at the midpoint predicted with the factor at the start, and the flight
/// with that factor is the exact linear one of [`crate::physics::trajectory`]. Second order in `h`; exact
/// when `f_D` is constant. Returns the end velocity, `int C (x) C dt` and the dissipation
/// `(f_D / tau) int C^2 dt` of the frozen flight, for which the energy identity holds exactly.
pub fn nonlinear_flight(gamma: f64, tau: f64, ratio: f64, c: &Vec3, h: f64) -> (Vec3, Sym, f64) {
    let with = |f: f64| Flow {
        shear: gamma,
        drag: Drag::Linear { tau: tau / f },
    };
    let f0 = nonlinear_drag_factor(tau, ratio, c.norm());
    let mid = with(f0).coefficients(0.5 * h).velocity(c);
    let fm = nonlinear_drag_factor(tau, ratio, mid.norm());
    let flow = with(fm);
    let integral = flight_integral(&flow, c, h);
    let loss = fm / tau * (integral[XX] + integral[YY] + integral[ZZ]);
    (flow.coefficients(h).velocity(c), integral, loss)
}

/// How long a frame rebased now keeps its speed bound: about [`CANDIDATES_PER_REBASE`]
/// candidates per particle at the current majorant (from the largest speed `speed`), and never
/// longer than [`MAX_SHEAR_AGE`] shear times or [`MAX_DECAY_AGE`] drag times.
fn horizon(p: &Params, speed: f64) -> f64 {
    let g_max = 2.0 * speed + 0.5 * p.flow.shear.abs() * p.sigma;
    let per_particle_rate =
        p.chi * 0.5 * p.density() * p.sigma * p.sigma * 4.0 * std::f64::consts::PI * g_max;
    let mut longest = f64::INFINITY;
    if p.flow.shear != 0.0 {
        longest = MAX_SHEAR_AGE / p.flow.shear.abs();
    }
    if let Drag::Linear { tau } = p.flow.drag {
        longest = longest.min(MAX_DECAY_AGE * tau);
    }
    if per_particle_rate > 0.0 {
        (CANDIDATES_PER_REBASE / per_particle_rate).min(longest)
    } else {
        longest
    }
}

#[cfg(test)]
mod tests;
