//! The Boltzmann equation linearized about a cold bath: whether a hot minority grows in the
//! quenched state of an infinite system (docs/physics.md §13).
//!
//! In the quenched state almost every particle moves at a peculiar speed of order
//! `gamma sigma`, far below the speeds `V ~ gamma / (n pi sigma^2)` at which a particle collides
//! about once per shear time. A few particles at such speeds (a perturbation `h` of the velocity
//! distribution) evolve by the Boltzmann equation linearized about the bath, which at these
//! speeds is a bath at rest: `h` streams under shear and drag by the exact flight of §2, and a
//! particle of velocity `C` collides with a bath particle at the rate `n sigma^2 (g.k)^+ dk`
//! (the relative velocity `g` includes the mean shear across the contact, as in DSMC), after
//! which both partners belong to `h`. So `h` is a branching population. Its energy
//! `E(t) = sum |C|^2` changes only by the shear's work and the drag (collisions conserve it),
//! and grows or decays as `e^{lambda t}` once the population has its stationary shape:
//! `lambda > 0` means the quenched state of the Boltzmann equation is linearly unstable.
//!
//! Lengths are in radii (`sigma = 2`), times in `1/gamma`. With the bath at rest the problem has
//! no length scale but `V`, so `lambda / gamma` depends on the Stokes number alone; only the
//! shear across the contact (`gamma sigma`, negligible against `V`) brings in the volume
//! fraction, which is why [`Problem`] keeps it.
//!
//! The population is followed exactly: each particle's collisions are the thinning of a
//! Poisson process whose rate bounds `n sigma^2 (g.k)^+` over the rest of the step
//! (`|g.k| <= |C| + gamma sigma / 2`, with `|C|` bounded by [`Flow::speed_bound`]). Particles
//! slower than [`Problem::cutoff`] are dropped: they decay before colliding and carry a
//! negligible share of the energy. When the population passes twice its target size, each
//! particle is kept with probability `target / size` and the common weight divided by it; below
//! half the target every particle is copied. Both leave the expected `E` unchanged.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::Vec3;
use crate::physics::collision::{approach_speed, collide};
use crate::physics::trajectory::{Drag, Flow};

/// One linearized problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Problem {
    /// Stokes number `gamma tau` (with `gamma = 1`); `None` for no drag.
    pub stokes: Option<f64>,
    /// Shear rate (1, or 0 to check the drag alone).
    pub shear: f64,
    /// Volume fraction of the bath.
    pub volume_fraction: f64,
    /// Initial and target population size.
    pub population: usize,
    /// Keep the population near its target by random halving or copying (off: follow every
    /// particle, for exact bookkeeping).
    pub control: bool,
    /// Particles slower than this are dropped.
    pub cutoff: f64,
    /// Time step of the population's bookkeeping (the flights within it are exact).
    pub step: f64,
}

/// Sphere diameter in radii.
const SIGMA: f64 = 2.0;

/// A direction uniform on the unit sphere (Archimedes: `z` uniform in `[-1, 1]`).
fn unit_vector(rng: &mut Xoshiro256PlusPlus) -> Vec3 {
    let z = 2.0 * rng.random::<f64>() - 1.0;
    let (s, c) = (std::f64::consts::TAU * rng.random::<f64>()).sin_cos();
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * c, r * s, z)
}

impl Problem {
    /// The problem at Stokes number `stokes` and volume fraction `phi`, with a population of
    /// `population` and the cutoff at a thousandth of the speed that collides once per drag
    /// time.
    pub fn new(stokes: f64, phi: f64, population: usize) -> Self {
        let mut p = Problem {
            stokes: Some(stokes),
            shear: 1.0,
            volume_fraction: phi,
            population,
            control: true,
            cutoff: 0.0,
            step: 0.1,
        };
        p.cutoff = 1e-3 / (p.collision_rate_per_speed() * stokes);
        p
    }

    /// `n pi sigma^2`: a bath particle's collision rate per unit speed of its partner.
    pub fn collision_rate_per_speed(&self) -> f64 {
        let n = 3.0 * self.volume_fraction / (4.0 * std::f64::consts::PI);
        n * std::f64::consts::PI * SIGMA * SIGMA
    }

    /// The speed at which a particle collides once per shear time, `gamma / (n pi sigma^2)`.
    pub fn speed_scale(&self) -> f64 {
        1.0 / self.collision_rate_per_speed()
    }

    fn flow(&self) -> Flow {
        Flow {
            shear: self.shear,
            drag: self.stokes.map_or(Drag::None, |tau| Drag::Linear { tau }),
        }
    }
}

/// The energy history of one population.
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    /// Times at the end of each step.
    pub times: Vec<f64>,
    /// `ln E` at those times (weights included).
    pub log_energy: Vec<f64>,
    /// Energy-weighted mean speed over the last step, in units of [`Problem::speed_scale`].
    pub mean_speed: f64,
    /// Collisions executed.
    pub collisions: u64,
}

impl History {
    /// The least-squares slope of `ln E` over times in `[from, to]`.
    pub fn growth_rate(&self, from: f64, to: f64) -> f64 {
        let pts: Vec<(f64, f64)> = self
            .times
            .iter()
            .zip(&self.log_energy)
            .filter(|(t, _)| (from..=to).contains(*t))
            .map(|(&t, &e)| (t, e))
            .collect();
        let m = pts.len() as f64;
        let (st, se) = pts.iter().fold((0.0, 0.0), |(a, b), (t, e)| (a + t, b + e));
        let (mt, me) = (st / m, se / m);
        let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |(a, b), (t, e)| {
            (a + (t - mt) * (e - me), b + (t - mt) * (t - mt))
        });
        sxy / sxx
    }
}

