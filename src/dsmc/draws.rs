//! The random choices of DSMC collision candidates (docs/physics.md §6), drawn ahead of their use.
//!
//! A candidate is three raw 64-bit numbers from its own stream, which nothing else reads: one
//! picks its channel (velocity, with probability `p_velocity`, or shear), one its first particle
//! (weighted by class ceiling in the velocity channel, uniform in the shear channel) and one its
//! second, uniform among the `N - 1` others. The numbers are turned into positions against the
//! frame when the candidate is tried ([`Raw::resolve`]), so the pair is exactly as the
//! majorant's rates require at that moment whatever collisions happened since it was drawn.
//! Because no velocity decides how many numbers the stream spends, every candidate is drawn
//! [`AHEAD`] candidates before it is tried and its probable pair, resolved against the frame as
//! it is then, is prefetched. For a large system (N = 10^7 velocities are 240 MB) those loads
//! would otherwise stall every candidate; a stale guess costs only a cache miss, and the
//! draws, so every result, are the same whatever `AHEAD` is.
//!
//! Impact directions, acceptances and everything else that depends on velocities come from a
//! second stream ([`acceptance_stream`], 2^128 draws away): [`unit_vector`], the cosine lobe
//! about a relative velocity ([`cosine_lobe`]) and the shear lobe ([`shear_lobe`]).

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::frame::Frame;
use crate::Vec3;

/// How many candidates ahead of its use each one is drawn and its velocities fetched: enough
/// to cover a load from the last cache level or memory (a candidate's work takes about 30 ns).
pub const AHEAD: usize = 8;

/// A candidate's raw numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Raw {
    channel: u64,
    first: u64,
    second: u64,
}

/// A candidate resolved against the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pick {
    /// Position of the first particle.
    pub i: usize,
    /// Position of the second, never `i`.
    pub j: usize,
    /// In the velocity channel, the first particle's class ceiling (reference units); `None` in
    /// the shear channel.
    pub ceiling: Option<f64>,
}

impl Raw {
    fn draw(rng: &mut Xoshiro256PlusPlus) -> Self {
        Raw {
            channel: rng.random(),
            first: rng.random(),
            second: rng.random(),
        }
    }

    /// The candidate these numbers make in `frame` (at least two particles) when the velocity
    /// channel has probability `p_velocity`.
    #[inline]
    pub fn resolve(&self, frame: &Frame, p_velocity: f64) -> Pick {
        let n = frame.len();
        let weighted = if to_unit(self.channel) < p_velocity {
            frame.pick_weighted(to_unit(self.first))
        } else {
            None
        };
        let (i, ceiling) = match weighted {
            Some((i, e)) => (i, Some(e)),
            None => (below(self.first, n), None),
        };
        let mut j = below(self.second, n - 1);
        if j >= i {
            j += 1;
        }
        Pick { i, j, ceiling }
    }
}

/// A drawn candidate and what it resolved to when drawn.
#[derive(Debug, Clone, Copy)]
struct Drawn {
    raw: Raw,
    /// The pick against the frame's layout `layout` with velocity-channel probability `p`;
    /// still the pick while both are unchanged, since resolving reads nothing else.
    guess: Option<(Pick, u64, f64)>,
}

/// The candidates of one system of fixed size, in the order they will be tried.
#[derive(Debug, Clone)]
pub struct Candidates {
    stream: Xoshiro256PlusPlus,
    /// The next [`AHEAD`] candidates; the next one to try is at `head`.
    ring: [Drawn; AHEAD],
    head: usize,
}

