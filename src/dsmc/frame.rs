//! Every particle's peculiar velocity in one common free-flight frame, sorted into speed classes
//! with true bounds (docs/physics.md §2, §6).
//!
//! In homogeneous DSMC every particle flies for the same time under the same linear drag and
//! shear, and the flight map `C -> decay (C - gamma t Cy e_x)` ([`Coefficients::velocity`]) is
//! linear and the same for all. So the frame stores reference velocities `W_i` at a reference time
//! `t_ref` and gives `C_i(t) = velocity(W_i)` with the coefficients of `t - t_ref`: a flight of the
//! whole system costs O(1) instead of O(N), and only the particles a collision touches are
//! evaluated. The frame also keeps `sum_i W_i (x) W_i` (the system's second moment, propagated
//! exactly by [`propagate_moments`], and summed with compensation so that it stays exact to
//! rounding over any number of collisions between rebases).
//!
//! Each particle's speed is bounded up to the frame's horizon `t_end`. With
//! `g = gamma (t - t_ref)`, `|C_i(t)|^2 = decay^2 f_i(g)` where
//! `f_i(g) = (W_x - g W_y)^2 + W_y^2 + W_z^2` is convex in `g`, so on `[t_ref, t_end]` it never
//! exceeds `e_i^2 = max(f_i(0), f_i(g_end))`: a function of `W_i` alone. The particles are kept
//! sorted by the class of `e_i` ([`Classes`]), so `|C_i(t)| <= decay(t) ceiling(class)` for every
//! member of a class, and the sum of all bounds is `decay(t)` times [`Frame::weight`].
//!
//! Contract: past `t_end` the bounds are void and [`Frame::rebase`] (O(N)) must be called before
//! they are used again; the velocities themselves stay exact (to a few ulps while `gamma (t - t_ref)`
//! is a few units, which the owner's horizon keeps).

use super::classes::Classes;
use crate::Vec3;
use crate::measure::observe::{Sym, XX, YY, ZZ, outer_sym, propagate_moments};
use crate::physics::trajectory::{Coefficients, Flow};

/// The velocities of a homogeneous system, stored relative to a common flight.
#[derive(Debug, Clone)]
pub struct Frame {
    flow: Flow,
    /// Reference velocities at `t_ref`, in class order.
    w: Vec<Vec3>,
    t_ref: f64,
    /// End of the time over which the speed bounds hold.
    t_end: f64,
    /// `gamma (t_end - t_ref)`.
    g_end: f64,
    /// `sum_i W_i (x) W_i` up to the last [`Frame::fold`], recomputed at every rebase.
    sum_ww: Compensated,
    /// The collisions' changes of `sum_ww` since the last fold.
    delta_ww: Sym,
    classes: Classes,
    /// Changes of the layout (positions of particles or weights of classes) so far.
    layout: u64,
    /// Each particle's class during a rebase (scratch kept between rebases so that its pages
    /// are not faulted in afresh each time).
    scratch: Vec<u16>,
    /// The lowest ceiling the ladder may have (absolute, at `t_ref`).
    floor: f64,
}

/// Consecutive positions a sample takes at a time ([`Frame::sample`]): 192 bytes.
pub const RUN: usize = 8;
/// How many runs ahead [`Frame::sample`] prefetches.
const SAMPLE_AHEAD: usize = 8;
/// Velocities summed plainly before their sum is added with compensation.
const BLOCK: usize = 256;

/// `max(f(0), f(g_end))` for reference velocity `w`.
#[inline]
fn ends_sq(g_end: f64, w: &Vec3) -> f64 {
    let sheared = w.x - g_end * w.y;
    let rest = w.y * w.y + w.z * w.z;
    (w.x * w.x).max(sheared * sheared) + rest
}

