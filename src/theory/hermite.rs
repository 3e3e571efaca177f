//! The velocity distribution the moment theory assumes: the Maxwellian times the first Hermite
//! (Grad) correction built from the second moments, and its one-dimensional marginals, to set
//! beside measured distributions (the paper's figure 14; docs/physics.md §8).
//!
//! With `T = <C.C>/3` and the traceless anisotropy `p_ij = <C_i C_j> - T delta_ij`,
//! ```text
//! f(C) = M_T(C) [1 + p_ij C_i C_j / (2 T^2)],   M_T the Maxwellian of temperature T,
//! ```
//! which has unit mass and exactly the second moments `<C_i C_j>` it was built from. Integrating
//! out two components (the cross terms vanish, the diagonal ones give `T`, and `p` is traceless)
//! gives the marginal along axis `a`:
//! ```text
//! f_a(c) = m_T(c) [1 + p_aa (c^2 - T) / (2 T^2)],   m_T the 1-D Gaussian of variance T,
//! ```
//! with variance `T + p_aa` and fourth moment `3 T^2 + 6 T p_aa`, so a flatness
//! `<c^4>/<c^2>^2 = (3 T^2 + 6 T p_aa) / (T + p_aa)^2`, and negative values where
//! `p_aa (c^2 - T) < -2 T^2` (a strongly anisotropic state).

use std::f64::consts::PI;

/// The Grad distribution of one second-moment tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grad {
    /// `T = <C.C>/3`.
    pub temperature: f64,
    /// The traceless anisotropy `p_ij = <C_i C_j> - T delta_ij`.
    pub anisotropy: [[f64; 3]; 3],
}

impl Grad {
    /// The distribution of the symmetric second moments `m[i][j] = <C_i C_j>`.
    pub fn from_moments(m: [[f64; 3]; 3]) -> Self {
        let t = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
        let mut p = m;
        for (i, row) in p.iter_mut().enumerate() {
            row[i] -= t;
        }
        Grad {
            temperature: t,
            anisotropy: p,
        }
    }

    /// The density at peculiar velocity `c`.
    pub fn density(&self, c: [f64; 3]) -> f64 {
        let t = self.temperature;
        let maxwell = (-(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) / (2.0 * t)).exp()
            / (2.0 * PI * t).powf(1.5);
        let mut q = 0.0;
        for (i, row) in self.anisotropy.iter().enumerate() {
            for (j, p) in row.iter().enumerate() {
                q += p * c[i] * c[j];
            }
        }
        maxwell * (1.0 + q / (2.0 * t * t))
    }

    /// The marginal density along axis `a` (0, 1, 2 for x, y, z) at `c`.
    pub fn marginal(&self, a: usize, c: f64) -> f64 {
        let t = self.temperature;
        let gauss = (-c * c / (2.0 * t)).exp() / (2.0 * PI * t).sqrt();
        gauss * (1.0 + self.anisotropy[a][a] * (c * c - t) / (2.0 * t * t))
    }

    /// The Maxwellian marginal of the same variance `<C_a^2>` along axis `a`, at `c`.
    pub fn maxwellian_marginal(&self, a: usize, c: f64) -> f64 {
        let v = self.temperature + self.anisotropy[a][a];
        (-c * c / (2.0 * v)).exp() / (2.0 * PI * v).sqrt()
    }

    /// The flatness `<C_a^4> / <C_a^2>^2` of the marginal along axis `a` (3 for a Gaussian).
    pub fn flatness(&self, a: usize) -> f64 {
        let (t, p) = (self.temperature, self.anisotropy[a][a]);
        (3.0 * t * t + 6.0 * t * p) / (t + p).powi(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::quadrature::gauss_legendre;

    /// An ignited-like state: strongly anisotropic, with a shear moment.
    fn state() -> [[f64; 3]; 3] {
        [[1.6, -0.45, 0.0], [-0.45, 0.8, 0.0], [0.0, 0.0, 0.6]]
    }

    /// Gauss–Legendre nodes on `[-l, l]`, split into `k` panels.
    fn nodes(l: f64, k: usize) -> Vec<(f64, f64)> {
        let rule = gauss_legendre(16);
        let h = 2.0 * l / k as f64;
        (0..k)
            .flat_map(|p| {
                let a = -l + p as f64 * h;
                rule.iter()
                    .map(move |&(x, w)| (a + 0.5 * h * (x + 1.0), 0.5 * h * w))
            })
            .collect()
    }

    #[test]
    fn the_density_has_unit_mass_and_the_moments_it_was_built_from() {
        let m = state();
        let g = Grad::from_moments(m);
        let q = nodes(14.0, 14);
        let mut mass = 0.0;
        let mut second = [[0.0; 3]; 3];
        for &(x, wx) in &q {
            for &(y, wy) in &q {
                for &(z, wz) in &q {
                    let f = g.density([x, y, z]) * wx * wy * wz;
                    mass += f;
                    let c = [x, y, z];
                    for i in 0..3 {
                        for j in 0..3 {
                            second[i][j] += f * c[i] * c[j];
                        }
                    }
                }
            }
        }
        assert!((mass - 1.0).abs() < 1e-10, "mass {mass}");
        for i in 0..3 {
            for j in 0..3 {
                assert!((second[i][j] - m[i][j]).abs() < 1e-10, "{i}{j}: {second:?}");
            }
        }
    }

    #[test]
    fn each_marginal_is_the_density_integrated_over_the_other_axes() {
        let g = Grad::from_moments(state());
        let q = nodes(14.0, 14);
        for a in 0..3 {
            for c in [-2.5, -0.7, 0.0, 1.1, 3.0] {
                let mut f = 0.0;
                for &(u, wu) in &q {
                    for &(v, wv) in &q {
                        let mut p = [u, v, u];
                        p[a] = c;
                        p[(a + 1) % 3] = u;
                        p[(a + 2) % 3] = v;
                        f += g.density(p) * wu * wv;
                    }
                }
                assert!((f - g.marginal(a, c)).abs() < 1e-12, "axis {a} at {c}");
            }
            // Its variance, flatness and the Maxwellian's variance, by quadrature.
            let moment = |k: i32, f: &dyn Fn(f64) -> f64| {
                q.iter().map(|&(c, w)| w * c.powi(k) * f(c)).sum::<f64>()
            };
            let var = moment(2, &|c| g.marginal(a, c));
            assert!((var - state()[a][a]).abs() < 1e-12);
            let flat = moment(4, &|c| g.marginal(a, c)) / (var * var);
            assert!((flat - g.flatness(a)).abs() < 1e-10, "{flat}");
            let mvar = moment(2, &|c| g.maxwellian_marginal(a, c));
            assert!((mvar - var).abs() < 1e-12);
            assert!((moment(0, &|c| g.marginal(a, c)) - 1.0).abs() < 1e-12);
        }
        // An isotropic state is the Maxwellian, flatness 3.
        let iso = Grad::from_moments([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]);
        assert_eq!(iso.flatness(0), 3.0);
    }
}
