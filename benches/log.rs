//! Hot paths of an MCAP log at N = 10^4 in the ignited state (St = 10, phi = 0.01): what the
//! run's thread does per logged state and frame, what the writer thread does with them, and
//! what replay and resume do per state read back.
//!
//! Throughputs are particles per second for the run's copies, a frame's painting and the
//! physical part of a state, and bytes of `/state` message per second for the whole snapshot's
//! encoding and decoding; the bytes per particle of a `/state` message and of a
//! `/scene` frame are printed.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use shearbox::log::encode;
use shearbox::log::scene::Painter;
use shearbox::md::Snapshot;
use shearbox::run;
use shearbox::scenario::Scenario;

fn logging(c: &mut Criterion) {
    let sc = Scenario::from_ron_str(
        "(method: MD, particles: 10000, volume_fraction: 0.01, shear_rate: 1.0,
          drag_time: Some(10.0), initial_temperature: 2860.0, seed: 1, warmup: 0.0, measure: 1.0)",
        "bench",
    )
    .expect("valid bench scenario");
    sc.validate().expect("valid bench scenario");
    let n = sc.particles;
    let mut sim = run::build(&sc).expect("bench system builds");
    // Melt the initial placement, so that cells and plans are those of a running system.
    for _ in 0..200_000 {
        sim.step();
    }
    let setup = *sim.setup();
    let mut snap = Snapshot::default();
    sim.snapshot_into(&mut snap);
    let mut bytes = Vec::new();
    encode::encode_snapshot(&setup, 0.0, &snap, &mut bytes);
    let stored: Vec<_> = sim.particles().iter().map(|q| (q.r, q.c, q.t)).collect();
    let painter = Painter::new(2.0 * run::RADIUS);
    let mut text = String::new();
    painter.frame(&setup, &stored, sim.now(), &mut text);
    eprintln!(
        "/state {} bytes/particle, /scene frame {} bytes/particle (JSON)",
        bytes.len() / n,
        text.len() / n
    );

    let mut group = c.benchmark_group("log");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4));
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("snapshot_into N=1e4", |b| {
        b.iter(|| sim.snapshot_into(black_box(&mut snap)))
    });
    group.bench_function("scene frame N=1e4", |b| {
        b.iter(|| painter.frame(&setup, black_box(&stored), sim.now(), &mut text))
    });
    // The physical part only: what export and the replay's checks read of every state.
    group.bench_function("decode_state N=1e4", |b| {
        b.iter(|| encode::decode_state(black_box(&bytes)).expect("decodes"))
    });
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function("encode_snapshot N=1e4", |b| {
        b.iter(|| encode::encode_snapshot(&setup, 0.0, black_box(&snap), &mut bytes))
    });
    group.bench_function("decode_snapshot N=1e4", |b| {
        b.iter(|| encode::decode_snapshot(black_box(&bytes)).expect("decodes"))
    });
    group.finish();
}

criterion_group!(benches, logging);
criterion_main!(benches);
