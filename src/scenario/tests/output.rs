//! The `output` section: its shapes, defaults, and the messages for its mistakes.

use super::*;

/// Quickstart with `output: <value>` appended.
fn with_output(value: &str) -> String {
    let end = QUICKSTART.rfind(')').unwrap();
    format!("{}    output: {value},\n)", &QUICKSTART[..end])
}

#[test]
fn an_output_section_reads_in_every_shape_with_the_cli_defaults() {
    let expected = Some(Output::new("run.mcap"));
    for value in [
        r#"Some((mcap: "run.mcap"))"#,
        r#"(mcap: "run.mcap")"#,
        r#"Some(( mcap: "run.mcap", ))"#,
    ] {
        let sc = parse_with(&with_output(value), &[]).unwrap();
        assert_eq!(sc.output, expected, "{value}");
    }
    let default = Output::new("x");
    assert_eq!(default.state_every, crate::scenario::DEFAULT_STATE_EVERY);
    assert_eq!(default.scene_fps, crate::scenario::DEFAULT_SCENE_FPS);
    let full = parse_with(
        &with_output(
            r#"Some((mcap: "/tmp/a.mcap", state_every: 0, scene_fps: 2.5, scene_particles: Some(7),
               collisions: true, compression: None))"#,
        ),
        &[],
    )
    .unwrap();
    assert_eq!(
        full.output,
        Some(Output {
            mcap: "/tmp/a.mcap".into(),
            state_every: 0,
            scene_fps: 2.5,
            scene_particles: Some(7),
            collisions: true,
            compression: crate::scenario::Compress::None,
        })
    );
    full.validate().unwrap();
    assert_eq!(
        Scenario::from_ron_str(&full.to_ron_string(), "rt").unwrap(),
        full
    );
    assert_eq!(parse_with(&with_output("None"), &[]).unwrap().output, None);
    // An override replaces or removes the section.
    let replaced = parse_with(&with_output("None"), &[r#"output=(mcap: "b.mcap")"#]).unwrap();
    assert_eq!(replaced.output, Some(Output::new("b.mcap")));
    let removed = parse_with(&with_output(r#"(mcap: "b.mcap")"#), &["output=None"]).unwrap();
    assert_eq!(removed.output, None);
}

#[test]
fn output_mistakes_are_named_with_their_place_and_fix() {
    let at = |value: &str, needle: &str| {
        let text = with_output(value);
        message(parse_with(&text, &[]), needle)
    };
    let unknown = at(r#"Some((mcap: "a.mcap", colisions: true))"#, "x.ron:");
    assert!(
        unknown.contains("unknown field `colisions` in `output` (did you mean `collisions`?)"),
        "{unknown}"
    );
    assert!(
        unknown.contains("its fields are: mcap, state_every"),
        "{unknown}"
    );
    let line = QUICKSTART.lines().count();
    assert!(
        unknown.starts_with(&format!("x.ron:{line}:")),
        "the section's line: {unknown}"
    );
    let wrong = at(
        r#"(mcap: "a.mcap", state_every: 1.5)"#,
        "field `state_every` of `output`",
    );
    assert!(wrong.contains("e.g. `state_every: 1000`"), "{wrong}");
    at(r#"(mcap: 3)"#, "field `mcap` of `output`");
    at(
        r#"(mcap: "a", compression: Gzip)"#,
        "field `compression` of `output`",
    );
    at(
        r#"(mcap: "a", collisions: 1)"#,
        "field `collisions` of `output`",
    );
    at(
        r#"(mcap: "a", scene_particles: -1)"#,
        "field `scene_particles`",
    );
    at(
        r#"(mcap: "a", mcap: "b")"#,
        "field `mcap` is given more than once",
    );
    at(r#"(state_every: 10)"#, "`output` has no `mcap` file");
    at(r#""run.mcap""#, "field `output` has the wrong type");
    let typed = message(
        parse_with(QUICKSTART, &[r#"output=(mcap: "a", scene_fsp: 1.0)"#]),
        "override `output=",
    );
    assert!(typed.contains("did you mean `scene_fps`?"), "{typed}");

    let valid = |value: &str| parse_with(&with_output(value), &[]).unwrap();
    message(
        valid(r#"(mcap: "a", scene_fps: -1.0)"#).validate(),
        "output.scene_fps = -1.0",
    );
    message(
        valid(r#"(mcap: "a", scene_fps: inf)"#).validate(),
        "output.scene_fps = inf",
    );
    message(valid(r#"(mcap: "")"#).validate(), "output.mcap");
    let dsmc = Scenario {
        method: Method::DSMC,
        ..valid(r#"(mcap: "a")"#)
    };
    message(dsmc.validate(), "output does not apply to method: DSMC");
}
