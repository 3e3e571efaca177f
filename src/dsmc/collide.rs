//! The collisions of one DSMC step: Bird's no-time-counter scheme under the class majorant of
//! docs/physics.md §6.
//!
//! The Boltzmann rate of a pair `{i, j}` colliding with impact direction `k` in `dk` is
//! `c (g.k)^+ dk`, `c = chi n sigma^2 / (N - 1)`, with `g.k = V.k + du.k`, `V = C_i - C_j` and
//! `du.k = -gamma sigma k_x k_y`. Since `g.k <= (V.k)^+ + (du.k)^+`, candidates are drawn at the
//! rate `c [(V.k)^+ + (du.k)^+]` and accepted with probability `(g.k)^+ / ((V.k)^+ + (du.k)^+)`
//! ([`accept`]). That rate is the sum of two channels, each drawn exactly:
//! - the velocity channel, `c (V.k)^+`: since `|V| <= B_i + B_j` (the particles' class bounds,
//!   [`super::frame`]), pairs are drawn at `c pi (B_i + B_j)` (the first particle in proportion
//!   to its bound, the second uniform), kept with probability `|V| / (B_i + B_j)`, and `k` is drawn
//!   from the cosine lobe `(V.k)^+ / (pi |V|)` ([`velocity_trial`]);
//! - the shear channel, `c (du.k)^+`: uniform pairs at `c 4 pi s`, `s = |gamma| sigma / (3 pi)`
//!   the mean of `(du.k)^+` over the sphere, and `k` from the shear lobe `(du.k)^+ / (4 pi s)`.
//!
//! Summed over pairs, the candidate rate is `Lambda = chi n sigma^2 (pi sum_i B_i + 2 pi s N)`
//! ([`Rates`]): it follows the speed distribution instead of the fastest particle. Within a step
//! the candidates are the thinning of the step's collision process on a clock of length `dt`:
//! each candidate advances it by `1 / Lambda`. A collision that moves a particle between classes
//! changes `Lambda` (up or down), and the remaining budget is rescaled by `Lambda' / Lambda`, so
//! the clock time left, and with it every pair's expected collisions, is unchanged; the clock
//! time left at the step's end carries over to the next. The bounds hold by construction (a
//! collided particle is reclassified at once, flights are bounded over the frame's horizon), so
//! the one majorant that could fail, `|V| <= B_i + B_j`, is checked on every velocity-channel
//! candidate and any failure counted in [`super::Counters::majorant_violations`].

use rand_xoshiro::Xoshiro256PlusPlus;

use super::Dsmc;
use super::draws::{cosine_lobe, shear_lobe, uniform};
use crate::Vec3;
use crate::physics::collision::{approach_speed, collide};

/// Candidate rates of the two channels at the time of one step's collisions.
#[derive(Debug, Clone, Copy)]
pub struct Rates {
    /// `chi n sigma^2 pi decay`: the velocity channel's rate per unit of reference-frame bound.
    per_weight: f64,
    /// `chi n sigma^2 2 pi s N`: the shear channel's rate.
    shear: f64,
}

impl Rates {
    /// The rates for `n` particles whose flight decay since the reference time is `decay`.
    pub fn new(p: &super::Params, n: usize, decay: f64) -> Self {
        let pi = std::f64::consts::PI;
        let base = p.chi * p.density() * p.sigma * p.sigma;
        let s = p.flow.shear.abs() * p.sigma / (3.0 * pi);
        Rates {
            per_weight: base * pi * decay,
            shear: base * 2.0 * pi * s * n as f64,
        }
    }

    /// The velocity channel's rate when the class ceilings sum to `weight`.
    #[inline]
    pub fn velocity(&self, weight: f64) -> f64 {
        self.per_weight * weight
    }

    /// The total rate.
    #[inline]
    pub fn total(&self, weight: f64) -> f64 {
        self.velocity(weight) + self.shear
    }
}

