//! Independent hard-sphere overlap auditor for the sheared periodic box.
//!
//! This module owns *checking*, never *simulating*: given a snapshot of sphere centres it
//! reports whether any sphere interpenetrates another sphere, or any periodic or
//! Lees–Edwards image of one (its own images included), by more than a tolerance. It
//! shares no code with the engine on purpose: the broad phase is a private uniform grid
//! written here, with a plain distance screen, and the narrow phase is parry's generic
//! [`query::contact()`] on two [`Ball`]s. A bug in the engine's cell list or collision
//! arithmetic therefore cannot hide itself by being repeated in the checker. This module is
//! meant to stay the crate's only user of parry.
//!
//! # Geometry
//!
//! The box has lengths `l` and is centred at the origin (primary coordinates in
//! `[-l/2, l/2)`). The image of a particle with integer label `n = [nx, ny, nz]` is displaced
//! by
//!
//! ```text
//! T(n) = (ny * offset + nx * l.x,  ny * l.y,  nz * l.z)
//! ```
//!
//! where `offset` is the current x displacement of the upper image layer (sliding brick
//! Lees–Edwards boundaries, shear gradient along y). Every `offset` is accepted; the
//! physical range is `0 <= offset < l.x`.
//!
//! # Contract
//!
//! * Overlap depth is an absolute length: `depth = 2 radius - |r_j + T(n) - r_i|`, in the
//!   units of the positions (not of the radius).
//! * A pair is reported iff `depth > tol`. `tol = 0` flags any interpenetration, a small
//!   positive `tol` forgives rounding at contact, and a negative `tol` flags gaps narrower
//!   than `-tol`. Decisions within a few ulps of the threshold are not guaranteed.
//! * Positions need not be wrapped into the primary box: every lattice image is considered,
//!   so a particle outside the box (say, drifted past a face between wraps) is audited as
//!   its periodic equivalent. Reported image labels refer to the positions exactly as
//!   given, so they must fit in `i32`.
//! * All functions panic on non-finite input, a non-positive radius or non-positive box
//!   lengths: an audit of a corrupt state must not pass silently.
//!
//! # Cost
//!
//! parry's `contact` on two balls dispatches through `dyn Shape` and computes a full
//! contact (points, normals, pose transforms), which is why it stays out of the engine's hot
//! loop. The test `timing_parry_vs_plain` (best of 30 passes over 10^4 pairs, opt-level 3,
//! shared 2-core machine) measured about 60 ns per pair for parry against about 2 ns for a
//! plain `|d|^2 < sigma^2` test. [`check_all`] visits O(N) candidate pairs for roughly
//! uniform densities, and screens them by distance so that parry sees only pairs within the
//! interaction range; at N = 10^4 and volume fraction 0.01 a whole audit executes about 1900
//! instructions per particle (callgrind), 3.1 times fewer than without the screen and the
//! runs of cells.

use std::ops::Range;

use crate::Vec3;
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::Ball;

/// Overlap deeper than this (in radii) stops an audited run and fails a replay's check.
pub const OVERLAP_TOLERANCE: f64 = 1e-9;

/// An interpenetration found by the auditor.
///
/// `image` is the label `n` of the image of particle `j` that overlaps particle `i`, i.e. the
/// offending centre is `r_j + T(n)` (see the module docs). `i == j` means a sphere overlaps
/// one of its own images, which happens only in a box too small for the spheres.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("overlap of particles {i} and {j} (image {image:?}) by {depth:.3e} (absolute length)")]
pub struct Overlap {
    /// First particle (the smaller index in [`check_all`] reports).
    pub i: usize,
    /// Second particle, whose image overlaps `i`.
    pub j: usize,
    /// Image label `[nx, ny, nz]` of `j`.
    pub image: [i32; 3],
    /// Overlap depth `2 radius - distance`, an absolute length in position units.
    pub depth: f64,
}

