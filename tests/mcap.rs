//! MCAP logs end to end: a logged run is the unlogged run, its replay reproduces it bit for bit,
//! a log altered by one bit or claiming another scenario is caught, and broken or foreign files
//! get one clear line and exit code 2.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::Arc;

use shearbox::app::replay;
use shearbox::app::run::Tap;
use shearbox::app::run::{self, Control};
use shearbox::io::log::{self, FileSink, LogError, LogSpec, Schedule, writer};

mod common;
use common::logs::{SHEARED, messages, quick, refused, rewrite, spec, stopped_log, verify};
use common::{scenario, scratch_dir, shearbox, stderr};

#[test]
fn a_logged_sheared_run_replays_bit_for_bit() {
    let dir = scratch_dir("mcap", "replay");
    let sc = scenario(SHEARED);
    let path = dir.join("run.mcap");
    let (outcome, written) = run::run_logged(&sc, &Control::default(), &spec(&path)).unwrap();
    assert_eq!(written, path);
    assert!(
        !writer::partial_name(&path).exists(),
        "the .partial file is left"
    );
    // The tap only reads: the logged run is the unlogged run.
    let plain = run::execute(&sc, &Control::default()).unwrap();
    assert_eq!(outcome.timeseries, plain.timeseries);
    assert_eq!(outcome.summary["collisions"], plain.summary["collisions"]);

    let found = verify(&path).unwrap();
    let collisions = plain.summary["collisions"].as_u64().unwrap();
    assert_eq!(found.collisions, collisions);
    assert!(found.states as u64 > collisions / 100, "{}", found.states);
    let r = found.reproduced.clone().unwrap();
    assert_eq!((r.states, r.collisions), (found.states, collisions));
    assert_eq!(r.segments.len(), found.states - 1, "every segment");
    assert_eq!(found.truncated, None);
    assert_eq!(found.span, (0.0, 2.5));
    let count = |topic: &str| {
        found
            .channels
            .values()
            .find(|c| c.topic == topic)
            .map_or(0, |c| c.messages)
    };
    assert_eq!(count("/state") as usize, found.states);
    assert_eq!(count("/collisions"), collisions);
    let bins = outcome.timeseries.lines().count() - 1;
    assert_eq!(count("/observables") as usize, bins, "one per bin");
    assert_eq!(
        found.energy,
        Some(bins),
        "the energy identity is recomputed"
    );
    assert_eq!(count("/scene"), 25, "10 frames per time unit over 2.5");
    let frame: serde_json::Value =
        serde_json::from_slice(&messages(&path, "/scene")[3]).expect("a frame is JSON");
    assert_eq!(
        frame["entities"][0]["spheres"].as_array().unwrap().len(),
        200
    );
    assert_eq!(
        frame["entities"][0]["lines"][0]["points"]
            .as_array()
            .unwrap()
            .len(),
        24
    );
    let obs: serde_json::Value =
        serde_json::from_slice(&messages(&path, "/observables")[10]).expect("JSON");
    assert!(obs["temperature"].as_f64().unwrap() > 0.0);
    assert!(obs["p_xy"].as_f64().unwrap().is_finite());
}

#[test]
fn the_same_scenario_logs_the_same_state_bytes() {
    let dir = scratch_dir("mcap", "determinism");
    let sc = scenario(SHEARED);
    let (a, b) = (dir.join("a.mcap"), dir.join("b.mcap"));
    run::run_logged(&sc, &Control::default(), &spec(&a)).unwrap();
    // Uncompressed chunks hold the same messages.
    let uncompressed = LogSpec {
        compression: shearbox::scenario::Compress::None,
        ..spec(&b)
    };
    run::run_logged(&sc, &Control::default(), &uncompressed).unwrap();
    verify(&b).expect("an uncompressed log verifies");
    let (sa, sb) = (messages(&a, "/state"), messages(&b, "/state"));
    assert!(sa.len() > 3);
    assert_eq!(sa, sb);
    assert_eq!(messages(&a, "/collisions"), messages(&b, "/collisions"));
}

