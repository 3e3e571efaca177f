//! Building the system of a scenario (MD or DSMC), fresh or continued from a previous run's
//! final state: the box and cell grid from `particles` and `volume_fraction`, the flow and drag
//! law, the initial state (docs/physics.md §1 and §3).

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::engine;
use super::{Control, FinalState, Measurement, Resumed, RunError, measure};
use crate::Vec3;
use crate::dsmc::{self, Dsmc, Params};
use crate::md::cells::Grid;
use crate::md::{Setup, Simulation};
use crate::physics::RADIUS;
use crate::physics::boundary::SlidingBrick;
use crate::physics::init;
use crate::physics::trajectory::{Drag, Flow};
use crate::scenario::{Method, Scenario};

/// Cell width in mean interparticle spacings (never below a diameter). Measured at phi = 0.01,
/// St = 10, N = 10^4: 1.0 -> 1.6e4, 0.7 -> 3.3e4, 0.5 -> 3.4e4 collisions/s; narrower cells
/// trade fewer candidate pairs for more transits.
const CELL_WIDTH_PER_SPACING: f64 = 0.7;

/// The imposed flow and drag law of a scenario.
pub fn flow(sc: &Scenario) -> Flow {
    Flow {
        shear: sc.shear_rate,
        drag: match sc.drag_time {
            Some(tau) => Drag::Linear { tau },
            None => Drag::None,
        },
    }
}

/// Flow, box and cell grid of a scenario.
pub fn setup(sc: &Scenario) -> Setup {
    let sigma = 2.0 * RADIUS;
    let n = sc.particles as f64;
    let side = (n * 4.0 / 3.0 * std::f64::consts::PI * RADIUS.powi(3) / sc.volume_fraction).cbrt();
    let spacing = side / n.cbrt();
    let k = Grid::cells_for(side, sigma, CELL_WIDTH_PER_SPACING * spacing);
    Setup {
        flow: flow(sc),
        bx: SlidingBrick::cube(side, sc.shear_rate),
        sigma,
        restitution: sc.restitution,
        cells: [k; 3],
    }
}

/// Least bytes of state a particle takes (docs/performance.md: 176 to 204 in MD, 26 in DSMC).
fn least_bytes_per_particle(method: Method) -> u64 {
    match method {
        Method::MD => 150,
        Method::DSMC => 24,
    }
}

/// Refuse a scenario whose state alone would not fit in the memory this machine has free (see
/// [`super::free_memory`]; not checked where that cannot be read), before anything is
/// allocated: the allocation would otherwise abort the process.
pub fn check_memory(sc: &Scenario) -> Result<(), RunError> {
    let Some(free) = super::free_memory() else {
        return Ok(());
    };
    let need = (sc.particles as u64).saturating_mul(least_bytes_per_particle(sc.method));
    if need > free {
        return Err(RunError::Memory {
            particles: sc.particles,
            need,
            free,
        });
    }
    Ok(())
}

/// The scenario's initial MD system.
pub fn build(sc: &Scenario) -> Result<Simulation, RunError> {
    if sc.method != Method::MD {
        return Err(RunError::Unsupported {
            what: "this needs positions, which only method: MD has",
        });
    }
    check_memory(sc)?;
    let s = setup(sc);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(sc.seed);
    let r = init::positions(sc.particles, s.sigma, &s.bx, &mut rng)?;
    let c = init::velocities(sc.particles, sc.initial_temperature, &mut rng);
    Ok(Simulation::new(s, r.into_iter().zip(c).collect(), 0.0))
}

/// The system of scenario `sc` continued from `state` (as a ramp does from the previous point).
///
/// The continuation needs the same box (particles and volume fraction) and the same shear rate:
/// the images' offset has slid with it since time 0 and cannot jump.
pub fn build_from(sc: &Scenario, state: &FinalState) -> Result<Simulation, RunError> {
    let s = setup(sc);
    let same_box = state.particles.len() == sc.particles
        && (state.box_side - s.bx.l.x).abs() <= 1e-12 * s.bx.l.x;
    if !same_box {
        return Err(RunError::Continuation {
            reason: format!(
                "the previous point has {} particles in a box of side {}, this one {} in a box of side {}; keep particles and volume_fraction fixed along a ramp",
                state.particles.len(),
                state.box_side,
                sc.particles,
                s.bx.l.x
            ),
        });
    }
    if state.shear_rate != sc.shear_rate {
        return Err(RunError::Continuation {
            reason: format!(
                "the previous point sheared at {}, this one at {}; keep shear_rate fixed along a ramp (vary drag_time to change the Stokes number)",
                state.shear_rate, sc.shear_rate
            ),
        });
    }
    Ok(Simulation::new(s, state.particles.clone(), state.time))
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

/// The simulated system of a scenario.
pub enum System {
    /// Event-driven molecular dynamics.
    Md(Box<Simulation>),
    /// Homogeneous DSMC, with the warnings its time step raised.
    Dsmc(Box<Dsmc>, Vec<String>),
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
                let now = sim.now();
                let from = Resumed {
                    start: now,
                    bin_start: now,
                    bins: Vec::new(),
                };
                let mut m = engine::drive(sc, engine::Dsmc::new(sc, sim, control), control, from)?;
                m.warnings.extend(warnings.iter().cloned());
                Ok(m)
            }
        }
    }
}

/// The initial DSMC system of a scenario (of either method: only its DSMC parameters are used),
/// with the warnings its time step raised.
pub fn fresh_dsmc(sc: &Scenario) -> Result<(Dsmc, Vec<String>), RunError> {
    check_memory(sc)?;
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