/// Follow a population started from `population` particles of speed `speed_scale`, directions
/// uniform, for `duration`, with random numbers from `seed`.
pub fn evolve(p: &Problem, duration: f64, seed: u64) -> History {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let v0 = p.speed_scale();
    let mut now: Vec<Vec3> = (0..p.population)
        .map(|_| unit_vector(&mut rng) * v0)
        .collect();
    let mut next = Vec::with_capacity(2 * p.population);
    // Particles born during a step, with the time left in it.
    let mut born: Vec<(Vec3, f64)> = Vec::new();
    let flow = p.flow();
    let rate = 4.0 * p.collision_rate_per_speed();
    let reach = 0.5 * p.shear.abs() * SIGMA;
    let mut log_weight = 0.0;
    let steps = (duration / p.step).round() as usize;
    let mut history = History {
        times: Vec::with_capacity(steps),
        log_energy: Vec::with_capacity(steps),
        mean_speed: 0.0,
        collisions: 0,
    };
    for s in 1..=steps {
        next.clear();
        born.extend(now.drain(..).map(|c| (c, p.step)));
        while let Some((mut c, mut left)) = born.pop() {
            loop {
                // Candidates at `rate (B + reach)`: `n sigma^2 4 pi` times the bound on `g.k`.
                let bound = flow.speed_bound(&c, left) + reach;
                let wait = -(1.0 - rng.random::<f64>()).ln() / (rate * bound);
                if wait >= left {
                    c = flow.coefficients(left).velocity(&c);
                    break;
                }
                c = flow.coefficients(wait).velocity(&c);
                left -= wait;
                let k = unit_vector(&mut rng);
                let dy = -SIGMA * k.y;
                let g = approach_speed(&c, &Vec3::zeros(), &k, dy, p.shear);
                if g > 0.0 && rng.random::<f64>() * bound < g {
                    let mut partner = Vec3::zeros();
                    collide(&mut c, &mut partner, &k, dy, p.shear, 1.0);
                    history.collisions += 1;
                    born.push((partner, left));
                }
            }
            if c.norm() >= p.cutoff {
                next.push(c);
            }
        }
        std::mem::swap(&mut now, &mut next);
        let energy: f64 = now.iter().map(|c| c.norm_squared()).sum();
        if energy == 0.0 {
            break;
        }
        history.times.push(s as f64 * p.step);
        history.log_energy.push(log_weight + energy.ln());
        history.mean_speed =
            now.iter().map(|c| c.norm_squared() * c.norm()).sum::<f64>() / energy / v0;
        if p.control && (now.len() > 2 * p.population || now.len() < p.population / 2) {
            let keep = p.population as f64 / now.len() as f64;
            if keep < 1.0 {
                now.retain(|_| rng.random::<f64>() < keep);
                log_weight -= keep.ln();
            } else {
                let copies = keep.round().max(1.0) as usize;
                let one = now.clone();
                for _ in 1..copies {
                    now.extend_from_slice(&one);
                }
                log_weight -= (copies as f64).ln();
            }
        }
    }
    history
}

/// The growth rate at one point, from independent populations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Mean over the populations of the growth rate `lambda` (units of `gamma`).
    pub rate: f64,
    /// Standard error of `rate` from the scatter between populations.
    pub stderr: f64,
    /// Mean energy-weighted speed of the populations in units of [`Problem::speed_scale`].
    pub mean_speed: f64,
}

/// Populations per [`rate`] estimate.
pub const POPULATIONS: u64 = 8;
/// Particles per population.
pub const POPULATION: usize = 4000;
/// How long each population is followed, in shear times; the rate is fitted over the second
/// half, after the start's transient (a few `1/|lambda|` and drag times) has passed.
pub const DURATION: f64 = 100.0;

/// `lambda(St)` at volume fraction `phi` from [`POPULATIONS`] populations with seeds
/// `0, 1, ...`.
pub fn rate(stokes: f64, phi: f64) -> Estimate {
    let p = Problem::new(stokes, phi, POPULATION);
    let runs: Vec<(f64, f64)> = (0..POPULATIONS)
        .map(|seed| {
            let h = evolve(&p, DURATION, seed);
            (h.growth_rate(0.5 * DURATION, DURATION), h.mean_speed)
        })
        .collect();
    let m = runs.len() as f64;
    let mean = runs.iter().map(|r| r.0).sum::<f64>() / m;
    let var = runs.iter().map(|r| (r.0 - mean).powi(2)).sum::<f64>() / (m - 1.0);
    Estimate {
        rate: mean,
        stderr: (var / m).sqrt(),
        mean_speed: runs.iter().map(|r| r.1).sum::<f64>() / m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without shear, collisions conserve the energy and drag removes it at `2/tau` exactly.
    #[test]
    fn without_shear_the_energy_decays_at_twice_the_drag_rate() {
        let mut p = Problem::new(10.0, 1e-3, 2000);
        p.shear = 0.0;
        p.cutoff = 0.0;
        p.control = false;
        let h = evolve(&p, 20.0, 1);
        assert!(h.collisions > 10_000, "{}", h.collisions);
        let slope = h.growth_rate(1.0, 20.0);
        assert!((slope + 0.2).abs() < 1e-12, "slope {slope}");
    }

    /// With neither drag nor shear, collisions alone conserve the energy to rounding.
    #[test]
    fn collisions_conserve_the_energy() {
        let mut p = Problem::new(10.0, 1e-3, 500);
        p.stokes = None;
        p.shear = 0.0;
        p.cutoff = 0.0;
        p.control = false;
        let h = evolve(&p, 5.0, 2);
        assert!(h.collisions > 1000);
        let spread = h.log_energy.iter().map(|e| (e - h.log_energy[0]).abs());
        assert!(spread.fold(0.0, f64::max) < 1e-12);
    }
}
