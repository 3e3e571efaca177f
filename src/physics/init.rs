//! Initial states: non-overlapping positions and peculiar velocities.
//!
//! Owns how a run starts. Positions: random sequential addition below `RSA_UP_TO` (its jamming
//! limit is ~0.38, and it is slow well before), otherwise a face-centred cubic lattice with the
//! sites filled in random order, to be melted by the warm-up. Velocities: Maxwellian peculiar
//! velocities, shifted to zero mean and scaled to the exact requested temperature
//! `T = <C.C>/3`; `T = 0` puts every particle at the local gas velocity.

use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::Vec3;
use crate::physics::boundary::SlidingBrick;
use crate::prefetch;

/// Volume fraction up to which random sequential addition is used.
pub const RSA_UP_TO: f64 = 0.25;

/// Why positions could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InitError {
    /// The lattice does not fit the box without overlap.
    #[error(
        "cannot place {n} spheres of diameter {sigma} without overlap in a box of side {side:.4}: lower volume_fraction"
    )]
    TooDense {
        /// Particles.
        n: usize,
        /// Diameter.
        sigma: f64,
        /// Box side.
        side: f64,
    },
}

/// `n` non-overlapping sphere centres in `bx` (diameter `sigma`), inside the box.
pub fn positions(
    n: usize,
    sigma: f64,
    bx: &SlidingBrick,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Vec<Vec3>, InitError> {
    let phi = n as f64 * std::f64::consts::PI * sigma.powi(3) / 6.0 / bx.volume();
    if phi <= RSA_UP_TO {
        Ok(random_addition(n, sigma, bx, rng))
    } else {
        lattice(n, sigma, bx, rng)
    }
}

fn random_addition(
    n: usize,
    sigma: f64,
    bx: &SlidingBrick,
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<Vec3> {
    // A private grid of bins at least sigma wide and about one particle each, as intrusive lists:
    // a new centre is tested against 27 bins, and memory stays O(N) however dilute.
    let spacing = (bx.volume() / n as f64).cbrt().max(sigma);
    let bins = [bx.l.x, bx.l.y, bx.l.z].map(|l| ((l / spacing).floor() as usize).max(1));
    const NIL: u32 = u32::MAX;
    let mut head = vec![NIL; bins[0] * bins[1] * bins[2]];
    let mut next: Vec<u32> = Vec::with_capacity(n);
    let bin_of = |r: &Vec3| -> [usize; 3] {
        let f = |x: f64, l: f64, b: usize| {
            (((x / l + 0.5) * b as f64).floor().max(0.0) as usize).min(b - 1)
        };
        [
            f(r.x, bx.l.x, bins[0]),
            f(r.y, bx.l.y, bins[1]),
            f(r.z, bx.l.z, bins[2]),
        ]
    };
    let flat = |b: [usize; 3]| (b[2] * bins[1] + b[1]) * bins[0] + b[0];
    let wrap = |i: usize, d: i64, n: usize| {
        let k = i as i64 + d;
        if k < 0 {
            (k + n as i64) as usize
        } else if k >= n as i64 {
            (k - n as i64) as usize
        } else {
            k as usize
        }
    };
    let draw = |g: &mut Xoshiro256PlusPlus| {
        Vec3::new(
            (g.random::<f64>() - 0.5) * bx.l.x,
            (g.random::<f64>() - 0.5) * bx.l.y,
            (g.random::<f64>() - 0.5) * bx.l.z,
        )
    };
    // The candidates' draws do not depend on which were accepted, so copies of the generator
    // run ahead and warm the cache: the bins of the candidate `HEADS_AHEAD` on, and the first
    // members of the bins of the one `MEMBERS_AHEAD` on. The copies are discarded, so `rng`
    // draws exactly what it drew without them, and the positions are the same.
    const HEADS_AHEAD: usize = 8;
    const MEMBERS_AHEAD: usize = 4;
    let (mut heads_ahead, mut members_ahead) = (rng.clone(), rng.clone());
    for _ in 0..HEADS_AHEAD {
        draw(&mut heads_ahead);
    }
    for _ in 0..MEMBERS_AHEAD {
        draw(&mut members_ahead);
    }
    let mut out: Vec<Vec3> = Vec::with_capacity(n);
    while out.len() < n {
        let b = bin_of(&draw(&mut heads_ahead));
        for dz in -1..=1 {
            for dy in -1..=1 {
                let nb = [b[0], wrap(b[1], dy, bins[1]), wrap(b[2], dz, bins[2])];
                prefetch(&head[flat(nb)]);
            }
        }
        let b = bin_of(&draw(&mut members_ahead));
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let nb = [
                        wrap(b[0], dx, bins[0]),
                        wrap(b[1], dy, bins[1]),
                        wrap(b[2], dz, bins[2]),
                    ];
                    if let Some(r) = out.get(head[flat(nb)] as usize) {
                        prefetch(r);
                    }
                }
            }
        }
        let r = draw(rng);
        let b = bin_of(&r);
        let mut clear = true;
        'scan: for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let nb = [
                        wrap(b[0], dx, bins[0]),
                        wrap(b[1], dy, bins[1]),
                        wrap(b[2], dz, bins[2]),
                    ];
                    let mut j = head[flat(nb)];
                    while j != NIL {
                        // Positions are placed at t = 0, when the sliding offset is zero.
                        let mut d = r - out[j as usize];
                        d.x -= (d.x / bx.l.x).round() * bx.l.x;
                        d.y -= (d.y / bx.l.y).round() * bx.l.y;
                        d.z -= (d.z / bx.l.z).round() * bx.l.z;
                        if d.norm_squared() < sigma * sigma {
                            clear = false;
                            break 'scan;
                        }
                        j = next[j as usize];
                    }
                }
            }
        }
        if clear {
            let f = flat(b);
            next.push(head[f]);
            head[f] = out.len() as u32;
            out.push(r);
        }
    }
    out
}

