//! DSMC against independent references (docs/physics.md §6, §10) and against MD, and its command
//! line: the quenched collision rate, MD-vs-DSMC agreement in the ignited state, the re-derived
//! quenched asymptote, the class majorant's acceptance and memory at a million particles, the
//! nonlinear drag's convergence in the time step, and refused time steps and options.

use serde_json::Value;
use shearbox::app::run::{self, Control};
use shearbox::app::sweep::Figure;
use shearbox::scenario::Scenario;

mod common;
use common::{scenario, scratch, shearbox, stderr};

fn summary(sc: &Scenario) -> Value {
    run::execute(sc, &Control::default()).unwrap().summary
}

fn get(s: &Value, key: &str) -> f64 {
    s[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing: {s}"))
}

/// Collisions per candidate of a DSMC summary.
fn acceptance(s: &Value) -> f64 {
    get(&s["dsmc"], "collisions") / get(&s["dsmc"], "candidates")
}

#[test]
fn quenched_collision_rate_is_smoluchowskis() {
    // All at the gas velocity, drag fast enough (St = 1) that every collision's particles are
    // back at the gas velocity long before they meet again: nu = (8/pi) phi gamma.
    let phi = 1e-4;
    let sc = scenario(&format!(
        "(method: DSMC, particles: 100000, volume_fraction: {phi}, shear_rate: 1.0,
          drag_time: Some(1.0), initial_temperature: 0.0, seed: 11, warmup: 0.0, measure: 2000.0)"
    ));
    let s = summary(&sc);
    let expected = 8.0 / std::f64::consts::PI * phi;
    let rate = get(&s, "collision_rate");
    let collisions = get(&s, "collisions");
    assert!(collisions > 20_000.0, "{collisions}");
    // The Poisson scatter of the count is 1/sqrt(collisions) <= 0.7%; 2% is the floor.
    assert!(
        ((rate - expected) / expected).abs() < 0.02,
        "rate {rate} vs {expected}"
    );
    assert_eq!(s["dsmc"]["majorant_violations"], 0);
    assert!(get(&s, "energy_identity_residual").abs() < 1e-12);
    // Slow pairs are drawn from the shear lobe: almost every candidate collides.
    assert!(acceptance(&s) > 0.8, "{}", acceptance(&s));
}

#[test]
fn a_million_quenched_particles_accept_most_candidates_in_26_bytes_each() {
    // St = 10 from rest: a heavy tail whose fastest particle would set a single majorant. The
    // class majorant keeps most candidates, the state is the velocities and a class per
    // particle, and each bin samples 65536 of the million for the distributions.
    let sc = scenario(
        "(method: DSMC, particles: 1000000, volume_fraction: 0.0005, shear_rate: 1.0,
          drag_time: Some(10.0), initial_temperature: 0.0, seed: 13, warmup: 0.0, measure: 20.0)",
    );
    let s = summary(&sc);
    assert!(get(&s, "collisions") > 10_000.0, "{s}");
    assert!(acceptance(&s) > 0.5, "{}", acceptance(&s));
    assert_eq!(s["dsmc"]["majorant_violations"], 0);
    assert!(get(&s, "state_bytes_per_particle") <= 26.01, "{s}");
    assert_eq!(s["distribution"]["values"], 200 * 65536);
    assert!(get(&s, "energy_identity_residual").abs() < 1e-12);
}

#[test]
fn quenched_kinetic_stress_tends_to_the_rederived_asymptote() {
    // At St^3 phi = 0.1 the quenched kinetic stress is within a few per cent of the leading
    // order (4.11) with the re-derived sources, and far from the printed (4.11), whose sources
    // are half and whose P_yy lacks a 1/pi (docs/physics.md §9 items 3, 4).
    let (st, phi) = (10.0, 1e-4);
    let sc = scenario(&format!(
        "(method: DSMC, particles: 50000, volume_fraction: {phi}, shear_rate: 1.0,
          drag_time: Some({st}), initial_temperature: 0.0, seed: 12, warmup: 100.0, measure: 3000.0)"
    ));
    let s = summary(&sc);
    let kinetic = &s["stress_kinetic"];
    let k = |i: usize, j: usize| kinetic[i][j].as_f64().unwrap();
    use shearbox::theory::{Coefficients, quenched};
    let re = quenched::stress(st, phi, Coefficients::Rederived);
    let printed = quenched::stress(st, phi, Coefficients::Published);
    for (name, md, theory, published) in [
        ("xx", k(0, 0), re.xx, printed.xx),
        ("xy", k(0, 1), re.xy, printed.xy),
        ("yy", k(1, 1), re.yy, printed.yy),
    ] {
        let ratio = md / theory;
        assert!(
            (0.97..1.12).contains(&ratio),
            "{name}: DSMC {md} vs re-derived {theory}"
        );
        assert!(
            (md / published - 1.0).abs() > 0.3,
            "{name}: DSMC {md} is as close to the printed {published}"
        );
    }
}