impl Frame {
    /// Particles with peculiar velocities `c` at time `t`, with a zero horizon (their bounds
    /// are their speeds, holding at `t` only); classes have ceilings `floor 2^a`, and the ladder
    /// never falls below `floor / 2`.
    pub fn new(flow: Flow, c: Vec<Vec3>, t: f64, floor: f64) -> Self {
        let n = c.len();
        let mut frame = Frame {
            flow,
            w: c,
            t_ref: t,
            t_end: t,
            g_end: 0.0,
            sum_ww: Compensated::default(),
            delta_ww: [0.0; 6],
            classes: Classes::new(floor, n),
            layout: 0,
            scratch: Vec::new(),
            floor,
        };
        frame.rebase(t, 0.0);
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

    /// Peculiar velocity of the particle at position `p` under the coefficients `k` of the
    /// current time.
    #[inline]
    pub fn velocity(&self, k: &Coefficients, p: usize) -> Vec3 {
        k.velocity(&self.w[p])
    }

    /// The class of reference velocity `w`.
    #[inline]
    fn class_of(&self, w: &Vec3) -> usize {
        self.classes.class_of(ends_sq(self.g_end, w))
    }

    /// Ceiling (reference units) of the class of the particle at position `p`.
    #[inline]
    pub fn ceiling_at(&self, p: usize) -> f64 {
        self.classes.ceiling(self.class_of(&self.w[p]))
    }

    /// Sum of every particle's class ceiling (reference units).
    #[inline]
    pub fn weight(&self) -> f64 {
        self.classes.weight()
    }

    /// Ceiling of the highest class (reference units): a bound on every speed, which the tests'
    /// single-majorant reference scheme needs.
    #[cfg(test)]
    pub fn top_ceiling(&self) -> f64 {
        self.classes.ceiling(self.classes.classes() - 1)
    }

    /// A position drawn with probability proportional to its class ceiling, from one uniform
    /// `u` in `[0, 1)`, and that ceiling.
    #[inline]
    pub fn pick_weighted(&self, u: f64) -> Option<(usize, f64)> {
        self.classes.pick_weighted(u)
    }

    /// Set the velocities of the particles at positions `pi` and `pj` (distinct) to `ci` and
    /// `cj` at the time of coefficients `k`, and move each into its new class. Positions of
    /// other particles may change; returns whether any class did.
    pub fn set_pair(
        &mut self,
        k: &Coefficients,
        pi: usize,
        ci: &Vec3,
        pj: usize,
        cj: &Vec3,
    ) -> bool {
        let (old_i, old_j) = (self.w[pi], self.w[pj]);
        // The inverse flight map with one division for both.
        let inv = 1.0 / k.decay;
        let back = |c: &Vec3| {
            let (y, z) = (c.y * inv, c.z * inv);
            Vec3::new(c.x * inv + k.shear_t * y, y, z)
        };
        let (new_i, new_j) = (back(ci), back(cj));
        let terms = [
            outer_sym(&new_i, &new_i),
            outer_sym(&new_j, &new_j),
            outer_sym(&old_i, &old_i),
            outer_sym(&old_j, &old_j),
        ];
        for (a, d) in self.delta_ww.iter_mut().enumerate() {
            *d += (terms[0][a] + terms[1][a]) - (terms[2][a] + terms[3][a]);
        }
        let (ai, aj) = (self.class_of(&old_i), self.class_of(&old_j));
        let (bi, bj) = (self.class_of(&new_i), self.class_of(&new_j));
        self.w[pi] = new_i;
        self.w[pj] = new_j;
        if ai == bi && aj == bj {
            return false;
        }
        let mut pj = pj;
        self.classes.relocate(&mut self.w, pi, ai, bi, &mut pj);
        let mut untracked = usize::MAX;
        self.classes
            .relocate(&mut self.w, pj, aj, bj, &mut untracked);
        self.classes.settle();
        self.layout += 1;
        true
    }

    /// A count that changes whenever a particle changes position or a class its weight: what
    /// a weighted or uniform pick resolves to is the same while it stays.
    #[inline]
    pub fn layout(&self) -> u64 {
        self.layout
    }

    /// Add the collisions' changes of the second moment, summed plainly since the last call,
    /// to its compensated sum: called once a step, so the plain part stays small.
    pub fn fold(&mut self) {
        self.sum_ww.add(&self.delta_ww);
        self.delta_ww = [0.0; 6];
    }

    /// Hint that the particle at position `p` will be read soon: starts loading both cache
    /// lines it may straddle. No effect on any value; a no-op off x86-64.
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

    /// Whether the speed bounds still hold at time `t`.
    #[inline]
    pub fn holds_at(&self, t: f64) -> bool {
        t <= self.t_end
    }

    /// `sum_i C_i (x) C_i` at the time of coefficients `k`.
    #[inline]
    pub fn second_moment(&self, k: &Coefficients) -> Sym {
        let (s, d) = (self.sum_ww.value(), self.delta_ww);
        propagate_moments(k, &std::array::from_fn(|a| s[a] + d[a]))
    }

    /// Peculiar kinetic energy `sum_i C_i^2 / 2` at the time of coefficients `k`.
    pub fn energy(&self, k: &Coefficients) -> f64 {
        let q = self.second_moment(k);
        0.5 * (q[XX] + q[YY] + q[ZZ])
    }

    /// Re-express every velocity at time `t` (which becomes the reference time), recompute the
    /// second moment, and let the speed bounds hold for `horizon` from `t`: the ladder's base
    /// follows the common decay (doubled whenever it falls below half the floor), so a particle
    /// changes class only when the shear turned its velocity, and the re-sort mostly reads.
    pub fn rebase(&mut self, t: f64, horizon: f64) {
        let k = self.coefficients(t);
        let mut base = self.classes.base() * k.decay;
        while base < 0.5 * self.floor {
            base *= 2.0;
        }
        self.classes.set_base(base);
        self.t_ref = t;
        self.t_end = t + horizon;
        // Without shear `f_i` is constant, and an endless horizon must not make 0 * inf.
        self.g_end = if self.flow.shear == 0.0 {
            0.0
        } else {
            self.flow.shear * horizon
        };
        let g_end = self.g_end;
        let mut sum = Compensated::default();
        let mut class = std::mem::take(&mut self.scratch);
        class.resize(self.w.len(), 0);
        // Plain sums over short blocks, compensated between blocks: as exact as compensating
        // every term, at the cost of a plain sum.
        for (ws, cs) in self.w.chunks_mut(BLOCK).zip(class.chunks_mut(BLOCK)) {
            let mut block = [0.0; 6];
            for (w, c) in ws.iter_mut().zip(cs) {
                *w = k.velocity(w);
                for (s, x) in block.iter_mut().zip(outer_sym(w, w)) {
                    *s += x;
                }
                // Any f64 speed, even infinite, is in a class below 1100.
                *c = self.classes.class_of(ends_sq(g_end, w)) as u16;
            }
            sum.add(&block);
        }
        self.sum_ww = sum;
        self.delta_ww = [0.0; 6];
        self.layout += 1;
        self.classes.sort(&mut self.w, &mut class);
        self.scratch = class;
    }

    /// Replace every velocity by `fly(C_i(now))`, its value at `later` (a flight the common map
    /// cannot express, such as nonlinear drag), which becomes the reference time; then as
    /// [`Frame::rebase`].
    pub fn advance_each(
        &mut self,
        now: f64,
        later: f64,
        mut fly: impl FnMut(&Vec3) -> Vec3,
        horizon: f64,
    ) {
        let k = self.coefficients(now);
        for w in &mut self.w {
            *w = fly(&k.velocity(w));
        }
        self.t_ref = later;
        self.rebase(later, horizon);
    }

    /// The largest peculiar speed at time `t` (within the horizon). A class's ceiling times the
    /// decay bounds its members' speeds, so the classes are read from the top down only until
    /// that bound falls below the largest speed found: a few of the fastest particles, not N.
    pub fn max_speed(&self, t: f64) -> f64 {
        let k = self.coefficients(t);
        let mut best: f64 = 0.0;
        for a in (0..self.classes.classes()).rev() {
            if self.classes.ceiling(a) * k.decay < best {
                break;
            }
            let (from, to) = self.classes.segment(a);
            for w in &self.w[from..to] {
                best = best.max(k.velocity(w).norm());
            }
        }
        best
    }

    /// Every peculiar velocity at time `t`, in the frame's (class) order.
    pub fn velocities(&self, t: f64) -> Vec<Vec3> {
        let k = self.coefficients(t);
        self.w.iter().map(|w| k.velocity(w)).collect()
    }

    /// The peculiar velocities at time `t` of about `m` particles (`m` rounded down to whole
    /// runs of [`RUN`], at least one run): a systematic sample of runs of consecutive positions,
    /// run `s` starting at `floor((s + u) N / B)` for `B` runs and offset `u` in `[0, 1)`,
    /// wrapping past the end. Every particle is in it with probability exactly `B RUN / N` (the
    /// starts are a lattice of spacing `N / B > RUN` with a uniform offset), and since positions
    /// run through the classes in order the sample is stratified by speed. Runs, not single
    /// positions, because a position costs a cache and TLB miss in a large system and a run
    /// shares them. All of them if `m >= N`.
    pub fn sample(&self, t: f64, m: usize, u: f64) -> Vec<Vec3> {
        let n = self.len();
        let runs = (m / RUN).max(1);
        if runs * RUN >= n {
            return self.velocities(t);
        }
        let k = self.coefficients(t);
        let stride = n as f64 / runs as f64;
        let start = |s: usize| (((s as f64 + u) * stride) as usize).min(n - 1);
        let mut out = Vec::with_capacity(runs * RUN);
        for s in 0..runs {
            // The runs are too far apart for the hardware to see the pattern.
            let ahead = start((s + SAMPLE_AHEAD).min(runs - 1));
            self.prefetch(ahead);
            self.prefetch((ahead + RUN - 1) % n);
            let first = start(s);
            out.extend((first..first + RUN).map(|p| k.velocity(&self.w[p % n])));
        }
        out
    }

    /// Bytes of heap state.
    pub fn state_bytes(&self) -> usize {
        self.w.capacity() * std::mem::size_of::<Vec3>()
            + self.scratch.capacity() * std::mem::size_of::<u16>()
            + self.classes.classes() * 2 * std::mem::size_of::<f64>()
    }
}

/// A sum of symmetric tensors with Neumaier's compensation: its error stays a few ulps of the
/// largest partial sum however many terms are added and taken away.
#[derive(Debug, Clone, Copy, Default)]
struct Compensated {
    sum: Sym,
    carry: Sym,
}

impl Compensated {
    #[inline]
    fn add(&mut self, x: &Sym) {
        for ((s, c), &v) in self.sum.iter_mut().zip(&mut self.carry).zip(x) {
            let t = *s + v;
            *c += if s.abs() >= v.abs() {
                (*s - t) + v
            } else {
                (v - t) + *s
            };
            *s = t;
        }
    }

