//! Periodic box with Lees–Edwards (sliding brick) images in y (docs/physics.md §4).
//!
//! Owns the geometry of images: the box `[-L/2, L/2)^3` centred at the origin, the x offset
//! `delta(t) = gamma Ly t mod Lx` of the image layer above, the displacement of any image, the
//! minimum image of a separation and the wrapping of a particle that leaves the box. Peculiar
//! velocities are image-invariant (the image above moves `gamma Ly` faster in x, exactly the
//! gas-velocity difference), so only positions are shifted.

use crate::Vec3;

/// Box lengths and the shear rate that slides the y images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingBrick {
    /// Box lengths `(Lx, Ly, Lz)`.
    pub l: Vec3,
    /// Shear rate `gamma` (0: an ordinary periodic box).
    pub shear: f64,
}

impl SlidingBrick {
    /// A cube of side `side`.
    pub fn cube(side: f64, shear: f64) -> Self {
        SlidingBrick {
            l: Vec3::new(side, side, side),
            shear,
        }
    }

    /// Box volume.
    pub fn volume(&self) -> f64 {
        self.l.x * self.l.y * self.l.z
    }

    /// `delta(t)` in `[0, Lx)`: x shift of the image layer at `y + Ly` at time `t`.
    #[inline]
    pub fn offset(&self, t: f64) -> f64 {
        (self.shear * self.l.y * t).rem_euclid(self.l.x)
    }

    /// Displacement of image `n = (nx, ny, nz)` at time `t`.
    #[inline]
    pub fn image(&self, n: [i32; 3], t: f64) -> Vec3 {
        self.image_at_offset(n, self.offset(t))
    }

    /// Displacement of image `n` when the sliding offset is `delta` (see [`SlidingBrick::offset`]).
    #[inline]
    pub fn image_at_offset(&self, n: [i32; 3], delta: f64) -> Vec3 {
        let [nx, ny, nz] = n.map(f64::from);
        Vec3::new(ny * delta + nx * self.l.x, ny * self.l.y, nz * self.l.z)
    }

    /// The image `n` of `r_j` nearest to `r_i` at time `t`, with `r_i - r_j = d`: shift x by the
    /// sliding offset of the y image first, then wrap (docs/physics.md §11, DynamO's rule).
    #[inline]
    pub fn nearest_image(&self, d: &Vec3, t: f64) -> [i32; 3] {
        let ny = (d.y / self.l.y).round();
        let nz = (d.z / self.l.z).round();
        let nx = ((d.x - ny * self.offset(t)) / self.l.x).round();
        [nx as i32, ny as i32, nz as i32]
    }

    /// Move `r`, which has just left the box through face `(axis, dir)` at time `t`, to the
    /// image inside: the jump is forced in that direction, since a crossing located from the safe
    /// side may leave `r` a rounding error short of the face. x is then wrapped again, because the
    /// sliding offset of a y crossing moves it anywhere along the row.
    #[inline]
    pub fn cross(&self, r: &mut Vec3, axis: u8, dir: i8, t: f64) {
        let d = f64::from(dir);
        match axis {
            0 => r.x -= d * self.l.x,
            1 => {
                r.y -= d * self.l.y;
                r.x -= d * self.offset(t);
                r.x -= (r.x / self.l.x).round() * self.l.x;
            }
            _ => r.z -= d * self.l.z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_a_face_lands_on_the_image() {
        let b = SlidingBrick::cube(10.0, 1.3);
        let t = 2.7;
        // The image of an inside point, once across the face, comes back onto that point.
        for (axis, dir, n) in [
            (0u8, 1i8, [1, 0, 0]),
            (1, 1, [0, 1, 0]),
            (1, -1, [0, -1, 0]),
            (2, -1, [0, 0, -1]),
        ] {
            let inside = Vec3::new(1.0, -4.0, 3.0);
            let mut r = inside + b.image(n, t);
            b.cross(&mut r, axis, dir, t);
            assert!((r - inside).norm() < 1e-12, "{axis} {dir}: {r:?}");
        }
    }

    #[test]
    fn image_above_moves_with_the_shear() {
        let b = SlidingBrick::cube(10.0, 0.5);
        // One box-height up means gamma Ly faster in x: after dt the offset grew by gamma Ly dt.
        let dt = 0.3;
        let grown = b.offset(1.0 + dt) - b.offset(1.0);
        assert!((grown - 0.5 * 10.0 * dt).abs() < 1e-12);
    }
}