/// Signed overlap depth of two balls of radius `radius` centred at `ri` and `rj`:
/// `2 radius - |rj - ri|`, positive when they interpenetrate, negative (minus the gap)
/// when separated. No periodic images are considered.
///
/// Computed with parry: the `contact` query when the balls touch or overlap, the
/// `distance` query for the gap otherwise.
///
/// # Panics
///
/// If `radius` is not positive and finite or a coordinate is not finite.
pub fn pair_depth(ri: &Vec3, rj: &Vec3, radius: f64) -> f64 {
    assert!(
        radius.is_finite() && radius > 0.0,
        "radius must be positive and finite, got {radius}"
    );
    assert_finite(ri);
    assert_finite(rj);
    let ball = Ball::new(radius);
    let (pi, pj) = (pose(ri), pose(rj));
    match query::contact(&pi, &ball, &pj, &ball, 0.0).expect(BALLS_SUPPORTED) {
        Some(contact) => -contact.dist,
        None => {
            -query::distance(&pi, &ball, &pj, &ball)
                .expect(BALLS_SUPPORTED)
                .distance
        }
    }
}

/// Checks particles `i` and `j` against each other through every image that can
/// possibly overlap (any box size, any offset) and returns the deepest overlap beyond `tol`.
///
/// With `i == j` the identity image is skipped, so this checks a sphere against its own
/// periodic images (`ri` and `rj` should then be the same point).
///
/// # Panics
///
/// On invalid box, radius, tolerance or positions (see the module docs).
// The argument list is the audit interface itself: two particles and the full box state.
#[allow(clippy::too_many_arguments)]
pub fn check_pair(
    i: usize,
    j: usize,
    ri: &Vec3,
    rj: &Vec3,
    l: &Vec3,
    offset: f64,
    radius: f64,
    tol: f64,
) -> Result<(), Overlap> {
    assert_finite(ri);
    assert_finite(rj);
    let auditor = Auditor::new(l, offset, radius, tol);
    match auditor.pair(i, j, ri, rj) {
        Some(overlap) => Err(overlap),
        None => Ok(()),
    }
}

/// Audits a whole configuration: every pair of spheres through all their periodic and
/// sliding images, and every sphere against its own images. Returns the deepest overlap
/// beyond `tol` (pairs reported with `i <= j`), or `Ok(())` if there is none.
///
/// The broad phase bins positions in a private uniform grid whose cells are at least one
/// interaction range wide, so partners sit in neighbouring cells; rows adjacent through the
/// sliding y faces are looked up at `x -/+ offset`. A candidate pair whose nearest image
/// (computed from the wrapped positions) is farther than the range plus a rounding margin is
/// dropped before parry, which decides every other one. Expected cost is O(N) for roughly uniform
/// densities. Boxes shorter than the interaction range along some axis admit partners
/// beyond the neighbouring cells, and are audited over all pairs instead (O(N^2)).
///
/// # Panics
///
/// On invalid box, radius, tolerance or positions (see the module docs).
pub fn check_all(
    positions: &[Vec3],
    l: &Vec3,
    offset: f64,
    radius: f64,
    tol: f64,
) -> Result<(), Overlap> {
    positions.iter().for_each(assert_finite);
    let auditor = Auditor::new(l, offset, radius, tol);
    let Some(first) = positions.first() else {
        return Ok(());
    };
    if auditor.reach <= 0.0 {
        // Even coincident centres are only 2 radius deep, which tol already forgives.
        return Ok(());
    }

    let mut deepest = None;
    // The distance from a sphere to its own image T(n) does not depend on the sphere's
    // position, so particle 0 stands for all of them.
    keep_deeper(&mut deepest, auditor.pair(0, 0, first, first));

    if l.iter().any(|&len| len < auditor.reach) {
        for (i, ri) in positions.iter().enumerate() {
            for (j, rj) in positions.iter().enumerate().skip(i + 1) {
                keep_deeper(&mut deepest, auditor.pair(i, j, ri, rj));
            }
        }
    } else {
        let grid = Grid::new(positions, &auditor);
        let screen = grid.screen(&auditor);
        let mut runs = Vec::with_capacity(27);
        for (i, ri) in positions.iter().enumerate() {
            grid.neighbour_runs(i, &auditor, &mut runs);
            for run in &runs {
                for &j in grid.members[run.clone()].iter().filter(|&&j| j > i) {
                    if screen.is_some_and(|far| grid.nearest_squared(i, j, &auditor) > far) {
                        continue;
                    }
                    keep_deeper(&mut deepest, auditor.pair(i, j, ri, &positions[j]));
                }
            }
        }
    }
    deepest.map_or(Ok(()), Err)
}

