//! Speed classes of the DSMC velocities, for the class majorant of docs/physics.md §6.
//!
//! Owns the layout of the frame's reference velocities: they are kept sorted into contiguous
//! segments, one per class, class 0 first. A particle's class is a pure function of its squared
//! speed bound `e^2` over the frame's horizon ([`Classes::class_of`]): class 0 holds
//! `e <= base`, class `a >= 1` holds `base 2^(a-1) < e <= base 2^a` (up to a relative margin
//! [`SAFE`]), so [`Classes::ceiling`]`(a) = base 2^a` bounds every member's speed and is at most
//! twice it. Because the class is recomputed from the velocity alone, no index map is stored:
//! the state is the velocities (24 bytes a particle) and `K + 1` segment starts (the frame adds
//! 2 bytes a particle of scratch for the rebase).
//!
//! A particle whose class changes is moved by swapping it across the segment boundaries
//! between its old and new class, one swap per class crossed ([`Classes::relocate`]); the
//! particles it displaces stay in their own segments. A rebase re-sorts everything in place in
//! O(N) ([`Classes::sort`], an American flag sort); since the owner scales `base` with the
//! common drag decay, almost every particle is already in place and the sort mostly reads.
//!
//! Particles are exchangeable: nothing outside the frame refers to one by position between
//! two collisions, so reordering them changes no result.

use crate::Vec3;

/// `e^2` is inflated by this factor before it is classified, so a ceiling exceeds a member's
/// bound by far more than the rounding of the speeds and relative velocities compared with it.
pub const SAFE: f64 = 1.0 + 1.0 / (1u64 << 30) as f64;

/// The segments of the velocities by class and the class ceilings.
#[derive(Debug, Clone)]
pub struct Classes {
    /// Ceiling of class 0, in the frame's reference units.
    base: f64,
    /// `1 / base^2`.
    inv_base_sq: f64,
    /// `start[a]` is the first position of class `a`; `start[K] = N`.
    start: Vec<usize>,
    /// `ceilings[a] = base 2^a`.
    ceilings: Vec<f64>,
    /// `n_a ceilings[a]` and `1 / ceilings[a]`, for weighted draws.
    weights: Vec<f64>,
    inverse: Vec<f64>,
    /// `sum_a n_a ceilings[a]`, recomputed from the counts after every change.
    weight: f64,
}

impl Classes {
    /// `n` particles, all in class 0 until sorted.
    pub fn new(base: f64, n: usize) -> Self {
        let mut c = Classes {
            base: 1.0,
            inv_base_sq: 1.0,
            start: vec![0, n],
            ceilings: vec![1.0],
            weights: Vec::new(),
            inverse: Vec::new(),
            weight: 0.0,
        };
        c.set_base(base);
        c
    }

    /// Ceiling of class 0.
    pub fn base(&self) -> f64 {
        self.base
    }

    /// Change the ladder's base; the classes are stale until [`Classes::sort`].
    pub fn set_base(&mut self, base: f64) {
        self.base = base;
        self.inv_base_sq = 1.0 / (base * base);
        self.set_ceilings(self.classes());
        self.reweigh();
    }

    /// Number of classes (at least one), the top one nonempty unless there are no particles.
    pub fn classes(&self) -> usize {
        self.ceilings.len()
    }

    /// Members of class `a`.
    #[inline]
    pub fn count(&self, a: usize) -> usize {
        self.start[a + 1] - self.start[a]
    }

    /// Ceiling of class `a`.
    #[inline]
    pub fn ceiling(&self, a: usize) -> f64 {
        self.ceilings[a]
    }

    /// `sum_a n_a ceiling(a)`: the sum of every particle's speed bound.
    #[inline]
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// The class of a particle whose squared speed bound is `e_sq`.
    #[inline]
    pub fn class_of(&self, e_sq: f64) -> usize {
        let x = e_sq * SAFE * self.inv_base_sq;
        if x <= 1.0 {
            return 0;
        }
        // x in [2^m, 2^(m+1)) lies in class (m + 2) / 2, whose squared ceiling 4^a exceeds it.
        let m = ((x.to_bits() >> 52) & 0x7ff) as usize - 1023;
        (m + 2) / 2
    }

