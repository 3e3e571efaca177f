//! Exact time integrals of the observables and the energy bookkeeping (docs/physics.md §5).
//!
//! Owns what is measured while the engine runs: every free flight contributes the *exact*
//! integral of `C (x) C` over its duration (closed forms below, no sampling), every collision its
//! collisional stress `r_ij (x) dp_i` and its change of peculiar kinetic energy. Accumulated into
//! consecutive time bins, these give time-averaged stresses per unit mass density and the exact
//! energy identity
//! `K(t1) - K(t0) = -gamma [ int sum C_x C_y dt + sum_coll (r_ij (x) dp_i)_xy ]
//!                  - (2/tau) int K dt - (inelastic losses)`,
//! which every run checks to rounding.
//!
//! Flight integrals: with `C(u) = e^{-u/tau} (C0 - gamma u Cy0 e_x)` and `a = 2/tau`,
//! `J_n = int_0^T u^n e^{-a u} du` (`n = 0, 1, 2`), e.g. `int Cx Cy = Cy0 (Cx0 J0 - gamma Cy0 J1)`.

use crate::Vec3;
use crate::physics::trajectory::{Coefficients, Drag, Flow};

/// Symmetric 3x3 tensor stored as `[xx, yy, zz, xy, xz, yz]`.
pub type Sym = [f64; 6];

/// Components of [`Sym`] by name.
pub const XX: usize = 0;
/// `yy` component index.
pub const YY: usize = 1;
/// `zz` component index.
pub const ZZ: usize = 2;
/// `xy` component index.
pub const XY: usize = 3;
/// `xz` component index.
pub const XZ: usize = 4;
/// `yz` component index.
pub const YZ: usize = 5;

/// Below this `x = aT` the closed forms of `J1`, `J2` cancel; their series are used instead.
const J_SERIES_BELOW: f64 = 0.1;

/// Terms of the series of `J0`, `J1`, `J2`: below [`J_SERIES_BELOW`] the twelfth term is below
/// `1e-20` of the first.
const SERIES_TERMS: usize = 12;

/// `J_n = T^(n+1) sum_k c_nk x^k` with `c_nk = (-1)^k / (k! (n+k+1))`, as a table so that the
/// series, evaluated for every particle and step under nonlinear drag, has no division.
const J_SERIES: [[f64; SERIES_TERMS]; 3] = {
    let mut c = [[0.0; SERIES_TERMS]; 3];
    let mut n = 0;
    while n < 3 {
        let mut factorial = 1.0;
        let mut k = 0;
        while k < SERIES_TERMS {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            c[n][k] = sign / (factorial * (n + k + 1) as f64);
            factorial *= (k + 1) as f64;
            k += 1;
        }
        n += 1;
    }
    c
};

/// `[J0, J1, J2]` for `a >= 0` (a = 0: no drag).
fn moments(a: f64, t: f64) -> [f64; 3] {
    if a == 0.0 {
        // Straight flights: the series' leading terms, the bits the series gives at x = 0.
        return [
            J_SERIES[0][0] * t,
            J_SERIES[1][0] * t * t,
            J_SERIES[2][0] * t * t * t,
        ];
    }
    let x = a * t;
    if x < J_SERIES_BELOW {
        let series = |c: &[f64; SERIES_TERMS]| c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck);
        [
            series(&J_SERIES[0]) * t,
            series(&J_SERIES[1]) * t * t,
            series(&J_SERIES[2]) * t * t * t,
        ]
    } else {
        let e = (-x).exp();
        let em1 = (-x).exp_m1();
        [
            -em1 / a,
            (1.0 - e * (1.0 + x)) / (a * a),
            (2.0 - e * (2.0 + x * (2.0 + x))) / (a * a * a),
        ]
    }
}

/// Exact `int_0^T C(u) (x) C(u) du` of one free flight from peculiar velocity `c0`.
pub fn flight_integral(flow: &Flow, c0: &Vec3, t: f64) -> Sym {
    flight_integral_of_moments(flow, &outer_sym(c0, c0), t)
}

/// Exact `int_0^T sum_i C_i(u) (x) C_i(u) du` for particles in free flight whose second moment
/// `sum_i C_i (x) C_i` is `q` at the start: the flight map is linear in `C`, so the integral is
/// linear in `q` (one flight is `q = c0 (x) c0`).
pub fn flight_integral_of_moments(flow: &Flow, q: &Sym, t: f64) -> Sym {
    let a = match flow.drag {
        Drag::None => 0.0,
        Drag::Linear { tau } => 2.0 / tau,
    };
    let [j0, j1, j2] = moments(a, t);
    let g = flow.shear;
    // Cx(u) e^{u/tau} = Cx0 - g u Cy0: its products with Cy, Cz bring in J1, its square J2.
    [
        q[XX] * j0 - 2.0 * g * q[XY] * j1 + g * g * q[YY] * j2,
        q[YY] * j0,
        q[ZZ] * j0,
        q[XY] * j0 - g * q[YY] * j1,
        q[XZ] * j0 - g * q[YZ] * j1,
        q[YZ] * j0,
    ]
}

