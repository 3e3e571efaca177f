//! Straight-line screening of candidate pairs before exact flights (docs/physics.md §3).
//!
//! Owns the cheap, conservative test that decides whether a pair is worth an exact contact
//! prediction. Each path departs from its tangent line by at most `max|acceleration| s^2 / 2`,
//! and the lab-frame acceleration is `-C/tau`, bounded by [`Flow::speed_bound`]` / tau`; so the
//! pair can only touch if the straight lines from its stored states come within `sigma` plus
//! both departures. Everything that belongs to the scanning particle alone is computed once per
//! scan, and the per-pair arithmetic is written out by component: this test runs for about a
//! hundred candidates per collision and dominates the engine's cost under drag and shear.

use crate::md::predict::{line_within, line_within_any_x_image};
use crate::physics::trajectory::{Drag, Flow};
use crate::{Vec3, min_num};

/// The scanning particle's side of the screen, at the scan time.
#[derive(Debug, Clone, Copy)]
pub struct Screen {
    shear: f64,
    /// `|gamma|`.
    shear_abs: f64,
    /// `1 / tau`, or `None` without drag (straight paths, no slack).
    rate: Option<f64>,
    /// `tau / e`: where `t e^-t/tau` peaks, capping the growth of `|C|` (see
    /// [`Flow::speed_bound`]).
    cap: f64,
    sigma: f64,
    /// Box length in x, the period of the x-images across the sliding faces.
    lx: f64,
    /// Position of the scanning particle.
    r: Vec3,
    /// Its lab-frame velocity.
    v: Vec3,
    /// `|C|` and `|C_y|` of the scanning particle.
    speed: f64,
    cy: f64,
}

impl Screen {
    /// The screen for a particle at `r` with peculiar velocity `c` (both at the scan time).
    #[inline]
    pub fn new(flow: &Flow, sigma: f64, lx: f64, r: &Vec3, c: &Vec3) -> Self {
        let tau = match flow.drag {
            Drag::None => None,
            Drag::Linear { tau } => Some(tau),
        };
        Screen {
            shear: flow.shear,
            shear_abs: flow.shear.abs(),
            rate: tau.map(f64::recip),
            cap: tau.map_or(f64::INFINITY, |tau| tau * std::f64::consts::E.recip()),
            sigma,
            lx,
            r: *r,
            v: flow.lab_velocity(r, c),
            speed: c.norm(),
            cy: c.y.abs(),
        }
    }

    /// [`Flow::acceleration_bound`] over `window` for a peculiar velocity of norm `speed` and
    /// `|C_y| = cy`, given the drag rate `1 / tau` (a product, where a quotient would cost a
    /// division per pair).
    #[inline]
    fn acceleration(&self, rate: f64, speed: f64, cy: f64, window: f64) -> f64 {
        if self.shear == 0.0 {
            speed * rate
        } else {
            (speed + self.shear_abs * min_num(window, self.cap) * cy) * rate
        }
    }

    /// The multiple of `Lx` to add to `shift` for the x-image of the particle stored at
    /// `(r, c)` `age` ago that is nearest the scanning particle in x now, from the straight
    /// line's separation (which departs from the true one by far less than `Lx / 2`).
    #[inline]
    pub fn nearest_x_image(&self, (r, c, age): (&Vec3, &Vec3, f64), shift: &Vec3) -> f64 {
        let half = 0.5 * self.lx;
        let mut dx = self.r.x - r.x - age * (c.x + self.shear * r.y) - shift.x;
        let mut image = 0.0;
        // Positions are within a fraction of a period of the box, so this takes a step or two.
        while dx > half {
            dx -= self.lx;
            image += self.lx;
        }
        while dx < -half {
            dx += self.lx;
            image -= self.lx;
        }
        image
    }

    /// Whether the scanning particle may touch, within `w` from now, the particle stored at
    /// `(r, c)` `age` ago, seen through an image displaced by `shift` (and through every
    /// x-image if `any_x_image`: a pair across the sliding faces).
    #[inline]
    pub fn near(
        &self,
        (r, c, age): (&Vec3, &Vec3, f64),
        w: f64,
        shift: &Vec3,
        any_x_image: bool,
    ) -> bool {
        let vx = c.x + self.shear * r.y;
        let line = Vec3::new(
            self.r.x - r.x - age * vx - shift.x,
            self.r.y - r.y - age * c.y - shift.y,
            self.r.z - r.z - age * c.z - shift.z,
        );
        // An image across a sliding face moves gamma * Ly faster in x than the particle itself.
        let dv = Vec3::new(
            self.v.x - vx - self.shear * shift.y,
            self.v.y - c.y,
            self.v.z - c.z,
        );
        // Straight paths need no slack; and windows are unbounded there without shear, where
        // the product would be 0 * inf.
        let slack = match self.rate {
            None => 0.0,
            Some(rate) => {
                let span = age + w;
                0.5 * (self.acceleration(rate, self.speed, self.cy, w) * w * w
                    + self.acceleration(rate, c.norm(), c.y.abs(), span) * span * span)
            }
        };
        let reach = self.sigma + slack;
        if any_x_image {
            line_within_any_x_image(&line, &dv, reach, w, self.lx)
        } else {
            line_within(&line, &dv, reach, w)
        }
    }
}
