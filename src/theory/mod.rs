//! Moment theory of Tsao & Koch (1995), sections 3–6, to plot beside the simulations
//! (docs/physics.md §8) in both the printed and the re-derived form where they differ
//! (docs/physics.md §9).
//!
//! Everything is in paper units: length `a` (the radius), time `1/gamma`, mass the particle mass.
//! `T` is the granular temperature per unit mass (mean `C.C = 3T`), stresses are per unit mass
//! density (a dilute kinetic stress is `<C_i C_j>`), `St = gamma tau_v`, `phi` the volume
//! fraction.
//!
//! What lives where:
//! - [`balance`]: the steady second-moment balance (2.7), solved numerically for any collision
//!   model; the closed forms below are checked against it.
//! - [`ignited`]: variance-driven collisions with linear drag, (3.14)–(3.31).
//! - [`quenched`]: shear-induced collisions of particles moving with the gas, (4.6)–(4.21).
//! - [`composite`]: both together, the quartic (5.5)–(5.6), its roots and critical points
//!   (5.7)–(5.21).
//! - [`nonlinear`]: the ignited state with the drag law (6.2), (6.3)–(6.5e).
//! - [`hermite`]: the Grad (Hermite) distribution built from second moments, and its marginals.
//! - [`growth`]: the growth rate of a hot minority in the quenched state of an infinite system
//!   (docs/physics.md §13).
//! - [`quadrature`]: Gauss–Legendre rules and the sphere integrals of (4.6).
//! - [`poly`]: real polynomials and their positive roots, bracketed so none is skipped.
//! - [`table`]: the rows printed by `shearbox theory`.

pub mod balance;
pub mod composite;
pub mod growth;
pub mod hermite;
pub mod ignited;
pub mod nonlinear;
pub mod poly;
pub mod quadrature;
pub mod quenched;
pub mod table;

use std::f64::consts::PI;

/// Which coefficients to use where the printed paper and a re-derivation disagree
/// (docs/physics.md §9). Each affected function says which equation and which correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Coefficients {
    /// As printed in the paper, to reproduce its figures' lines.
    Published,
    /// Re-derived from the balance (2.7) and the collision integral (4.6).
    #[default]
    Rederived,
}

/// A failure of the theory functions: a parameter outside the theory's domain, a malformed
/// sweep, or (not the user's fault) a numeric solve that did not converge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TheoryError {
    /// A parameter outside the range where the formula means anything.
    #[error("{name} = {value} is out of range: it must be {allowed}")]
    OutOfRange {
        /// The parameter's name as the user knows it.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// The ignited state (3.20c) does not exist below `St = sqrt(171/7)` (3.31).
    #[error("St = {st} is below sqrt(171/7) = 4.9425, where the ignited state ceases to exist")]
    NotIgnited {
        /// The Stokes number asked for.
        st: f64,
    },
    /// A sweep that is not `VALUE`, `START:STOP:COUNT` or `START:STOP:logCOUNT`.
    #[error(
        "bad range {text:?}: {reason}; write VALUE, START:STOP:COUNT or START:STOP:logCOUNT, e.g. 5:50:46 or 1e-4:1e-1:log30"
    )]
    BadRange {
        /// The text as given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// An option given to a table that has no use for it.
    #[error("{option} does not apply to `theory {kind}`")]
    NotApplicable {
        /// The option, e.g. `--st`.
        option: &'static str,
        /// The table kind.
        kind: &'static str,
    },
    /// Newton's method on the second-moment balance did not converge.
    #[error(
        "the second-moment balance did not converge in {iterations} Newton steps (relative residual {residual:e})"
    )]
    NoConvergence {
        /// Newton steps taken.
        iterations: usize,
        /// The best relative residual reached.
        residual: f64,
    },
}

impl TheoryError {
    /// True when the user can fix it by changing the input (all but [`TheoryError::NoConvergence`]).
    pub fn is_user_error(&self) -> bool {
        !matches!(self, TheoryError::NoConvergence { .. })
    }
}

/// The second moment of a simple shear flow, per unit mass density: `P_ij = <C_i C_j>`
/// (paper units). `P_xz = P_yz = 0` by the flow's symmetry under `z -> -z`, so only four
/// components are kept.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stress {
    /// Flow direction normal stress.
    pub xx: f64,
    /// Gradient direction normal stress.
    pub yy: f64,
    /// Vorticity direction normal stress.
    pub zz: f64,
    /// Shear stress (negative in simple shear).
    pub xy: f64,
}

impl Stress {
    /// From `[xx, yy, zz, xy]`.
    pub fn from_array(v: [f64; 4]) -> Self {
        Stress {
            xx: v[0],
            yy: v[1],
            zz: v[2],
            xy: v[3],
        }
    }

    /// As `[xx, yy, zz, xy]`.
    pub fn to_array(self) -> [f64; 4] {
        [self.xx, self.yy, self.zz, self.xy]
    }

    /// Granular temperature `T = tr(P)/3`, which is also the pressure `p`.
    pub fn temperature(&self) -> f64 {
        (self.xx + self.yy + self.zz) / 3.0
    }

    /// First normal stress difference `N1 = (P_xx - P_yy)/p` (docs/physics.md §5).
    pub fn n1(&self) -> f64 {
        (self.xx - self.yy) / self.temperature()
    }