/// What a velocity-channel candidate's first stage decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trial {
    /// Not kept.
    Rejected,
    /// Kept, with this impact direction.
    Direction(Vec3),
    /// `|V|` exceeded the bound (a defect, counted); kept, with this direction.
    Violation(Vec3),
}

/// The velocity channel's first stage for relative velocity `v` and bound `bound`: kept with
/// probability `|v| / bound`, then a direction from the cosine lobe about `v`.
#[inline]
pub fn velocity_trial(rng: &mut Xoshiro256PlusPlus, v: &Vec3, bound: f64) -> Trial {
    let speed = v.norm();
    if speed > bound {
        return Trial::Violation(cosine_lobe(rng, &(v / speed)));
    }
    if uniform(rng) * bound >= speed {
        return Trial::Rejected;
    }
    Trial::Direction(cosine_lobe(rng, &(v / speed)))
}

/// The final acceptance of a candidate with relative velocity `v` and direction `k`: with
/// probability `(g.k)^+ / ((v.k)^+ + (du.k)^+)`, where `g.k` is the approach speed the collision
/// rule uses.
#[inline]
pub fn accept(
    rng: &mut Xoshiro256PlusPlus,
    ci: &Vec3,
    cj: &Vec3,
    k: &Vec3,
    gamma: f64,
    sigma: f64,
) -> bool {
    let gk = approach_speed(ci, cj, k, -sigma * k.y, gamma);
    if gk <= 0.0 {
        return false;
    }
    let majorant = (ci - cj).dot(k).max(0.0) + (-gamma * sigma * k.x * k.y).max(0.0);
    // Rounding may put `gk` an ulp above the majorant it equals: then it collides surely.
    uniform(rng) * majorant < gk
}