    fn value(&self) -> Sym {
        std::array::from_fn(|a| self.sum[a] + self.carry[a])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::trajectory::Drag;

    #[test]
    fn frame_velocities_match_individual_flights_and_classes_bound_them() {
        let flow = Flow {
            shear: 1.0,
            drag: Drag::Linear { tau: 4.0 },
        };
        let c0: Vec<Vec3> = (0..40)
            .map(|p| {
                let s = p as f64;
                Vec3::new(
                    (1.3 * s).sin(),
                    (0.7 * s).cos() * 2f64.powi(p % 7 - 3),
                    0.1 * s,
                )
            })
            .collect();
        let mut frame = Frame::new(flow, c0.clone(), 1.0, 0.01);
        frame.rebase(1.0, 2.0);
        // Flights are exact, and every speed stays under its class ceiling times the decay at
        // every time up to the horizon, by convexity.
        let mut flown: Vec<(Vec3, f64)> = Vec::new();
        for step in 0..=100 {
            let t = 1.0 + 0.02 * step as f64;
            let k = frame.coefficients(t);
            assert!(frame.holds_at(t));
            for p in 0..frame.len() {
                let c = frame.velocity(&k, p);
                assert!(
                    c.norm() <= k.decay * frame.ceiling_at(p),
                    "t = {t}, p = {p}"
                );
            }
            if step == 30 {
                flown = (0..frame.len())
                    .map(|p| (frame.velocity(&k, p), frame.velocity(&k, p).norm()))
                    .collect();
            }
        }
        let mut speeds: Vec<f64> = c0
            .iter()
            .map(|c| flow.advance(&Vec3::zeros(), c, 0.6).1.norm())
            .collect();
        let mut framed: Vec<f64> = flown.iter().map(|f| f.1).collect();
        speeds.sort_by(f64::total_cmp);
        framed.sort_by(f64::total_cmp);
        for (a, b) in speeds.iter().zip(&framed) {
            assert!((a - b).abs() < 1e-14 * (1.0 + a));
        }
        assert!(!frame.holds_at(3.0 + 1e-12));
        // A pair set mid-flight flies on from there, moves class, and the sums follow it.
        let k = frame.coefficients(1.6);
        let (fast, slow) = (Vec3::new(30.0, 1.0, -1.0), Vec3::zeros());
        assert!(frame.set_pair(&k, 3, &fast, 4, &slow));
        let k2 = frame.coefficients(2.5);
        let direct = flow.advance(&Vec3::zeros(), &fast, 0.9).1;
        let found = (0..frame.len()).find(|&p| (frame.velocity(&k2, p) - direct).norm() < 1e-12);
        let top = found.expect("the fast particle is still there");
        assert_eq!(frame.ceiling_at(top), frame.top_ceiling());
        let energy = frame.energy(&k2);
        let direct_energy: f64 = (0..frame.len())
            .map(|p| 0.5 * frame.velocity(&k2, p).norm_squared())
            .sum();
        assert!((energy - direct_energy).abs() < 1e-13 * energy);
        frame.rebase(2.5, 1.0);
        let k3 = frame.coefficients(2.5);
        assert!((frame.energy(&k3) - energy).abs() < 1e-13 * energy);
        let weight: f64 = (0..frame.len()).map(|p| frame.ceiling_at(p)).sum();
        assert!((frame.weight() - weight).abs() < 1e-12 * weight);
    }

    #[test]
    fn samples_hold_every_particle_equally_often() {
        let flow = Flow {
            shear: 1.0,
            drag: Drag::None,
        };
        // Distinct speeds over many classes, so each particle is known by its velocity.
        let n = 103;
        let c: Vec<Vec3> = (0..n)
            .map(|p| Vec3::new(1.1f64.powi(p), 0.0, 0.0))
            .collect();
        let frame = Frame::new(flow, c, 0.0, 0.5);
        let offsets = 20_000;
        let mut seen = vec![0usize; n as usize];
        for q in 0..offsets {
            let sample = frame.sample(0.0, 2 * RUN, (q as f64 + 0.5) / offsets as f64);
            assert_eq!(sample.len(), 2 * RUN);
            for v in sample {
                seen[(v.x.ln() / 1.1f64.ln()).round() as usize] += 1;
            }
        }
        let share = (2 * RUN) as f64 / n as f64;
        for (p, &k) in seen.iter().enumerate() {
            let f = k as f64 / offsets as f64;
            assert!((f - share).abs() < 2e-3, "particle {p}: {f} vs {share}");
        }
        assert_eq!(frame.sample(0.0, 200, 0.3).len(), n as usize);
    }

    #[test]
    fn compensated_sums_lose_nothing_to_cancellation() {
        let mut s = Compensated::default();
        let big = [1e16, 0.0, 0.0, 0.0, 0.0, 0.0];
        let one = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        s.add(&big);
        for _ in 0..1000 {
            s.add(&one);
        }
        s.add(&big.map(|v| -v));
        assert_eq!(s.value()[0], 1000.0);
    }
}
