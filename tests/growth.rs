//! The growth rate of a hot minority in the quenched state (`theory::growth`), against the full
//! DSMC's runaway and against the scaling the linearized problem must obey.

use shearbox::app::run::fresh_dsmc;
use shearbox::measure::fit::line;
use shearbox::scenario::Scenario;
use shearbox::theory::growth;

/// `ln T` against time over the stretch of a DSMC ignition from rest where `lo < T < hi`: the
/// hot particles are then a small minority of a bath that is still quenched.
fn runaway_rate(phi: f64, stokes: f64, particles: usize, lo: f64, hi: f64) -> f64 {
    let text = format!(
        "(method: DSMC, particles: {particles}, volume_fraction: {phi:?}, shear_rate: 1.0, \
         drag_time: Some({stokes:?}), initial_temperature: 0.0, seed: 3, warmup: 0.0, measure: 400.0)"
    );
    let sc = Scenario::from_ron_str(&text, "runaway").expect("valid scenario");
    let (mut sim, _) = fresh_dsmc(&sc).expect("builds");
    let mut pts = Vec::new();
    while sim.now() < 400.0 {
        let t = sim.now() + 1.0;
        sim.run_until(t, |_| true);
        let temp = sim.temperature();
        if temp > lo && temp < hi {
            pts.push((sim.now(), temp.ln()));
        }
        if temp >= hi {
            break;
        }
    }
    assert!(pts.len() >= 10, "too few points in the runaway: {pts:?}");
    line(&pts).expect("distinct times").slope
}

#[test]
fn the_full_dsmc_runs_away_at_the_linear_growth_rate() {
    let phi = 2e-3;
    let linear = growth::rate(10.0, phi);
    // Between T = 10 and 1000 the run's temperature is the hot minority's energy over N (the
    // bath's is about 0.05): its growth rate is the linear one.
    let full = runaway_rate(phi, 10.0, 50_000, 10.0, 1000.0);
    let rel = (full - linear.rate) / linear.rate;
    eprintln!(
        "DSMC runaway {full:.4}, linear {:.4} ± {:.4}",
        linear.rate, linear.stderr
    );
    assert!(
        rel.abs() < 0.1,
        "DSMC runaway {full} against linear {} ± {}",
        linear.rate,
        linear.stderr
    );
}

#[test]
fn the_growth_rate_does_not_depend_on_the_volume_fraction() {
    let (a, b) = (growth::rate(10.0, 1e-4), growth::rate(10.0, 1e-3));
    let sigma = (a.stderr.powi(2) + b.stderr.powi(2)).sqrt();
    assert!((a.rate - b.rate).abs() < 4.0 * sigma, "{a:?} against {b:?}");
    assert!(a.stderr < 0.01 && b.stderr < 0.01);
    // The population sits at speeds of order gamma / (n pi sigma^2), whatever phi is.
    assert!(
        (a.mean_speed / b.mean_speed - 1.0).abs() < 0.2,
        "{a:?} {b:?}"
    );
}

#[test]
fn a_hot_minority_decays_at_low_stokes_numbers_and_grows_at_high_ones() {
    let low = growth::rate(4.0, 1e-3);
    let high = growth::rate(8.0, 1e-3);
    assert!(low.rate + 4.0 * low.stderr < 0.0, "{low:?}");
    assert!(high.rate - 4.0 * high.stderr > 0.0, "{high:?}");
}
