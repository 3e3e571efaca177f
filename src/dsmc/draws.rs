//! The random choices of DSMC collision candidates (docs/physics.md §6), drawn ahead of their use.
//!
//! A candidate is an ordered pair of distinct particles `(i, j)`, uniform among the `N (N - 1)`,
//! and a uniform impact direction `k`. These come from their own random stream, which nothing
//! else reads; whether a candidate is accepted is decided by the owner with a second stream
//! ([`acceptance_stream`], 2^128 draws away). Because no velocity ever decides how many numbers
//! the candidates' stream spends, every candidate is known [`AHEAD`] candidates before it is
//! tried, and [`Candidates::next`] starts loading its two velocities then. For a large system
//! (N = 10^6 velocities are 24 MB, far beyond the core's cache) those loads would otherwise
//! stall every candidate; the draws, and so every result, are the same whatever `AHEAD` is.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::frame::Frame;
use crate::Vec3;

/// How many candidates ahead of its use each one is drawn and its velocities fetched: enough
/// to cover a load from the last cache level or memory (a candidate's work takes about 30 ns).
pub const AHEAD: usize = 8;

/// One collision candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// First particle.
    pub i: usize,
    /// Second particle, never `i`.
    pub j: usize,
    /// Unit vector from `i`'s centre to `j`'s at contact.
    pub k: Vec3,
}

/// The candidates of one system of fixed size, in the order they will be tried.
#[derive(Debug, Clone)]
pub struct Candidates {
    stream: Xoshiro256PlusPlus,
    /// The next [`AHEAD`] candidates; the next one to try is at `head`.
    ring: [Candidate; AHEAD],
    head: usize,
    n: usize,
}

impl Candidates {
    /// The candidates of a system of `n` particles drawn from the stream seeded with `seed`.
    /// With fewer than two particles there are none, and [`Candidates::next`] must not be called.
    pub fn new(seed: u64, n: usize) -> Self {
        let mut stream = Xoshiro256PlusPlus::seed_from_u64(seed);
        let none = Candidate {
            i: 0,
            j: 0,
            k: Vec3::zeros(),
        };
        let mut ring = [none; AHEAD];
        if n >= 2 {
            for slot in &mut ring {
                *slot = draw(&mut stream, n);
            }
        }
        Candidates {
            stream,
            ring,
            head: 0,
            n,
        }
    }

    /// The next candidate; draws the one [`AHEAD`] after it and starts loading its velocities
    /// from `frame`.
    #[inline]
    pub fn next(&mut self, frame: &Frame) -> Candidate {
        let fresh = draw(&mut self.stream, self.n);
        frame.prefetch(fresh.i);
        frame.prefetch(fresh.j);
        let c = std::mem::replace(&mut self.ring[self.head], fresh);
        self.head = (self.head + 1) % AHEAD;
        c
    }
}

/// The stream deciding acceptances for the system seeded with `seed`: the candidates' stream
/// jumped 2^128 draws ahead, so the two never overlap.
pub fn acceptance_stream(seed: u64) -> Xoshiro256PlusPlus {
    let mut s = Xoshiro256PlusPlus::seed_from_u64(seed);
    s.jump();
    s
}

#[inline]
fn draw(rng: &mut Xoshiro256PlusPlus, n: usize) -> Candidate {
    let i = rng.random_range(0..n);
    let mut j = rng.random_range(0..n - 1);
    if j >= i {
        j += 1;
    }
    Candidate {
        i,
        j,
        k: unit_vector(rng),
    }
}

/// A uniform unit vector (Marsaglia 1972: no trigonometry).
#[inline]
fn unit_vector(rng: &mut Xoshiro256PlusPlus) -> Vec3 {
    loop {
        let a = 2.0 * rng.random::<f64>() - 1.0;
        let b = 2.0 * rng.random::<f64>() - 1.0;
        let s = a * a + b * b;
        if s < 1.0 {
            let r = 2.0 * (1.0 - s).sqrt();
            return Vec3::new(a * r, b * r, 1.0 - 2.0 * s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: usize) -> Frame {
        let flow = crate::physics::trajectory::Flow {
            shear: 1.0,
            drag: crate::physics::trajectory::Drag::None,
        };
        Frame::new(flow, vec![Vec3::zeros(); n], 0.0, |_| 1.0)
    }

    #[test]
    fn drawing_ahead_tries_the_stream_in_order() {
        let (n, f) = (7, frame(7));
        let mut ahead = Candidates::new(42, n);
        let mut direct = Xoshiro256PlusPlus::seed_from_u64(42);
        for _ in 0..1000 {
            assert_eq!(ahead.next(&f), draw(&mut direct, n));
        }
    }

    #[test]
    fn pairs_are_distinct_and_uniform_and_directions_isotropic() {
        let (n, draws) = (5, 400_000);
        let f = frame(n);
        let mut c = Candidates::new(7, n);
        let mut counts = vec![0u64; n * n];
        let (mut k_sum, mut kx2) = (Vec3::zeros(), 0.0);
        for _ in 0..draws {
            let d = c.next(&f);
            assert_ne!(d.i, d.j);
            assert!((d.k.norm() - 1.0).abs() < 1e-12);
            counts[d.i * n + d.j] += 1;
            k_sum += d.k;
            kx2 += d.k.x * d.k.x;
        }
        let expected = draws as f64 / (n * (n - 1)) as f64;
        let chi2: f64 = (0..n * n)
            .filter(|p| p / n != p % n)
            .map(|p| (counts[p] as f64 - expected).powi(2) / expected)
            .sum();
        // 19 degrees of freedom: chi^2 above 45 has probability below 1e-3.
        assert!(chi2 < 45.0, "chi^2 = {chi2}");
        // Each component has variance 1/3 and <k_x^2> a variance 4/45 per draw.
        let sd = (1.0 / 3.0 / draws as f64).sqrt();
        assert!(k_sum.amax() / (draws as f64) < 5.0 * sd, "{k_sum:?}");
        let sd2 = (4.0 / 45.0 / draws as f64).sqrt();
        assert!((kx2 / draws as f64 - 1.0 / 3.0).abs() < 5.0 * sd2);
    }

    #[test]
    fn the_acceptance_stream_is_not_the_candidates_stream() {
        let mut a = acceptance_stream(3);
        let mut b = Xoshiro256PlusPlus::seed_from_u64(3);
        let (x, y): (Vec<u64>, Vec<u64>) = (0..64)
            .map(|_| (a.random::<u64>(), b.random::<u64>()))
            .unzip();
        assert!(x.iter().all(|v| !y.contains(v)));
    }
}
