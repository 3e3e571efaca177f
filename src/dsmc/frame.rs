//! Every particle's peculiar velocity in one common free-flight frame (PHYSICS.md §2, §6).
//!
//! In homogeneous DSMC every particle flies for the same time under the same linear drag and
//! shear, and the flight map `C -> decay (C - gamma t Cy e_x)` ([`Coefficients::velocity`]) is
//! linear and the same for all. So the frame stores reference velocities `W_i` at a reference time
//! `t_ref` and gives `C_i(t) = velocity(W_i)` with the coefficients of `t - t_ref`: a flight of the
//! whole system costs O(1) instead of O(N), and only the particles a collision touches are
//! evaluated. The frame also keeps `sum_i W_i (x) W_i` (the system's second moment, propagated
//! exactly by [`propagate_moments`]) and running maxima of `|W|` and `|W_y|`, from which a true
//! bound on `max |C_i(t)|` follows.
//!
//! Contract: [`Frame::rebase`] re-expresses every `W_i` at the current time (O(N)); the owner
//! calls it often enough that `gamma (t - t_ref)` stays small (the speed bound loosens with it and
//! the inverse map loses digits) and at every bin end (to refresh the running sums exactly).

use crate::Vec3;
use crate::observe::{Sym, XX, YY, ZZ, outer_sym, propagate_moments};
use crate::trajectory::{Coefficients, Flow};

/// The velocities of a homogeneous system, stored relative to a common flight.
#[derive(Debug, Clone)]
pub struct Frame {
    flow: Flow,
    /// Reference velocities at `t_ref`.
    w: Vec<Vec3>,
    t_ref: f64,
    /// `sum_i W_i (x) W_i`, updated at every collision and recomputed at every rebase.
    sum_ww: Sym,
    /// Upper bounds on `max_i |W_i|` and `max_i |W_iy|` (exact right after a rebase).
    max_w: f64,
    max_wy: f64,
}

impl Frame {
    /// Particles with peculiar velocities `c` at time `t`.
    pub fn new(flow: Flow, c: Vec<Vec3>, t: f64) -> Self {
        let mut frame = Frame {
            flow,
            w: c,
            t_ref: t,
            sum_ww: [0.0; 6],
            max_w: 0.0,
            max_wy: 0.0,
        };
        frame.refresh();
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
        self.max_w = self.max_w.max(new.norm());
        self.max_wy = self.max_wy.max(new.y.abs());
        self.w[p] = new;
    }

    /// Upper bound on `max_i |C_i|` at the time of coefficients `k`:
    /// `|C_i| = decay |W_i - shear_t W_iy e_x| <= decay (max|W| + |shear_t| max|W_y|)`.
    #[inline]
    pub fn speed_bound(&self, k: &Coefficients) -> f64 {
        k.decay * (self.max_w + k.shear_t.abs() * self.max_wy)
    }

    /// How much [`Frame::speed_bound`] may exceed the true maximum at the time of `k`, relative
    /// (0 right after a rebase).
    pub fn looseness(&self, k: &Coefficients) -> f64 {
        if self.max_w > 0.0 {
            k.shear_t.abs() * self.max_wy / self.max_w
        } else {
            0.0
        }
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

    /// Re-express every velocity at time `t` (which becomes the reference time) and recompute the
    /// running sums and maxima exactly.
    pub fn rebase(&mut self, t: f64) {
        let k = self.coefficients(t);
        for w in &mut self.w {
            *w = k.velocity(w);
        }
        self.t_ref = t;
        self.refresh();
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

    fn refresh(&mut self) {
        self.sum_ww = [0.0; 6];
        self.max_w = 0.0;
        self.max_wy = 0.0;
        for w in &self.w {
            for (s, x) in self.sum_ww.iter_mut().zip(outer_sym(w, w)) {
                *s += x;
            }
            self.max_w = self.max_w.max(w.norm());
            self.max_wy = self.max_wy.max(w.y.abs());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::Drag;

    #[test]
    fn frame_velocities_match_individual_flights() {
        let flow = Flow {
            shear: 1.0,
            drag: Drag::Linear { tau: 4.0 },
        };
        let c0 = vec![Vec3::new(1.0, -2.0, 0.5), Vec3::new(-0.3, 0.7, 2.0)];
        let mut frame = Frame::new(flow, c0.clone(), 1.0);
        let k = frame.coefficients(1.6);
        for (p, c) in c0.iter().enumerate() {
            let direct = flow.advance(&Vec3::zeros(), c, 0.6).1;
            assert!((frame.velocity(&k, p) - direct).norm() < 1e-14);
            assert!(frame.speed_bound(&k) >= direct.norm());
        }
        // A velocity set mid-flight flies on from there, and the sums follow it.
        let kick = Vec3::new(3.0, 1.0, -1.0);
        frame.set_velocity(&k, 1, &kick);
        let k2 = frame.coefficients(2.5);
        let direct = flow.advance(&Vec3::zeros(), &kick, 0.9).1;
        assert!((frame.velocity(&k2, 1) - direct).norm() < 1e-13);
        let energy = frame.energy(&k2);
        frame.rebase(2.5);
        let k3 = frame.coefficients(2.5);
        assert!((frame.energy(&k3) - energy).abs() < 1e-13 * energy);
        assert!((frame.velocity(&k3, 1) - direct).norm() < 1e-13);
    }
}
