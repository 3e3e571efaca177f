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
//! Collisions are Bird's no-time-counter scheme with a majorant that follows the speed
//! distribution ([`collide`]): particles are sorted into geometric speed classes whose ceilings
//! bound them over the frame's horizon ([`classes`], [`frame`]), and candidates are drawn in two
//! channels, one in proportion to the pair's speed bounds with its impact direction from the
//! cosine lobe of the relative velocity, one uniform with its direction from the lobe of the
//! shear-induced approach speed. The candidate rate is then
//! `chi n sigma^2 (pi sum_i B_i + 2 pi s N)` instead of `chi (N/2) n sigma^2 4 pi g_max` with
//! `g_max` set by the fastest particle, and each pair still collides at exactly its Boltzmann rate
//! `chi n sigma^2 (g.k)^+ / (N - 1)`. Candidates and acceptances come from two independent random
//! streams, so candidates are drawn ahead and their velocities fetched before they are needed
//! ([`draws`]). A candidate whose relative speed exceeds its bound would mean a defect: it is
//! counted in [`Counters::majorant_violations`] and reported, never silent. `chi` is 1 for the
//! Boltzmann equation, or the Carnahan–Starling contact value `g(sigma)` to compare with MD at
//! finite `phi` (`enskog: true`).
//!
//! The velocity distributions of a run are histograms of a systematic sample of at most
//! [`SAMPLE`] particles per bin ([`Dsmc::sample_velocities`]), so a bin's end costs O(1) in `N`
//! beyond that sample.
//!
//! Nonlinear drag (docs/physics.md §7) has no closed-form flight: each particle flies by the
//! second-order [`nonlinear_flight`], at O(N) per half step, and the drag dissipation is recorded
//! flight by flight so the energy identity still holds to rounding.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::Vec3;
use crate::measure::observe::{Bin, Observer, Sym, XX, YY, ZZ, flight_integral};
use crate::physics::trajectory::{Drag, Flow, nonlinear_drag_factor};

pub mod classes;
pub mod collide;
pub mod draws;
pub mod frame;
pub mod step;

use collide::Rates;
use draws::{Candidates, acceptance_stream};
use frame::Frame;
use step::{SAFETY, Scales, WARN_ABOVE};

/// Most particles whose velocities a bin's end samples for the distributions
/// ([`Dsmc::sample_velocities`]).
pub const SAMPLE: usize = 1 << 16;
/// The ladder's lowest class ceiling, as a fraction of the shear channel's mean approach speed
/// `|gamma| sigma / (3 pi)`: the slow particles' bounds then add at most `1/64` to the
/// candidates.
const FLOOR_OF_SHEAR: f64 = 1.0 / 32.0;
/// Without shear, the lowest class ceiling as a fraction of the initial largest speed.
const FLOOR_OF_SPEED: f64 = 1.0 / (1u64 << 20) as f64;

/// The frame's horizon spans about this many candidates per particle, so that its O(N) rebase
/// costs a few per cent of the candidates' work.
const CANDIDATES_PER_REBASE: f64 = 4.0;
/// Longest frame horizon, in shear times `gamma (t - t_ref)`: the inverse flight map's rounding
/// grows with it (a velocity's round trip by about `g` ulps, the propagated second moment by
/// about `g^2`, 10^-14 at 8), and so do the speed bounds of a sheared particle. A quenched
/// state's candidates are so few that this cap alone sets how often the O(N) rebase runs.
const MAX_SHEAR_AGE: f64 = 8.0;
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
    /// Uniform numbers deciding which candidates collide, and their directions.
    acceptance: Xoshiro256PlusPlus,
    /// Offsets of the bins' velocity samples.
    sampling: Xoshiro256PlusPlus,
    observer: Observer,
    /// Collision clock time owed to the next step (NTC's fractional remainder, as time because
    /// the candidate rate changes).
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
        let lowest = floor(&params, &c);
        let frame = Frame::new(params.flow, c, t, lowest);
        let k = frame.coefficients(t);
        let energy = frame.energy(&k);
        let mut sampling = Xoshiro256PlusPlus::seed_from_u64(seed);
        sampling.long_jump();
        let sim = Dsmc {
            params,
            observer: Observer::new(params.flow, t, energy),
            frame,
            now: t,
            candidates: Candidates::new(seed),
            acceptance: acceptance_stream(seed),
            sampling,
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

    /// Every peculiar velocity now (in no particular order: particles are exchangeable).
    pub fn velocities(&self) -> Vec<Vec3> {
        self.frame.velocities(self.now)
    }

    /// The peculiar velocities now of a systematic sample of `min(N, SAMPLE)` particles
    /// ([`Frame::sample`]), with a fresh random offset each call: every particle is in it with
    /// the same probability, so histograms of the samples estimate the distribution without bias,
    /// at a cost in O(SAMPLE) whatever `N`.
    pub fn sample_velocities(&mut self) -> Vec<Vec3> {
        let u = self.sampling.random::<f64>();
        self.frame.sample(self.now, SAMPLE, u)
    }

    /// Granular temperature `<C.C>/3` now.
    pub fn temperature(&self) -> f64 {
        let q = self.frame.second_moment(&self.frame.coefficients(self.now));
        (q[XX] + q[YY] + q[ZZ]) / (3.0 * self.len() as f64)
    }

    /// The largest peculiar speed `max |C|` now, reading only the fastest classes.
    pub fn max_speed(&self) -> f64 {
        self.frame.max_speed(self.now)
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
        let energy = self.frame.energy(&self.frame.coefficients(self.now));
        self.observer.close(self.now, energy)
    }

    /// The horizon a frame rebased now gets, from the candidate rate now.
    fn horizon(&self) -> f64 {
        let n = self.len().max(1);
        let decay = self.frame.coefficients(self.now).decay;
        let rate = Rates::new(&self.params, n, decay).total(self.frame.weight());
        horizon(&self.params, rate / n as f64)
    }

    fn rebase(&mut self) {
        let h = self.horizon();
        self.frame.rebase(self.now, h);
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
            let shear = self.params.flow.shear;
            let mut integral = [0.0; 6];
            let mut loss = 0.0;
            let h_frame = self.horizon();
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
                h_frame,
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
    let mid = with(f0).velocity_after(c, 0.5 * h);
    let fm = nonlinear_drag_factor(tau, ratio, mid.norm());
    let flow = with(fm);
    let integral = flight_integral(&flow, c, h);
    let loss = fm / tau * (integral[XX] + integral[YY] + integral[ZZ]);
    (flow.velocity_after(c, h), integral, loss)
}

/// The ladder's lowest class ceiling for the initial velocities `c`: a small fraction of the
/// shear channel's mean approach speed, or without shear of the largest speed (any positive
/// value is exact; this one keeps the slow particles' share of the candidates small).
fn floor(p: &Params, c: &[Vec3]) -> f64 {
    let s = p.flow.shear.abs() * p.sigma / (3.0 * std::f64::consts::PI);
    if s > 0.0 {
        return FLOOR_OF_SHEAR * s;
    }
    let fastest = c.iter().map(|v| v.norm()).fold(0.0, f64::max);
    if fastest > 0.0 {
        FLOOR_OF_SPEED * fastest
    } else {
        1.0
    }
}

/// How long a frame rebased now keeps its speed bounds: about [`CANDIDATES_PER_REBASE`]
/// candidates per particle at the current candidate rate per particle, and never longer than
/// [`MAX_SHEAR_AGE`] shear times or [`MAX_DECAY_AGE`] drag times.
fn horizon(p: &Params, per_particle_rate: f64) -> f64 {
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