#[test]
fn ignited_md_and_enskog_dsmc_agree() {
    // phi = 0.01, St = 10: MD (which has the Enskog contact value built in) and DSMC scaled by
    // g(sigma) agree on T, mu_p/mu_p* and N1 within 3 combined standard errors or 2%.
    let md = summary(&scenario(
        "(method: MD, particles: 1000, volume_fraction: 0.01, shear_rate: 1.0, drag_time: Some(10.0),
          initial_temperature: 3000.0, seed: 21, warmup: 30.0, measure: 300.0)",
    ));
    let dsmc = summary(&scenario(
        "(method: DSMC, particles: 20000, volume_fraction: 0.01, shear_rate: 1.0,
          drag_time: Some(10.0), initial_temperature: 3000.0, seed: 22, warmup: 30.0,
          measure: 300.0, enskog: true)",
    ));
    for key in ["temperature", "viscosity_ratio", "n1"] {
        let (a, b) = (get(&md, key), get(&dsmc, key));
        let err = (get(&md, &format!("{key}_stderr")).powi(2)
            + get(&dsmc, &format!("{key}_stderr")).powi(2))
        .sqrt();
        let allowed = (3.0 * err).max(0.02 * a.abs());
        assert!(
            (a - b).abs() < allowed,
            "{key}: MD {a} vs DSMC {b} (allowed {allowed})"
        );
    }
    assert_eq!(dsmc["dsmc"]["majorant_violations"], 0);
    assert!(acceptance(&dsmc) > 0.3, "{}", acceptance(&dsmc));
}

