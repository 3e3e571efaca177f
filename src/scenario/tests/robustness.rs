//! No input panics or breaks the one-line rule.

use super::*;

#[test]
fn user_text_cannot_break_the_line() {
    let msg = message(
        Scenario::from_ron_str("(\n  bogus: 1)", "a\nb.ron"),
        "a\\nb.ron:2:3: unknown field `bogus`",
    );
    assert!(!msg.contains('\n'));
    assert_eq!(one_line("x\u{2028}y\r"), "x\\u{2028}y\\r");
}

#[test]
fn edit_distance_basics() {
    assert_eq!(edit_distance("", "abc"), 3);
    assert_eq!(edit_distance("kitten", "sitting"), 3);
    assert_eq!(edit_distance("seed", "seed"), 0);
}

fn finite_or_infinite() -> impl Strategy<Value = f64> {
    use proptest::num::f64::{INFINITE, NEGATIVE, NORMAL, POSITIVE, SUBNORMAL, ZERO};
    POSITIVE | NEGATIVE | NORMAL | SUBNORMAL | ZERO | INFINITE
}

fn any_scenario() -> impl Strategy<Value = Scenario> {
    let f = finite_or_infinite;
    (
        (
            prop_oneof![Just(Method::MD), Just(Method::DSMC)],
            any::<usize>(),
            f(),
            f(),
        ),
        (proptest::option::of(f()), f(), any::<u64>(), f(), f()),
        (f(), proptest::option::of(f()), any::<bool>()),
        (
            proptest::option::of(any::<u64>()),
            proptest::option::of(f()),
            any::<bool>(),
            proptest::option::of(f()),
        ),
        proptest::option::of((any::<bool>(), any::<u64>(), f(), any::<bool>())),
    )
        .prop_map(|(a, b, c, d, e)| Scenario {
            method: a.0,
            particles: a.1,
            volume_fraction: a.2,
            shear_rate: a.3,
            drag_time: b.0,
            initial_temperature: b.1,
            seed: b.2,
            warmup: b.3,
            measure: b.4,
            restitution: c.0,
            sample_interval: c.1,
            max_events: d.0,
            time_step: d.1,
            enskog: d.2,
            nonlinear_drag: d.3,
            velocity_distribution: c.2,
            output: e.map(|(named, state_every, scene_fps, collisions)| Output {
                state_every,
                scene_fps,
                collisions,
                ..Output::new(if named { "run.mcap" } else { "" })
            }),
        })
}

/// Reading (and validating whatever parses) must not panic, and every
/// error must be one line.
fn check_total(result: Result<Scenario, ScenarioError>) {
    let error = match result {
        Ok(scenario) => scenario.validate().err(),
        Err(error) => Some(error),
    };
    if let Some(error) = error {
        let text = error.to_string();
        assert!(!text.contains('\n'), "not one line: {text}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn any_scenario_round_trips(scenario in any_scenario()) {
        let text = scenario.to_ron_string();
        prop_assert_eq!(Scenario::from_ron_str(&text, "rt").unwrap(), scenario);
    }

    #[test]
    fn random_text_never_panics(text in any::<String>()) {
        check_total(Scenario::from_ron_str(&text, "r"));
    }

    #[test]
    fn ron_like_text_never_panics(text in "[(){}\\[\\],:a-z_A-Z0-9.\"' \n#!/*=-]{0,200}") {
        check_total(Scenario::from_ron_str(&text, "r"));
    }

    #[test]
    fn mutated_scenarios_never_panic(
        edits in proptest::collection::vec(
            (any::<prop::sample::Index>(), 0..3u8, proptest::char::any()),
            1..8,
        )
    ) {
        let mut chars: Vec<char> = QUICKSTART.chars().collect();
        for (index, op, c) in edits {
            let at = index.index(chars.len() + 1);
            match op {
                0 => chars.insert(at, c),
                1 if at < chars.len() => { chars.remove(at); }
                _ if at < chars.len() => chars[at] = c,
                _ => chars.push(c),
            }
        }
        let text: String = chars.into_iter().collect();
        check_total(Scenario::from_ron_str(&text, "m"));
    }

    #[test]
    fn random_overrides_never_panic(overrides in proptest::collection::vec("[a-z_]{0,20}=?[a-zA-Z0-9.()\"\n/-]{0,12}", 0..4)) {
        let refs: Vec<&str> = overrides.iter().map(String::as_str).collect();
        check_total(parse_with(QUICKSTART, &refs));
    }
}