#[test]
fn one_flipped_bit_in_a_state_fails_the_replay() {
    let dir = scratch_dir("mcap", "flip");
    let sc = scenario(SHEARED);
    let good = dir.join("good.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&good)).unwrap();
    let copy = dir.join("copy.mcap");
    rewrite(&good, &copy, |_, _, _| {});
    verify(&copy).expect("an unaltered copy verifies");

    let bad = dir.join("bad.mcap");
    // The last bit of particle 7's x in state 3: one ulp, far below any overlap.
    rewrite(&good, &bad, |topic, k, data| {
        if topic == "/state" && k == 3 {
            data[64 + 48 * 7] ^= 1;
        }
    });
    let err = verify(&bad).unwrap_err();
    assert!(matches!(err, LogError::Mismatch { .. }), "{err}");
    assert!(err.to_string().contains("state 3"), "{err}");
    assert!(err.to_string().contains("particle 7"), "{err}");
    assert!(!err.is_user_error());
    // Reading and auditing alone cannot see it.
    quick(&bad).expect("audit passes");
}

#[test]
fn a_log_claiming_another_scenario_fails_after_the_first_collision() {
    let dir = scratch_dir("mcap", "claim");
    let ran = scenario(SHEARED);
    // The same initial state, but slightly inelastic: the runs part at the first collision.
    let mut claimed = ran.clone();
    claimed.restitution = 0.999;
    let path = dir.join("claim.mcap");
    let spec = spec(&path);
    let sink = FileSink::create(&spec, &claimed, None).unwrap();
    let schedule = Schedule {
        state_every: spec.state_every,
        scene_fps: 0.0,
        collisions: true,
    };
    let mut tap = Tap::new(sink, schedule);
    let mut sim = run::build(&ran).unwrap();
    run::measure_recorded(&ran, &mut sim, &Control::default(), Some(&mut tap)).unwrap();
    let sink = tap.close(&sim).unwrap();
    let ending = writer::Ending::Ran {
        partial: false,
        summary: serde_json::Value::Null,
    };
    sink.finish(&sim, ending).unwrap();
    let err = verify(&path).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, LogError::Mismatch { .. }), "{text}");
    assert!(
        !text.contains("state 0 "),
        "the initial states agree: {text}"
    );
}

#[test]
fn a_stopped_run_still_finishes_its_log() {
    let path = scratch_dir("mcap", "stopped").join("stopped.mcap");
    let outcome = stopped_log(&path, 100);
    assert_eq!(outcome.summary["partial"], true);
    let found = verify(&path).unwrap();
    let end = found.end.expect("an end record");
    assert_eq!(end["partial"], "true");
    // The stopping point is not part of the scenario: all but the last state are re-simulated.
    assert_eq!(found.reproduced.unwrap().states, found.states - 1);
    assert!(found.states >= 2);
}

