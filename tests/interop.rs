//! Interoperability: the official Python `mcap` reader reads a shearbox log (schemas, channels,
//! message counts, the last `/state` and every `/collisions` message decoded), and every `/scene`
//! message validates against Foxglove's own SceneUpdate JSON Schema (from the @foxglove/schemas
//! package).
//!
//! Needs tools from the package registries, so it is ignored by a plain `cargo test`; `.ci/run`
//! sets them up with `tests/interop/setup.sh DIR` and runs it with `SHEARBOX_INTEROP=DIR`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use shearbox::app::run;
use shearbox::app::run::Control;
use shearbox::io::log::{LogSpec, encode, scene};
use shearbox::scenario::Scenario;

const SCENARIO: &str = "(method: MD, particles: 60, volume_fraction: 0.05, shear_rate: 1.0,
  drag_time: Some(5.0), initial_temperature: 50.0, seed: 4, warmup: 0.2, measure: 1.0)";

#[test]
#[ignore = "needs Python's mcap and Foxglove's schemas: run tests/interop/setup.sh DIR, then SHEARBOX_INTEROP=DIR"]
fn python_reads_the_log_and_foxglove_accepts_its_scenes() {
    let tools = PathBuf::from(
        std::env::var("SHEARBOX_INTEROP")
            .expect("SHEARBOX_INTEROP names the folder tests/interop/setup.sh set up"),
    );
    let dir = std::env::temp_dir().join(format!("shearbox-interop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let sc = Scenario::from_ron_str(SCENARIO, "test").unwrap();
    let spec = LogSpec {
        state_every: 50,
        scene_fps: 20.0,
        collisions: true,
        ..LogSpec::new(&path)
    };
    run::run_logged(&sc, &Control::default(), &spec).unwrap();

    let buf = std::fs::read(&path).unwrap();
    let mut counts = BTreeMap::<String, u64>::new();
    let (mut last_state, mut collisions) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match m.channel.topic.as_str() {
            "/state" => last_state = m.data.into_owned(),
            "/collisions" => collisions.push(m.data.into_owned()),
            _ => {}
        }
    }

    let out = Command::new(tools.join("venv/bin/python"))
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/interop/read_log.py"
        ))
        .arg(&path)
        .arg(tools.join("SceneUpdate.json"))
        .output()
        .expect("the virtual environment's python runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();

    let expected = [
        ("/state", "shearbox.State", "shearbox.le", "shearbox.le"),
        (
            "/collisions",
            "shearbox.Collision",
            "shearbox.le",
            "shearbox.le",
        ),
        ("/observables", "shearbox.Observables", "jsonschema", "json"),
        ("/scene", "foxglove.SceneUpdate", "jsonschema", "json"),
    ];
    let topics = read["topics"].as_object().unwrap();
    assert_eq!(topics.len(), expected.len(), "{topics:?}");
    for (topic, schema, schema_encoding, message_encoding) in expected {
        let t = &topics[topic];
        assert_eq!(t["schema"], schema, "{topic}");
        assert_eq!(t["schema_encoding"], schema_encoding, "{topic}");
        assert_eq!(t["message_encoding"], message_encoding, "{topic}");
        assert!(counts[topic] > 0, "{topic}");
        assert_eq!(t["messages"], counts[topic], "{topic}");
        assert_eq!(read["summary_counts"][topic], counts[topic], "{topic}");
    }
    assert_eq!(read["scene_valid"], counts["/scene"]);
    assert_eq!(read["observables_valid"], counts["/observables"]);
    assert_eq!(read["metadata"]["shearbox"]["seed"], "4");

    // The schema the log carries for /scene is Foxglove's, unchanged.
    let official: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tools.join("SceneUpdate.json")).unwrap()).unwrap();
    let carried: serde_json::Value = serde_json::from_str(scene::SCENE_SCHEMA_TEXT).unwrap();
    assert_eq!(carried, official);

    let ours = encode::decode_state(&last_state).unwrap();
    let theirs = &read["last_state"];
    assert_eq!(theirs["version"], encode::STATE_VERSION);
    assert_eq!(theirs["t"].as_f64().unwrap(), ours.time);
    assert_eq!(theirs["offset"].as_f64().unwrap(), ours.offset);
    assert_eq!(theirs["collisions"], ours.collisions);
    let particles = theirs["particles"].as_array().unwrap();
    assert_eq!(particles.len(), 60);
    for (p, (r, c)) in ours.particles.iter().enumerate() {
        let got: Vec<f64> = particles[p]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(got, [r.x, r.y, r.z, c.x, c.y, c.z], "particle {p}");
    }

    let theirs = read["collisions"].as_array().unwrap();
    assert_eq!(theirs.len(), collisions.len());
    for (k, (data, theirs)) in collisions.iter().zip(theirs).enumerate() {
        let ours = encode::decode_collision(data).unwrap();
        let dp: Vec<f64> = theirs["dp"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(theirs["t"].as_f64().unwrap(), ours.t, "collision {k}");
        assert_eq!(theirs["i"], ours.i, "collision {k}");
        assert_eq!(theirs["j"], ours.j, "collision {k}");
        assert_eq!(dp, ours.dp.as_slice(), "collision {k}");
        assert_eq!(
            theirs["image"],
            serde_json::json!(ours.image),
            "collision {k}"
        );
    }
    let through_y = theirs.iter().filter(|c| c["image"][1] != 0).count();
    assert!(through_y > 0, "no collision through a sliding face");
}
