//! Every particle's peculiar velocity in one common free-flight frame (docs/physics.md §2, §6).
//!
//! In homogeneous DSMC every particle flies for the same time under the same linear drag and
//! shear, and the flight map `C -> decay (C - gamma t Cy e_x)` ([`Coefficients::velocity`]) is
//! linear and the same for all. So the frame stores reference velocities `W_i` at a reference time
//! `t_ref` and gives `C_i(t) = velocity(W_i)` with the coefficients of `t - t_ref`: a flight of the
//! whole system costs O(1) instead of O(N), and only the particles a collision touches are
//! evaluated. The frame also keeps `sum_i W_i (x) W_i` (the system's second moment, propagated
//! exactly by [`propagate_moments`]) and a true bound on `max_i |C_i(t)|`.
//!
//! The bound holds up to the frame's horizon `t_end`. With `g = gamma (t - t_ref)`,
//! `|C_i(t)|^2 = decay^2 f_i(g)` where `f_i(g) = (W_x - g W_y)^2 + W_y^2 + W_z^2` is convex in `g`,
//! so on `[t_ref, t_end]` it never exceeds the larger of its values at the two ends: the frame
//! keeps `B^2 = max_i max(f_i(0), f_i(g_end))`, raised whenever a collision sets a velocity, and
//! `max_i |C_i(t)| <= decay(t) B`.
//!
//! Contract: past `t_end` the bound is void and [`Frame::rebase`] (O(N)) must be called before
//! it is used again; the velocities themselves stay exact (to a few ulps while `gamma (t - t_ref)`
//! is a few units, which the owner's horizon keeps).

use crate::Vec3;
use crate::measure::observe::{Sym, XX, YY, ZZ, outer_sym, propagate_moments};
use crate::physics::trajectory::{Coefficients, Flow};

/// The velocities of a homogeneous system, stored relative to a common flight.
#[derive(Debug, Clone)]
pub struct Frame {
    flow: Flow,
    /// Reference velocities at `t_ref`.
    w: Vec<Vec3>,
    t_ref: f64,
    /// End of the time over which the speed bound holds.
    t_end: f64,
    /// `gamma (t_end - t_ref)`.
    g_end: f64,
    /// `sum_i W_i (x) W_i`, updated at every collision and recomputed at every rebase.
    sum_ww: Sym,
    /// `B^2 = max_i max(f_i(0), f_i(g_end))`.
    bound_sq: f64,
}

impl Frame {
    /// Particles with peculiar velocities `c` at time `t`; the speed bound holds for the
    /// `horizon` chosen from the current maximum speed.
    pub fn new(flow: Flow, c: Vec<Vec3>, t: f64, horizon: impl FnOnce(f64) -> f64) -> Self {
        let mut frame = Frame {
            flow,
            w: c,
            t_ref: t,
            t_end: t,
            g_end: 0.0,
            sum_ww: [0.0; 6],
            bound_sq: 0.0,
        };
        frame.rebase(t, horizon);
        frame
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.w.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.w.is_empty()
    }

    /// Flight coefficients from the reference time to `t`.
    #[inline]
    pub fn coefficients(&self, t: f64) -> Coefficients {
        self.flow.coefficients(t - self.t_ref)
    }

    /// Peculiar velocity of particle `p` under the coefficients `k` of the current time.
    #[inline]
    pub fn velocity(&self, k: &Coefficients, p: usize) -> Vec3 {
        k.velocity(&self.w[p])
    }

    /// Set particle `p`'s peculiar velocity to `c` at the time of coefficients `k`.
    #[inline]
    pub fn set_velocity(&mut self, k: &Coefficients, p: usize, c: &Vec3) {
        let old = self.w[p];
        let new = k.initial_velocity(c);
        let (a, b) = (outer_sym(&old, &old), outer_sym(&new, &new));
        for (s, (x, y)) in self.sum_ww.iter_mut().zip(a.iter().zip(&b)) {
            *s += y - x;
        }
        self.bound_sq = self.bound_sq.max(self.ends_sq(&new));
        self.w[p] = new;
    }

    /// Hint that particle `p`'s velocity will be read soon: starts loading both cache lines it
    /// may straddle. No effect on any value; a no-op off x86-64.
    #[inline]
    pub fn prefetch(&self, p: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            let first = (&self.w[p] as *const Vec3).cast::<i8>();
            let last = first.wrapping_add(std::mem::size_of::<Vec3>() - 1);
            // SAFETY: a prefetch never faults and reads nothing the program sees; both addresses
            // lie inside `self.w[p]`.
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(first);
                _mm_prefetch::<_MM_HINT_T0>(last);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = p;
    }

    /// Whether the speed bound still holds at time `t`.
    #[inline]
    pub fn holds_at(&self, t: f64) -> bool {
        t <= self.t_end
    }

    /// Upper bound on `max_i |C_i|` at the time of coefficients `k`, which must lie within the
    /// horizon ([`Frame::holds_at`]).
    #[inline]
    pub fn speed_bound(&self, k: &Coefficients) -> f64 {
        k.decay * self.bound_sq.sqrt()
    }