    /// The position of a particle drawn with probability proportional to its class ceiling,
    /// from one uniform `u` in `[0, 1)`, and that ceiling. The classes are scanned from the top,
    /// where the weight of a heavy tail lies. `None` without particles.
    #[inline]
    pub fn pick_weighted(&self, u: f64) -> Option<(usize, f64)> {
        let mut target = u * self.weight;
        for a in (0..self.classes()).rev() {
            // An empty class weighs 0 and is never chosen.
            let w = self.weights[a];
            if target < w {
                let offset = ((target * self.inverse[a]) as usize).min(self.count(a) - 1);
                return Some((self.start[a] + offset, self.ceilings[a]));
            }
            target -= w;
        }
        // Only rounding in the running subtraction can leave `target` past the last class.
        let a = (0..self.classes()).find(|&a| self.count(a) > 0)?;
        Some((self.start[a + 1] - 1, self.ceilings[a]))
    }

    /// The first position of class `a` and one past its last.
    pub fn segment(&self, a: usize) -> (usize, usize) {
        (self.start[a], self.start[a + 1])
    }

    /// Move the particle at position `p` from class `from` to class `to` in `w`, adding classes
    /// at the top if needed; returns its new position. `track`, another particle's position, is
    /// updated if that particle is displaced. The weight is stale until [`Classes::settle`].
    pub fn relocate(
        &mut self,
        w: &mut [Vec3],
        mut p: usize,
        from: usize,
        to: usize,
        track: &mut usize,
    ) -> usize {
        if from == to {
            return p;
        }
        let n = w.len();
        if self.classes() <= to {
            self.start.resize(to + 2, n);
            self.set_ceilings(to + 1);
        }
        let mut swap = |w: &mut [Vec3], a: usize, b: usize| {
            w.swap(a, b);
            if *track == b {
                *track = a;
            }
        };
        if to > from {
            // Swap with the last member of each class on the way and move its end below it.
            for a in from..to {
                let last = self.start[a + 1] - 1;
                swap(w, p, last);
                p = last;
                self.start[a + 1] -= 1;
            }
        } else {
            for a in (to + 1..=from).rev() {
                let first = self.start[a];
                swap(w, p, first);
                p = first;
                self.start[a] += 1;
            }
        }
        p
    }

    /// Drop empty classes at the top and recompute the weight, after relocations.
    pub fn settle(&mut self) {
        self.trim();
        self.reweigh();
    }

    /// Sort `w` into its classes in place, given each particle's class (`class`, as
    /// [`Classes::class_of`] gives it, permuted along with `w`): an American flag sort, one swap
    /// per particle out of place, so an almost sorted system costs one read of `class`.
    pub fn sort(&mut self, w: &mut [Vec3], class: &mut [u16]) {
        let mut counts = vec![0usize; self.classes()];
        // Counted by runs of equal classes: an almost sorted system is long runs.
        for run in class.chunk_by(|a, b| a == b) {
            let a = run[0] as usize;
            if counts.len() <= a {
                counts.resize(a + 1, 0);
            }
            counts[a] += run.len();
        }
        let k = counts.len();
        self.start.clear();
        self.start.push(0);
        for (a, &c) in counts.iter().enumerate() {
            self.start.push(self.start[a] + c);
        }
        self.set_ceilings(k);
        let mut next: Vec<usize> = self.start[..k].to_vec();
        for a in 0..k {
            let (mut p, end) = (next[a], self.start[a + 1]);
            while p < end {
                let c = class[p] as usize;
                if c == a {
                    p += 1;
                } else {
                    // Classes below `a` are complete, so `c > a`.
                    w.swap(p, next[c]);
                    class.swap(p, next[c]);
                    next[c] += 1;
                }
            }
            next[a] = p;
        }
        self.trim();
        self.reweigh();
    }

    /// Drop empty classes at the top, keeping class 0.
    fn trim(&mut self) {
        // An empty top class starts at N, so the class below it still ends there.
        while self.classes() > 1 && self.count(self.classes() - 1) == 0 {
            self.start.pop();
            self.ceilings.pop();
            self.inverse.pop();
        }
    }

