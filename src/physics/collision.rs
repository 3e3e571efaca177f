//! The hard-sphere collision rule in peculiar velocities (docs/physics.md §3), shared by MD and
//! DSMC.
//!
//! Equal masses, unit vector `k` from `i` to `j` at contact, full relative velocity
//! `g = v_i - v_j = C_i - C_j + gamma dy e_x` with `dy = y_i - y_j` (image included): the normal
//! component of `g` is reversed and scaled by the restitution coefficient `e`,
//! `C_i -= (1+e)/2 (g.k) k`, `C_j += (1+e)/2 (g.k) k`.

use crate::Vec3;

/// What a collision transferred: the momentum change of `i` (unit mass) and the approach speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impact {
    /// `dp_i = -(1+e)/2 (g.k) k`; `j` receives `-dp_i`.
    pub dp: Vec3,
    /// Normal approach speed `g.k` (> 0 for an approaching pair).
    pub approach: f64,
}

/// Apply the collision rule to `ci`, `cj` in place and return the impact.
///
/// The caller guarantees an approaching pair (`g.k > 0`); the rule itself is applied regardless.
#[inline]
pub fn collide(
    ci: &mut Vec3,
    cj: &mut Vec3,
    k: &Vec3,
    dy: f64,
    shear: f64,
    restitution: f64,
) -> Impact {
    let g = Vec3::new(ci.x - cj.x + shear * dy, ci.y - cj.y, ci.z - cj.z);
    let approach = g.dot(k);
    let dp = k * (-0.5 * (1.0 + restitution) * approach);
    *ci += dp;
    *cj -= dp;
    Impact { dp, approach }
}

/// Normal approach speed `g.k` without applying anything.
#[inline]
pub fn approach_speed(ci: &Vec3, cj: &Vec3, k: &Vec3, dy: f64, shear: f64) -> f64 {
    (ci.x - cj.x + shear * dy) * k.x + (ci.y - cj.y) * k.y + (ci.z - cj.z) * k.z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elastic_conserves_lab_momentum_and_energy() {
        let shear = 0.7;
        let (yi, yj) = (0.4, -1.1);
        let mut ci = Vec3::new(0.3, -1.2, 0.5);
        let mut cj = Vec3::new(-0.8, 0.9, 0.1);
        let k = Vec3::new(0.2, -0.9, 0.3).normalize();
        let lab = |c: &Vec3, y: f64| Vec3::new(c.x + shear * y, c.y, c.z);
        let (vi, vj) = (lab(&ci, yi), lab(&cj, yj));
        let imp = collide(&mut ci, &mut cj, &k, yi - yj, shear, 1.0);
        let (wi, wj) = (lab(&ci, yi), lab(&cj, yj));
        assert!((vi + vj - wi - wj).norm() < 1e-14);
        let e0 = vi.norm_squared() + vj.norm_squared();
        let e1 = wi.norm_squared() + wj.norm_squared();
        assert!((e0 - e1).abs() < 1e-13 * e0);
        // The normal relative velocity is reversed.
        assert!(((wi - wj).dot(&k) + imp.approach).abs() < 1e-13);
    }
}