const BALLS_SUPPORTED: &str = "parry supports ball-ball queries";

/// Relative widening of integer image ranges and of grid cells, so that floating-point
/// rounding in the broad phase can only add candidates for parry to reject, never drop one.
const SLACK: f64 = 1e-9;

/// Validated box state plus the derived quantities every pair check needs.
struct Auditor {
    l: Vec3,
    offset: f64,
    ball: Ball,
    tol: f64,
    /// Centre distance below which an overlap exceeds `tol`.
    reach: f64,
    /// parry only returns contacts closer than this; a negative `tol` asks about gaps.
    prediction: f64,
}

impl Auditor {
    fn new(l: &Vec3, offset: f64, radius: f64, tol: f64) -> Self {
        assert!(
            l.iter().all(|&len| len.is_finite() && len > 0.0),
            "box lengths must be positive and finite, got {l:?}"
        );
        assert!(offset.is_finite(), "offset must be finite, got {offset}");
        assert!(
            radius.is_finite() && radius > 0.0,
            "radius must be positive and finite, got {radius}"
        );
        assert!(tol.is_finite(), "tolerance must be finite, got {tol}");
        Self {
            l: *l,
            offset,
            ball: Ball::new(radius),
            tol,
            reach: 2.0 * radius - tol,
            prediction: (-tol).max(0.0),
        }
    }

    fn shift(&self, [nx, ny, nz]: [i32; 3]) -> Vec3 {
        let (nx, ny, nz) = (f64::from(nx), f64::from(ny), f64::from(nz));
        Vec3::new(
            ny * self.offset + nx * self.l.x,
            ny * self.l.y,
            nz * self.l.z,
        )
    }

    /// Deepest overlap beyond `tol` between `ri` and any image of `rj`. Images are
    /// enumerated per axis (y first, since the y image fixes the x shift), keeping only
    /// those whose coordinate separation is within reach; parry decides the rest.
    fn pair(&self, i: usize, j: usize, ri: &Vec3, rj: &Vec3) -> Option<Overlap> {
        let d = rj - ri;
        let pi = pose(ri);
        let mut deepest = None;
        for ny in image_range(d.y, self.l.y, self.reach) {
            let dx = d.x + f64::from(ny) * self.offset;
            for nx in image_range(dx, self.l.x, self.reach) {
                for nz in image_range(d.z, self.l.z, self.reach) {
                    let image = [nx, ny, nz];
                    if i == j && image == [0, 0, 0] {
                        continue;
                    }
                    let pj = pose(&(rj + self.shift(image)));
                    let contact = query::contact(&pi, &self.ball, &pj, &self.ball, self.prediction)
                        .expect(BALLS_SUPPORTED);
                    if let Some(contact) = contact.filter(|c| -c.dist > self.tol) {
                        let overlap = Overlap {
                            i,
                            j,
                            image,
                            depth: -contact.dist,
                        };
                        keep_deeper(&mut deepest, Some(overlap));
                    }
                }
            }
        }
        deepest
    }
}

/// Integers `n` with `|d + n * len| <= reach`, widened by [`SLACK`].
fn image_range(d: f64, len: f64, reach: f64) -> std::ops::RangeInclusive<i32> {
    let lo = ((-reach - d) / len - SLACK).ceil();
    let hi = ((reach - d) / len + SLACK).floor();
    // Saturating casts: labels beyond i32 cannot be reported anyway (see the module docs).
    (lo as i32)..=(hi as i32)
}

/// Replaces `deepest` by `found` if `found` is an overlap strictly deeper (ties keep the
/// first found, which keeps reports deterministic).
fn keep_deeper(deepest: &mut Option<Overlap>, found: Option<Overlap>) {
    if let Some(found) = found
        && deepest.as_ref().is_none_or(|d| found.depth > d.depth)
    {
        *deepest = Some(found);
    }
}