#[test]
fn a_foreign_mcap_is_refused() {
    let dir = scratch_dir("mcap", "foreign");
    let path = dir.join("camera.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let channel = Arc::new(mcap::Channel {
        id: 1,
        topic: "/camera".into(),
        schema: None,
        message_encoding: "json".into(),
        metadata: BTreeMap::new(),
    });
    w.write(&mcap::Message {
        channel,
        sequence: 1,
        log_time: 0,
        publish_time: 0,
        data: Cow::Borrowed(b"{}"),
    })
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let err = verify(&path).unwrap_err();
    assert!(matches!(err, LogError::Foreign { .. }), "{err}");
    assert!(err.to_string().contains("/camera"), "{err}");
    refused(
        &shearbox(&["replay", path.to_str().unwrap()]),
        "is not a shearbox log",
    );

    // A message on a channel no record defines, as a hand-made file may hold: named, with the
    // file, as not a shearbox log.
    let bare = dir.join("bare.mcap");
    let mut bytes = mcap::MAGIC.to_vec();
    let mut record = |op: u8, body: &[u8]| {
        bytes.push(op);
        bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
        bytes.extend_from_slice(body);
    };
    let mut header = 0u32.to_le_bytes().to_vec(); // profile: empty string
    header.extend_from_slice(&0u32.to_le_bytes()); // library: empty string
    record(0x01, &header);
    let mut message = 0u16.to_le_bytes().to_vec(); // channel 0
    message.extend_from_slice(&[0; 20]); // sequence, log and publish time
    record(0x05, &message);
    std::fs::write(&bare, bytes).unwrap();
    let o = shearbox(&["replay", bare.to_str().unwrap()]);
    refused(&o, "channel 0, which no channel record defines");
    assert!(
        stderr(&o).contains("bare.mcap is not a shearbox log"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn unreadable_and_non_mcap_files_are_refused() {
    let dir = scratch_dir("mcap", "unreadable");
    refused(
        &shearbox(&["replay", dir.join("missing.mcap").to_str().unwrap()]),
        "cannot read",
    );
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not an mcap file").unwrap();
    refused(
        &shearbox(&["replay", text.to_str().unwrap()]),
        "not an MCAP file",
    );
}

#[test]
fn a_truncated_log_replays_up_to_its_last_complete_chunk() {
    let dir = scratch_dir("mcap", "truncated");
    let sc = scenario(SHEARED);
    let path = dir.join("full.mcap");
    // Frames at 200 per time unit fill several 1 MiB chunks.
    let spec = LogSpec {
        scene_fps: 200.0,
        ..spec(&path)
    };
    run::run_logged(&sc, &Control::default(), &spec).unwrap();
    let full = verify(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let found = verify(&cut).expect("the complete chunks verify");
    assert!(found.truncated.is_some());
    assert!(
        found.states > 0 && found.states < full.states,
        "{} of {}",
        found.states,
        full.states
    );
    assert_eq!(found.reproduced.unwrap().states, found.states);

    let o = shearbox(&["replay", cut.to_str().unwrap()]);
    refused(&o, "is truncated");
    assert!(String::from_utf8_lossy(&o.stdout).contains("channels:"));

    // Export and the recomputed observables read the same complete chunks, and say so.
    let every = replay::export::Window {
        from: f64::NEG_INFINITY,
        to: f64::INFINITY,
    };
    let csv = dir.join("cut.csv");
    let (frames, why) =
        replay::export::export_frames(&cut, every, replay::export::Format::Csv, &csv).unwrap();
    assert_eq!(
        (frames, why.as_deref()),
        (found.states, found.truncated.as_deref())
    );
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert_eq!(rows, 1 + sc.particles * frames);
    let (_, bins, why) = replay::export::observables(&cut, every).unwrap();
    assert!(why.is_some() && bins > 0);
    let o = shearbox(&[
        "replay",
        cut.to_str().unwrap(),
        "--export",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the log is truncated or damaged"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_cli_writes_and_replays_a_log() {
    let dir = scratch_dir("mcap", "cli");
    let sc = dir.join("s.ron");
    std::fs::write(&sc, SHEARED).unwrap();
    let path = dir.join("run.mcap");
    let run = shearbox(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
        "--quiet",
        "--mcap",
        path.to_str().unwrap(),
        "--state-every",
        "50",
        "--scene-fps",
        "4",
        "--collisions",
        "--mcap-compression",
        "lz4",
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(stderr(&run).contains("run.mcap"));
    let o = shearbox(&["replay", path.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", stderr(&o));
    assert!(out.contains("reproduced bit for bit"), "{out}");
    assert!(out.contains("/scene"), "{out}");
    refused(
        &shearbox(&[
            "run",
            sc.to_str().unwrap(),
            "--out",
            dir.join("out2").to_str().unwrap(),
            "--mcap",
            dir.join("no/such/dir/x.mcap").to_str().unwrap(),
        ]),
        "cannot write MCAP log",
    );
}

#[test]
fn a_bin_altered_on_observables_fails_the_energy_identity() {
    let dir = scratch_dir("mcap", "energy");
    let sc = scenario(SHEARED);
    let good = dir.join("good.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&good)).unwrap();
    let bad = dir.join("bad.mcap");
    // A measured bin (the first 50 are the warm-up's).
    rewrite(&good, &bad, |topic, k, data| {
        if topic == "/observables" && k == 120 {
            let mut v: serde_json::Value = serde_json::from_slice(data).unwrap();
            let loss = &mut v["exact"]["bin"]["inelastic_loss"];
            *loss = (loss.as_f64().unwrap() + 1e-3).into();
            *data = serde_json::to_vec(&v).unwrap();
        }
    });
    let err = quick(&bad).unwrap_err();
    assert!(matches!(err, LogError::Mismatch { .. }), "{err}");
    assert!(err.to_string().contains("energy_"), "{err}");
}

#[test]
fn a_shearbox_log_without_states_is_refused() {
    let dir = scratch_dir("mcap", "nostate");
    let sc = scenario(SHEARED);
    let good = dir.join("good.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&good)).unwrap();
    let buf = std::fs::read(&good).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().expect("a summary");
    let path = dir.join("nostate.mcap");
    let mut out = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    for index in &summary.metadata_indexes {
        out.write_metadata(&mcap::read::metadata(&buf, index).unwrap())
            .unwrap();
    }
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/state" {
            out.write(&m).unwrap();
        }
    }
    out.finish().unwrap();
    drop(out);
    let err = verify(&path).unwrap_err();
    assert!(matches!(err, LogError::Foreign { .. }), "{err}");
    let p = path.to_str().unwrap();
    refused(&shearbox(&["replay", p]), "no /state channel");
    let file = dir.join("s.ron");
    std::fs::write(&file, SHEARED).unwrap();
    let f = file.to_str().unwrap();
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    refused(
        &shearbox(&["run", f, "--resume", p, "--out", o, "--quiet"]),
        "no complete /state message",
    );
    let missing = dir.join("missing.mcap");
    let m = missing.to_str().unwrap();
    refused(
        &shearbox(&["run", f, "--resume", m, "--out", o, "--quiet"]),
        "cannot read",
    );
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not an mcap file").unwrap();
    let t = text.to_str().unwrap();
    refused(
        &shearbox(&["run", f, "--resume", t, "--out", o, "--quiet"]),
        "not an MCAP file",
    );
}

#[test]
fn the_cli_exports_frames_and_recomputes_observables_over_a_window() {
    let dir = scratch_dir("mcap", "export");
    let sc = scenario(SHEARED);
    let path = dir.join("run.mcap");
    let (outcome, _) = run::run_logged(&sc, &Control::default(), &spec(&path)).unwrap();
    let p = path.to_str().unwrap();
    let times: Vec<f64> = messages(&path, "/state")
        .iter()
        .map(|m| log::encode::decode_state(m).unwrap().time)
        .collect();
    let inside = times.iter().filter(|&&t| (1.0..=2.0).contains(&t)).count();
    assert!(inside > 0 && inside < times.len());

    let csv = dir.join("frames.csv");
    let window = ["--from", "1.0", "--to", "2.0"];
    let o = shearbox(
        &[
            &["replay", p, "--export", csv.to_str().unwrap()],
            &window[..],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{o:?}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 1 + 200 * inside);
    assert!(text.starts_with("t,particle,x,y,z,cx,cy,cz\n"));

    let xyz = dir.join("frames.xyz");
    let args = [
        "replay",
        p,
        "--export",
        xyz.to_str().unwrap(),
        "--format",
        "xyz",
    ];
    let o = shearbox(&[&args[..], &window[..]].concat());
    assert!(o.status.success(), "{o:?}");
    let text = std::fs::read_to_string(&xyz).unwrap();
    assert_eq!(text.lines().count(), 202 * inside);
    assert_eq!(text.lines().next(), Some("200"));

    // Over the whole run the recomputed observables are the run's.
    let o = shearbox(&["replay", p, "--observables"]);
    assert!(o.status.success(), "{o:?}");
    let again: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in ["temperature", "temperature_stderr", "energy_balance"] {
        assert_eq!(again[key], outcome.summary[key], "{key}");
    }
    let o = shearbox(&[&["replay", p, "--observables"], &window[..]].concat());
    let part: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(part["measured_time"].as_f64().unwrap().round(), 1.0);
    assert_ne!(part["temperature"], outcome.summary["temperature"]);

    // A window that is none, or that holds nothing of the log, is refused, naming the log's
    // span, and leaves no export behind.
    let last = *times.last().unwrap();
    let span = format!("span t = 0 .. {last}");
    for (flags, needle) in [
        (
            &[
                "--export",
                csv.to_str().unwrap(),
                "--from",
                "2",
                "--to",
                "1",
            ][..],
            "holds no time",
        ),
        (
            &["--export", csv.to_str().unwrap(), "--from", "NaN"],
            "holds no time",
        ),
        (
            &["--export", csv.to_str().unwrap(), "--from", "1e6"],
            span.as_str(),
        ),
        (
            &["--observables", "--from", "1e6", "--to", "2e6"],
            "no logged bins",
        ),
    ] {
        std::fs::remove_file(&csv).ok();
        refused(&shearbox(&[&["replay", p][..], flags].concat()), needle);
        assert!(!csv.exists(), "{flags:?}");
    }

    // An export that would replace the log, or cannot be written, or fails half-way, leaves
    // the log as it was and no output behind.
    let logged = std::fs::read(&path).unwrap();
    refused(
        &shearbox(&["replay", p, "--export", p]),
        "it is the log being read",
    );
    let killed = writer::partial_name(&dir.join("again.mcap"));
    std::fs::copy(&path, &killed).unwrap();
    refused(
        &shearbox(&[
            "replay",
            killed.to_str().unwrap(),
            "--export",
            dir.join("again.mcap").to_str().unwrap(),
        ]),
        "it is the log being read",
    );
    assert_eq!(std::fs::read(&path).unwrap(), logged);
    assert_eq!(std::fs::read(&killed).unwrap(), logged);
    let nowhere = dir.join("no/such/dir/frames.csv");
    refused(
        &shearbox(&["replay", p, "--export", nowhere.to_str().unwrap()]),
        "choose another --export path",
    );
    let broken = dir.join("broken.mcap");
    let last = times.len() - 1;
    rewrite(&path, &broken, |topic, k, data| {
        if topic == "/state" && k == last {
            data.truncate(100);
        }
    });
    let out = dir.join("half.csv");
    refused(
        &shearbox(&[
            "replay",
            broken.to_str().unwrap(),
            "--export",
            out.to_str().unwrap(),
        ]),
        &format!("corrupt log {}: ", broken.display()),
    );
    assert!(!out.exists() && !writer::partial_name(&out).exists());
}

#[test]
fn a_damaged_chunk_ends_the_reading_there() {
    let dir = scratch_dir("mcap", "damaged");
    let sc = scenario(SHEARED);
    let path = dir.join("plain.mcap");
    // Frames at 200 per time unit fill several 1 MiB chunks.
    let plain = LogSpec {
        compression: shearbox::scenario::Compress::None,
        scene_fps: 200.0,
        ..spec(&path)
    };
    run::run_logged(&sc, &Control::default(), &plain).unwrap();
    let full = quick(&path).unwrap();
    assert_eq!(full.truncated, None);
    let mut bytes = std::fs::read(&path).unwrap();
    // One bit of a particle's x in a late state, inside an uncompressed chunk (not the first,
    // which holds the channels).
    let states: Vec<usize> = bytes
        .windows(4)
        .enumerate()
        .filter(|(_, w)| w == b"SBST")
        .map(|(at, _)| at)
        .collect();
    let late = states[states.len() * 8 / 10];
    assert!(late > 1 << 21, "{late}");
    bytes[late + 64 + 48 * 5] ^= 1;
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let found = quick(&bad).unwrap();
    let why = found.truncated.clone().expect("the damage is noticed");
    assert!(why.contains("CRC"), "{why}");
    assert!(
        found.states < full.states,
        "{} of {}",
        found.states,
        full.states
    );
}
