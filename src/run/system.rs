//! One run of either method: the scenario's system (MD or DSMC), built fresh or continued, and
//! driven through the same warm-up and measurement bins.
//!
//! MD keeps its own driver ([`super::measure_recorded`], which also serves recorders and
//! audits); a DSMC run is driven here with the same bin edges, progress and stop rules, so both
//! methods produce the same [`Measurement`] and reduce through the same [`super::summarize`].

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    Control, FinalState, Measurement, Meter, Outcome, Phased, RADIUS, RunError, build, build_from,
    flow, measure, summarize,
};
use crate::Vec3;
use crate::dsmc::{self, Dsmc, Params};
use crate::ignition::scenario_threshold;
use crate::init;
use crate::marginal::Marginals;
use crate::md::{Counters, Simulation};
use crate::scenario::{Method, Scenario};

/// The simulated system of a scenario.
pub enum System {
    /// Event-driven molecular dynamics.
    Md(Box<Simulation>),
    /// Homogeneous DSMC, with the warnings its time step raised.
    Dsmc(Box<Dsmc>, Vec<String>),
}

/// The DSMC parameters of a scenario.
pub fn dsmc_params(sc: &Scenario) -> Params {
    Params {
        flow: flow(sc),
        volume_fraction: sc.volume_fraction,
        sigma: 2.0 * RADIUS,
        restitution: sc.restitution,
        chi: if sc.enskog {
            dsmc::contact_value(sc.volume_fraction)
        } else {
            1.0
        },
        time_step: sc.time_step,
        nonlinear_drag: sc.nonlinear_drag,
    }
}

impl System {
    /// The scenario's initial system.
    pub fn build(sc: &Scenario) -> Result<Self, RunError> {
        match sc.method {
            Method::MD => Ok(System::Md(Box::new(build(sc)?))),
            Method::DSMC => {
                let (sim, warnings) = fresh_dsmc(sc)?;
                Ok(System::Dsmc(Box::new(sim), warnings))
            }
        }
    }

    /// The scenario's system continued from `state` (a ramp's previous point).
    pub fn from_state(sc: &Scenario, state: &FinalState) -> Result<Self, RunError> {
        if state.method != sc.method {
            return Err(RunError::Continuation {
                reason: format!(
                    "the previous point ran {:?}, this one {:?}; keep method fixed along a ramp",
                    state.method, sc.method
                ),
            });
        }
        match sc.method {
            Method::MD => Ok(System::Md(Box::new(build_from(sc, state)?))),
            Method::DSMC => {
                if state.particles.len() != sc.particles {
                    return Err(RunError::Continuation {
                        reason: format!(
                            "the previous point has {} particles, this one {}; keep particles fixed along a ramp",
                            state.particles.len(),
                            sc.particles
                        ),
                    });
                }
                let c = state.particles.iter().map(|p| p.1).collect();
                dsmc_system(sc, c, state.time)
            }
        }
    }

    /// The state the system is in now.
    pub fn final_state(&self) -> FinalState {
        match self {
            System::Md(sim) => FinalState::of(sim),
            System::Dsmc(sim, _) => FinalState {
                method: Method::DSMC,
                time: sim.now(),
                box_side: 0.0,
                shear_rate: sim.params().flow.shear,
                particles: sim
                    .velocities()
                    .into_iter()
                    .map(|c| (Vec3::zeros(), c))
                    .collect(),
            },
        }
    }

    /// Warm up and measure for the scenario's durations from the system's current time.
    pub fn measure(&mut self, sc: &Scenario, control: &Control) -> Result<Measurement, RunError> {
        match self {
            System::Md(sim) => measure(sc, sim, control),
            System::Dsmc(sim, warnings) => {
                if control.check {
                    return Err(RunError::Unsupported {
                        what: "--check audits overlaps, but DSMC has no positions; drop --check or use method: MD",
                    });
                }
                let mut m = measure_dsmc(sc, sim, control);
                m.warnings.extend(warnings.iter().cloned());
                Ok(m)
            }
        }
    }
}

/// The initial DSMC system of a scenario (of either method: only its DSMC parameters are used),
/// with the warnings its time step raised.
pub fn fresh_dsmc(sc: &Scenario) -> Result<(Dsmc, Vec<String>), RunError> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(sc.seed);
    let c = init::velocities(sc.particles, sc.initial_temperature, &mut rng);
    Ok(Dsmc::new(dsmc_params(sc), c, 0.0, sc.seed)?)
}

