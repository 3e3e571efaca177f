//! The auditor against brute force, planted overlaps and lattices.

use super::*;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Unit diameter throughout, so depths and tolerances read in diameters.
const R: f64 = 0.5;
const SIGMA: f64 = 2.0 * R;

mod timing;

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

/// The screen before parry takes the nearest image from wrapped positions; a planted overlap
/// must survive it whatever the offset (also outside `[0, Lx)`), the tolerance and the lattice
/// copy each particle is given in.
#[test]
fn planted_overlaps_survive_the_screen_for_any_offset() {
    let mut rng = rng(7);
    let faces = [
        Face::SlidingTop,
        Face::SlidingBottom,
        Face::Corner,
        Face::X,
        Face::Z,
    ];
    for case in 0..30 {
        let n = rng.random_range(100..=400);
        let phi = rng.random_range(0.02..0.15);
        let l = random_box(&mut rng, n, phi);
        // Up to about two box lengths, as far as the brute force looks.
        let offset = match case % 3 {
            0 => rng.random::<f64>() * l.x,
            1 => (1.0 + 0.9 * rng.random::<f64>()) * l.x,
            _ => -1.9 * rng.random::<f64>() * l.x,
        };
        let mut positions = random_packing(&mut rng, n, &l, offset);
        let face = faces[case % faces.len()];
        let (a, b) = (rng.random_range(0..n / 2), rng.random_range(n / 2..n));
        let depth = rng.random_range(1e-6..0.2);
        let image = plant(
            &mut rng,
            &mut positions,
            (a, b),
            &l,
            offset,
            face,
            depth,
            false,
        );
        let context = format!("case {case} {face:?}: l {l:?} offset {offset:.3} depth {depth:e}");
        for tol in [0.0, 0.5 * depth, -0.01] {
            let found = check_all(&positions, &l, offset, R, tol).expect_err(&context);
            assert_eq!((found.i, found.j, found.image), (a, b, image), "{context}");
            assert!((found.depth - depth).abs() < 1e-9, "{context}: {found:?}");
        }
        // Lattice copies of the particles change nothing but the image label.
        let shifts: Vec<[i32; 3]> = (0..n)
            .map(|_| [0; 3].map(|_| rng.random_range(-2..=2)))
            .collect();
        let copies: Vec<Vec3> = positions
            .iter()
            .zip(&shifts)
            .map(|(r, &k)| r + image_shift(&l, offset, k))
            .collect();
        let found = check_all(&copies, &l, offset, R, 0.0).expect_err(&context);
        let relabelled: [i32; 3] = std::array::from_fn(|k| image[k] + shifts[a][k] - shifts[b][k]);
        assert_eq!(
            (found.i, found.j, found.image),
            (a, b, relabelled),
            "{context}"
        );
        assert!((found.depth - depth).abs() < 1e-9, "{context}: {found:?}");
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
