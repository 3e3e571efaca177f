//! The reduction of a run's bins to errors (`report::estimate`: pseudo-values and the
//! autocorrelation analysis of 20 observables), for the default 200 bins and for 2 x 10^4 bins of a
//! long run, with a temperature that is correlated over about ten bins. Compare with a run's wall
//! time: an N = 10^4 MD run of the quickstart takes about 10 s per 100 time units.

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use shearbox::measure::observe::Bin;
use shearbox::measure::report;
use shearbox::physics::trajectory::{Drag, Flow};

/// Bins of a sheared, ignited run whose temperature wanders as an AR(1) with `tau` of about 10
/// bins, and whose stresses follow it with white noise on top.
fn bins(count: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<Bin> {
    let rho: f64 = 0.9;
    let mut wander: f64 = 0.0;
    (0..count)
        .map(|i| {
            wander = rho * wander + (1.0 - rho * rho).sqrt() * rng.sample::<f64, _>(StandardNormal);
            let t = 3000.0 * (1.0 + 0.02 * wander);
            let noise =
                |rng: &mut Xoshiro256PlusPlus| 1.0 + 0.01 * rng.sample::<f64, _>(StandardNormal);
            let n = 1000.0;
            Bin {
                t0: i as f64,
                t1: i as f64 + 1.0,
                kinetic: [
                    1.2 * t * n * noise(rng),
                    -0.9 * t * n * noise(rng),
                    0.0,
                    0.95 * t * n * noise(rng),
                    0.0,
                    0.85 * t * n,
                ],
                collisional: [
                    0.02 * t * n * noise(rng),
                    -0.03 * t * n * noise(rng),
                    0.0,
                    0.02 * t * n,
                    0.0,
                    0.02 * t * n,
                ],
                collisions: 2000,
                energy_start: 1.5 * t * n,
                energy_end: 1.5 * t * n,
                ..Bin::default()
            }
        })
        .collect()
}

fn estimate(c: &mut Criterion) {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 10.0 },
    };
    let mut group = c.benchmark_group("stats");
    group.measurement_time(Duration::from_secs(3));
    for count in [200, 20_000] {
        let data = bins(count, &mut Xoshiro256PlusPlus::seed_from_u64(1));
        group.throughput(Throughput::Elements(count as u64));
        group.bench_with_input(BenchmarkId::new("estimate", count), &data, |b, data| {
            b.iter(|| report::estimate(&[data], 1000, &flow, 0.01, 5.0))
        });
    }
    group.finish();
}

criterion_group!(benches, estimate);
criterion_main!(benches);
