//! A run's window, progress and stop rules, shared by the MD and DSMC drivers: the bin edges
//! (which fall on the warm-up end exactly), the progress bar or shared counter, and the
//! `max_events` and Ctrl-C stops.

use std::sync::atomic::Ordering;
use std::time::Instant;

use super::{Control, Progress};
use crate::scenario::Scenario;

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
}

impl<'a> Meter<'a> {
    /// The window of scenario `sc` for a run that started at `t_start`, with `reported`
    /// collisions already counted.
    pub(super) fn new(sc: &'a Scenario, control: &'a Control, t_start: f64, reported: u64) -> Self {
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

    /// Show progress at time `now` after `collisions`; whether the run may go on (`events`
    /// under `max_events`, no stop requested).
    pub(super) fn keep_going(&mut self, now: f64, collisions: u64, events: u64) -> bool {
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
        let under_limit = self.sc.max_events.is_none_or(|m| events < m);
        under_limit && !self.control.stop.load(Ordering::Relaxed)
    }

    /// Clear the bar and count the last collisions.
    pub(super) fn finish(mut self, collisions: u64) {
        if let Progress::Shared(counter) = &self.control.progress {
            counter.fetch_add(collisions - self.reported, Ordering::Relaxed);
        }
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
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