    /// Ceilings (and their inverses) of `k` classes.
    fn set_ceilings(&mut self, k: usize) {
        self.ceilings.clear();
        self.ceilings.extend((0..k).map(|a| self.base * pow2(a)));
        self.inverse.clear();
        self.inverse.extend(self.ceilings.iter().map(|e| 1.0 / e));
    }

    fn reweigh(&mut self) {
        let k = self.classes();
        self.weights.clear();
        let (start, ceilings) = (&self.start, &self.ceilings);
        self.weights
            .extend((0..k).map(|a| (start[a + 1] - start[a]) as f64 * ceilings[a]));
        self.weight = self.weights.iter().sum();
    }
}

/// `2^a` exactly.
#[inline]
fn pow2(a: usize) -> f64 {
    f64::from_bits(((1023 + a as u64).min(2046)) << 52)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e_sq(w: &Vec3) -> f64 {
        w.norm_squared()
    }

    fn sorted(w: &[Vec3], c: &Classes) -> bool {
        (0..c.classes()).all(|a| {
            let (s, e) = c.segment(a);
            w[s..e].iter().all(|v| c.class_of(e_sq(v)) == a)
        }) && c.segment(c.classes() - 1).1 == w.len()
    }

    fn classes(w: &[Vec3], c: &Classes) -> Vec<u16> {
        w.iter().map(|v| c.class_of(e_sq(v)) as u16).collect()
    }

    #[test]
    fn ceilings_bound_and_are_within_a_factor_two() {
        let c = Classes::new(0.5, 0);
        for &e in &[
            0.0, 1e-300, 0.3, 0.5, 0.5000001, 0.99, 1.0, 1.0001, 3.7, 1e6, 1e150,
        ] {
            let a = c.class_of(e * e);
            let ceiling = c.base * pow2(a);
            assert!(ceiling >= e * SAFE.sqrt(), "{e}: class {a}");
            assert!(a == 0 || ceiling <= 2.0 * e * SAFE, "{e}: class {a}");
        }
    }

    #[test]
    fn sort_relocate_and_pick_keep_the_segments_true() {
        let mut w: Vec<Vec3> = (0..200)
            .map(|i| Vec3::new((i as f64 * 0.37).sin() * 2f64.powi(i % 13), 0.1, 0.0))
            .collect();
        let mut c = Classes::new(0.25, w.len());
        let mut class = classes(&w, &c);
        c.sort(&mut w, &mut class);
        assert!(sorted(&w, &c));
        let weight: f64 = w.iter().map(|v| c.ceiling(c.class_of(e_sq(v)))).sum();
        assert!((c.weight() - weight).abs() < 1e-12 * weight);
        // Speed a particle up past the top and slow another to rest, tracking a third.
        let (p, q) = (17, 150);
        let mut track = q;
        let from = c.class_of(e_sq(&w[p]));
        w[p] = Vec3::new(1e5, 0.0, 0.0);
        let to = c.class_of(e_sq(&w[p]));
        let moved = c.relocate(&mut w, p, from, to, &mut track);
        assert_eq!(w[moved], Vec3::new(1e5, 0.0, 0.0));
        let from = c.class_of(e_sq(&w[track]));
        w[track] = Vec3::zeros();
        let mut none = usize::MAX;
        let rest = c.relocate(&mut w, track, from, 0, &mut none);
        c.settle();
        assert_eq!(w[rest], Vec3::zeros());
        assert!(sorted(&w, &c));
        // A weighted draw lands in proportion to the ceilings.
        let top = c.classes() - 1;
        let share = c.ceiling(top) * c.count(top) as f64 / c.weight();
        let draws = 100_000;
        let hits = (0..draws)
            .filter(|k| {
                let (pos, e) = c.pick_weighted(*k as f64 / draws as f64).unwrap();
                assert_eq!(c.ceiling(c.class_of(e_sq(&w[pos]))), e);
                pos >= c.segment(top).0
            })
            .count();
        assert!((hits as f64 / draws as f64 - share).abs() < 1e-4, "{hits}");
    }
}
