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
    /// line's separation: exact for straight paths (no drag), where the line is the path.
    #[inline]
    pub fn nearest_x_image(&self, (r, c, age): (&Vec3, &Vec3, f64), shift: &Vec3) -> f64 {
        self.reduce(self.line_dx((r, c, age), shift)).0
    }

    /// The x separation from the scanning particle, now, of the straight line from the state
    /// `(r, c)` stored `age` ago, seen through `shift`.
    #[inline]
    fn line_dx(&self, (r, c, age): (&Vec3, &Vec3, f64), shift: &Vec3) -> f64 {
        self.r.x - r.x - age * (c.x + self.shear * r.y) - shift.x
    }

    /// A bound on the lab-frame acceleration of a partner of peculiar velocity `c` over `span`
    /// from then, 0 without drag: what [`Screen::checked_x_image`] and [`Screen::near`] allow
    /// for its path's curving, computed once for both.
    #[inline]
    pub fn partner_acceleration(&self, c: &Vec3, span: f64) -> f64 {
        match self.rate {
            None => 0.0,
            Some(rate) => self.acceleration(rate, c.norm(), c.y.abs(), span),
        }
    }

    /// [`Screen::nearest_x_image`] where the line decides it under drag too, given the bound
    /// `accel` of [`Screen::partner_acceleration`] over at least `age`. The path departs from
    /// the line by at most `e = accel age^2 / 2`, so the path's nearest image is the line's
    /// when the line's separation from it is within `Lx / 2 - e`. `None` when it is not (a
    /// state stored long ago): then [`Screen::nearest_x_image_at`] of the flown position
    /// decides.
    #[inline]
    pub fn checked_x_image(
        &self,
        stored: (&Vec3, &Vec3, f64),
        shift: &Vec3,
        accel: f64,
    ) -> Option<f64> {
        let (image, rest) = self.reduce(self.line_dx(stored, shift));
        let age = stored.2;
        (rest.abs() + 0.5 * accel * age * age < 0.5 * self.lx).then_some(image)
    }

    /// The multiple of `Lx` to add to `shift` for the x-image nearest the scanning particle of
    /// a particle at `x` now.
    #[inline]
    pub fn nearest_x_image_at(&self, x: f64, shift: &Vec3) -> f64 {
        self.reduce(self.r.x - x - shift.x).0
    }

    /// `(image, rest)` with `dx = rest + image`, `image` a multiple of `Lx` and `|rest| <= Lx/2`.
    #[inline]
    fn reduce(&self, mut dx: f64) -> (f64, f64) {
        let half = 0.5 * self.lx;
        let mut image = 0.0;
        // A few steps: under shear a stored x drifts out of the box between a particle's
        // updates, by several periods where those are rare.
        while dx > half {
            dx -= self.lx;
            image += self.lx;
        }
        while dx < -half {
            dx += self.lx;
            image -= self.lx;
        }
        (image, dx)
    }

    /// Whether the scanning particle may touch, within `w` from now, the particle stored at
    /// `(r, c)` `age` ago, seen through an image displaced by `shift` (and through every
    /// x-image if `any_x_image`: a pair across the sliding faces); `accel` is its
    /// [`Screen::partner_acceleration`] over `age + w`.
    #[inline]
    pub fn near(
        &self,
        (r, c, age): (&Vec3, &Vec3, f64),
        w: f64,
        shift: &Vec3,
        any_x_image: bool,
        accel: f64,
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
                    + accel * span * span)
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
