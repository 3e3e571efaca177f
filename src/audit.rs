//! Independent hard-sphere overlap auditor for the sheared periodic box.
//!
//! This module owns *checking*, never *simulating*: given a snapshot of sphere centres it
//! reports whether any sphere interpenetrates another sphere, or any periodic or
//! Lees–Edwards image of one (its own images included), by more than a tolerance. It
//! shares no code with the engine on purpose: the broad phase is a private uniform grid
//! written here, and the narrow phase is parry's generic [`query::contact`] on two
//! [`Ball`]s. A bug in the engine's cell list or collision arithmetic therefore cannot
//! hide itself by being repeated in the checker. This module is meant to stay the crate's
//! only user of parry.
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
//! uniform densities; a whole audit took about 1.5 to 3 us per particle at volume
//! fractions 0.05 to 0.2 (5000 and 20000 spheres).

use crate::Vec3;
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::Ball;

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
/// sliding y faces are looked up at `x -/+ offset`. Expected cost is O(N) for roughly uniform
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
        let mut cells = Vec::with_capacity(27);
        for (i, ri) in positions.iter().enumerate() {
            grid.neighbour_cells(i, &auditor, &mut cells);
            for &cell in &cells {
                for &j in grid.members(cell).iter().filter(|&&j| j > i) {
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
    if let Some(found) = found {
        if deepest.as_ref().is_none_or(|d| found.depth > d.depth) {
            *deepest = Some(found);
        }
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
    /// Wrapped x of each particle, needed to locate the partner row across a sliding face.
    wrapped_x: Vec<f64>,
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
        Self {
            dims,
            start,
            members,
            coords,
            wrapped_x: wrapped.iter().map(|p| p.x).collect(),
        }
    }

    fn members(&self, cell: usize) -> &[usize] {
        &self.members[self.start[cell]..self.start[cell + 1]]
    }

    /// Fills `cells` with the distinct cells that can hold a partner of particle `i`.
    fn neighbour_cells(&self, i: usize, auditor: &Auditor, cells: &mut Vec<usize>) {
        let [nx, ny, nz] = self.dims.map(|d| d as isize);
        let [cx, cy, cz] = self.coords[i].map(|c| c as isize);
        cells.clear();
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
                    let x = wrap(self.wrapped_x[i] + shift, auditor.l.x);
                    bin(x, auditor.l.x, self.dims[0]) as isize
                }
            };
            for dx in -1..=1 {
                for dz in -1..=1 {
                    let c = [
                        (centre_x + dx).rem_euclid(nx) as usize,
                        row as usize,
                        (cz + dz).rem_euclid(nz) as usize,
                    ];
                    let cell = linear(self.dims, c);
                    // Boxes only one or two cells across reach the same cell several ways.
                    if !cells.contains(&cell) {
                        cells.push(cell);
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
    let t = ((x / len + 0.5) * dims as f64).floor();
    (t.max(0.0) as usize).min(dims - 1)
}

/// Periodic wrap into `[-len/2, len/2)`; in-range values are returned unchanged.
fn wrap(x: f64, len: f64) -> f64 {
    x - len * (x / len + 0.5).floor()
}

/// The primary-box equivalent of `r`: wrapping across the y faces must carry the
/// Lees–Edwards x displacement along, otherwise the binned point is not an image of `r`.
fn wrap_le(r: &Vec3, l: &Vec3, offset: f64) -> Vec3 {
    let ky = (r.y / l.y + 0.5).floor();
    Vec3::new(wrap(r.x - ky * offset, l.x), r.y - ky * l.y, wrap(r.z, l.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use std::time::Instant;

    /// Unit diameter throughout, so depths and tolerances read in diameters.
    const R: f64 = 0.5;
    const SIGMA: f64 = 2.0 * R;

    fn rng(seed: u64) -> Xoshiro256PlusPlus {
        Xoshiro256PlusPlus::seed_from_u64(seed)
    }

    /// T(n) written out again from the specification, independently of `Auditor::shift`.
    fn image_shift(l: &Vec3, offset: f64, n: [i32; 3]) -> Vec3 {
        let [nx, ny, nz] = n.map(f64::from);
        Vec3::new(ny * offset + nx * l.x, ny * l.y, nz * l.z)
    }

    /// Primary-box position `p` and label `n` with `r = p + T(n)`.
    fn le_reduce(r: &Vec3, l: &Vec3, offset: f64) -> (Vec3, [i32; 3]) {
        let ky = (r.y / l.y + 0.5).floor();
        let x = r.x - ky * offset;
        let kx = (x / l.x + 0.5).floor();
        let kz = (r.z / l.z + 0.5).floor();
        let p = Vec3::new(x - kx * l.x, r.y - ky * l.y, r.z - kz * l.z);
        (p, [kx as i32, ky as i32, kz as i32])
    }

    fn random_in_box(rng: &mut Xoshiro256PlusPlus, l: &Vec3) -> Vec3 {
        Vec3::from_fn(|a, _| (rng.random::<f64>() - 0.5) * l[a])
    }

    fn random_unit(rng: &mut Xoshiro256PlusPlus) -> Vec3 {
        loop {
            let v = Vec3::from_fn(|_, _| 2.0 * rng.random::<f64>() - 1.0);
            let n2 = v.norm_squared();
            if n2 > 1e-6 && n2 <= 1.0 {
                return v / n2.sqrt();
            }
        }
    }

    /// Box holding `n` unit spheres at volume fraction `phi`, with random aspect ratios.
    fn random_box(rng: &mut Xoshiro256PlusPlus, n: usize, phi: f64) -> Vec3 {
        let volume = n as f64 * std::f64::consts::PI / 6.0 / phi;
        let aspect = Vec3::from_fn(|_, _| rng.random_range(0.6..1.6));
        aspect * (volume / aspect.product()).cbrt()
    }

    /// Overlaps between `ri` and every image of `rj` by exhaustive search over a generous
    /// block of images, with the plain test |d|^2 < reach^2.
    #[allow(clippy::too_many_arguments)]
    fn brute_force_pair(
        (i, j): (usize, usize),
        ri: &Vec3,
        rj: &Vec3,
        l: &Vec3,
        offset: f64,
        radius: f64,
        tol: f64,
        found: &mut Vec<Overlap>,
    ) {
        let reach = 2.0 * radius - tol;
        let ky = (reach / l.y).ceil() as i32 + 1;
        let kz = (reach / l.z).ceil() as i32 + 1;
        // |ny * offset| can reach ky * l.x, hence the wider x block.
        let kx = (reach / l.x).ceil() as i32 + ky + 2;
        for nx in -kx..=kx {
            for ny in -ky..=ky {
                for nz in -kz..=kz {
                    let image = [nx, ny, nz];
                    if i == j && image == [0, 0, 0] {
                        continue;
                    }
                    let d = rj + image_shift(l, offset, image) - ri;
                    if d.norm_squared() < reach * reach {
                        found.push(Overlap {
                            i,
                            j,
                            image,
                            depth: 2.0 * radius - d.norm(),
                        });
                    }
                }
            }
        }
    }

    /// Every overlap of the configuration, self-images included, over all pairs.
    fn brute_force_all(
        positions: &[Vec3],
        l: &Vec3,
        offset: f64,
        radius: f64,
        tol: f64,
    ) -> Vec<Overlap> {
        let mut found = Vec::new();
        for (i, ri) in positions.iter().enumerate() {
            for (j, rj) in positions.iter().enumerate().skip(i) {
                brute_force_pair((i, j), ri, rj, l, offset, radius, tol, &mut found);
            }
        }
        found
    }

    fn brute_force(
        positions: &[Vec3],
        l: &Vec3,
        offset: f64,
        radius: f64,
        tol: f64,
    ) -> Option<Overlap> {
        brute_force_all(positions, l, offset, radius, tol)
            .into_iter()
            .reduce(|a, b| if b.depth > a.depth { b } else { a })
    }

    fn assert_agree(audit: Result<(), Overlap>, oracle: Option<Overlap>, context: &str) {
        match (audit, oracle) {
            (Ok(()), None) => {}
            (Err(a), Some(o)) => {
                assert_eq!((a.i, a.j), (o.i, o.j), "{context}: pair differs");
                assert!(
                    (a.depth - o.depth).abs() < 1e-9,
                    "{context}: depth {} vs brute force {}",
                    a.depth,
                    o.depth
                );
                // A sphere overlaps its own images +-n equally deeply; either label is right.
                if a.i != a.j {
                    assert_eq!(a.image, o.image, "{context}: image differs");
                }
            }
            (a, o) => panic!("{context}: auditor {a:?} vs brute force {o:?}"),
        }
    }

    /// Random sequential addition of non-overlapping unit spheres, checked through all images.
    fn random_packing(rng: &mut Xoshiro256PlusPlus, n: usize, l: &Vec3, offset: f64) -> Vec<Vec3> {
        let mut positions: Vec<Vec3> = Vec::with_capacity(n);
        let mut found = Vec::new();
        while positions.len() < n {
            let candidate = random_in_box(rng, l);
            // The candidate has no index yet; usize::MAX cannot alias a placed particle.
            for (j, rj) in positions.iter().enumerate() {
                brute_force_pair(
                    (usize::MAX, j),
                    &candidate,
                    rj,
                    l,
                    offset,
                    R,
                    0.0,
                    &mut found,
                );
            }
            if found.is_empty() {
                positions.push(candidate);
            }
            found.clear();
        }
        positions
    }

    proptest! {
        #[test]
        fn pair_depth_matches_closed_form(
            a in prop::array::uniform3(-5.0..5.0f64),
            b in prop::array::uniform3(-5.0..5.0f64),
            radius in 0.05..3.0f64,
        ) {
            let (ri, rj) = (Vec3::from(a), Vec3::from(b));
            let exact = 2.0 * radius - (rj - ri).norm();
            prop_assert!((pair_depth(&ri, &rj, radius) - exact).abs() < 1e-12);
        }
    }

    #[test]
    fn pair_depth_special_cases() {
        let o = Vec3::zeros();
        assert_eq!(pair_depth(&o, &o, 0.7), 1.4);
        assert!(pair_depth(&o, &Vec3::new(1.0, 0.0, 0.0), 0.5).abs() < 1e-15);
        assert!((pair_depth(&o, &Vec3::new(0.0, 3.0, 4.0), 1.0) + 3.0).abs() < 1e-12);
    }

    #[test]
    fn random_configurations_match_brute_force() {
        let mut rng = rng(1);
        for case in 0..24 {
            let n = rng.random_range(50..=300);
            let phi = rng.random_range(0.01..0.3);
            let l = random_box(&mut rng, n, phi);
            let offset = rng.random::<f64>() * l.x;
            let tol = [0.0, 0.05, -0.03][case % 3];
            let positions: Vec<Vec3> = (0..n).map(|_| random_in_box(&mut rng, &l)).collect();
            let context = format!("case {case}: n {n} phi {phi:.3} l {l:?} offset {offset:.3}");
            let audit = check_all(&positions, &l, offset, R, tol);
            assert_agree(
                audit.clone(),
                brute_force(&positions, &l, offset, R, tol),
                &context,
            );
            // Moving particles by lattice vectors changes nothing but the image labels.
            let unwrapped: Vec<Vec3> = positions
                .iter()
                .map(|r| r + image_shift(&l, offset, [0; 3].map(|_| rng.random_range(-2..=2))))
                .collect();
            match (check_all(&unwrapped, &l, offset, R, tol), audit) {
                (Ok(()), Ok(())) => {}
                (Err(m), Err(a)) => assert!(
                    (m.i, m.j) == (a.i, a.j) && (m.depth - a.depth).abs() < 1e-9,
                    "{context}, unwrapped: {m:?} vs {a:?}"
                ),
                other => panic!("{context}, unwrapped: {other:?}"),
            }
        }
    }

    #[derive(Clone, Copy, Debug)]
    enum Face {
        X,
        Z,
        SlidingTop,
        SlidingBottom,
        /// Across the top sliding face and the z face at once.
        Corner,
    }

    impl Face {
        fn crossed_by(self, [nx, ny, nz]: [i32; 3]) -> bool {
            match self {
                Face::X => nx != 0 && ny == 0 && nz == 0,
                Face::Z => nx == 0 && ny == 0 && nz != 0,
                // The offset may push the image through an x face as well; that is fine.
                Face::SlidingTop => ny == 1 && nz == 0,
                Face::SlidingBottom => ny == -1 && nz == 0,
                Face::Corner => ny == 1 && nz != 0,
            }
        }

        fn near(self, r: &mut Vec3, l: &Vec3, depth_into_box: f64) {
            match self {
                Face::X => r.x = 0.5 * l.x - depth_into_box,
                Face::Z => r.z = -0.5 * l.z + depth_into_box,
                Face::SlidingTop => r.y = 0.5 * l.y - depth_into_box,
                Face::SlidingBottom => r.y = -0.5 * l.y + depth_into_box,
                Face::Corner => {
                    r.y = 0.5 * l.y - depth_into_box;
                    r.z = 0.5 * l.z - depth_into_box;
                }
            }
        }
    }

    /// Moves particles `a` and `b` of a packing so that `b`'s image `n` overlaps `a` by
    /// `depth` across `face`, and nothing else overlaps. Returns the label `n`.
    /// With `ignore_offset`, `b` is placed where an offset-blind box would put it instead.
    #[allow(clippy::too_many_arguments)]
    fn plant(
        rng: &mut Xoshiro256PlusPlus,
        positions: &mut [Vec3],
        (a, b): (usize, usize),
        l: &Vec3,
        offset: f64,
        face: Face,
        depth: f64,
        ignore_offset: bool,
    ) -> [i32; 3] {
        let original = (positions[a], positions[b]);
        loop {
            let mut ra = random_in_box(rng, l);
            face.near(&mut ra, l, rng.random::<f64>() * 0.45);
            let target = ra + random_unit(rng) * (SIGMA - depth);
            let (rb, n) = le_reduce(&target, l, if ignore_offset { 0.0 } else { offset });
            if !face.crossed_by(n) {
                continue;
            }
            positions[a] = ra;
            positions[b] = rb;
            // The rest of the packing is overlap-free, so only pairs with a or b can overlap.
            let mut overlaps = Vec::new();
            for (k, rk) in positions.iter().enumerate() {
                brute_force_pair((a, k), &ra, rk, l, offset, R, 0.0, &mut overlaps);
                if k != a {
                    brute_force_pair((b, k), &rb, rk, l, offset, R, 0.0, &mut overlaps);
                }
            }
            let only_planted = if ignore_offset {
                overlaps.is_empty()
            } else {
                overlaps.len() == 1 && (overlaps[0].i, overlaps[0].j) == (a, b)
            };
            if only_planted {
                return n;
            }
            (positions[a], positions[b]) = original;
        }
    }

    #[test]
    fn planted_overlaps_across_every_face_are_found() {
        let mut rng = rng(2);
        let faces = [
            Face::X,
            Face::Z,
            Face::SlidingTop,
            Face::SlidingBottom,
            Face::Corner,
        ];
        for case in 0..20 {
            let n = rng.random_range(50..=200);
            let phi = rng.random_range(0.05..0.2);
            let l = random_box(&mut rng, n, phi);
            let offset = rng.random::<f64>() * l.x;
            let mut positions = random_packing(&mut rng, n, &l, offset);
            assert_eq!(check_all(&positions, &l, offset, R, 0.0), Ok(()));

            let face = faces[case % faces.len()];
            let a = rng.random_range(0..n);
            let b = (a + rng.random_range(1..n)) % n;
            let depth = rng.random_range(0.05..0.5);
            let n_ab = plant(
                &mut rng,
                &mut positions,
                (a, b),
                &l,
                offset,
                face,
                depth,
                false,
            );
            let expected = if a < b {
                Overlap {
                    i: a,
                    j: b,
                    image: n_ab,
                    depth,
                }
            } else {
                Overlap {
                    i: b,
                    j: a,
                    image: n_ab.map(|k| -k),
                    depth,
                }
            };
            let context = format!("case {case} {face:?}: l {l:?} offset {offset:.3}");

            let found = check_all(&positions, &l, offset, R, 0.0).expect_err(&context);
            assert_eq!(
                (found.i, found.j, found.image),
                (expected.i, expected.j, expected.image)
            );
            assert!((found.depth - depth).abs() < 1e-9, "{context}: {found:?}");
            let (pi, pj) = (&positions[expected.i], &positions[expected.j]);
            let pair = check_pair(expected.i, expected.j, pi, pj, &l, offset, R, 0.0);
            assert_eq!(pair, Err(found.clone()), "{context}");
            // Forgiving more than the depth must accept the configuration again.
            assert_eq!(check_all(&positions, &l, offset, R, depth + 1e-6), Ok(()));
            assert_agree(
                Err(found),
                brute_force(&positions, &l, offset, R, 0.0),
                &context,
            );
        }
    }

    #[test]
    fn offset_blind_image_is_not_an_overlap() {
        let mut rng = rng(3);
        for case in 0..10 {
            let n = 120;
            let l = random_box(&mut rng, n, 0.1);
            // Far enough from 0 and l.x that the true sliding image is out of reach.
            let offset = rng.random_range(0.3..0.7) * l.x;
            let mut positions = random_packing(&mut rng, n, &l, offset);
            let face = [Face::SlidingTop, Face::SlidingBottom][case % 2];
            plant(
                &mut rng,
                &mut positions,
                (7, 42),
                &l,
                offset,
                face,
                0.3,
                true,
            );
            // The test has teeth: an auditor ignoring the offset would flag this pair.
            let blind = brute_force_all(&positions, &l, 0.0, R, 0.0);
            assert!(blind.iter().any(|o| (o.i, o.j) == (7, 42)));
            assert_eq!(
                check_all(&positions, &l, offset, R, 0.0),
                Ok(()),
                "case {case}"
            );
        }
    }

    fn fcc(cells: usize, a: f64) -> (Vec<Vec3>, Vec3) {
        let basis = [
            [0.0, 0.0, 0.0],
            [0.0, 0.5, 0.5],
            [0.5, 0.0, 0.5],
            [0.5, 0.5, 0.0],
        ];
        let side = cells as f64 * a;
        let mut positions = Vec::new();
        for i in 0..cells {
            for j in 0..cells {
                for k in 0..cells {
                    for b in basis {
                        let cell = Vec3::new(i as f64 + b[0], j as f64 + b[1], k as f64 + b[2]);
                        positions.push(cell * a - Vec3::repeat(0.5 * side));
                    }
                }
            }
        }
        (positions, Vec3::repeat(side))
    }

    #[test]
    fn close_packed_lattice_passes_only_with_a_commensurate_offset() {
        // Nearest neighbours at exactly one diameter: the densest packing there is.
        let a = SIGMA * std::f64::consts::SQRT_2;
        let (positions, l) = fcc(5, a);
        let tol = 1e-9;
        for k in 0..5 {
            let offset = k as f64 * a;
            assert_eq!(check_all(&positions, &l, offset, R, tol), Ok(()), "k {k}");
        }
        // Half a cell of slip stacks the layers across the sliding face on top of each other.
        let found = check_all(&positions, &l, 0.5 * a, R, tol).unwrap_err();
        assert_eq!(found.image[1].abs(), 1, "{found:?}");
        assert!((found.depth - (SIGMA - 0.5 * a)).abs() < 1e-9, "{found:?}");
    }

    #[test]
    fn simple_cubic_lattice_passes_for_any_offset() {
        let spacing = SIGMA * (1.0 + 1e-9);
        let dims = [7, 6, 8];
        let l = Vec3::new(7.0, 6.0, 8.0) * spacing;
        let positions: Vec<Vec3> = (0..dims[0])
            .flat_map(|i| (0..dims[1]).flat_map(move |j| (0..dims[2]).map(move |k| [i, j, k])))
            .map(|c| Vec3::from(c.map(|v| v as f64)) * spacing - l / 2.0)
            .collect();
        let mut rng = rng(4);
        for _ in 0..10 {
            let offset = rng.random::<f64>() * l.x;
            assert_eq!(check_all(&positions, &l, offset, R, 0.0), Ok(()));
        }
        // The spacing exceeds the diameter by 1e-9, so forgiving less than nothing fails.
        let found = check_all(&positions, &l, 0.0, R, -2e-9).unwrap_err();
        assert!((found.depth + 1e-9).abs() < 1e-12, "{found:?}");
    }

    #[test]
    fn box_thinner_than_a_diameter_matches_brute_force() {
        let mut rng = rng(5);
        let l = Vec3::new(6.0, 0.8, 6.0);
        for case in 0..10 {
            // Offsets near 0 or l.x would make every sphere overlap its own sliding image.
            let offset = rng.random_range(1.0..5.0);
            let positions: Vec<Vec3> = (0..40).map(|_| random_in_box(&mut rng, &l)).collect();
            assert_agree(
                check_all(&positions, &l, offset, R, 0.0),
                brute_force(&positions, &l, offset, R, 0.0),
                &format!("case {case}"),
            );
        }
    }

    #[test]
    fn sphere_overlaps_its_own_image_in_a_tiny_box() {
        let l = Vec3::new(3.0, 3.0, 0.9);
        let found = check_all(&[Vec3::new(0.3, -1.0, 0.2)], &l, 1.2, R, 0.0).unwrap_err();
        assert_eq!((found.i, found.j), (0, 0));
        assert_eq!(found.image[..2], [0, 0]);
        assert_eq!(found.image[2].abs(), 1);
        assert!((found.depth - 0.1).abs() < 1e-12);
        assert_eq!(
            check_all(&[Vec3::zeros()], &Vec3::repeat(1.1), 0.3, R, 0.0),
            Ok(())
        );
    }

    #[test]
    fn unwrapped_positions_are_audited_as_their_images() {
        let l = Vec3::new(5.0, 4.0, 6.0);
        let offset = 1.7;
        let a = Vec3::new(0.2, 1.8, 0.1);
        let b = Vec3::new(0.2 - offset, -1.6, 0.1); // upper image sits 0.6 above a
        let shifted = b + image_shift(&l, offset, [2, -3, 1]);
        let found = check_all(&[a, shifted], &l, offset, R, 0.0).unwrap_err();
        assert!((found.depth - 0.4).abs() < 1e-12, "{found:?}");
        assert_eq!(found.image, [-2, 4, -1]);
    }

    /// Best of several passes over `pairs`, in ns per pair (a busy machine inflates the
    /// best pass least), and the number of pairs `hit` accepts.
    fn best_ns_per_pair(
        pairs: &[(Vec3, Vec3)],
        hit: impl Fn(&Vec3, &Vec3) -> bool,
    ) -> (f64, usize) {
        let mut best = f64::INFINITY;
        let mut hits = 0;
        for _ in 0..30 {
            let start = Instant::now();
            hits = pairs
                .iter()
                .filter(|(ri, rj)| std::hint::black_box(hit(ri, rj)))
                .count();
            best = best.min(start.elapsed().as_nanos() as f64 / pairs.len() as f64);
        }
        (best, hits)
    }

    /// Run alone with `--nocapture` to read the timing note quoted in the module docs.
    #[test]
    fn timing_parry_vs_plain() {
        let mut rng = rng(6);
        let pairs: Vec<(Vec3, Vec3)> = (0..10_000)
            .map(|_| {
                let ri = random_in_box(&mut rng, &Vec3::repeat(10.0));
                (ri, ri + random_in_box(&mut rng, &Vec3::repeat(3.0)))
            })
            .collect();
        let ball = Ball::new(R);
        let (parry_ns, parry_hits) = best_ns_per_pair(&pairs, |ri, rj| {
            query::contact(&pose(ri), &ball, &pose(rj), &ball, 0.0)
                .expect(BALLS_SUPPORTED)
                .is_some()
        });
        let (plain_ns, plain_hits) =
            best_ns_per_pair(&pairs, |ri, rj| (rj - ri).norm_squared() < SIGMA * SIGMA);
        println!("ns per pair: parry contact {parry_ns:.1}, plain |d|^2 {plain_ns:.1}");
        assert_eq!(parry_hits, plain_hits);
        assert!(parry_hits > 1000, "the sample must contain overlaps");
    }
}
