//! Hot paths of the engine: free flight, contact prediction, and whole events.
//!
//! The event benches report events per second (criterion's throughput). Each also prints the
//! collisions per wall second of one longer untimed stretch and the state memory per particle,
//! which are the figures the README quotes.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shearbox::Vec3;
use shearbox::app::run;
use shearbox::md::predict::contact;
use shearbox::physics::trajectory::{Drag, Flow};
use shearbox::scenario::Scenario;

fn random_vec(rng: &mut Xoshiro256PlusPlus, scale: f64) -> Vec3 {
    Vec3::new(
        scale * (rng.random::<f64>() - 0.5),
        scale * (rng.random::<f64>() - 0.5),
        scale * (rng.random::<f64>() - 0.5),
    )
}

fn flight(c: &mut Criterion) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let states: Vec<(Vec3, Vec3, f64)> = (0..1024)
        .map(|_| {
            (
                random_vec(&mut rng, 100.0),
                random_vec(&mut rng, 100.0),
                rng.random::<f64>(),
            )
        })
        .collect();
    let mut group = c.benchmark_group("flight");
    group.throughput(Throughput::Elements(states.len() as u64));
    for (name, drag) in [
        ("drag", Drag::Linear { tau: 10.0 }),
        ("ballistic", Drag::None),
    ] {
        let flow = Flow { shear: 1.0, drag };
        group.bench_function(name, |b| {
            b.iter(|| {
                for (r, v, t) in &states {
                    black_box(flow.advance(r, v, *t));
                }
            })
        });
    }
    group.finish();
}

fn prediction(c: &mut Criterion) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    // Pairs a few diameters apart heading roughly at each other: the case that needs the root finder.
    let pairs: Vec<(Vec3, Vec3)> = (0..1024)
        .map(|_| {
            let dr = random_vec(&mut rng, 12.0);
            let dc = -dr * 10.0 + random_vec(&mut rng, 30.0);
            (dr, dc)
        })
        .collect();
    let mut group = c.benchmark_group("contact");
    group.throughput(Throughput::Elements(pairs.len() as u64));
    for (name, flow) in [
        (
            "drag+shear",
            Flow {
                shear: 1.0,
                drag: Drag::Linear { tau: 10.0 },
            },
        ),
        (
            "ballistic+shear",
            Flow {
                shear: 1.0,
                drag: Drag::None,
            },
        ),
        (
            "drag",
            Flow {
                shear: 0.0,
                drag: Drag::Linear { tau: 10.0 },
            },
        ),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                for (dr, dc) in &pairs {
                    black_box(contact(&flow, dr, dc, 2.0, 0.5));
                }
            })
        });
    }
    group.finish();
}

fn scenario(phi: f64, shear: f64, drag: &str, temperature: f64) -> Scenario {
    let s = Scenario::from_ron_str(
        &format!(
            "(method: MD, particles: 10000, volume_fraction: {phi}, shear_rate: {shear},
              drag_time: {drag}, initial_temperature: {temperature}, seed: 1, warmup: 0.0, measure: 1.0)"
        ),
        "bench",
    )
    .expect("valid bench scenario");
    s.validate().expect("valid bench scenario");
    s
}

fn events(c: &mut Criterion) {
    let cases = [
        ("ballistic phi=0.3", scenario(0.3, 0.0, "None", 1.0)),
        ("ballistic phi=0.01", scenario(0.01, 0.0, "None", 1.0)),
        ("St=10 phi=0.01", scenario(0.01, 1.0, "Some(10.0)", 2860.0)),
    ];
    let mut group = c.benchmark_group("events");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    for (name, sc) in &cases {
        let mut sim = run::build(sc).expect("bench system builds");
        // Melt the initial placement so the measured events are typical ones.
        for _ in 0..200_000 {
            sim.step();
        }
        let (c0, start) = (sim.counters().collisions, Instant::now());
        for _ in 0..1_000_000 {
            sim.step();
        }
        let rate = (sim.counters().collisions - c0) as f64 / start.elapsed().as_secs_f64();
        eprintln!(
            "{name}: {rate:.3e} collisions/s over 10^6 events; state {} bytes/particle",
            sim.state_bytes() / sc.particles
        );
        const BATCH: u64 = 10_000;
        group.throughput(Throughput::Elements(BATCH));
        group.bench_with_input(BenchmarkId::from_parameter(name), &(), |b, _| {
            b.iter(|| {
                for _ in 0..BATCH {
                    black_box(sim.step());
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, flight, prediction, events);
criterion_main!(benches);