impl Dsmc {
    /// The collisions of one step of length `dt`, all at the current time.
    pub(super) fn collide_all(&mut self, dt: f64) {
        let n = self.len();
        if n < 2 {
            return;
        }
        if !self.frame.holds_at(self.now) {
            self.rebase();
        }
        let p = self.params;
        let (gamma, sigma) = (p.flow.shear, p.sigma);
        let k = self.frame.coefficients(self.now);
        let rates = Rates::new(&p, n, k.decay);
        let mut lambda = rates.total(self.frame.weight());
        if lambda <= 0.0 {
            self.carry = 0.0;
            return;
        }
        let mut p_velocity = rates.velocity(self.frame.weight()) / lambda;
        let mut budget = (self.carry + dt) * lambda;
        while budget >= 1.0 {
            budget -= 1.0;
            self.counters.candidates += 1;
            let pick = self.candidates.next(&self.frame, p_velocity);
            let mut ci = self.frame.velocity(&k, pick.i);
            let mut cj = self.frame.velocity(&k, pick.j);
            let kv = match pick.ceiling {
                Some(e) => {
                    let bound = k.decay * (e + self.frame.ceiling_at(pick.j));
                    match velocity_trial(&mut self.acceptance, &(ci - cj), bound) {
                        Trial::Rejected => continue,
                        Trial::Direction(kv) => kv,
                        Trial::Violation(kv) => {
                            self.counters.majorant_violations += 1;
                            kv
                        }
                    }
                }
                None => shear_lobe(&mut self.acceptance, gamma),
            };
            if !accept(&mut self.acceptance, &ci, &cj, &kv, gamma, sigma) {
                continue;
            }
            let before = ci.norm_squared() + cj.norm_squared();
            let imp = collide(&mut ci, &mut cj, &kv, -sigma * kv.y, gamma, p.restitution);
            let after = ci.norm_squared() + cj.norm_squared();
            self.observer
                .collision(&(-sigma * kv), &imp.dp, 0.5 * (after - before));
            self.counters.collisions += 1;
            if self.frame.set_pair(&k, pick.i, &ci, pick.j, &cj) {
                let changed = rates.total(self.frame.weight());
                budget *= changed / lambda;
                lambda = changed;
                p_velocity = rates.velocity(self.frame.weight()) / lambda;
            }
        }
        self.frame.fold();
        self.carry = budget / lambda;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use std::f64::consts::PI;

    /// `int (g.k)^+ h(k) dk` over the sphere for relative velocity `v`, by the midpoint rule in
    /// `cos(theta)` and `phi`.
    fn quadrature(v: &Vec3, gamma: f64, sigma: f64, h: impl Fn(&Vec3) -> f64) -> f64 {
        let (nz, nphi) = (600, 1200);
        let mut sum = 0.0;
        for a in 0..nz {
            let z = -1.0 + (a as f64 + 0.5) * 2.0 / nz as f64;
            let rho = (1.0 - z * z).sqrt();
            for b in 0..nphi {
                let phi = (b as f64 + 0.5) * 2.0 * PI / nphi as f64;
                let k = Vec3::new(rho * phi.cos(), rho * phi.sin(), z);
                let gk = v.dot(&k) - gamma * sigma * k.x * k.y;
                sum += gk.max(0.0) * h(&k);
            }
        }
        sum * (2.0 / nz as f64) * (2.0 * PI / nphi as f64)
    }

    #[test]
    fn the_two_channels_collide_at_the_boltzmann_density() {
        // One pair of relative velocity v under bound B >= |v|: the velocity channel draws
        // candidates at the rate pi B and the shear channel at 4 pi s (per unit c). Whatever
        // collides must do so at the density (g.k)^+ in k: its rate and moments are quadratures.
        let sigma = 2.0;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let moments: [fn(&Vec3) -> f64; 4] = [|_| 1.0, |k| k.x * k.y, |k| k.x * k.x, |k| k.z];
        for (v, gamma) in [
            (Vec3::zeros(), 1.0f64),
            (Vec3::new(0.2, -0.3, 0.1), 1.0),
            (Vec3::new(0.2, -0.3, 0.1), -0.7),
            (Vec3::new(4.0, 1.0, -2.0), 1.0),
            (Vec3::new(-1.0, 0.5, 3.0), 0.0),
        ] {
            let bound = 1.7 * v.norm() + 0.1;
            let s = gamma.abs() * sigma / (3.0 * PI);
            let (rv, rs) = (PI * bound, 4.0 * PI * s);
            let trials = 2_000_000;
            let mut sums = [0.0; 4];
            let mut hits = 0u64;
            for _ in 0..trials {
                let k = if uniform(&mut rng) * (rv + rs) < rv {
                    match velocity_trial(&mut rng, &v, bound) {
                        Trial::Direction(k) => k,
                        Trial::Rejected => continue,
                        Trial::Violation(_) => panic!("|v| is under its bound"),
                    }
                } else {
                    shear_lobe(&mut rng, gamma)
                };
                if accept(&mut rng, &v, &Vec3::zeros(), &k, gamma, sigma) {
                    hits += 1;
                    for (s, h) in sums.iter_mut().zip(&moments) {
                        *s += h(&k);
                    }
                }
            }
            let per_trial = (rv + rs) / trials as f64;
            let rate = quadrature(&v, gamma, sigma, |_| 1.0);
            let counted = hits as f64 * per_trial;
            let sd = (hits as f64).sqrt() * per_trial;
            assert!(
                (counted - rate).abs() < 5.0 * sd,
                "{v:?}: {counted} vs {rate}"
            );
            for (m, (s, h)) in sums.iter().zip(&moments).enumerate().skip(1) {
                let exact = quadrature(&v, gamma, sigma, h);
                let found = s * per_trial;
                // Each moment's function is at most 1 in size: its count scatters less.
                assert!(
                    (found - exact).abs() < 5.0 * sd + 1e-6,
                    "{v:?} moment {m}: {found} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn a_relative_speed_over_its_bound_is_a_violation() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        let v = Vec3::new(3.0, 0.0, 4.0);
        assert!(matches!(
            velocity_trial(&mut rng, &v, 4.99),
            Trial::Violation(_)
        ));
        assert!(!matches!(
            velocity_trial(&mut rng, &v, 5.0),
            Trial::Violation(_)
        ));
    }
}
