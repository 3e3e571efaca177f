//! The quenched state's velocity distribution against its closed form, runs ended at ignition,
//! and the critical-point protocol of figure 9 (its lower critical point against the theory, and
//! its command line).

use shearbox::app::run::{self, Control};
use shearbox::measure::marginal::Marginals;

mod common;
use common::{scenario, scratch, scratch_dir, shearbox, stderr};

/// Run the protocol `text` into a fresh folder of the suite, successfully; its output folder.
fn critical(name: &str, text: &str) -> std::path::PathBuf {
    let dir = scratch_dir("ignition", name);
    let spec = dir.join("p.ron");
    std::fs::write(&spec, text).unwrap();
    let out = dir.join("out");
    let o = shearbox(&[
        "critical",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

/// A particle's velocity decays as `C_y = C_y0 exp(-a/St)` since its last collision, `a` ago,
/// and in the quenched state `a` is exponential with the shear-induced rate `nu = (8/pi) phi
/// gamma` (docs/physics.md §6). So far below the shear velocity `f_y ~ |C_y|^(nu St - 1)`: the
/// paper's (4.5) `1/|C_y|`, tilted by the finite collision rate. St = 4 is below `St_c1`, so
/// nothing ignites.
#[test]
fn quenched_velocity_tail_follows_the_last_collision_law() {
    let (phi, st) = (3e-3, 4.0);
    let expected = 8.0 / std::f64::consts::PI * phi * st - 1.0;
    let exponents: Vec<f64> = (1..=4)
        .map(|seed| {
            let sc = scenario(&format!(
                "(method: DSMC, particles: 5000, volume_fraction: {phi}, shear_rate: 1.0,
                  drag_time: Some({st}), initial_temperature: 0.0, seed: {seed},
                  warmup: 300.0, measure: 1500.0, sample_interval: Some(5.0))"
            ));
            let out = run::execute(&sc, &Control::default()).unwrap();
            let m =
                Marginals::from_csv(out.distribution.as_deref().expect("DSMC samples")).unwrap();
            m.power_law(1, 1e-6, 1e-2).expect("forty bins").exponent
        })
        .collect();
    let n = exponents.len() as f64;
    let mean = exponents.iter().sum::<f64>() / n;
    let var = exponents.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let err = (var / n).sqrt();
    assert!(
        (mean - expected).abs() < 4.0 * err,
        "exponent {mean} ± {err} against {expected} ({exponents:?})"
    );
    // The test tells the tilt from the bare 1/|C_y|.
    assert!((expected + 1.0).abs() > 20.0 * err, "error {err} too large");
}

#[test]
fn a_run_ends_at_its_ignition_when_asked() {
    let sc = scenario(
        "(method: DSMC, particles: 1000, volume_fraction: 0.003, shear_rate: 1.0,
          drag_time: Some(10.0), initial_temperature: 0.0, seed: 2, warmup: 100.0,
          measure: 2000.0, sample_interval: Some(5.0))",
    );
    let control = Control {
        stop_on_ignition: true,
        ..Control::default()
    };
    let s = run::execute(&sc, &control).unwrap().summary;
    let at = s["ignited_at"][0].as_f64().expect("ignited");
    assert!(at < 2100.0, "{s}");
    assert_eq!(s["state"], "ignited");
    assert!(!s["partial"].as_bool().unwrap());
    assert!(s["simulated_time"].as_f64().unwrap() <= at + 1e-9);
    // The same run without the stop goes on to the end, ignited.
    let s = run::execute(&sc, &Control::default()).unwrap().summary;
    assert!(s["ignited_at"].is_null());
    assert_eq!(s["simulated_time"].as_f64().unwrap(), 2100.0);
    assert_eq!(s["state"], "ignited");
}

/// The protocol's lower critical point: runs from a large variance quench below `St_c1` and
/// stay ignited above it. The composite theory puts it at 4.90 (5.17), the ignited theory's
/// existence limit is `sqrt(171/7) = 4.94`, the paper's simulations "about 5".
#[test]
fn quenching_brackets_the_lower_critical_point() {
    let out = critical(
        "lower",
        "Critical(
            base: (method: DSMC, particles: 1000, volume_fraction: 0.001, shear_rate: 1.0,
                   drag_time: Some(10.0), initial_temperature: 0.0, seed: 1, warmup: 0.0,
                   measure: 1.0),
            seeds: 4,
            sample_interval: 5.0,
            observation_times: [1000.0],
            bisection_steps: 3,
            lower: [(volume_fraction: 0.001, particles: [1000], stokes: [4.0, 4.5, 5.5])],
        )",
    );
    let csv = std::fs::read_to_string(out.join("critical.csv")).unwrap();
    let row: Vec<&str> = csv
        .lines()
        .nth(1)
        .expect("one critical point")
        .split(',')
        .collect();
    let st: f64 = row[4].parse().expect("bracketed");
    let (lo, hi): (f64, f64) = (row[6].parse().unwrap(), row[7].parse().unwrap());
    assert!((4.5..=5.5).contains(&st), "St_c1 = {st}");
    assert!(
        (hi - lo - 1.0 / 8.0).abs() < 1e-12,
        "three halvings of [4.5, 5.5]: {lo}..{hi}"
    );
    for f in [
        "runs.csv",
        "ensembles.csv",
        "critical.json",
        "fig9.png",
        "fig9.svg",
        "fig9.md",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let ensembles = std::fs::read_to_string(out.join("ensembles.csv")).unwrap();
    let fraction = |st: &str| -> f64 {
        let line = ensembles
            .lines()
            .find(|l| l.starts_with(&format!("quenching,{st},")))
            .unwrap_or_else(|| panic!("St = {st} in {ensembles}"));
        line.rsplit(',').next().unwrap().parse().unwrap()
    };
    assert_eq!(fraction("4"), 1.0, "every run quenches well below St_c1");
    assert_eq!(fraction("5.5"), 0.0, "no run quenches well above it");
}

#[test]
fn bad_protocols_are_refused_with_one_line() {
    let dir = scratch_dir("ignition", "bad");
    let base = "base: (method: DSMC, particles: 100, volume_fraction: 0.001, shear_rate: 1.0,
                drag_time: Some(10.0), initial_temperature: 0.0, seed: 1, warmup: 0.0, measure: 1.0)";
    let cases = [
        (
            format!(
                "Critical({base}, seeds: 2, sample_interval: 5.0, observation_times: [100.0], upper: [(stokes: 10.0, particles: [100], volume_fractions: [0.002, 0.001])])"
            ),
            "upper[0].volume_fractions",
        ),
        (
            format!("Critical({base}, seeds: 2, sample_interval: 5.0, observation_time: [100.0])"),
            "observation_time",
        ),
        (
            format!(
                "Critical({base}, seeds: 2, sample_interval: 500.0, observation_times: [100.0], lower: [(volume_fraction: 0.001, particles: [100], stokes: [4.0])])"
            ),
            "sample_interval",
        ),
        (
            format!(
                "Critical({base}, seeds: 2, sample_interval: 5.0, observation_times: [100.0], lower: [(volume_fraction: 1.5, particles: [100], stokes: [4.0])])"
            ),
            "volume_fraction",
        ),
        (
            format!(
                "Critical({}, seeds: 2, sample_interval: 5.0, observation_times: [100.0], lower: [(volume_fraction: 0.001, particles: [100], stokes: [4.0])])",
                base.replace("DSMC", "MD")
            ),
            "base.method",
        ),
    ];
    for (k, (text, needle)) in cases.iter().enumerate() {
        let spec = dir.join(format!("bad{k}.ron"));
        std::fs::write(&spec, text).unwrap();
        let out = scratch("ignition", &format!("bad-out{k}"));
        let o = shearbox(&[
            "critical",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "case {k}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "case {k}: {e}");
        assert!(e.contains(needle), "case {k}: {e}");
        assert!(!out.exists(), "case {k}: nothing is written");
    }
}

#[test]
fn an_interrupted_protocol_stops_within_a_look_and_writes_what_it_has() {
    let dir = scratch_dir("ignition", "interrupt");
    let spec = dir.join("p.ron");
    // Quenched runs watched for 10^6 time units in looks of 5: each look is far shorter than
    // the engine's polling period, and a run takes minutes.
    std::fs::write(
        &spec,
        "Critical(
            base: (method: DSMC, particles: 20000, volume_fraction: 0.0001, shear_rate: 1.0,
                   drag_time: Some(10.0), initial_temperature: 0.0, seed: 1, warmup: 0.0,
                   measure: 1.0),
            seeds: 2,
            sample_interval: 5.0,
            observation_times: [1000000.0],
            upper: [(stokes: 10.0, particles: [20000], volume_fractions: [0.0001, 0.01])],
        )",
    )
    .unwrap();
    let out = dir.join("out");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args([
            "critical",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let sent = std::time::Instant::now();
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if sent.elapsed().as_secs() > 20 {
            let _ = child.kill();
            panic!("still running 20 s after Ctrl-C");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(130));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("critical.json")).unwrap()).unwrap();
    assert_eq!(meta["partial"], true);
}

#[test]
fn a_limit_protocol_draws_the_critical_point_against_n_and_t_obs() {
    let out = critical(
        "limit",
        "Critical(
            base: (method: DSMC, particles: 100, volume_fraction: 0.001, shear_rate: 1.0,
                   drag_time: Some(10.0), initial_temperature: 0.0, seed: 1, warmup: 0.0,
                   measure: 1.0),
            seeds: 8,
            sample_interval: 5.0,
            observation_times: [100.0, 300.0, 1000.0],
            bisection_steps: 1,
            upper: [(stokes: 10.0, particles: [100, 300, 1000],
                     volume_fractions: [2e-4, 4e-4, 8e-4, 1.6e-3, 3.2e-3, 6.4e-3])],
            figure: Limit,
        )",
    );
    for f in ["critical-limit.png", "critical-limit.svg"] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert!(!out.join("fig9.png").exists());
    let md = std::fs::read_to_string(out.join("critical-limit.md")).unwrap();
    // Nine critical points (three N, three t_obs), two fits over the six with t_obs >= 300,
    // the settled state of each N.
    let rows = |prefix: &str| md.lines().filter(|l| l.starts_with(prefix)).count();
    assert_eq!(rows("| 10 | 100 | "), 3, "{md}");
    assert_eq!(rows("| 10 | 6 | "), 2, "{md}");
    assert_eq!(rows("| 10 | 2.0000e-4 |"), 3, "{md}");
    // The quenched state's fastest particle is faster in a larger system.
    let speeds: Vec<f64> = md
        .lines()
        .filter(|l| l.starts_with("| 10 | 2.0000e-4 |"))
        .map(|l| l.split('|').nth(6).unwrap().trim().parse().unwrap())
        .collect();
    assert!(speeds.windows(2).all(|w| w[0] < w[1]), "{speeds:?}");
}
