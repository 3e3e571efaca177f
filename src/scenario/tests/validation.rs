//! Range checks and their messages.

use super::*;

#[test]
fn validation_messages() {
    let base = quickstart();
    let md_step = Scenario {
        time_step: Some(0.1),
        ..base.clone()
    };
    assert_eq!(
        message(md_step.validate(), "time_step"),
        "time_step does not apply to method: MD; remove it (or set time_step: None), or use method: DSMC"
    );
    let md_enskog = Scenario {
        enskog: true,
        ..base.clone()
    };
    message(md_enskog.validate(), "enskog");
    let dsmc = Scenario {
        method: Method::DSMC,
        time_step: Some(0.1),
        enskog: true,
        ..base.clone()
    };
    assert!(dsmc.validate().is_ok());
    let bad_step = Scenario {
        time_step: Some(-1.0),
        ..dsmc.clone()
    };
    message(bad_step.validate(), "time_step = -1.0 is out of range");
    let one = Scenario {
        particles: 1,
        ..base.clone()
    };
    assert_eq!(
        message(one.validate(), "particles"),
        "particles = 1: need at least 2 particles"
    );
    let bad: Vec<(Scenario, &str)> = vec![
        (
            Scenario {
                volume_fraction: 0.0,
                ..base.clone()
            },
            "volume_fraction",
        ),
        (
            Scenario {
                volume_fraction: 0.6,
                ..base.clone()
            },
            "volume_fraction",
        ),
        (
            Scenario {
                volume_fraction: f64::NAN,
                ..base.clone()
            },
            "volume_fraction = NaN",
        ),
        (
            Scenario {
                shear_rate: -1.0,
                ..base.clone()
            },
            "shear_rate",
        ),
        (
            Scenario {
                shear_rate: f64::INFINITY,
                ..base.clone()
            },
            "shear_rate = inf",
        ),
        (
            Scenario {
                drag_time: Some(0.0),
                ..base.clone()
            },
            "drag_time",
        ),
        (
            Scenario {
                drag_time: Some(f64::NAN),
                ..base.clone()
            },
            "drag_time",
        ),
        (
            Scenario {
                initial_temperature: -0.5,
                ..base.clone()
            },
            "initial_temperature",
        ),
        (
            Scenario {
                warmup: -1.0,
                ..base.clone()
            },
            "warmup",
        ),
        (
            Scenario {
                warmup: f64::INFINITY,
                ..base.clone()
            },
            "warmup",
        ),
        (
            Scenario {
                measure: 0.0,
                ..base.clone()
            },
            "measure",
        ),
        (
            Scenario {
                restitution: 0.0,
                ..base.clone()
            },
            "restitution",
        ),
        (
            Scenario {
                restitution: 1.01,
                ..base.clone()
            },
            "restitution",
        ),
        (
            Scenario {
                sample_interval: Some(0.0),
                ..base.clone()
            },
            "sample_interval",
        ),
        (
            Scenario {
                sample_interval: Some(300.5),
                ..base.clone()
            },
            "sample_interval = 300.5",
        ),
        (
            Scenario {
                max_events: Some(0),
                ..base.clone()
            },
            "max_events = 0",
        ),
    ];
    for (scenario, needle) in bad {
        let msg = message(scenario.validate(), needle);
        assert!(msg.contains("is out of range: it must be"), "{msg}");
    }
}

#[test]
fn validation_accepts_the_edges() {
    let base = quickstart();
    let edges = [
        Scenario {
            particles: 2,
            ..base.clone()
        },
        Scenario {
            volume_fraction: 0.599,
            ..base.clone()
        },
        Scenario {
            shear_rate: 0.0,
            drag_time: None,
            ..base.clone()
        },
        Scenario {
            initial_temperature: 0.0,
            warmup: 0.0,
            ..base.clone()
        },
        Scenario {
            restitution: 1.0,
            ..base.clone()
        },
        Scenario {
            sample_interval: Some(300.0),
            ..base.clone()
        },
        Scenario {
            max_events: Some(1),
            ..base.clone()
        },
    ];
    for scenario in edges {
        assert!(scenario.validate().is_ok(), "{scenario:?}");
    }
}

#[test]
fn stokes_number() {
    let base = quickstart();
    assert_eq!(
        Scenario {
            shear_rate: 2.0,
            ..base.clone()
        }
        .stokes(),
        Some(20.0)
    );
    assert_eq!(
        Scenario {
            shear_rate: 0.0,
            ..base.clone()
        }
        .stokes(),
        None
    );
    assert_eq!(
        Scenario {
            drag_time: None,
            ..base
        }
        .stokes(),
        None
    );
}