fn dsmc_system(sc: &Scenario, c: Vec<Vec3>, t: f64) -> Result<System, RunError> {
    // A continued run (a ramp's next point, t > 0) must not replay the random stream its
    // predecessor began with: the start time's bits are mixed into the seed (a fresh run, t = 0,
    // keeps the scenario's seed).
    let seed = sc.seed ^ t.to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let (sim, warnings) = Dsmc::new(dsmc_params(sc), c, t, seed)?;
    Ok(System::Dsmc(Box::new(sim), warnings))
}

/// Reduce runs of a scenario of either method.
pub fn summarize_any(sc: &Scenario, runs: &[Measurement]) -> Outcome {
    match sc.method {
        Method::MD => summarize(sc, &super::setup(sc), runs),
        Method::DSMC => super::summary::summarize_dsmc(sc, runs),
    }
}

/// The DSMC counterpart of [`super::measure_recorded`]: the same bin edges, progress and stops.
fn measure_dsmc(sc: &Scenario, sim: &mut Dsmc, control: &Control) -> Measurement {
    let mut meter = Meter::new(sc, control, sim.now(), 0);
    let mut bins = Vec::new();
    let mut marginals = marginal_bins(sc);
    let ignition = scenario_threshold(sc).filter(|_| control.stop_on_ignition);
    let mut ignited_at = None;
    let mut partial = false;
    let mut t = meter.t_start;
    let (warm_end, end) = (meter.warm_end, meter.end);
    while t < end && !partial && ignited_at.is_none() {
        let edge = meter.edge(t);
        partial = !sim.run_until(edge, |s| {
            let c = s.counters();
            meter.keep_going(s.now(), c.collisions, c.candidates)
        });
        let warmup = t < warm_end;
        let bin = sim.close_bin();
        if bin.duration() > 0.0 {
            meter.observe_temperature(sim.temperature());
            bins.push(Phased { warmup, bin });
            if !warmup {
                marginals.add(&sim.sample_velocities());
            }
        }
        t = sim.now();
        if ignition.is_some_and(|level| sim.temperature() > level) {
            ignited_at = Some(t);
        }
        // Bins shorter than the polling period are polled at their end.
        let c = sim.counters();
        partial |= t < end && !meter.keep_going(t, c.collisions, c.candidates);
    }
    let (t_start, started) = (meter.t_start, meter.started);
    let (stopped_by, mut warnings) = meter.finish(sim.counters().collisions);
    let c = sim.counters();
    if c.long_steps > 0 {
        warnings.push(format!(
            "{} of {} DSMC steps were longer than the shortest time scale of their state; set a shorter time_step or time_step: None",
            c.long_steps, c.steps
        ));
    }
    if c.majorant_violations > 0 {
        warnings.push(format!(
            "{} DSMC candidates exceeded the collision majorant (an engine defect): the collision rate is biased; please report it",
            c.majorant_violations
        ));
    }
    Measurement {
        seed: sc.seed,
        start: t_start,
        end: sim.now(),
        bins,
        counters: Counters {
            events: c.candidates,
            collisions: c.collisions,
            ..Counters::default()
        },
        partial,
        wall_seconds: started.elapsed().as_secs_f64(),
        state_bytes: sim.state_bytes(),
        dsmc: Some(c),
        warnings,
        marginals: Some(marginals),
        ignited_at,
        stopped_by,
    }
}

/// Linear bins of a twentieth of the velocity scale, 400 on each side: the scale is
/// `gamma a max(St, 1)` under shear and drag (a quenched state's `C_x` reaches `O(St gamma a)`,
/// the paper's section 4), `gamma a` under shear alone, and otherwise the initial thermal speed
/// (or `a` per unit time if that is zero too).
fn marginal_bins(sc: &Scenario) -> Marginals {
    let shear = sc.shear_rate.abs() * RADIUS;
    let scale = match (shear > 0.0, sc.stokes()) {
        (true, Some(st)) => shear * st.max(1.0),
        (true, None) => shear,
        (false, _) if sc.initial_temperature > 0.0 => sc.initial_temperature.sqrt(),
        _ => RADIUS,
    };
    Marginals::new(scale / 20.0, 400)
}
