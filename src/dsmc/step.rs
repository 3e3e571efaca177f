//! The DSMC time step: chosen from the drag, collision and shear times, or given and checked
//! (docs/physics.md §6: `dt << min(collision time, tau_v)`; the paper's section 4).
//!
//! Within a step the flights and the collisions are split symmetrically (half flight, all
//! collisions at the step's midpoint, half flight), so the splitting error is second order in `dt`.
//! The shortest of the three times sets the scale:
//! - the drag time `tau_v`;
//! - the mean free time `1/nu`, estimated at temperature `T` as
//!   `nu = chi (4 n sigma^2 sqrt(pi T) + (8/pi) phi gamma)`: the thermal (Enskog,
//!   docs/physics.md §10) and the shear-induced (Smoluchowski, §6) collision rates per particle
//!   added, an upper estimate of the rate whichever dominates;
//! - the shear time `1/gamma`, over which the shear alone makes the velocity distribution
//!   anisotropic.
//!
//! The automatic step is [`SAFETY`] times that scale, recomputed at every sample from the current
//! temperature. A given step is refused when longer than the scale itself at the start, and warned
//! about when longer than [`WARN_ABOVE`] times it; later in the run a state that has shortened the
//! collision time below the given step is counted (`long_steps`), not hidden.

use std::f64::consts::PI;

/// Automatic step as a fraction of the shortest time scale. The convergence table of
/// `shearbox validate dsmc` (README, `docs/validation/dsmc.md`) shows the ignited state at this
/// step within 1.1 standard errors of a step five times shorter, and off by 5 at a step ten times
/// longer.
pub const SAFETY: f64 = 0.1;
/// A given step longer than this fraction of the shortest time scale is warned about.
pub const WARN_ABOVE: f64 = 0.25;

/// The time scales a step is measured against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    /// `tau_v` (infinite without drag).
    pub drag: f64,
    /// Estimated mean free time `1/nu` (infinite with neither motion nor shear).
    pub collision: f64,
    /// `1/gamma` (infinite without shear).
    pub shear: f64,
}

impl Scales {
    /// Scales at temperature `t` for volume fraction `phi`, shear rate `gamma`, drag time
    /// `tau` (None = no drag), and contact-value factor `chi` (1 = Boltzmann).
    pub fn at(t: f64, phi: f64, gamma: f64, tau: Option<f64>, chi: f64) -> Self {
        let thermal = 12.0 * phi * (t.max(0.0) / PI).sqrt();
        let sheared = 8.0 / PI * phi * gamma.abs();
        let nu = chi * (thermal + sheared);
        Scales {
            drag: tau.unwrap_or(f64::INFINITY),
            collision: if nu > 0.0 { 1.0 / nu } else { f64::INFINITY },
            shear: if gamma != 0.0 {
                1.0 / gamma.abs()
            } else {
                f64::INFINITY
            },
        }
    }

    /// The shortest of the three.
    pub fn shortest(&self) -> f64 {
        self.drag.min(self.collision).min(self.shear)
    }

    /// Which scale is the shortest, for messages.
    pub fn shortest_name(&self) -> &'static str {
        let m = self.shortest();
        if m == self.drag {
            "drag time"
        } else if m == self.collision {
            "mean free time"
        } else {
            "shear time 1/shear_rate"
        }
    }

    /// The automatic step; `None` when no scale is finite (nothing ever changes).
    pub fn automatic(&self) -> Option<f64> {
        let m = self.shortest();
        m.is_finite().then_some(SAFETY * m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quenched_and_ignited_scales() {
        // All at the gas velocity: the shear-induced rate (8/pi) phi gamma.
        let q = Scales::at(0.0, 5e-4, 1.0, Some(10.0), 1.0);
        assert!((q.collision - PI / (8.0 * 5e-4)).abs() < 1e-9 * q.collision);
        assert_eq!(q.shortest(), 1.0);
        assert_eq!(q.shortest_name(), "shear time 1/shear_rate");
        // Hot and dense enough that collisions are the fastest process.
        let hot = Scales::at(3000.0, 0.01, 1.0, Some(10.0), 1.0);
        assert!(hot.collision < 1.0);
        assert_eq!(hot.shortest_name(), "mean free time");
        assert_eq!(hot.automatic(), Some(SAFETY * hot.collision));
        assert_eq!(Scales::at(0.0, 0.01, 0.0, None, 1.0).automatic(), None);
    }
}
