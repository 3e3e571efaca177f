//! Reading scenarios: files, overrides, and the messages for what is wrong with them.

use super::*;
use proptest::prelude::*;
use std::path::PathBuf;

mod output;
mod robustness;
mod validation;

pub(super) const QUICKSTART: &str = include_str!("../../../scenarios/quickstart.ron");

pub(super) fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

pub(super) fn quickstart() -> Scenario {
    Scenario {
        method: Method::MD,
        particles: 1000,
        volume_fraction: 0.01,
        shear_rate: 1.0,
        drag_time: Some(10.0),
        initial_temperature: 3000.0,
        seed: 1,
        warmup: 20.0,
        measure: 300.0,
        restitution: 1.0,
        sample_interval: None,
        max_events: None,
        time_step: None,
        enskog: false,
        nonlinear_drag: None,
        velocity_distribution: false,
        output: None,
    }
}

/// The message of `result`'s error, checked to be one line naming `needle`.
pub(super) fn message<T: fmt::Debug>(result: Result<T, ScenarioError>, needle: &str) -> String {
    let text = result.expect_err("expected an error").to_string();
    assert!(!text.contains('\n'), "not one line: {text}");
    assert!(text.contains(needle), "`{needle}` not in: {text}");
    text
}

pub(super) fn parse_with(text: &str, overrides: &[&str]) -> Result<Scenario, ScenarioError> {
    let overrides = overrides
        .iter()
        .map(|text| parse_override(text))
        .collect::<Result<Vec<_>, _>>()?;
    parse(text, "x.ron", &overrides, Retired::Reject)
}

