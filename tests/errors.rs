//! The error calibration in short (the long one is `shearbox validate errors`): independent
//! DSMC runs of a small ignited system, whose quoted errors must match the scatter of their
//! means, while a jackknife over 20 fixed blocks of the same runs must not.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde_json::Value;
use shearbox::app::run::{self, Control, System};
use shearbox::app::validate::errors::{CONTRAST_BLOCKS, Check, Run, check_point};
use shearbox::measure::report;

mod common;
use common::scenario;

/// Seeds: the ratio's own noise is about 1/sqrt(2 (SEEDS - 1)) = 6 %.
const SEEDS: u64 = 128;

/// The short calibration's criteria, wider than `validate errors`'s: the temperature's ratio of
/// spread to quoted error in this band, and no chi-square p-value of the temperature,
/// `mu_p/mu_p*` or `N1` (under the design-matched null) below this level. The fixed 20-block
/// jackknife must fail the band.
const BAND: (f64, f64) = (0.8, 1.25);
const LEVEL: f64 = 1e-3;

/// Each run's measurement, in the default 200 bins.
const MEASURE: f64 = 400.0;

fn passes(checks: &[Check]) -> bool {
    checks.iter().all(|c| {
        let ratio_ok = c.quantity != "temperature" || (BAND.0..=BAND.1).contains(&c.quoted.ratio);
        ratio_ok && (c.quantity == "n2" || c.p_design >= LEVEL)
    })
}

/// Whether the fixed-block jackknife's temperature error passes the same ratio band.
fn contrast_passes(checks: &[Check]) -> bool {
    checks
        .iter()
        .filter(|c| c.quantity == "temperature")
        .all(|c| (BAND.0..=BAND.1).contains(&c.contrast.expect("bins at hand").ratio))
}

#[test]
fn quoted_errors_match_the_scatter_between_seeds_and_fixed_blocks_do_not() {
    // St = 10, phi = 0.01, 200 particles: the temperature's correlation time is about 14 time
    // units, so a run holds about 29 of them and each of 20 fixed blocks 1.5.
    let runs: Vec<Run> = (1..=SEEDS)
        .into_par_iter()
        .map(|seed| {
            let sc = scenario(&format!(
                "(method: DSMC, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
                  drag_time: Some(10.0), initial_temperature: 3000.0, seed: {seed},
                  warmup: 50.0, measure: {MEASURE:?})"
            ));
            let mut system = System::build(&sc).unwrap();
            let m = system.measure(&sc, &Control::default()).unwrap();
            let bins: Vec<_> = m.bins.iter().filter(|b| !b.warmup).map(|b| b.bin).collect();
            let contrast = report::block_jackknife(
                &bins,
                sc.particles,
                &run::flow(&sc),
                sc.volume_fraction,
                CONTRAST_BLOCKS,
            );
            Run {
                summary: run::summarize_any(&sc, &[m]).summary,
                contrast: Some(contrast),
            }
        })
        .collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let checks = check_point("dsmc-200", &runs, 200, MEASURE / 200.0, &mut rng);
    let show = |c: &Check| {
        format!(
            "{}: ratio {:.3} [{:.3}, {:.3}], p {:.2e}; 20 blocks: ratio {:.3}; tau {:.1}; {} lower bounds",
            c.quantity,
            c.quoted.ratio,
            c.quoted.ratio_low,
            c.quoted.ratio_high,
            c.p_design,
            c.contrast.unwrap().ratio,
            c.correlation_time,
            c.lower_bounds
        )
    };
    let table: Vec<String> = checks.iter().map(show).collect();
    assert!(passes(&checks), "{table:#?}");
    assert!(
        !contrast_passes(&checks),
        "the fixed blocks passed too: {table:#?}"
    );
    // Nearly every run holds enough correlation times for its error to be an estimate (a run
    // whose estimate of tau is high by half says its error is a lower bound).
    assert!(
        checks.iter().all(|c| c.lower_bounds as u64 <= SEEDS / 10),
        "{table:#?}"
    );
}

#[test]
fn a_run_shorter_than_its_correlation_times_says_its_errors_are_lower_bounds() {
    // 40 time units against the temperature's correlation time of about 14.
    let short = scenario(
        "(method: DSMC, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
          drag_time: Some(10.0), initial_temperature: 3000.0, seed: 3, warmup: 50.0,
          measure: 40.0)",
    );
    let s = run::execute(&short, &Control::default()).unwrap().summary;
    assert_eq!(
        s["errors"]["temperature"]["lower_bound"], true,
        "{}",
        s["errors"]
    );
    let warning = s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .find(|w| w.contains("lower bounds"))
        .unwrap_or_else(|| panic!("no lower-bound warning: {}", s["warnings"]));
    assert!(
        warning.contains("temperature") && warning.contains("measure at least"),
        "{warning}"
    );
    let suggested: f64 = warning
        .split("measure at least ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    let tau = s["errors"]["temperature"]["correlation_time"]
        .as_f64()
        .unwrap();
    assert!(suggested >= 20.0 * tau && suggested > 40.0, "{warning}");
    // Long enough: no lower bound, no warning.
    let long = scenario(
        "(method: DSMC, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
          drag_time: Some(10.0), initial_temperature: 3000.0, seed: 3, warmup: 50.0,
          measure: 800.0)",
    );
    let s = run::execute(&long, &Control::default()).unwrap().summary;
    assert_eq!(
        s["errors"]["temperature"]["lower_bound"], false,
        "{}",
        s["errors"]
    );
    assert!(
        !s["warnings"].to_string().contains("lower bounds"),
        "{}",
        s["warnings"]
    );
}
