//! EDMD "hold" benchmark for the event calendars.
//!
//! One hold = pop the earliest event, reschedule its slot later, and
//! reschedule two random partner slots (a collision invalidates the
//! partners' predicted events). Criterion reports the time per hold.

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shearbox::md::scheduler::{Blocks, Calendar, IndexedQueue, LazyHeap};

/// Unit-mean exponential increment; `1 - u` lies in (0, 1], so `ln` stays finite.
fn increment(rng: &mut Xoshiro256PlusPlus) -> f64 {
    -(1.0 - rng.random::<f64>()).ln()
}

fn hold<C: Calendar>(calendar: &mut C, rng: &mut Xoshiro256PlusPlus, slots: usize) {
    let (slot, t) = calendar.pop().expect("hold keeps every slot pending");
    calendar.schedule(slot, t + increment(rng));
    for _ in 0..2 {
        let partner = rng.random_range(0..slots);
        calendar.schedule(partner, t + increment(rng));
    }
}

fn bench_calendar<C: Calendar>(group: &mut BenchmarkGroup<'_, WallTime>, name: &str, slots: usize) {
    // Same seed for every implementation, so each sees the same workload.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x5eed);
    let mut calendar = C::with_slots(slots);
    for slot in 0..slots {
        calendar.schedule(slot, rng.random::<f64>());
    }
    group.bench_function(BenchmarkId::new(name, slots), |b| {
        b.iter(|| hold(black_box(&mut calendar), &mut rng, slots));
    });
}

fn holds(c: &mut Criterion) {
    let mut group = c.benchmark_group("hold");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for slots in [10_000, 1_000_000] {
        bench_calendar::<LazyHeap>(&mut group, "LazyHeap", slots);
        bench_calendar::<IndexedQueue>(&mut group, "IndexedQueue", slots);
        bench_calendar::<Blocks>(&mut group, "Blocks", slots);
    }
    group.finish();
}

criterion_group!(benches, holds);
criterion_main!(benches);
