//! The event loops that drive a [`Simulation`] through time: to a given time, or through a
//! stretch nobody watches event by event (a log between its states). Both poll the caller's
//! stop condition every 4096 events and leave the system between events, where a snapshot or a
//! bin can be taken.

use super::{Record, Simulation};

impl Simulation {
    /// Process every event up to and including time `t`, then stand at `t`.
    /// `keep_going` is polled every few thousand events; returns `false` if it stopped the run early.
    pub fn run_until(&mut self, t: f64, keep_going: impl FnMut(&Self) -> bool) -> bool {
        let (_, going) = self.run_quietly(t, u64::MAX, &mut 0, keep_going);
        if going {
            self.now = t;
        }
        going
    }

    /// [`Simulation::step`] through every event up to and including time `t`, stopping right
    /// after the collision that brings the collision count to `collisions`, and leaving the clock
    /// at the last event (not at `t`). `keep_going` is polled every 4096
    /// events counted in `polled`, which carries the count across calls. Returns the last event's
    /// record, and `false` if `keep_going` asked to stop.
    pub fn run_quietly(
        &mut self,
        t: f64,
        collisions: u64,
        polled: &mut u32,
        mut keep_going: impl FnMut(&Self) -> bool,
    ) -> (Option<Record>, bool) {
        let mut last = None;
        while let Some(next) = self.next_time() {
            if next > t {
                break;
            }
            last = self.step();
            *polled += 1;
            if *polled == 4096 {
                *polled = 0;
                if !keep_going(self) {
                    return (last, false);
                }
            }
            if self.counters.collisions >= collisions {
                break;
            }
        }
        (last, true)
    }
}
