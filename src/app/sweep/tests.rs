use super::*;

const BASE: &str = "base: (method: MD, particles: 50, volume_fraction: 0.01, shear_rate: 1.0,
    drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1, warmup: 0.0, measure: 1.0)";

fn sweep(rest: &str) -> Result<Sweep, SweepError> {
    Sweep::from_ron_str(&format!("Sweep({BASE}, {rest})"), "test.ron")
}

#[test]
fn a_grid_is_every_combination() {
    let s = sweep(r#"grid: { "drag_time": [5.0, 10.0], "seed": [1, 2, 3] }"#).unwrap();
    assert_eq!(s.points.len(), 6);
    assert_eq!(s.varied, ["drag_time", "seed"]);
    assert_eq!(s.points[4].scenario.drag_time, Some(10.0));
    assert_eq!(s.points[4].scenario.seed, 2);
    assert_eq!(s.points[4].label, "004_drag_time=10.0_seed=2");
}

#[test]
fn a_list_changes_only_its_fields() {
    let s =
        sweep(r#"points: [{ "drag_time": 20.0, "measure": 5.0 }, { "particles": 60 }]"#).unwrap();
    assert_eq!(s.points[0].scenario.measure, 5.0);
    assert_eq!(s.points[0].scenario.particles, 50);
    assert_eq!(s.points[1].scenario.particles, 60);
    assert_eq!(s.points[1].scenario.drag_time, Some(10.0));
}

#[test]
fn theory_start_sets_the_ignited_temperature() {
    let s = sweep(r#"grid: { "drag_time": [3.0, 10.0] }, start: Theory"#).unwrap();
    // Below St = sqrt(171/7) there is no ignited state: the base value stays.
    assert_eq!(s.points[0].scenario.initial_temperature, 3000.0);
    // docs/physics.md §8 at St = 10: Theta = 0.87158, sqrt(T) = 5 sqrt(pi) St Theta / (144 phi).
    let root_t = 5.0 * std::f64::consts::PI.sqrt() * 10.0 * 0.87158 / 1.44;
    let t = s.points[1].scenario.initial_temperature;
    assert!((t / (root_t * root_t) - 1.0).abs() < 1e-4, "{t}");
}

fn message(r: Result<Sweep, SweepError>) -> String {
    let m = r.expect_err("must be rejected").to_string();
    assert!(!m.contains('\n'), "one line: {m}");
    m
}

#[test]
fn bad_sweeps_are_rejected_with_a_line_naming_the_problem() {
    let m = message(sweep(r#"grid: { "drag_tme": [5.0] }"#));
    assert!(m.contains("drag_tme") && m.contains("drag_time"), "{m}");
    let m = message(sweep(r#"grid: { "particles": [1.5] }"#));
    assert!(m.contains("particles") && m.contains("point 0"), "{m}");
    let m = message(sweep(r#"grid: { "drag_time": [] }"#));
    assert!(m.contains("empty"), "{m}");
    let m = message(sweep(r#"points: []"#));
    assert!(m.contains("no points"), "{m}");
    let m = message(sweep(""));
    assert!(m.contains("exactly one of"), "{m}");
    let m = message(sweep(
        r#"grid: { "volume_fraction": [0.01, 0.02] }, mode: Ramp"#,
    ));
    assert!(m.contains("volume_fraction") && m.contains("Ramp"), "{m}");
    let m = message(sweep(r#"grid: { "seed": [1] }, replicas: 0"#));
    assert!(m.contains("replicas"), "{m}");
    let m = message(sweep(r#"grid: { "seed": [1] }, colour: 3"#));
    assert!(m.contains("colour"), "{m}");
}

#[test]
fn base_errors_point_into_the_sweep_file() {
    let text = "Sweep(\n  base: (method: MD, particles: 50, volume_fraction: 0.01, shear_rate: 1.0,\n  drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1, warmup: 0.0, measure: 1.0,\n  partciles: 3),\n  grid: { \"seed\": [1] })";
    let m = Sweep::from_ron_str(text, "f.ron").unwrap_err().to_string();
    assert!(m.starts_with("f.ron:4:3"), "{m}");
}

#[test]
fn a_sweep_whose_scenarios_would_log_is_refused() {
    let logged = BASE.replace(
        "measure: 1.0)",
        r#"measure: 1.0, output: (mcap: "a.mcap"))"#,
    );
    let text = format!(r#"Sweep({logged}, grid: {{ "seed": [1, 2] }})"#);
    let err = Sweep::from_ron_str(&text, "test.ron")
        .unwrap_err()
        .to_string();
    assert!(err.contains("output does not apply to a sweep"), "{err}");
    let point = sweep(r#"points: [{ "output": Some((mcap: "b.mcap")) }]"#).unwrap_err();
    assert!(point.to_string().contains("point 0"), "{point}");
}
