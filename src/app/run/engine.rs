//! The one bin loop that drives both methods: warm-up and measurement bins with the same
//! edges, progress, stop rules and watchdog ([`Meter`]), over anything that is an [`Engine`].
//!
//! [`Md`] adapts an MD [`Simulation`] (with its recorder and `--check` audits, docs/physics.md
//! §9) and [`Dsmc`] a DSMC system (with its distribution histograms and the stop on ignition,
//! §6 and §8). What differs between the methods lives in those two adapters; the loop, and
//! with it the meaning of a bin, a partial run and every stop, is written once.

use super::meter::{Meter, Tally};
use super::{Control, Measurement, Recorder, Resumed, RunError};
use crate::dsmc;
use crate::md::audit::{self, OVERLAP_TOLERANCE};
use crate::md::{Counters, Record, Simulation};
use crate::measure::marginal::Marginals;
use crate::measure::observe::{Bin, Phased};
use crate::measure::report::Moments;
use crate::physics::RADIUS;
use crate::physics::trajectory::Flow;
use crate::scenario::Scenario;

/// Events between whole-system audits under `--check` (pairs are audited at every collision).
const AUDIT_EVERY: u64 = 20_000;
/// Events between polls of the stop condition in a stepped MD run (as in
/// [`Simulation::run_until`]).
const POLL_EVERY: u32 = 4096;

/// A simulated system as the bin loop sees it.
pub(super) trait Engine {
    /// Current time.
    fn now(&self) -> f64;
    /// What the watchdog counts so far.
    fn counts(&self) -> Tally;
    /// Before the first bin.
    fn start(&mut self) -> Result<(), RunError> {
        Ok(())
    }
    /// Advance to `t_end`, asking `keep_going(now, counts)` at every poll; whether `t_end` was
    /// reached.
    fn advance(
        &mut self,
        t_end: f64,
        keep_going: &mut dyn FnMut(f64, Tally) -> bool,
    ) -> Result<bool, RunError>;
    /// The bin that ends now; `completed`: the advance reached its edge.
    fn bin(&mut self, completed: bool) -> Bin;
    /// The temperature the watchdog is told of after `bin`.
    fn temperature(&self, bin: &Bin) -> f64;
    /// A bin of positive length has been closed.
    fn binned(&mut self, phased: &Phased) -> Result<(), RunError>;
    /// Whether the run ends here, complete, after the bin just closed.
    fn ended(&mut self) -> bool {
        false
    }
    /// After the last bin: the method's part of the measurement.
    fn finish(self, m: &mut Measurement) -> Result<(), RunError>;
}

/// Measure `engine` for scenario `sc`'s durations from `from`, under `control`.
pub(super) fn drive(
    sc: &Scenario,
    mut engine: impl Engine,
    control: &Control,
    from: Resumed,
) -> Result<Measurement, RunError> {
    let Resumed {
        start: t_start,
        bin_start,
        mut bins,
    } = from;
    let mut meter = Meter::new(sc, control, t_start, engine.counts());
    engine.start()?;
    let mut partial = false;
    let mut ended = false;
    let mut t = bin_start;
    while t < meter.end && !partial && !ended {
        let edge = meter.edge(t);
        let completed = engine.advance(edge, &mut |now, tally| meter.keep_going(now, tally))?;
        partial = !completed;
        let warmup = t < meter.warm_end;
        let bin = engine.bin(completed);
        if bin.duration() > 0.0 {
            meter.observe_temperature(engine.temperature(&bin));
            let phased = Phased { warmup, bin };
            engine.binned(&phased)?;
            bins.push(phased);
        }
        t = engine.now();
        ended = engine.ended();
        // Bins shorter than the polling period are polled at their end.
        partial |= t < meter.end && !meter.keep_going(t, engine.counts());
    }
    let started = meter.started;
    let (stopped_by, warnings) = meter.finish(engine.counts().collisions);
    let mut m = Measurement {
        seed: sc.seed,
        start: t_start,
        end: engine.now(),
        bins,
        counters: Counters::default(),
        partial,
        wall_seconds: 0.0,
        state_bytes: 0,
        dsmc: None,
        warnings,
        marginals: None,
        ignited_at: None,
        stopped_by,
    };
    engine.finish(&mut m)?;
    m.wall_seconds = started.elapsed().as_secs_f64();
    Ok(m)
}

/// An MD run: the simulation, shown to a recorder if there is one, audited under `check`, with
/// its distribution histograms if the scenario asks for them.
pub(super) struct Md<'s, 'r> {
    sim: &'s mut Simulation,
    recorder: Option<&'r mut dyn Recorder>,
    check: bool,
    flow: Flow,
    audited: u64,
    marginals: Option<Marginals>,
}

