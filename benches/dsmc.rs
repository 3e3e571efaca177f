//! The DSMC hot path: collision candidates per second on one core, in the ignited and the
//! quenched state and at N = 10^6, with the acceptance and the state's bytes per particle; and
//! what every bin end does for the distributions: sample at most `dsmc::SAMPLE` velocities and
//! add them to the `marginal` histograms (values per second, histogram bytes).
//!
//! Each case is warmed up to its steady state first; every timed iteration then runs the same
//! stretch of simulated time from that state, so its throughput is the candidates an untimed
//! pilot of that stretch drew.

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use shearbox::app::run::System;
use shearbox::dsmc::Dsmc;
use shearbox::measure::marginal::Marginals;
use shearbox::scenario::Scenario;

fn system(particles: usize, phi: f64, temperature: f64) -> Dsmc {
    let sc = Scenario::from_ron_str(
        &format!(
            "(method: DSMC, particles: {particles}, volume_fraction: {phi}, shear_rate: 1.0,
              drag_time: Some(10.0), initial_temperature: {temperature}, seed: 1, warmup: 0.0,
              measure: 1.0)"
        ),
        "bench",
    )
    .expect("valid bench scenario");
    sc.validate().expect("valid bench scenario");
    match System::build(&sc).expect("bench system builds") {
        System::Dsmc(sim, _) => *sim,
        System::Md(_) => unreachable!("a DSMC scenario builds a DSMC system"),
    }
}

fn candidates(c: &mut Criterion) {
    let cases = [
        (
            "ignited phi=0.01 N=1e4",
            system(10_000, 0.01, 3000.0),
            20.0,
            0.5,
        ),
        (
            "quenched phi=5e-4 N=1e4",
            system(10_000, 5e-4, 0.0),
            300.0,
            100.0,
        ),
        (
            "ignited phi=0.01 N=1e6",
            system(1_000_000, 0.01, 3000.0),
            5.0,
            0.02,
        ),
        (
            "quenched phi=5e-4 N=1e6",
            system(1_000_000, 5e-4, 0.0),
            100.0,
            8.0,
        ),
    ];
    let mut group = c.benchmark_group("dsmc");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for (name, mut sim, warmup, stretch) in cases {
        sim.run_until(warmup, |_| true);
        let mut pilot = sim.clone();
        let (c0, k0, start) = (
            pilot.counters().candidates,
            pilot.counters().collisions,
            Instant::now(),
        );
        pilot.run_until(pilot.now() + stretch, |_| true);
        let drawn = pilot.counters().candidates - c0;
        let collided = pilot.counters().collisions - k0;
        eprintln!(
            "{name}: {:.3e} candidates/s ({drawn} in one stretch of {stretch}, {:.1}% accepted); state {} bytes/particle",
            drawn as f64 / start.elapsed().as_secs_f64(),
            100.0 * collided as f64 / drawn as f64,
            pilot.state_bytes() / pilot.len()
        );
        group.throughput(Throughput::Elements(drawn));
        // Every iteration runs the same stretch from the same warmed-up state, so it draws
        // exactly the pilot's candidates (a system left running could ignite, or cool).
        group.bench_with_input(BenchmarkId::from_parameter(name), &(), |b, _| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let mut s = sim.clone();
                    let t = s.now() + stretch;
                    let start = Instant::now();
                    s.run_until(t, |_| true);
                    total += start.elapsed();
                }
                total
            })
        });
    }
    group.finish();
}

/// One bin end's distribution work in a quenched state: the sample of a million particles, and
/// a snapshot of ten thousand added to the marginal histograms.
fn marginals(c: &mut Criterion) {
    let mut large = system(1_000_000, 5e-4, 0.0);
    large.run_until(100.0, |_| true);
    let mut sim = system(10_000, 5e-4, 0.0);
    sim.run_until(300.0, |_| true);
    let velocities = sim.velocities();
    let mut m = Marginals::new(0.5, 400);
    let bytes = std::mem::size_of::<Marginals>()
        + m.axes
            .iter()
            .map(|a| 8 * (a.linear.len() + a.log.len()))
            .sum::<usize>();
    println!("marginal histograms: {bytes} bytes, whatever N");
    let mut group = c.benchmark_group("marginal");
    group.throughput(Throughput::Elements(large.sample_velocities().len() as u64));
    group.bench_function("sample N=1e6 quenched", |b| {
        b.iter(|| large.sample_velocities())
    });
    group.throughput(Throughput::Elements(3 * velocities.len() as u64));
    group.bench_function("add N=1e4 quenched", |b| b.iter(|| m.add(&velocities)));
    group.finish();
}

criterion_group!(benches, candidates, marginals);
criterion_main!(benches);