fn pose(r: &Vec3) -> Pose {
    Pose::from_translation(Vector::new(r.x, r.y, r.z))
}

fn assert_finite(r: &Vec3) {
    assert!(
        r.iter().all(|c| c.is_finite()),
        "positions must be finite, got {r:?}"
    );
}

/// Uniform grid over the primary box, in compressed-row form.
struct Grid {
    dims: [usize; 3],
    /// Particles of cell `c` are `members[start[c]..start[c + 1]]`.
    start: Vec<usize>,
    members: Vec<usize>,
    /// Cell coordinates of each particle's wrapped position.
    coords: Vec<[usize; 3]>,
    /// Each particle's wrapped position: its x locates the partner row across a sliding face,
    /// and all of it screens pairs.
    wrapped: Vec<Vec3>,
    /// Largest coordinate magnitude of the positions as given, which bounds the rounding of
    /// the wrapped ones.
    extent: f64,
}

impl Grid {
    /// Bins `positions`; requires every box length to be at least `auditor.reach`.
    fn new(positions: &[Vec3], auditor: &Auditor) -> Self {
        let l = auditor.l;
        let n = positions.len();
        // Cells at least one reach wide keep every partner within +-1 cell; cells no
        // smaller than the volume per particle keep memory O(N) in very dilute boxes.
        let width = (auditor.reach * (1.0 + SLACK)).max((l.product() / n as f64).cbrt());
        let dims = [0, 1, 2].map(|a| ((l[a] / width).floor() as usize).max(1));

        let wrapped: Vec<Vec3> = positions
            .iter()
            .map(|r| wrap_le(r, &l, auditor.offset))
            .collect();
        let coords: Vec<[usize; 3]> = wrapped
            .iter()
            .map(|p| [0, 1, 2].map(|a| bin(p[a], l[a], dims[a])))
            .collect();

        let cell_count = dims.iter().product::<usize>();
        let mut start = vec![0; cell_count + 1];
        for c in &coords {
            start[linear(dims, *c) + 1] += 1;
        }
        for c in 0..cell_count {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut members = vec![0; n];
        for (i, c) in coords.iter().enumerate() {
            let cell = linear(dims, *c);
            members[fill[cell]] = i;
            fill[cell] += 1;
        }
        let extent = positions.iter().map(|r| r.amax()).fold(0.0, f64::max);
        Self {
            dims,
            start,
            members,
            coords,
            wrapped,
            extent,
        }
    }

    /// The squared centre distance beyond which a pair cannot be within reach through any
    /// image, as [`Grid::nearest_squared`] computes it: reach plus a margin far above the
    /// rounding of wrapping. `None` when an axis is shorter than two such distances, so that
    /// more than one image of a pair may be within reach and every candidate goes to parry.
    fn screen(&self, auditor: &Auditor) -> Option<f64> {
        let scale = auditor.reach + auditor.l.amax() + auditor.offset.abs() + self.extent;
        let far = auditor.reach * (1.0 + SLACK) + SLACK * scale;
        auditor
            .l
            .iter()
            .all(|&len| len >= 2.0 * far)
            .then_some(far * far)
    }

    /// Squared distance of `i` and the nearest image of `j`, from the wrapped positions: the
    /// nearest y image first, since it shifts x by the offset, then the nearest in x and z.
    /// When every box length is at least two reaches, a pair within reach is so only through
    /// this image.
    fn nearest_squared(&self, i: usize, j: usize, auditor: &Auditor) -> f64 {
        let l = auditor.l;
        let mut d = self.wrapped[j] - self.wrapped[i];
        // Wrapped coordinates differ by less than a box length.
        if d.y > 0.5 * l.y {
            d.y -= l.y;
            d.x -= auditor.offset;
        } else if d.y < -0.5 * l.y {
            d.y += l.y;
            d.x += auditor.offset;
        }
        // The offset moves x by up to a box length more; any other offset takes the general way.
        let half = 0.5 * l.x;
        if d.x.abs() > half {
            d.x -= if d.x.abs() <= 3.0 * half {
                l.x.copysign(d.x)
            } else {
                l.x * (d.x / l.x).round()
            };
        }
        if d.z > 0.5 * l.z {
            d.z -= l.z;
        } else if d.z < -0.5 * l.z {
            d.z += l.z;
        }
        d.norm_squared()
    }

    /// Fills `runs` with ranges of `members` that hold, each once, every particle of the cells
    /// that can hold a partner of particle `i`: the 3 x 3 columns along z around its cell
    /// (across a sliding face, around `x -/+ offset`), three cells of each.
    fn neighbour_runs(&self, i: usize, auditor: &Auditor, runs: &mut Vec<Range<usize>>) {
        let [nx, ny, nz] = self.dims.map(|d| d as isize);
        let [cx, cy, cz] = self.coords[i].map(|c| c as isize);
        // Three or more cells along every axis make the 27 cells distinct; with fewer, some are
        // reached several ways.
        let distinct = self.dims.iter().all(|&d| d >= 3);
        let mut seen = [0; 27];
        let mut count = 0;
        runs.clear();
        for dy in -1..=1 {
            let row = cy + dy;
            // A partner across the top face is an upper image, displaced by +offset, so it
            // is found at x - offset in the primary box; across the bottom face, at x + offset.
            let (row, x_shift) = if row >= ny {
                (row - ny, Some(-auditor.offset))
            } else if row < 0 {
                (row + ny, Some(auditor.offset))
            } else {
                (row, None)
            };
            let centre_x = match x_shift {
                None => cx,
                Some(shift) => {
                    let x = wrap(self.wrapped[i].x + shift, auditor.l.x);
                    bin(x, auditor.l.x, self.dims[0]) as isize
                }
            };
            for dx in -1..=1 {
                let x = (centre_x + dx).rem_euclid(nx) as usize;
                let column = linear(self.dims, [x, row as usize, 0]);
                if distinct && cz >= 1 && cz + 1 < nz {
                    // A column's cells are consecutive, and so are their members.
                    let first = column + cz as usize - 1;
                    runs.push(self.start[first]..self.start[first + 3]);
                    continue;
                }
                for dz in -1..=1 {
                    let cell = column + (cz + dz).rem_euclid(nz) as usize;
                    if distinct || !seen[..count].contains(&cell) {
                        seen[count] = cell;
                        count += 1;
                        runs.push(self.start[cell]..self.start[cell + 1]);
                    }
                }
            }
        }
    }
}

fn linear(dims: [usize; 3], [x, y, z]: [usize; 3]) -> usize {
    (x * dims[1] + y) * dims[2] + z
}

/// Cell index of a wrapped coordinate; clamped because wrapping can round onto `len / 2`.
fn bin(x: f64, len: f64, dims: usize) -> usize {
    // Truncation is the floor of what the clamp keeps.
    let t = (x / len + 0.5) * dims as f64;
    (t.max(0.0) as usize).min(dims - 1)
}

/// `x.floor()` without the library call it is on x86-64 without SSE4.1 (the broad phase takes
/// several per particle): truncation, corrected below negative non-integers, is exact where
/// `|x| < 2^52`; beyond, every float is an integer.
fn floor(x: f64) -> f64 {
    if x.abs() < 4.5e15 {
        let t = x as i64 as f64;
        if t > x { t - 1.0 } else { t }
    } else {
        x.floor()
    }
}

/// Periodic wrap into `[-len/2, len/2)`; in-range values are returned unchanged.
fn wrap(x: f64, len: f64) -> f64 {
    x - len * floor(x / len + 0.5)
}

/// The primary-box equivalent of `r`: wrapping across the y faces must carry the
/// Lees–Edwards x displacement along, otherwise the binned point is not an image of `r`.
fn wrap_le(r: &Vec3, l: &Vec3, offset: f64) -> Vec3 {
    let ky = floor(r.y / l.y + 0.5);
    Vec3::new(wrap(r.x - ky * offset, l.x), r.y - ky * l.y, wrap(r.z, l.z))
}

#[cfg(test)]
mod tests;