/// The second moment `sum_i C_i (x) C_i` after a flight with coefficients `k`, from its value `q`
/// at the start (`C -> decay (C - shear_t Cy e_x)` for every particle).
pub fn propagate_moments(k: &Coefficients, q: &Sym) -> Sym {
    let (d2, g) = (k.decay * k.decay, k.shear_t);
    [
        d2 * (q[XX] - 2.0 * g * q[XY] + g * g * q[YY]),
        d2 * q[YY],
        d2 * q[ZZ],
        d2 * (q[XY] - g * q[YY]),
        d2 * (q[XZ] - g * q[YZ]),
        d2 * q[YZ],
    ]
}

/// Outer product `a (x) b` symmetrised, as [`Sym`] (`a (x) b` itself when it is symmetric).
#[inline]
pub fn outer_sym(a: &Vec3, b: &Vec3) -> Sym {
    [
        a.x * b.x,
        a.y * b.y,
        a.z * b.z,
        0.5 * (a.x * b.y + a.y * b.x),
        0.5 * (a.x * b.z + a.z * b.x),
        0.5 * (a.y * b.z + a.z * b.y),
    ]
}

#[inline]
fn trace(s: &Sym) -> f64 {
    s[XX] + s[YY] + s[ZZ]
}

#[inline]
fn add(acc: &mut Sym, s: &Sym, w: f64) {
    for (a, b) in acc.iter_mut().zip(s) {
        *a += w * b;
    }
}

/// Sums over one time bin.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Bin {
    /// Start time.
    pub t0: f64,
    /// End time.
    pub t1: f64,
    /// `int sum_i C_i (x) C_i dt` (unit mass).
    pub kinetic: Sym,
    /// `sum_coll r_ij (x) dp_i`.
    pub collisional: Sym,
    /// Number of collisions.
    pub collisions: u64,
    /// Energy lost to inelasticity: per collision, the peculiar kinetic energy that the shear
    /// work `-gamma (r (x) dp)_xy` does not account for.
    pub inelastic_loss: f64,
    /// Under a nonlinear drag law, the drag dissipation `int sum_i (f_D,i / tau) C_i^2 dt`,
    /// accumulated flight by flight; `None` under linear drag, where it is
    /// `(1/tau) tr(kinetic)` ([`Bin::dissipation`]).
    #[serde(default)]
    pub drag_loss: Option<f64>,
    /// Peculiar kinetic energy `sum C^2 / 2` at `t0`.
    pub energy_start: f64,
    /// Peculiar kinetic energy at `t1`.
    pub energy_end: f64,
}

impl Bin {
    /// Duration.
    pub fn duration(&self) -> f64 {
        self.t1 - self.t0
    }

    /// Drag dissipation: `(2/tau) int K dt = (1/tau) int sum C^2 dt` for linear drag, the
    /// accumulated [`Bin::drag_loss`] for a nonlinear one.
    pub fn dissipation(&self, flow: &Flow) -> f64 {
        self.drag_loss
            .unwrap_or_else(|| flow.drag_rate() * trace(&self.kinetic))
    }

    /// Shear work `-gamma V int P_xy dt` (unit mass).
    pub fn shear_work(&self, flow: &Flow) -> f64 {
        -flow.shear * (self.kinetic[XY] + self.collisional[XY])
    }

    /// Residual of the exact energy identity: `dK - (work - dissipation - losses)`.
    pub fn energy_residual(&self, flow: &Flow) -> f64 {
        (self.energy_end - self.energy_start)
            - (self.shear_work(flow) - self.dissipation(flow) - self.inelastic_loss)
    }
}

/// Accumulates flights and collisions into the current [`Bin`].
#[derive(Debug, Clone)]
pub struct Observer {
    flow: Flow,
    current: Bin,
}

impl Observer {
    /// Start the first bin at `t0` with kinetic energy `energy`.
    pub fn new(flow: Flow, t0: f64, energy: f64) -> Self {
        Observer {
            flow,
            current: Bin {
                t0,
                energy_start: energy,
                ..Bin::default()
            },
        }
    }

    /// Continue with `current` as the open bin (a restored snapshot's).
    pub fn resume(flow: Flow, current: Bin) -> Self {
        Observer { flow, current }
    }

    /// The open bin.
    pub fn current(&self) -> &Bin {
        &self.current
    }

    /// Record a free flight of duration `t` from peculiar velocity `c0`.
    #[inline]
    pub fn flight(&mut self, c0: &Vec3, t: f64) {
        if t > 0.0 {
            add(
                &mut self.current.kinetic,
                &flight_integral(&self.flow, c0, t),
                1.0,
            );
        }
    }