fn lattice(
    n: usize,
    sigma: f64,
    bx: &SlidingBrick,
    rng: &mut Xoshiro256PlusPlus,
) -> Result<Vec<Vec3>, InitError> {
    let m = ((n as f64 / 4.0).cbrt().ceil() as usize).max(1);
    let a = bx.l / m as f64;
    let nearest = (a.x.min(a.y).min(a.z)) / std::f64::consts::SQRT_2;
    if nearest < sigma * (1.0 + 1e-9) {
        return Err(InitError::TooDense {
            n,
            sigma,
            side: bx.l.x,
        });
    }
    let basis = [
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.0],
        [0.5, 0.0, 0.5],
        [0.0, 0.5, 0.5],
    ];
    let mut sites = Vec::with_capacity(4 * m * m * m);
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                for b in &basis {
                    sites.push(Vec3::new(
                        (i as f64 + b[0] + 0.25) * a.x - 0.5 * bx.l.x,
                        (j as f64 + b[1] + 0.25) * a.y - 0.5 * bx.l.y,
                        (k as f64 + b[2] + 0.25) * a.z - 0.5 * bx.l.z,
                    ));
                }
            }
        }
    }
    // Partial Fisher–Yates: the first n sites of a uniformly random order.
    for i in 0..n {
        let last = sites.len() - 1;
        let j = i + (rng.random::<f64>() * (sites.len() - i) as f64) as usize;
        sites.swap(i, j.min(last));
    }
    sites.truncate(n);
    Ok(sites)
}

/// Peculiar velocities with zero mean and `<C.C>/3 = temperature` exactly (Maxwellian shape).
pub fn velocities(n: usize, temperature: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<Vec3> {
    if temperature == 0.0 || n < 2 {
        return vec![Vec3::zeros(); n];
    }
    let mut c: Vec<Vec3> = (0..n)
        .map(|_| {
            Vec3::new(
                StandardNormal.sample(rng),
                StandardNormal.sample(rng),
                StandardNormal.sample(rng),
            )
        })
        .collect();
    let mean = c.iter().sum::<Vec3>() / n as f64;
    for v in &mut c {
        *v -= mean;
    }
    let t_now = c.iter().map(|v| v.norm_squared()).sum::<f64>() / (3.0 * n as f64);
    let scale = (temperature / t_now).sqrt();
    for v in &mut c {
        *v *= scale;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn min_distance(r: &[Vec3], bx: &SlidingBrick) -> f64 {
        let mut best = f64::INFINITY;
        for i in 0..r.len() {
            for j in 0..i {
                let mut d = r[i] - r[j];
                for a in 0..3 {
                    d[a] -= (d[a] / bx.l[a]).round() * bx.l[a];
                }
                best = best.min(d.norm());
            }
        }
        best
    }

    #[test]
    fn placements_do_not_overlap() {
        for phi in [0.01, 0.2, 0.3, 0.45] {
            let n = 500;
            let side = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI / phi).cbrt();
            let bx = SlidingBrick::cube(side, 1.0);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
            let r = positions(n, 2.0, &bx, &mut rng).unwrap();
            assert_eq!(r.len(), n);
            assert!(min_distance(&r, &bx) >= 2.0, "phi = {phi}");
            assert!(
                r.iter()
                    .all(|p| (0..3).all(|a| p[a].abs() <= 0.5 * bx.l[a]))
            );
        }
    }

    #[test]
    fn velocities_have_exact_moments() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let c = velocities(1000, 2.5, &mut rng);
        let mean = c.iter().sum::<Vec3>() / 1000.0;
        let t = c.iter().map(|v| v.norm_squared()).sum::<f64>() / 3000.0;
        assert!(mean.norm() < 1e-12);
        assert!((t - 2.5).abs() < 1e-12);
    }
}
