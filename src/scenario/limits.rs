//! What a scenario asks of the machine, checked before anything runs: the box's size against
//! the precision of positions, the bins and DSMC steps a run keeps or takes, the exact flight's
//! drag factors against the range of `f64`, and the expected number of collisions (the Enskog
//! rate, floored by the shear-induced rate, docs/physics.md §6 and §10).
//!
//! A scenario past one of these limits can never finish, or would finish with meaningless
//! numbers, so it is refused with the field to change; one that is merely large is run, with
//! its expected cost printed first ([`Scenario::expected_collisions`]).

use super::{Method, Scenario, ScenarioError};

/// Most bins (warm-up and measurement) a run keeps in memory and in its time series.
pub const MAX_BINS: f64 = 1e6;
/// Most collisions a run may be expected to need: about 300 years at 10^5 collisions/s.
pub const MAX_COLLISIONS: f64 = 1e15;
/// Largest MD box side in radii: positions then still resolve 1e-7 radii.
pub const MAX_BOX_SIDE: f64 = 1e9;
/// Most DSMC steps of a given `time_step`.
pub const MAX_DSMC_STEPS: f64 = 1e13;
/// The range of drag times the exact flight evaluates without overflow: its factors hold
/// `tau^2` and `1/tau^2`.
pub const DRAG_TIME_RANGE: (f64, f64) = (1e-100, 1e100);
/// Expected collisions above which the run command prints the expected cost first (about
/// two minutes at `ASSUMED_RATE`).
pub const ANNOUNCE_COLLISIONS: f64 = 1e7;

/// Whether `x` is above `limit` or not a number (an overflow that went through an infinity).
fn beyond(x: f64, limit: f64) -> bool {
    x.is_nan() || x > limit
}

/// Collisions per second assumed for [`Scenario::cost_note`] (MD at N = 10^4, phi = 0.01).
const ASSUMED_RATE: f64 = 1e5;

/// Diameter in radii, the unit of length.
const SIGMA: f64 = 2.0;

impl Scenario {
    /// Side of the cubic MD box in radii for `particles` at `volume_fraction`.
    pub fn box_side(&self) -> f64 {
        let volume =
            self.particles as f64 * 4.0 / 3.0 * std::f64::consts::PI / self.volume_fraction;
        volume.cbrt()
    }

    /// Collisions per particle per unit time expected at `temperature`: the Enskog rate
    /// `4 n sigma^2 g(sigma) sqrt(pi T)`, floored by the shear-induced rate `(8/pi) phi gamma`.
    pub fn expected_collision_rate(&self, temperature: f64) -> f64 {
        let phi = self.volume_fraction;
        let n = phi / (4.0 / 3.0 * std::f64::consts::PI);
        let g = (1.0 - phi / 2.0) / (1.0 - phi).powi(3);
        let thermal = 4.0 * n * SIGMA * SIGMA * g * (std::f64::consts::PI * temperature).sqrt();
        thermal.max(8.0 / std::f64::consts::PI * phi * self.shear_rate)
    }

    /// Expected collisions of a run: half the particles times
    /// [`Scenario::expected_collision_rate`] at the initial temperature, over warm-up and
    /// measurement.
    pub fn expected_collisions(&self) -> f64 {
        let rate = self.expected_collision_rate(self.initial_temperature);
        0.5 * self.particles as f64 * rate * (self.warmup + self.measure)
    }

    /// The expected cost of a run above [`ANNOUNCE_COLLISIONS`], to print before it starts.
    pub fn cost_note(&self) -> Option<String> {
        let collisions = self.expected_collisions();
        let minutes = collisions / ASSUMED_RATE / 60.0;
        let time = if minutes < 90.0 {
            format!("{minutes:.0} min")
        } else {
            format!("{:.1} h", minutes / 60.0)
        };
        (collisions > ANNOUNCE_COLLISIONS).then(|| {
            format!(
                "expected about {collisions:.1e} collisions: about {time} at {ASSUMED_RATE:e} collisions/s (set max_events to cap it)"
            )
        })
    }

    /// Refuse what cannot finish or cannot be represented (see the module doc).
    pub(super) fn check_limits(&self) -> Result<(), ScenarioError> {
        let duration = self.warmup + self.measure;
        let infeasible = |reason: String| Err(ScenarioError::Infeasible { reason });
        if let Some(tau) = self.drag_time {
            let (lo, hi) = DRAG_TIME_RANGE;
            if !(lo..=hi).contains(&tau) {
                return infeasible(format!(
                    "drag_time = {tau:?} is outside [{lo:e}, {hi:e}], where the exact flight's factors tau^2 and 1/tau^2 stay finite; use drag_time: None for no drag, or a drag time in that range"
                ));
            }
        }
        let side = self.box_side();
        if self.method == Method::MD && side < 2.0 * SIGMA {
            // The smallest count whose box is two diameters wide.
            let fewest = (8.0 * SIGMA.powi(3) * self.volume_fraction
                / (4.0 / 3.0 * std::f64::consts::PI))
                .ceil();
            return infeasible(format!(
                "particles = {} at volume_fraction = {:?} make a box of side {side:.3} radii, under two diameters, where a sphere can touch two images of another at once; use particles >= {fewest} at this volume fraction",
                self.particles, self.volume_fraction
            ));
        }
        if self.method == Method::MD && beyond(side, MAX_BOX_SIDE) {
            return infeasible(format!(
                "particles = {} at volume_fraction = {:?} make a box of side {side:e} radii, beyond {MAX_BOX_SIDE:e}, where positions no longer resolve a collision; raise volume_fraction or lower particles",
                self.particles, self.volume_fraction
            ));
        }
        let bins = duration / self.effective_sample_interval();
        if beyond(bins, MAX_BINS) {
            let field = if self.sample_interval.is_some() {
                "sample_interval"
            } else {
                "sample_interval (None: measure/200)"
            };
            return infeasible(format!(
                "warmup + measure = {duration:?} holds {bins:.3e} bins of {field} = {:?}, more than {MAX_BINS:e}; raise sample_interval or shorten warmup",
                self.effective_sample_interval()
            ));
        }
        if let (Method::DSMC, Some(dt)) = (self.method, self.time_step) {
            let steps = duration / dt;
            if beyond(steps, MAX_DSMC_STEPS) {
                return infeasible(format!(
                    "warmup + measure = {duration:?} takes {steps:.3e} DSMC steps of time_step = {dt:?}, more than {MAX_DSMC_STEPS:e}; raise time_step, or time_step: None for automatic"
                ));
            }
        }
        let collisions = self.expected_collisions();
        if beyond(collisions, MAX_COLLISIONS) {
            return infeasible(format!(
                "the run would need about {collisions:.1e} collisions (particles = {}, initial_temperature = {:?}, shear_rate = {:?}, warmup + measure = {duration:?}), more than {MAX_COLLISIONS:e}; lower one of them",
                self.particles, self.initial_temperature, self.shear_rate
            ));
        }
        Ok(())
    }
}