    /// Record flights under a nonlinear drag law (which the observer's flow does not know):
    /// their `int C (x) C dt`, summed, is `integral`, and their drag dissipated `drag_loss`.
    #[inline]
    pub fn nonlinear_flights(&mut self, integral: &Sym, drag_loss: f64) {
        add(&mut self.current.kinetic, integral, 1.0);
        *self.current.drag_loss.get_or_insert(0.0) += drag_loss;
    }

    /// Record the free flight of a whole system of duration `t` whose second moment
    /// `sum_i C_i (x) C_i` is `q` at its start (see [`flight_integral_of_moments`]).
    #[inline]
    pub fn flight_of_moments(&mut self, q: &Sym, t: f64) {
        if t > 0.0 {
            add(
                &mut self.current.kinetic,
                &flight_integral_of_moments(&self.flow, q, t),
                1.0,
            );
        }
    }

    /// Record a collision: separation `r_ij = r_i - r_j` at contact, momentum change `dp` of `i`,
    /// and the change of peculiar kinetic energy of the pair.
    #[inline]
    pub fn collision(&mut self, rij: &Vec3, dp: &Vec3, energy_change: f64) {
        let s = outer_sym(rij, dp);
        add(&mut self.current.collisional, &s, 1.0);
        self.current.collisions += 1;
        self.current.inelastic_loss += -energy_change - self.flow.shear * s[XY];
    }

    /// Close the current bin at `t1` (all flights must have been recorded up to `t1`) with kinetic
    /// energy `energy`, and open the next.
    pub fn close(&mut self, t1: f64, energy: f64) -> Bin {
        let mut done = self.current;
        done.t1 = t1;
        done.energy_end = energy;
        self.current = Bin {
            t0: t1,
            energy_start: energy,
            ..Bin::default()
        };
        done
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Midpoint-rule quadrature of C(u) (x) C(u) using the propagator itself.
    fn quadrature(flow: &Flow, c0: &Vec3, t: f64) -> Sym {
        let n = 200_000;
        let h = t / n as f64;
        let mut acc = [0.0; 6];
        for k in 0..n {
            let (_, c) = flow.advance(&Vec3::zeros(), c0, (k as f64 + 0.5) * h);
            add(&mut acc, &outer_sym(&c, &c), h);
        }
        acc
    }

    #[test]
    fn flight_integral_matches_quadrature() {
        let c0 = Vec3::new(1.3, -0.7, 0.4);
        for (drag, t) in [
            (Drag::Linear { tau: 2.0 }, 0.05),
            (Drag::Linear { tau: 2.0 }, 1.5),
            (Drag::Linear { tau: 0.3 }, 4.0),
            (Drag::None, 0.8),
        ] {
            let flow = Flow { shear: 1.7, drag };
            let exact = flight_integral(&flow, &c0, t);
            let num = quadrature(&flow, &c0, t);
            for (e, q) in exact.iter().zip(&num) {
                assert!(
                    (e - q).abs() < 1e-9 * (1.0 + q.abs()),
                    "{drag:?} {t}: {e} vs {q}"
                );
            }
        }
    }

    #[test]
    fn moments_propagate_like_the_velocities() {
        let cs = [Vec3::new(1.3, -0.7, 0.4), Vec3::new(-0.2, 2.1, -1.5)];
        let sum = |cs: &[Vec3]| {
            let mut q = [0.0; 6];
            for c in cs {
                add(&mut q, &outer_sym(c, c), 1.0);
            }
            q
        };
        let flow = Flow {
            shear: 1.7,
            drag: Drag::Linear { tau: 2.0 },
        };
        let k = flow.coefficients(0.9);
        let moved: Vec<Vec3> = cs.iter().map(|c| k.velocity(c)).collect();
        let direct = sum(&moved);
        let propagated = propagate_moments(&k, &sum(&cs));
        for (d, p) in direct.iter().zip(&propagated) {
            assert!((d - p).abs() < 1e-13 * (1.0 + d.abs()), "{d} vs {p}");
        }
    }

    #[test]
    fn straight_flights_take_the_series_bits_and_the_elementary_integrals() {
        for t in [1e-9, 0.37, 2.0, 1234.5] {
            let straight = moments(0.0, t);
            assert_eq!(straight, moments(f64::MIN_POSITIVE, t));
            let exact = [t, t * t / 2.0, t * t * t / 3.0];
            for (s, e) in straight.iter().zip(&exact) {
                assert!((s - e).abs() <= 4.0 * f64::EPSILON * e, "{s} vs {e}");
            }
        }
    }

    #[test]
    fn moment_series_and_closed_form_agree_at_the_switch() {
        let a = 1.0;
        let below = moments(a, J_SERIES_BELOW * (1.0 - 1e-12));
        let above = moments(a, J_SERIES_BELOW * (1.0 + 1e-12));
        for (b, c) in below.iter().zip(&above) {
            assert!((b - c).abs() < 1e-11 * c.abs(), "{b} {c}");
        }
    }
}

/// Measurement bins, tagged by phase.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Phased {
    /// Whether the bin lies in the warm-up.
    pub warmup: bool,
    /// The bin.
    pub bin: Bin,
}