#[test]
fn shipped_dsmc_scenario_runs_from_the_command_line() {
    let out = scratch("dsmc", "quenched");
    let o = shearbox(&[
        "run",
        "scenarios/dsmc-quenched.ron",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "measure=200.0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["state"], "quenched");
    assert_eq!(s["scenario"]["method"], "DSMC");
    assert!(s["dsmc"]["steps"].as_u64().unwrap() > 0);
    assert!(out.join("timeseries.csv").exists());
}

/// A user error: exit code 2, one line naming `needle`, no result files.
fn refused(args: &[&str], needle: &str) {
    let out = scratch("dsmc", &format!("refused-{}", needle.len()));
    let mut all = args.to_vec();
    all.extend(["--out", out.to_str().unwrap()]);
    let o = shearbox(&all);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.contains(needle), "{needle:?} not in: {err}");
    assert!(!out.join("summary.json").exists());
}

#[test]
fn bad_dsmc_input_is_refused_with_one_line() {
    let ignited = "scenarios/dsmc-ignited.ron";
    // The ignited state's mean free time is about 0.27: a step of 1 is longer.
    refused(
        &["run", ignited, "--set", "time_step=1.0"],
        "time_step = 1.0 is longer than the mean free time",
    );
    refused(
        &["run", ignited, "--set", "time_step=-0.1"],
        "time_step = -0.1 is out of range",
    );
    refused(&["run", ignited, "--check"], "DSMC has no positions");
    refused(
        &["run", ignited, "--mcap", "/tmp/never.mcap"],
        "DSMC has no positions",
    );
    refused(
        &["run", "scenarios/quickstart.ron", "--set", "time_step=0.1"],
        "time_step does not apply to method: MD",
    );
}

#[test]
fn a_long_given_step_is_warned_about() {
    let out = scratch("dsmc", "warned");
    let o = shearbox(&[
        "run",
        "scenarios/dsmc-ignited.ron",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "time_step=0.15",
        "--set",
        "measure=5.0",
        "--set",
        "warmup=0.0",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: time_step = 0.15 is 0.5"),
        "no warning in: {err}"
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["warnings"][0].as_str().unwrap().contains("time_step"));
}

/// `shearbox sweep FILE --out OUT`, which must succeed.
fn sweep_into(file: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    let o = shearbox(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

#[test]
fn a_quenched_sweep_draws_its_figure() {
    let dir = scratch("dsmc", "fig3");
    std::fs::create_dir_all(&dir).unwrap();
    let sweep = dir.join("fig3.ron");
    std::fs::write(
        &sweep,
        "Sweep(base: (method: DSMC, particles: 4000, volume_fraction: 0.0005, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 0.0, seed: 3, warmup: 50.0, measure: 300.0),
         grid: { \"volume_fraction\": [0.0002, 0.0005] }, figure: Some(QuenchedPhi))",
    )
    .unwrap();
    let out = dir.join("out");
    let o = sweep_into(&sweep, &out);
    for &f in Figure::QuenchedPhi.files() {
        assert!(out.join(f).exists(), "{f} missing: {}", stderr(&o));
    }
    let table = std::fs::read_to_string(out.join("fig3.md")).unwrap();
    assert_eq!(table.lines().count(), 4, "{table}");
    assert!(table.contains("| 0.0002 | quenched |"), "{table}");
    // `shearbox plot` redraws the same figure from the sweep's folder.
    std::fs::remove_file(out.join("fig3.png")).unwrap();
    let o = shearbox(&["plot", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("fig3.png").exists());
}

/// The exponential midpoint flight of the nonlinear drag (docs/physics.md §7) has converged at
/// the automatic step: the ignited state at phi = 1e-3, St = 10, rho_p/rho_f = 1000 (figure 10's
/// hottest point) sits within its errors of a run at a quarter of the step, on two seeds each.
#[test]
fn nonlinear_drag_at_the_automatic_step_matches_a_fine_step_reference() {
    let run_with = |step: &str, seed: u64| {
        summary(&scenario(&format!(
            "(method: DSMC, particles: 1000, volume_fraction: 0.001, shear_rate: 1.0,
              drag_time: Some(10.0), initial_temperature: 6700.0, seed: {seed}, warmup: 100.0,
              measure: 600.0, nonlinear_drag: Some(1000.0), time_step: {step})"
        )))
    };
    let mean = |runs: &[Value], key: &str| {
        let m = runs.iter().map(|s| get(s, key)).sum::<f64>() / runs.len() as f64;
        let e = runs
            .iter()
            .map(|s| get(s, &format!("{key}_stderr")).powi(2))
            .sum::<f64>()
            .sqrt()
            / runs.len() as f64;
        (m, e)
    };
    let auto: Vec<Value> = (1..=2).map(|seed| run_with("None", seed)).collect();
    let fine: Vec<Value> = (1..=2)
        .map(|seed| run_with("Some(0.025)", seed + 10))
        .collect();
    let step = get(&auto[0]["dsmc"], "max_step");
    assert!(step > 0.09 && step <= 0.1, "automatic step {step}");
    for key in ["temperature", "viscosity_ratio", "n1"] {
        let ((a, ea), (f, ef)) = (mean(&auto, key), mean(&fine, key));
        assert!(
            ea < 0.02 * a.abs() && ef < 0.02 * f.abs(),
            "{key}: {a} ± {ea}, {f} ± {ef}"
        );
        assert!(
            (a - f).abs() < 3.0 * ea.hypot(ef),
            "{key}: automatic step {a} ± {ea}, step 0.025 {f} ± {ef}"
        );
    }
}

#[test]
fn the_nonlinear_drag_and_hermite_sweeps_draw_their_figures() {
    let dir = scratch("dsmc", "fig10-14");
    std::fs::create_dir_all(&dir).unwrap();
    let draw = |name: &str, text: &str| {
        let sweep = dir.join(format!("{name}.ron"));
        std::fs::write(&sweep, text).unwrap();
        let out = dir.join(name);
        sweep_into(&sweep, &out);
        out
    };
    let out = draw(
        "nonlinear",
        "Sweep(base: (method: DSMC, particles: 500, volume_fraction: 0.002, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 20000.0, seed: 4, warmup: 20.0,
           measure: 60.0, nonlinear_drag: Some(1000.0)),
         points: [
           { \"volume_fraction\": 0.0002, \"initial_temperature\": 0.0 },
           { \"volume_fraction\": 0.0003 },
           { \"volume_fraction\": 0.004, \"initial_temperature\": 20000.0 },
           { \"volume_fraction\": 0.002 },
           { \"volume_fraction\": 0.001, \"initial_temperature\": 20000.0 },
         ],
         replicas: 2, mode: Ramp, figure: Some(Nonlinear))",
    );
    for &f in Figure::Nonlinear.files() {
        assert!(out.join(f).exists(), "{f}");
    }
    let table = std::fs::read_to_string(out.join("fig10-13.md")).unwrap();
    assert!(
        table.contains("| 0.0003 | ramp up | 0 / 0 / 2 |"),
        "{table}"
    );
    assert!(
        table.contains("| 0.002 | ramp down | 2 / 0 / 2 |"),
        "{table}"
    );
    assert!(
        table.contains("| 0.001 | from a large variance | 2 / 0 / 2 |"),
        "{table}"
    );
    let out = draw(
        "hermite",
        "Sweep(base: (method: MD, particles: 300, volume_fraction: 0.01, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 3000.0, seed: 4, warmup: 5.0,
           measure: 20.0, velocity_distribution: true),
         points: [{ \"method\": MD }, { \"method\": DSMC, \"enskog\": true }],
         figure: Some(Hermite))",
    );
    for &f in Figure::Hermite.files() {
        assert!(out.join(f).exists(), "{f}");
    }
    let table = std::fs::read_to_string(out.join("fig14.md")).unwrap();
    assert_eq!(table.lines().count(), 4, "{table}");
    assert!(table.contains("| MD | 300 | 10 | 0.01 |"), "{table}");
}
