//! Storage order is invisible (src/md/order.rs): a system relabelled cell by cell at arbitrary
//! events runs bit for bit like the same system relabelled only on the engine's own schedule.
//! Compared: every event's record (pairs named by particle), every bin, and the complete
//! snapshot (in particle order) at the end.

use shearbox::app::run;
use shearbox::md::{Record, Simulation};
use shearbox::scenario::Scenario;

fn build(text: &str) -> Simulation {
    run::build(&Scenario::from_ron_str(text, "test").unwrap()).unwrap()
}

/// Run two copies for `events` events, relabelling one every `every` events, closing a bin in
/// both every 997 events; assert they agree throughout. Returns the collisions seen.
fn agree(text: &str, events: usize, every: usize) -> u64 {
    let (mut a, mut b) = (build(text), build(text));
    for k in 1..=events {
        if k % every == 0 {
            b.renumber();
        }
        let (ra, rb): (Option<Record>, Option<Record>) = (a.step(), b.step());
        assert_eq!(ra, rb, "event {k}");
        if k % 997 == 0 {
            assert_eq!(a.close_bin(), b.close_bin(), "bin at event {k}");
        }
    }
    assert_eq!(a.snapshot(), b.snapshot());
    assert_eq!(a.positions(), b.positions());
    a.counters().collisions
}

#[test]
fn relabelling_under_shear_and_drag_changes_nothing() {
    let seen = agree(
        "(method: MD, particles: 400, volume_fraction: 0.02, shear_rate: 1.0, drag_time: Some(10.0),
          initial_temperature: 300.0, seed: 5, warmup: 0.0, measure: 1.0)",
        40_000,
        101,
    );
    assert!(seen > 1000, "{seen} collisions");
}

#[test]
fn relabelling_a_dense_sheared_elastic_gas_changes_nothing() {
    let seen = agree(
        "(method: MD, particles: 500, volume_fraction: 0.3, shear_rate: 1.0, drag_time: None,
          initial_temperature: 1.0, seed: 8, warmup: 0.0, measure: 1.0)",
        40_000,
        37,
    );
    assert!(seen > 10_000, "{seen} collisions");
}

#[test]
fn relabelling_a_dilute_gas_at_rest_changes_nothing() {
    let seen = agree(
        "(method: MD, particles: 300, volume_fraction: 0.01, shear_rate: 0.0, drag_time: None,
          initial_temperature: 1.0, seed: 2, warmup: 0.0, measure: 1.0)",
        30_000,
        53,
    );
    assert!(seen > 1000, "{seen} collisions");
}
