//! parry's ball-ball contact against a plain distance test, for the cost note in the module
//! docs.

use super::*;
use std::time::Instant;

/// Best of several passes over `pairs`, in ns per pair (a busy machine inflates the
/// best pass least), and the number of pairs `hit` accepts.
fn best_ns_per_pair(pairs: &[(Vec3, Vec3)], hit: impl Fn(&Vec3, &Vec3) -> bool) -> (f64, usize) {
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