/// `QUICKSTART` without the line that sets `field`.
pub(super) fn without(field: &str) -> String {
    let prefix = format!("{field}:");
    QUICKSTART
        .lines()
        .filter(|line| !line.trim_start().starts_with(&prefix))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn scenario_files_load_and_validate() {
    let quick = Scenario::load(&scenario_path("quickstart.ron"), &[]).unwrap();
    assert_eq!(quick, quickstart());
    assert_eq!(quick.stokes(), Some(10.0));
    let equilibrium = Scenario::load(&scenario_path("equilibrium.ron"), &[]).unwrap();
    let expected = Scenario {
        particles: 2000,
        volume_fraction: 0.3,
        shear_rate: 0.0,
        drag_time: None,
        initial_temperature: 1.0,
        measure: 100.0,
        ..quickstart()
    };
    assert_eq!(equilibrium, expected);
    assert_eq!(equilibrium.stokes(), None);
}

/// The commented-out optional fields in quickstart.ron document the
/// defaults; uncommenting them must not change anything.
#[test]
fn documented_defaults_are_the_defaults() {
    let mut uncommented = 0;
    let text: Vec<String> = QUICKSTART
        .lines()
        .map(|line| {
            let rest = line.trim_start().strip_prefix("// ");
            match rest.and_then(|rest| rest.split_once(':')) {
                Some((name, _)) if field_spec(name).is_some() => {
                    uncommented += 1;
                    rest.unwrap_or_default().to_owned()
                }
                _ => line.to_owned(),
            }
        })
        .collect();
    assert_eq!(uncommented, 3);
    let parsed = Scenario::from_ron_str(&text.join("\n"), "q").unwrap();
    assert_eq!(parsed, quickstart());
}

#[test]
fn field_table_matches_serde() {
    // With every field written out: an absent output section and a false
    // velocity_distribution are left out.
    let full = Scenario {
        output: Some(Output::new("run.mcap")),
        velocity_distribution: true,
        ..quickstart()
    };
    assert!(!quickstart().to_ron_string().contains("output"));
    assert!(
        !quickstart()
            .to_ron_string()
            .contains("velocity_distribution")
    );
    let text = full.to_ron_string();
    let RawScenario(pairs) = ron_options().from_str(&text).unwrap();
    let serde_names: Vec<&str> = pairs.iter().map(|&(key, _)| key).collect();
    let table_names: Vec<&str> = FIELDS.iter().map(|spec| spec.name).collect();
    assert_eq!(serde_names, table_names);
}

#[test]
fn field_examples_are_valid_values() {
    for spec in &FIELDS {
        let assignment = format!("{}={}", spec.name, spec.example);
        let scenario = parse_with(QUICKSTART, &[assignment.as_str()]).unwrap();
        scenario.validate().unwrap();
    }
}

#[test]
fn round_trip_through_ron() {
    let full = Scenario {
        restitution: 0.9,
        sample_interval: Some(0.25),
        max_events: Some(1_000_000),
        output: Some(Output {
            collisions: true,
            ..Output::new("logs/run.mcap")
        }),
        ..quickstart()
    };
    for scenario in [quickstart(), full] {
        let text = scenario.to_ron_string();
        assert!(text.contains('\n'), "not pretty: {text}");
        assert_eq!(Scenario::from_ron_str(&text, "rt").unwrap(), scenario);
    }
}

#[test]
fn omitted_optional_fields_take_defaults() {
    let text = "(method: MD, particles: 10, volume_fraction: 0.1, shear_rate: 1, \
                drag_time: None, initial_temperature: 0, seed: 3, warmup: 0, measure: 1)";
    let scenario = Scenario::from_ron_str(text, "t").unwrap();
    assert_eq!(scenario.restitution, 1.0);
    assert_eq!(scenario.sample_interval, None);
    assert_eq!(scenario.max_events, None);
    assert_eq!(scenario.effective_sample_interval(), 1.0 / 200.0);
    let named = format!("Scenario{text}");
    assert_eq!(Scenario::from_ron_str(&named, "t").unwrap(), scenario);
}

#[test]
fn options_accept_bare_values_and_some() {
    for (value, expected) in [
        ("10.5", Some(10.5)),
        ("Some(10.5)", Some(10.5)),
        ("None", None),
    ] {
        let text = QUICKSTART.replace("Some(10.0)", value);
        let scenario = Scenario::from_ron_str(&text, "t").unwrap();
        assert_eq!(scenario.drag_time, expected, "drag_time: {value}");
    }
}

#[test]
fn syntax_error_has_file_line_and_column() {
    let text = "(\n    method: MD,\n    particles: 1000\n    seed: 1,\n)";
    let text = message(
        Scenario::from_ron_str(text, "scenarios/x.ron"),
        "scenarios/x.ron:4:",
    );
    assert!(text.starts_with("scenarios/x.ron:4:5: "), "{text}");
}

#[test]
fn unknown_field_suggests_the_closest() {
    let text = QUICKSTART.replace("volume_fraction:", "volume_fracton:");
    let line = text
        .lines()
        .position(|l| l.contains("volume_fracton"))
        .unwrap();
    let msg = message(
        Scenario::from_ron_str(&text, "scenarios/x.ron"),
        "unknown field `volume_fracton` (did you mean `volume_fraction`?); fields are: method, particles,",
    );
    assert!(
        msg.starts_with(&format!("scenarios/x.ron:{}:5: ", line + 1)),
        "{msg}"
    );
    assert!(
        msg.ends_with("sample_interval, max_events, time_step, enskog, nonlinear_drag, velocity_distribution, output"),
        "{msg}"
    );
}

#[test]
fn suggestions() {
    assert_eq!(closest_field("Particles"), Some("particles"));
    assert_eq!(closest_field("temperature"), Some("initial_temperature"));
    assert_eq!(closest_field("seeds"), Some("seed"));
    assert_eq!(closest_field("zzzz"), None);
    let text = QUICKSTART.replace("seed:", "colour:");
    let msg = message(Scenario::from_ron_str(&text, "x.ron"), "`colour`");
    assert!(!msg.contains("did you mean"), "{msg}");
}

#[test]
fn duplicate_field() {
    let text = QUICKSTART.replace("seed: 1,", "seed: 1, seed: 2,");
    message(
        Scenario::from_ron_str(&text, "x.ron"),
        "field `seed` is given more than once",
    );
}

#[test]
fn missing_field_is_named() {
    let msg = message(
        Scenario::from_ron_str(&without("seed"), "scenarios/x.ron"),
        "scenarios/x.ron: missing field `seed`",
    );
    assert!(msg.contains("`seed=1`"), "{msg}");
}

#[test]
fn wrong_type_names_the_field_and_its_position() {
    let cases = [
        ("particles: 1000", "particles: \"many\"", "particles"),
        ("particles: 1000", "particles: 1.5", "particles"),
        ("particles: 1000", "particles: -3", "particles"),
        ("method: MD", "method: md", "method"),
        (
            "drag_time: Some(10.0)",
            "drag_time: Some(Some(1.0))",
            "drag_time",
        ),
        ("seed: 1", "seed: [1]", "seed"),
    ];
    for (from, to, field) in cases {
        let text = QUICKSTART.replace(&format!("\n    {from},"), &format!("\n    {to},"));
        let line = 1 + text
            .lines()
            .position(|l| l.trim_start() == format!("{to},"))
            .unwrap();
        let col = 5 + field.len() + 2;
        let msg = message(
            Scenario::from_ron_str(&text, "x.ron"),
            &format!("x.ron:{line}:{col}: field `{field}` has the wrong type"),
        );
        assert!(msg.contains(&format!("e.g. `{field}: ")), "{msg}");
    }
}

#[test]
fn override_changes_value_and_keeps_the_rest() {
    let path = scenario_path("quickstart.ron");
    let overrides = ["particles=500".to_owned(), "drag_time=Some(5.0)".to_owned()];
    let scenario = Scenario::load(&path, &overrides).unwrap();
    let expected = Scenario {
        particles: 500,
        drag_time: Some(5.0),
        ..quickstart()
    };
    assert_eq!(scenario, expected);
}

#[test]
fn override_options_bare_or_none() {
    let bare = parse_with(QUICKSTART, &["drag_time=5.0"]).unwrap();
    assert_eq!(bare.drag_time, Some(5.0));
    let none = parse_with(QUICKSTART, &["drag_time = None", "max_events=7"]).unwrap();
    assert_eq!(none.drag_time, None);
    assert_eq!(none.max_events, Some(7));
    let last_wins = parse_with(QUICKSTART, &["seed=2", "seed=3", "method=MD"]).unwrap();
    assert_eq!(last_wins.seed, 3);
}

#[test]
fn override_supplies_a_missing_field() {
    let scenario = parse_with(&without("seed"), &["seed=9"]).unwrap();
    assert_eq!(
        scenario,
        Scenario {
            seed: 9,
            ..quickstart()
        }
    );
}

#[test]
fn override_errors() {
    message(
        parse_with(QUICKSTART, &["particles500"]),
        "override `particles500` is not of the form field=value",
    );
    message(
        parse_with(QUICKSTART, &["=5"]),
        "not of the form field=value",
    );
    message(parse_with(QUICKSTART, &["seed="]), "override `seed=`");
    message(
        parse_with(QUICKSTART, &["volume_fracton=0.1"]),
        "override `volume_fracton=0.1`: unknown field `volume_fracton` (did you mean `volume_fraction`?)",
    );
    message(
        parse_with(QUICKSTART, &["drag_time=Some(5"]),
        "override `drag_time=Some(5`: ",
    );
    message(
        parse_with(QUICKSTART, &["particles=lots"]),
        "override `particles=lots`: field `particles` has the wrong type",
    );
    message(parse_with(QUICKSTART, &["seed=1.5"]), "e.g. `seed=1`");
    message(parse_with(QUICKSTART, &["seed=\"a\nb\""]), "seed");
}

#[test]
fn overrides_are_checked_before_the_file_is_read() {
    let missing = Path::new("/nonexistent/shearbox/x.ron");
    let result = Scenario::load(missing, &["partcles=5".to_owned()]);
    message(result, "did you mean `particles`?");
}

#[test]
fn unreadable_file_names_path_and_reason() {
    let missing = Path::new("/nonexistent/shearbox/x.ron");
    let error = Scenario::load(missing, &[]).unwrap_err();
    let reason = match &error {
        ScenarioError::Unreadable { reason, .. } => reason.to_string(),
        other => panic!("wrong variant: {other:?}"),
    };
    let msg = message(
        Err::<(), _>(error),
        "/nonexistent/shearbox/x.ron: cannot read",
    );
    assert!(msg.contains(&reason), "{msg}");
}

#[test]
fn load_validates() {
    let path = scenario_path("quickstart.ron");
    let result = Scenario::load(&path, &["volume_fraction=0.7".to_owned()]);
    let msg = message(result, "volume_fraction");
    assert_eq!(
        msg,
        "volume_fraction = 0.7 is out of range: it must be in (0, 0.6)"
    );
}

#[test]
fn retired_blocks_is_refused_with_its_reason_but_dropped_from_records() {
    let text = QUICKSTART.replace("seed: 1,", "seed: 1,\n    blocks: 20,");
    let msg = message(
        Scenario::from_ron_str(&text, "scenarios/x.ron"),
        "field `blocks` was retired: error bars choose their own correlation window",
    );
    assert!(
        msg.starts_with("scenarios/x.ron:") && msg.ends_with("; delete it"),
        "{msg}"
    );
    let dir = std::env::temp_dir().join(format!("shearbox-retired-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("q.ron");
    std::fs::write(&path, QUICKSTART).unwrap();
    message(
        Scenario::load(&path, &["blocks=40".to_string()]),
        "override `blocks=40`: field `blocks` was retired",
    );
    std::fs::remove_dir_all(&dir).unwrap();
    // A log written by an older build recorded `blocks`; it still reads, as the same scenario.
    assert_eq!(
        Scenario::from_recorded(&text, "the log's metadata").unwrap(),
        Scenario::from_ron_str(QUICKSTART, "q").unwrap()
    );
}