impl Candidates {
    /// The candidates drawn from the stream seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        let mut stream = Xoshiro256PlusPlus::seed_from_u64(seed);
        let ring = std::array::from_fn(|_| Drawn {
            raw: Raw::draw(&mut stream),
            guess: None,
        });
        Candidates {
            stream,
            ring,
            head: 0,
        }
    }

    /// The next candidate, resolved against `frame` (at least two particles); draws the one
    /// [`AHEAD`] after it and starts loading the velocities it would pick now.
    #[inline]
    pub fn next(&mut self, frame: &Frame, p_velocity: f64) -> Pick {
        let raw = Raw::draw(&mut self.stream);
        let guess = raw.resolve(frame, p_velocity);
        frame.prefetch(guess.i);
        frame.prefetch(guess.j);
        let fresh = Drawn {
            raw,
            guess: Some((guess, frame.layout(), p_velocity)),
        };
        let due = std::mem::replace(&mut self.ring[self.head], fresh);
        self.head = (self.head + 1) % AHEAD;
        match due.guess {
            Some((pick, layout, p)) if layout == frame.layout() && p == p_velocity => pick,
            _ => due.raw.resolve(frame, p_velocity),
        }
    }
}

/// The stream deciding acceptances for the system seeded with `seed`: the candidates' stream
/// jumped 2^128 draws ahead, so the two never overlap.
pub fn acceptance_stream(seed: u64) -> Xoshiro256PlusPlus {
    let mut s = Xoshiro256PlusPlus::seed_from_u64(seed);
    s.jump();
    s
}