    /// `max(f(0), f(g_end))` for reference velocity `w`.
    #[inline]
    fn ends_sq(&self, w: &Vec3) -> f64 {
        let sheared = w.x - self.g_end * w.y;
        let rest = w.y * w.y + w.z * w.z;
        (w.x * w.x).max(sheared * sheared) + rest
    }

    /// `sum_i C_i (x) C_i` at the time of coefficients `k`.
    #[inline]
    pub fn second_moment(&self, k: &Coefficients) -> Sym {
        propagate_moments(k, &self.sum_ww)
    }

    /// Peculiar kinetic energy `sum_i C_i^2 / 2` at the time of coefficients `k`.
    pub fn energy(&self, k: &Coefficients) -> f64 {
        let q = self.second_moment(k);
        0.5 * (q[XX] + q[YY] + q[ZZ])
    }

    /// Re-express every velocity at time `t` (which becomes the reference time), recompute the
    /// running sums exactly, and let the speed bound hold for the `horizon` chosen from the
    /// current maximum speed.
    pub fn rebase(&mut self, t: f64, horizon: impl FnOnce(f64) -> f64) {
        let k = self.coefficients(t);
        self.sum_ww = [0.0; 6];
        let mut max_sq = 0.0f64;
        for w in &mut self.w {
            *w = k.velocity(w);
            for (s, x) in self.sum_ww.iter_mut().zip(outer_sym(w, w)) {
                *s += x;
            }
            max_sq = max_sq.max(w.norm_squared());
        }
        self.t_ref = t;
        let h = horizon(max_sq.sqrt());
        self.t_end = t + h;
        self.g_end = self.flow.shear * h;
        self.bound_sq = if self.g_end == 0.0 {
            max_sq
        } else {
            self.w.iter().map(|w| self.ends_sq(w)).fold(0.0, f64::max)
        };
    }

    /// Replace every velocity by `fly(C_i(now))`, its value at `later` (a flight the common map
    /// cannot express, such as nonlinear drag), which becomes the reference time; then as
    /// [`Frame::rebase`].
    pub fn advance_each(
        &mut self,
        now: f64,
        later: f64,
        mut fly: impl FnMut(&Vec3) -> Vec3,
        horizon: impl FnOnce(f64) -> f64,
    ) {
        let k = self.coefficients(now);
        for w in &mut self.w {
            *w = fly(&k.velocity(w));
        }
        self.t_ref = later;
        self.rebase(later, horizon);
    }

    /// Every peculiar velocity at time `t`.
    pub fn velocities(&self, t: f64) -> Vec<Vec3> {
        let k = self.coefficients(t);
        self.w.iter().map(|w| k.velocity(w)).collect()
    }

    /// Bytes of heap state.
    pub fn state_bytes(&self) -> usize {
        self.w.capacity() * std::mem::size_of::<Vec3>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::trajectory::Drag;

    #[test]
    fn frame_velocities_match_individual_flights() {
        let flow = Flow {
            shear: 1.0,
            drag: Drag::Linear { tau: 4.0 },
        };
        let c0 = vec![Vec3::new(1.0, -2.0, 0.5), Vec3::new(-0.3, 0.7, 2.0)];
        let mut frame = Frame::new(flow, c0.clone(), 1.0, |_| 2.0);
        let k = frame.coefficients(1.6);
        for (p, c) in c0.iter().enumerate() {
            let direct = flow.advance(&Vec3::zeros(), c, 0.6).1;
            assert!((frame.velocity(&k, p) - direct).norm() < 1e-14);
        }
        // The bound holds at every time up to the horizon, by convexity, and is void after it.
        for step in 0..=100 {
            let t = 1.0 + 0.02 * step as f64;
            let k = frame.coefficients(t);
            let max = c0
                .iter()
                .map(|c| flow.advance(&Vec3::zeros(), c, t - 1.0).1.norm())
                .fold(0.0, f64::max);
            assert!(frame.holds_at(t));
            assert!(frame.speed_bound(&k) >= max * (1.0 - 1e-15), "t = {t}");
        }
        assert!(!frame.holds_at(3.0 + 1e-12));
        // A velocity set mid-flight flies on from there, and the sums follow it.
        let kick = Vec3::new(3.0, 1.0, -1.0);
        frame.set_velocity(&k, 1, &kick);
        let k2 = frame.coefficients(2.5);
        let direct = flow.advance(&Vec3::zeros(), &kick, 0.9).1;
        assert!((frame.velocity(&k2, 1) - direct).norm() < 1e-13);
        let energy = frame.energy(&k2);
        frame.rebase(2.5, |_| 1.0);
        let k3 = frame.coefficients(2.5);
        assert!((frame.energy(&k3) - energy).abs() < 1e-13 * energy);
        assert!((frame.velocity(&k3, 1) - direct).norm() < 1e-13);
    }
}
