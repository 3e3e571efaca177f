//! Hot paths of an MCAP log at N = 10^4 in the ignited state (St = 10, phi = 0.01): what the
//! run's thread does per logged state and frame, what the writer thread does with them, and
//! what replay and resume do per state read back; and `replay` of a whole log.
//!
//! Throughputs are particles per second for the run's copies, a frame's painting and the
//! physical part of a state, bytes of `/state` message per second for the whole snapshot's
//! encoding and decoding, and bytes of file per second for `replay`; the bytes per particle
//! of a `/state` message and of a `/scene` frame are printed.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use shearbox::app::replay;
use shearbox::app::replay::{ReplayOptions, Resimulate};
use shearbox::app::run::{self, Control};
use shearbox::io::log::scene::Painter;
use shearbox::io::log::{LogSpec, encode};
use shearbox::md::Snapshot;
use shearbox::scenario::Scenario;

/// N = 10^4 at St = 10, phi = 0.01, started at the ignited temperature, `measure` long.
fn ignited(measure: f64) -> Scenario {
    let sc = Scenario::from_ron_str(
        &format!(
            "(method: MD, particles: 10000, volume_fraction: 0.01, shear_rate: 1.0,
              drag_time: Some(10.0), initial_temperature: 2860.0, seed: 1, warmup: 0.0,
              measure: {measure:?})"
        ),
        "bench",
    )
    .expect("valid bench scenario");
    sc.validate().expect("valid bench scenario");
    sc
}

fn logging(c: &mut Criterion) {
    let sc = ignited(1.0);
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
    let stored: Vec<_> = (0..sim.len()).map(|p| sim.stored(p)).collect();
    let painter = Painter::new(2.0 * shearbox::physics::RADIUS);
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

/// `replay` of the log of 0.5 time units of the same system, with a state every 1000
/// collisions and 10 frames per time unit as in the speed target: the reading, checks
/// and audit alone (`--quick`), and with the default sample of segments re-simulated.
fn replaying(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("shearbox-bench-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary folder");
    let path = dir.join("bench.mcap");
    let spec = LogSpec {
        state_every: 1000,
        scene_fps: 10.0,
        ..LogSpec::new(&path)
    };
    run::run_logged(&ignited(0.5), &Control::default(), &spec).expect("bench run logs");
    let bytes = std::fs::metadata(&path).expect("the log").len();
    eprintln!("replayed log: {:.1} MB", bytes as f64 / 1e6);
    let mut group = c.benchmark_group("replay");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    group.throughput(Throughput::Bytes(bytes));
    for (name, resimulate) in [
        ("quick N=1e4", Resimulate::None),
        ("default N=1e4", Resimulate::Sample),
    ] {
        let options = ReplayOptions {
            resimulate,
            threads: None,
        };
        group.bench_function(name, |b| {
            b.iter(|| replay::replay(black_box(&path), options).expect("the log verifies"))
        });
    }
    group.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, logging, replaying);
criterion_main!(benches);