    /// Second normal stress difference `N2 = (P_yy - P_zz)/p` (docs/physics.md §5).
    pub fn n2(&self) -> f64 {
        (self.yy - self.zz) / self.temperature()
    }

    /// Particle viscosity over the dilute-gas value, `mu_p/mu_p* = -P_xy 48 phi / (5 sqrt(pi) sqrt(T))`
    /// (3.21b; docs/physics.md §5).
    pub fn viscosity_ratio(&self, phi: f64) -> f64 {
        -self.xy * 48.0 * phi / (5.0 * PI.sqrt() * self.temperature().sqrt())
    }

    /// The largest component magnitude, the scale of the tensor.
    pub fn max_abs(&self) -> f64 {
        self.to_array().iter().fold(0.0, |m, v| m.max(v.abs()))
    }
}

impl std::ops::Add for Stress {
    type Output = Stress;
    fn add(self, o: Stress) -> Stress {
        Stress {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            zz: self.zz + o.zz,
            xy: self.xy + o.xy,
        }
    }
}

impl std::ops::Sub for Stress {
    type Output = Stress;
    fn sub(self, o: Stress) -> Stress {
        self + o * -1.0
    }
}

impl std::ops::Mul<f64> for Stress {
    type Output = Stress;
    fn mul(self, s: f64) -> Stress {
        Stress {
            xx: self.xx * s,
            yy: self.yy * s,
            zz: self.zz * s,
            xy: self.xy * s,
        }
    }
}

/// Variance-driven collision frequency of the second moments,
/// `nu = 48 phi sqrt(T) / (5 sqrt(pi))` (3.14a; docs/physics.md §8), i.e. `omega^(2,2)` of (3.8) in
/// paper units.
pub fn collision_frequency(phi: f64, t: f64) -> f64 {
    48.0 * phi * t.sqrt() / (5.0 * PI.sqrt())
}

/// Reject a Stokes number that is not positive and finite.
pub(crate) fn check_st(st: f64) -> Result<(), TheoryError> {
    if st.is_finite() && st > 0.0 {
        Ok(())
    } else {
        Err(TheoryError::OutOfRange {
            name: "St",
            value: st,
            allowed: "positive and finite",
        })
    }
}

/// Reject a volume fraction outside `(0, 0.6)`.
pub(crate) fn check_phi(phi: f64) -> Result<(), TheoryError> {
    if phi > 0.0 && phi < 0.6 {
        Ok(())
    } else {
        Err(TheoryError::OutOfRange {
            name: "phi",
            value: phi,
            allowed: "between 0 and 0.6 (exclusive), the volume fractions a run takes",
        })
    }
}

/// The Stokes number at which the ignited moment theory is evaluated when the scenario's is
/// below its existence limit `sqrt(171/7) = 4.94` (docs/physics.md §8).
pub const ST_IGNITED_FLOOR: f64 = 5.0;

/// The temperature (in units of `(gamma a)^2`) that separates the two states at `(st, phi)`:
/// the geometric mean of the quenched asymptote's `T` ((4.11), re-derived) and the ignited
/// moment theory's `T` ((3.20c), at `max(st, ST_IGNITED_FLOOR)`). The two states are many
/// decades apart (at `St = 10`, `phi = 10^-3`: `T = 0.053` and `2.9e5`, threshold 123), and a
/// run that crosses it in either direction completes the jump within a few drag times, so the
/// passage time hardly depends on where between them the line is drawn.
pub fn threshold(st: f64, phi: f64) -> f64 {
    let q = quenched::stress(st, phi, Coefficients::Rederived).temperature();
    let i = ignited::state(st.max(ST_IGNITED_FLOOR), phi, Coefficients::Rederived)
        .map_or(f64::NAN, |s| s.t);
    (q * i).sqrt()
}

#[cfg(test)]
mod threshold_tests {
    use super::*;

    #[test]
    fn threshold_lies_between_the_states() {
        // The quenched (4.11) temperature at St = 10, phi = 10^-3 as figure 3's table prints it,
        // (0.15479 + 2.5869e-3 + 6.4672e-4) / 3, and the ignited one from docs/physics.md §8:
        // sqrt(T) = 5 sqrt(pi) St Theta / (144 phi) with Theta(10) = 0.87158.
        let ignited = (5.0 * std::f64::consts::PI.sqrt() * 10.0 * 0.87158 / 0.144).powi(2);
        let expected = (0.158_023_62 / 3.0 * ignited).sqrt();
        let t = threshold(10.0, 1e-3);
        assert!((t / expected - 1.0).abs() < 1e-4, "{t} against {expected}");
        // Across the protocol's range the line stays at least a decade from both states.
        for (st, phi) in [(4.0, 1e-3), (7.0, 1e-2), (20.0, 1e-4), (6.0, 3e-2)] {
            let q = quenched::stress(st, phi, Coefficients::Rederived).temperature();
            let i = ignited::state(st.max(ST_IGNITED_FLOOR), phi, Coefficients::Rederived)
                .unwrap()
                .t;
            let t = threshold(st, phi);
            assert!(
                t > 10.0 * q && 10.0 * t < i,
                "St = {st}, phi = {phi}: {q} < {t} < {i}"
            );
        }
    }
}
