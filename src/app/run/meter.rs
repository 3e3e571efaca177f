//! A run's window, progress and stop rules, shared by the MD and DSMC drivers: the bin edges
//! (which fall on the warm-up end exactly), the progress bar or shared counter, the
//! `max_events` and stop-signal stops, and the watchdog that ends a run whose events pile up.
//!
//! The watchdog looks at windows of at least [`WINDOW_EVENTS`] events, and of more than twice
//! the particles, since every particle may have an event at one time (the horizons of the
//! predictions made together at the start fall together). A window in which the clock did not
//! move at all is a pile-up if contacts were served in it (collisions, or contacts that found
//! their spheres no longer approaching: the end of a collapse), a stall otherwise; one whose
//! collisions per particle per unit time exceed
//! [`PILE_UP`] times the larger of the Enskog rate (at the higher of the initial and the last
//! bin's temperature) and the shear-induced rate `(8/pi) phi gamma` is a pile-up: inelastic
//! collapse, or spheres held in contact by a drag much faster than the shear. Neither can end,
//! and neither is a state the engine measures, so the run stops, partial, and says why.

use std::sync::atomic::Ordering;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{Control, Progress};
use crate::scenario::Scenario;

/// Events in a watchdog window.
const WINDOW_EVENTS: u64 = 4096;
/// Fewest collisions in a window for its rate to be judged.
const WINDOW_COLLISIONS: u64 = 1024;
/// How many times the expected collision rate a window may reach before it is a pile-up.
pub const PILE_UP: f64 = 1000.0;

/// What makes events pile up, as told to the user.
const PILE_UP_CAUSES: &str = "inelastic collapse if restitution < 1, or spheres kept in contact by a drag_time much shorter than 1/shear_rate, whose flights lose their rebound to drag";

/// Why a run stopped by itself before the scenario's end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Halt {
    /// It reached `max_events`.
    MaxEvents,
    /// Its clock stopped advancing.
    Stalled,
    /// Its collision rate ran away (`PILE_UP` times the expected rate).
    PileUp,
    /// It was asked to stop from outside: a stop signal, or in a sweep the failure of another
    /// run.
    Signal,
}

/// What the watchdog counts, from the start of a run.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Tally {
    pub(super) collisions: u64,
    /// The work it polls by: events for MD, collision candidates for DSMC.
    pub(super) events: u64,
    /// Contacts that found their spheres not approaching (MD's grazes): the contacts of a
    /// collapse that has closed, which repeat at one instant without a collision.
    pub(super) grazes: u64,
}

/// The counts and time at the start of the watchdog's window.
#[derive(Clone, Copy)]
struct Window {
    t: f64,
    at: Tally,
}

/// The measurement window of one run and how it is shown and stopped.
pub(super) struct Meter<'a> {
    sc: &'a Scenario,
    control: &'a Control,
    pub(super) started: Instant,
    pub(super) t_start: f64,
    pub(super) warm_end: f64,
    pub(super) end: f64,
    interval: f64,
    bar: Option<indicatif::ProgressBar>,
    /// Collisions already added to a shared counter.
    reported: u64,
    /// Why the run stopped, and the warning to give the user (none where the caller tells
    /// them: a stop signal).
    halt: Option<(Halt, Option<String>)>,
    window: Window,
    /// Highest temperature seen (initial, or a closed bin's), for the expected collision rate.
    temperature: f64,
}

impl<'a> Meter<'a> {
    /// The window of scenario `sc` for a run that started at `t_start` with the counts `at`
    /// (a resumed run's collisions already reported among them).
    pub(super) fn new(sc: &'a Scenario, control: &'a Control, t_start: f64, at: Tally) -> Self {
        let reported = at.collisions;
        let end = t_start + sc.warmup + sc.measure;
        Meter {
            sc,
            control,
            started: Instant::now(),
            t_start,
            warm_end: t_start + sc.warmup,
            end,
            interval: sc.effective_sample_interval(),
            bar: matches!(control.progress, Progress::Bar).then(|| progress_bar(end - t_start)),
            reported,
            halt: None,
            window: Window {
                t: t_start,
                at: Tally { events: 0, ..at },
            },
            temperature: sc.initial_temperature,
        }
    }

    /// The end of the bin that starts at `t`: bins never straddle the warm-up end.
    pub(super) fn edge(&self, t: f64) -> f64 {
        let limit = if t < self.warm_end {
            self.warm_end
        } else {
            self.end
        };
        (t + self.interval).min(limit)
    }