/// `u` as a uniform number in `[0, 1)` (its top 53 bits).
#[inline]
fn to_unit(u: u64) -> f64 {
    (u >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `u` as a uniform integer below `n`: the high word of `u n`, biased by at most `n / 2^64`
/// (below 10^-12 for any system that fits in memory).
#[inline]
fn below(u: u64, n: usize) -> usize {
    ((u as u128 * n as u128) >> 64) as usize
}

/// A uniform number in `[0, 1)`.
#[inline]
pub fn uniform(rng: &mut Xoshiro256PlusPlus) -> f64 {
    rng.random::<f64>()
}

/// A uniform unit vector (Marsaglia 1972: no trigonometry).
#[inline]
pub fn unit_vector(rng: &mut Xoshiro256PlusPlus) -> Vec3 {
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

/// A unit vector with density `(axis.k)^+ / pi` on the sphere, for a unit `axis`: the direction
/// of a uniform point on the unit sphere centred at `axis`, which passes through the origin
/// (the area element there is `4 cos(theta)` times the solid angle, Lambert's construction).
#[inline]
pub fn cosine_lobe(rng: &mut Xoshiro256PlusPlus, axis: &Vec3) -> Vec3 {
    loop {
        let p = axis + unit_vector(rng);
        let n2 = p.norm_squared();
        if n2 > 1e-300 {
            return p / n2.sqrt();
        }
    }
}

/// A unit vector with density proportional to `(-sign k_x k_y)^+` on the sphere (`sign` is the
/// shear rate's): the shear-induced approach speed `-gamma sigma k_x k_y` where it is positive.
/// In spherical angles about `z` the density factorises as `(1 - k_z^2) |sin 2 phi|`: `k_z` is
/// the median of three uniforms on `[-1, 1]` (whose density is `3 (1 - k_z^2) / 4`), and
/// `cos 2 phi` is uniform within a quadrant, which sets `|k_x|` and `|k_y|` without trigonometry.
#[inline]
pub fn shear_lobe(rng: &mut Xoshiro256PlusPlus, sign: f64) -> Vec3 {
    let mut u = || 2.0 * rng.random::<f64>() - 1.0;
    let (a, b, c) = (u(), u(), u());
    let kz = a.min(b).max(a.max(b).min(c));
    let w = u();
    let rho = (1.0 - kz * kz).max(0.0).sqrt();
    let kx = rho * (0.5 * (1.0 + w)).sqrt();
    let ky = rho * (0.5 * (1.0 - w)).sqrt();
    // The x sign is free; the y sign makes -sign kx ky positive.
    let sx = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let sy = if sign > 0.0 { -sx } else { sx };
    Vec3::new(sx * kx, sy * ky, kz)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: usize) -> Frame {
        let flow = crate::physics::trajectory::Flow {
            shear: 1.0,
            drag: crate::physics::trajectory::Drag::None,
        };
        let c = (0..n)
            .map(|p| Vec3::new(p as f64 * p as f64, 1.0, 0.0))
            .collect();
        Frame::new(flow, c, 0.0, 1.0)
    }

    #[test]
    fn drawing_ahead_tries_the_stream_in_order() {
        let f = frame(7);
        let mut ahead = Candidates::new(42);
        let mut direct = Xoshiro256PlusPlus::seed_from_u64(42);
        for k in 0..1000 {
            let p = (k % 3) as f64 / 2.0;
            assert_eq!(ahead.next(&f, p), Raw::draw(&mut direct).resolve(&f, p));
        }
    }

    #[test]
    fn shear_channel_pairs_are_distinct_and_uniform_and_velocity_ones_weighted() {
        let (n, draws) = (5, 400_000);
        let f = frame(n);
        let mut c = Candidates::new(7);
        let mut counts = vec![0u64; n * n];
        for _ in 0..draws {
            let d = c.next(&f, 0.0);
            assert_ne!(d.i, d.j);
            assert_eq!(d.ceiling, None);
            counts[d.i * n + d.j] += 1;
        }
        let expected = draws as f64 / (n * (n - 1)) as f64;
        let chi2: f64 = (0..n * n)
            .filter(|p| p / n != p % n)
            .map(|p| (counts[p] as f64 - expected).powi(2) / expected)
            .sum();
        // 19 degrees of freedom: chi^2 above 45 has probability below 1e-3.
        assert!(chi2 < 45.0, "chi^2 = {chi2}");
        // In the velocity channel the first particle comes in proportion to its ceiling.
        let mut firsts = vec![0u64; n];
        for _ in 0..draws {
            let d = c.next(&f, 1.0);
            assert_eq!(d.ceiling, Some(f.ceiling_at(d.i)));
            firsts[d.i] += 1;
        }
        let total: f64 = (0..n).map(|p| f.ceiling_at(p)).sum();
        for (p, &k) in firsts.iter().enumerate() {
            let e = draws as f64 * f.ceiling_at(p) / total;
            assert!((k as f64 - e).abs() < 5.0 * e.sqrt(), "{p}: {k} vs {e}");
        }
    }

    #[test]
    fn lobes_have_their_densities() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let draws = 400_000;
        let axis = Vec3::new(0.6, -0.0, 0.8);
        // Density cos(theta)/pi on the hemisphere: <cos> = 2/3, <cos^2> = 1/2.
        let (mut c1, mut c2) = (0.0, 0.0);
        for _ in 0..draws {
            let k = cosine_lobe(&mut rng, &axis);
            let c = k.dot(&axis);
            assert!((k.norm() - 1.0).abs() < 1e-12 && c >= 0.0);
            c1 += c;
            c2 += c * c;
        }
        let m = draws as f64;
        assert!((c1 / m - 2.0 / 3.0).abs() < 5.0 * (1.0 / 18.0 / m).sqrt());
        assert!((c2 / m - 0.5).abs() < 5.0 * (1.0 / 12.0 / m).sqrt());
        // Density |kx ky| (1 - ...) on the half where -kx ky > 0: <kz^2> = 1/5, <|kx ky|> =
        // <(kx ky)^2> / <|kx ky|> over the sphere = (1/15) / (2 / (3 pi)) = pi / 10.
        for sign in [1.0, -1.0] {
            let (mut z2, mut xy) = (0.0, 0.0);
            for _ in 0..draws {
                let k = shear_lobe(&mut rng, sign);
                assert!((k.norm() - 1.0).abs() < 1e-12);
                assert!(-sign * k.x * k.y >= 0.0);
                z2 += k.z * k.z;
                xy += (k.x * k.y).abs();
            }
            assert!((z2 / m - 0.2).abs() < 5.0 * (0.06 / m).sqrt(), "{}", z2 / m);
            let pi10 = std::f64::consts::PI / 10.0;
            assert!(
                (xy / m - pi10).abs() < 5.0 * (0.03 / m).sqrt(),
                "{}",
                xy / m
            );
        }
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