impl<'s, 'r> Md<'s, 'r> {
    pub(super) fn new(
        sc: &Scenario,
        sim: &'s mut Simulation,
        recorder: Option<&'r mut dyn Recorder>,
        check: bool,
    ) -> Self {
        Md {
            sim,
            recorder,
            check,
            flow: super::flow(sc),
            audited: 0,
            marginals: sc.velocity_distribution.then(|| marginal_bins(sc)),
        }
    }
}

impl Engine for Md<'_, '_> {
    fn now(&self) -> f64 {
        self.sim.now()
    }

    fn counts(&self) -> Tally {
        md_tally(self.sim)
    }

    fn start(&mut self) -> Result<(), RunError> {
        if self.check {
            audit_all(self.sim)?;
        }
        if let Some(r) = self.recorder.as_deref_mut() {
            r.start(self.sim)?;
        }
        Ok(())
    }

    /// Without a recorder or `check` the loop is [`Simulation::run_until`] itself; with either,
    /// events are stepped one at a time.
    fn advance(
        &mut self,
        t_end: f64,
        keep_going: &mut dyn FnMut(f64, Tally) -> bool,
    ) -> Result<bool, RunError> {
        let mut going = |s: &Simulation| keep_going(s.now(), md_tally(s));
        match self.recorder.as_deref_mut() {
            Some(r) => run_stepwise(self.sim, t_end, self.check, &mut self.audited, r, going),
            None if self.check => {
                run_stepwise(self.sim, t_end, true, &mut self.audited, &mut Silent, going)
            }
            None => Ok(self.sim.run_until(t_end, &mut going)),
        }
    }

    fn bin(&mut self, completed: bool) -> Bin {
        // A stopped run leaves its system unclosed so that it can be resumed bit for bit.
        if completed {
            self.sim.close_bin()
        } else {
            self.sim.peek_bin()
        }
    }

    fn temperature(&self, bin: &Bin) -> f64 {
        Moments::of(&[bin], self.sim.len(), &self.flow).temperature()
    }

    fn binned(&mut self, phased: &Phased) -> Result<(), RunError> {
        if let (false, Some(m)) = (phased.warmup, self.marginals.as_mut()) {
            m.add(&self.sim.velocities());
        }
        match self.recorder.as_deref_mut() {
            Some(r) => r.bin(self.sim, phased),
            None => Ok(()),
        }
    }

    fn finish(self, m: &mut Measurement) -> Result<(), RunError> {
        if self.check {
            audit_all(self.sim)?;
        }
        m.counters = self.sim.counters();
        m.state_bytes = self.sim.state_bytes();
        m.marginals = self.marginals;
        Ok(())
    }
}

/// The recorder of an unrecorded but audited run.
struct Silent;

impl Recorder for Silent {}

/// Like [`Simulation::run_until`], one event at a time: each shown to `recorder`, and with
/// `check` each collision pair audited with parry and the whole system every `AUDIT_EVERY` events.
fn run_stepwise(
    sim: &mut Simulation,
    t_end: f64,
    check: bool,
    audited: &mut u64,
    recorder: &mut dyn Recorder,
    mut keep_going: impl FnMut(&Simulation) -> bool,
) -> Result<bool, RunError> {
    let mut polled = 0u32;
    while let Some(next) = sim.next_time() {
        if next > t_end {
            break;
        }
        if let (false, Some((t, collisions))) = (check, recorder.quiet(sim)) {
            let (last, going) =
                sim.run_quietly(t.min(t_end), collisions, &mut polled, &mut keep_going);
            if let Some(record) = last {
                recorder.event(sim, &record)?;
                if recorder.done() {
                    return Ok(false);
                }
            }
            if !going {
                return Ok(false);
            }
            if last.is_some() {
                continue;
            }
        }
        recorder.before(sim, next)?;
        let Some(record) = sim.step() else { break };
        if let (true, Record::Collision { t, i, j, .. }) = (check, record) {
            let bx = sim.setup().bx;
            let (ri, rj) = (sim.state_at(i, t).0, sim.state_at(j, t).0);
            audit::check_pair(
                i,
                j,
                &ri,
                &rj,
                &bx.l,
                bx.offset(t),
                RADIUS,
                OVERLAP_TOLERANCE,
            )
            .map_err(overlap_at(sim))?;
        }
        recorder.event(sim, &record)?;
        if recorder.done() {
            return Ok(false);
        }
        if check {
            *audited += 1;
            if (*audited).is_multiple_of(AUDIT_EVERY) {
                audit_all(sim)?;
            }
        }
        polled += 1;
        if polled == POLL_EVERY {
            polled = 0;
            if !keep_going(sim) {
                return Ok(false);
            }
        }
    }
    recorder.before(sim, t_end)?;
    Ok(sim.run_until(t_end, keep_going))
}