    /// Show progress at time `now` with the counts `tally`; whether the run may go on (its
    /// events under `max_events`, no stop requested).
    pub(super) fn keep_going(&mut self, now: f64, tally: Tally) -> bool {
        let Tally {
            collisions, events, ..
        } = tally;
        match &self.control.progress {
            Progress::Bar => {
                if let Some(b) = &self.bar {
                    b.set_position(((now - self.t_start) * 1000.0) as u64);
                    let rate = collisions as f64 / self.started.elapsed().as_secs_f64();
                    b.set_message(format!(
                        "t = {:.2} of {:.2}, {rate:.3e} collisions/s",
                        now - self.t_start,
                        self.end - self.t_start
                    ));
                }
            }
            Progress::Shared(counter) => {
                counter.fetch_add(collisions - self.reported, Ordering::Relaxed);
                self.reported = collisions;
            }
            Progress::Hidden => {}
        }
        if self.sc.max_events.is_some_and(|m| events >= m) {
            self.halt_with(
                Halt::MaxEvents,
                format!(
                    "stopped by max_events = {} after {events} events, before the scenario's end: the results are partial",
                    self.sc.max_events.unwrap_or_default()
                ),
            );
            return false;
        }
        if self.watch(now, tally) {
            return false;
        }
        if self.control.stop.load(Ordering::Relaxed) {
            self.halt.get_or_insert((Halt::Signal, None));
            return false;
        }
        true
    }

    /// A closed bin's temperature, which raises the expected collision rate if it is the
    /// highest seen.
    pub(super) fn observe_temperature(&mut self, t: f64) {
        if t > self.temperature {
            self.temperature = t;
        }
    }

    /// Judge the watchdog's window once it holds enough events; whether the run must stop.
    fn watch(&mut self, now: f64, tally: Tally) -> bool {
        let w = self.window;
        if tally.events < w.at.events + WINDOW_EVENTS.max(2 * self.sc.particles as u64 + 2) {
            return false;
        }
        self.window = Window { t: now, at: tally };
        let (de, dc, dt) = (
            tally.events - w.at.events,
            tally.collisions - w.at.collisions,
            now - w.t,
        );
        let dg = tally.grazes - w.at.grazes;
        if dt <= 0.0 {
            // Contacts served without the clock moving are a pile-up whether or not they still
            // collide: a collapse ends in spheres that touch without approaching.
            let why = if dc > 0 || dg > 0 {
                format!(
                    "{de} events ({dc} collisions, {dg} contacts without approach) at t = {now} without the clock advancing: an event pile-up ({PILE_UP_CAUSES})"
                )
            } else {
                format!(
                    "{de} events at t = {now} without the clock advancing (the run's time scales are beyond f64's resolution)"
                )
            };
            let halt = if dc > 0 || dg > 0 {
                Halt::PileUp
            } else {
                Halt::Stalled
            };
            self.halt_with(halt, format!("stopped: {why}; the results are partial"));
            return true;
        }
        if dc < WINDOW_COLLISIONS {
            return false;
        }
        let rate = 2.0 * dc as f64 / (self.sc.particles as f64 * dt);
        let expected = self.sc.expected_collision_rate(self.temperature);
        if rate > PILE_UP * expected {
            self.halt_with(
                Halt::PileUp,
                format!(
                    "stopped: {dc} collisions between t = {} and {now}, {rate:.3e} per particle per unit time, over {PILE_UP} times the expected {expected:.3e}: an event pile-up ({PILE_UP_CAUSES}); the results are partial",
                    w.t
                ),
            );
            return true;
        }
        false
    }

    fn halt_with(&mut self, halt: Halt, why: String) {
        self.halt.get_or_insert((halt, Some(why)));
    }

    /// Clear the bar and count the last collisions; why the run stopped by itself, if it did,
    /// and the warnings to pass on.
    pub(super) fn finish(mut self, collisions: u64) -> (Option<Halt>, Vec<String>) {
        if let Progress::Shared(counter) = &self.control.progress {
            counter.fetch_add(collisions - self.reported, Ordering::Relaxed);
        }
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        match self.halt {
            Some((halt, why)) => (Some(halt), why.into_iter().collect()),
            None => (None, Vec::new()),
        }
    }
}

/// Progress in simulated time (thousandths of a time unit, so short runs still move the bar).
fn progress_bar(total: f64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new((total * 1000.0) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {msg}, ETA {eta}",
        )
        .expect("valid template"),
    );
    bar
}