/// What the watchdog counts of an MD run.
fn md_tally(sim: &Simulation) -> Tally {
    let c = sim.counters();
    Tally {
        collisions: c.collisions,
        events: c.events,
        grazes: c.grazes,
    }
}

/// What the watchdog counts of a DSMC run: its collision candidates are its work.
fn dsmc_tally(sim: &dsmc::Dsmc) -> Tally {
    let c = sim.counters();
    Tally {
        collisions: c.collisions,
        events: c.candidates,
        grazes: 0,
    }
}

fn audit_all(sim: &Simulation) -> Result<(), RunError> {
    let bx = sim.setup().bx;
    let t = sim.now();
    audit::check_all(
        &sim.positions(),
        &bx.l,
        bx.offset(t),
        RADIUS,
        OVERLAP_TOLERANCE,
    )
    .map_err(overlap_at(sim))
}

/// Wrap an overlap found now into the error that stops the run.
fn overlap_at(sim: &Simulation) -> impl FnOnce(audit::Overlap) -> RunError {
    let (event, time) = (sim.counters().events, sim.now());
    move |overlap| RunError::Overlap {
        event,
        time,
        overlap,
    }
}

/// A DSMC run: the system, its distribution histograms over the measurement, and the
/// temperature at which it is ended as ignited (`None`: never).
pub(super) struct Dsmc<'a> {
    sim: &'a mut dsmc::Dsmc,
    marginals: Marginals,
    ignition: Option<f64>,
    ignited_at: Option<f64>,
}

impl<'a> Dsmc<'a> {
    pub(super) fn new(sc: &Scenario, sim: &'a mut dsmc::Dsmc, control: &Control) -> Self {
        Dsmc {
            sim,
            marginals: marginal_bins(sc),
            ignition: sc.ignition_threshold().filter(|_| control.stop_on_ignition),
            ignited_at: None,
        }
    }
}

impl Engine for Dsmc<'_> {
    fn now(&self) -> f64 {
        self.sim.now()
    }

    fn counts(&self) -> Tally {
        dsmc_tally(self.sim)
    }

    fn advance(
        &mut self,
        t_end: f64,
        keep_going: &mut dyn FnMut(f64, Tally) -> bool,
    ) -> Result<bool, RunError> {
        Ok(self
            .sim
            .run_until(t_end, |s| keep_going(s.now(), dsmc_tally(s))))
    }

    fn bin(&mut self, _completed: bool) -> Bin {
        self.sim.close_bin()
    }

    fn temperature(&self, _bin: &Bin) -> f64 {
        self.sim.temperature()
    }

    fn binned(&mut self, phased: &Phased) -> Result<(), RunError> {
        if !phased.warmup {
            self.marginals.add(&self.sim.sample_velocities());
        }
        Ok(())
    }

    fn ended(&mut self) -> bool {
        if self
            .ignition
            .is_some_and(|level| self.sim.temperature() > level)
        {
            self.ignited_at = Some(self.sim.now());
        }
        self.ignited_at.is_some()
    }

    fn finish(self, m: &mut Measurement) -> Result<(), RunError> {
        let c = self.sim.counters();
        if c.long_steps > 0 {
            m.warnings.push(format!(
                "{} of {} DSMC steps were longer than the shortest time scale of their state; set a shorter time_step or time_step: None",
                c.long_steps, c.steps
            ));
        }
        if c.majorant_violations > 0 {
            m.warnings.push(format!(
                "{} DSMC candidates exceeded the collision majorant (an engine defect): the collision rate is biased; please report it",
                c.majorant_violations
            ));
        }
        m.counters = Counters {
            events: c.candidates,
            collisions: c.collisions,
            ..Counters::default()
        };
        m.state_bytes = self.sim.state_bytes();
        m.dsmc = Some(c);
        m.marginals = Some(self.marginals);
        m.ignited_at = self.ignited_at;
        Ok(())
    }
}

/// Linear bins of a twentieth of the velocity scale, 400 on each side. Under shear the scale is
/// `gamma a max(St, 1)` with drag (a quenched state's `C_x` reaches `O(St gamma a)`, the paper's
/// section 4) and `gamma a` without, or a quarter of the initial thermal speed if that is larger
/// (so that the bins reach five thermal speeds of an ignited start); without shear it is the
/// initial thermal speed (or `a` per unit time if that is zero too).
fn marginal_bins(sc: &Scenario) -> Marginals {
    let shear = sc.shear_rate.abs() * RADIUS;
    let thermal = sc.initial_temperature.sqrt();
    let scale = match (shear > 0.0, sc.stokes()) {
        (true, Some(st)) => (shear * st.max(1.0)).max(thermal / 4.0),
        (true, None) => shear.max(thermal / 4.0),
        (false, _) if thermal > 0.0 => thermal,
        _ => RADIUS,
    };
    Marginals::new(scale / 20.0, 400)
}
