//! The scenario's `output` section: it logs the run as `--mcap` does, the flags override its
//! fields, and its mistakes are refused in one line with exit code 2.

use shearbox::app::replay;
use shearbox::io::log;

mod common;
use common::logs::{SHEARED, refused, verify};
use common::{scratch_dir, shearbox, stderr};

/// `SHEARED` with an `output` section.
fn with_output(output: &str) -> String {
    format!("{}, output: {output})", SHEARED.trim_end_matches(')'))
}

fn channel<'a>(
    found: &'a replay::Replay,
    topic: &str,
) -> Option<&'a replay::verify::ChannelSummary> {
    found.channels.values().find(|c| c.topic == topic)
}

#[test]
fn the_scenario_output_section_logs_the_run_and_flags_override_it() {
    let dir = scratch_dir("mcap", "output");
    let file = dir.join("s.ron");
    std::fs::write(
        &file,
        with_output(r#"Some((mcap: "logs.mcap", state_every: 40, scene_fps: 0.0, collisions: true, compression: Lz4))"#),
    )
    .unwrap();
    let (f, out) = (file.to_str().unwrap(), dir.join("out"));
    let o = out.to_str().unwrap();
    let run = shearbox(&["run", f, "--out", o, "--quiet"]);
    assert!(run.status.success(), "{}", stderr(&run));
    // A relative file is in the --out folder.
    let path = out.join("logs.mcap");
    let found = verify(&path).unwrap();
    assert_eq!(found.metadata["state_every"], "40");
    assert_eq!(found.metadata["collisions"], "true");
    assert!(
        found.states as u64 > found.collisions / 40,
        "{}",
        found.states
    );
    assert_eq!(
        channel(&found, "/collisions").unwrap().messages,
        found.collisions
    );
    assert!(channel(&found, "/scene").is_none());
    let buf = std::fs::read(&path).unwrap();
    let compressions: Vec<String> = mcap::read::LinearReader::new(&buf)
        .unwrap()
        .filter_map(|r| match r.unwrap() {
            mcap::records::Record::Chunk { header, .. } => Some(header.compression),
            _ => None,
        })
        .collect();
    assert!(!compressions.is_empty() && compressions.iter().all(|c| c == "lz4"));

    // Flags override the section's fields, and --mcap its file.
    let elsewhere = dir.join("flags.mcap");
    let args = [
        "--mcap",
        elsewhere.to_str().unwrap(),
        "--state-every",
        "0",
        "--scene-fps",
        "4",
    ];
    let run = shearbox(&[&["run", f, "--out", o, "--quiet"], &args[..]].concat());
    assert!(run.status.success(), "{}", stderr(&run));
    let found = verify(&elsewhere).unwrap();
    assert_eq!(found.states, 2, "only the first and last state");
    assert_eq!(
        channel(&found, "/scene").unwrap().messages,
        10,
        "4 frames per time unit over 2.5"
    );
    assert!(
        channel(&found, "/collisions").is_some(),
        "kept from the section"
    );

    // Resuming into the log being resumed would overwrite it.
    refused(
        &shearbox(&[
            "run",
            f,
            "--out",
            o,
            "--quiet",
            "--resume",
            path.to_str().unwrap(),
        ]),
        "the log being continued",
    );
    // So would resuming a killed writer's `X.partial` into `X`, which is written as `X.partial`.
    let killed = log::writer::partial_name(&path);
    std::fs::rename(&path, &killed).unwrap();
    let logged = std::fs::read(&killed).unwrap();
    let k = killed.to_str().unwrap();
    let p = path.to_str().unwrap();
    refused(
        &shearbox(&["run", f, "--out", o, "--quiet", "--resume", k, "--mcap", p]),
        "the log being continued",
    );
    assert_eq!(std::fs::read(&killed).unwrap(), logged);
    std::fs::rename(&killed, &path).unwrap();
    // With `output: None` from the command line there is no log, and a log flag alone is refused.
    let bare = dir.join("bare");
    let none = shearbox(&[
        "run",
        f,
        "--out",
        bare.to_str().unwrap(),
        "--quiet",
        "--set",
        "output=None",
    ]);
    assert!(none.status.success(), "{}", stderr(&none));
    assert!(!bare.join("logs.mcap").exists());
    refused(
        &shearbox(&[
            "run",
            f,
            "--out",
            bare.to_str().unwrap(),
            "--set",
            "output=None",
            "--collisions",
        ]),
        "--collisions sets up a log",
    );
}

#[test]
fn a_wrong_output_section_is_refused_in_one_line() {
    let dir = scratch_dir("mcap", "output-errors");
    let out = dir.join("out");
    let cases = [
        (
            r#"Some((mcap: "a.mcap", colisions: true))"#,
            "did you mean `collisions`?",
        ),
        (
            r#"Some((mcap: "a.mcap", state_every: -1))"#,
            "field `state_every` of `output`",
        ),
        (
            r#"Some((mcap: "a.mcap", scene_fps: -2.0))"#,
            "output.scene_fps = -2.0",
        ),
        (r#"Some((state_every: 5))"#, "`output` has no `mcap` file"),
        (
            r#"Some((mcap: "a.mcap", compression: Gzip))"#,
            "field `compression` of `output`",
        ),
    ];
    for (k, (output, needle)) in cases.iter().enumerate() {
        let file = dir.join(format!("{k}.ron"));
        std::fs::write(&file, with_output(output)).unwrap();
        let o = shearbox(&[
            "run",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        refused(&o, needle);
    }
    let file = dir.join("dsmc.ron");
    std::fs::write(&file, with_output(r#"Some((mcap: "a.mcap"))"#)).unwrap();
    let o = shearbox(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "method=DSMC",
    ]);
    refused(&o, "output does not apply to method: DSMC");
    assert!(!out.join("a.mcap").exists());
}

/// A log that would take the place of the scenario file, of a result file or of a folder, or
/// whose frames could never all be written, is refused before the run, in one line, and
/// nothing is changed.
#[test]
fn a_log_that_would_replace_something_is_refused_before_the_run() {
    let dir = scratch_dir("mcap", "log-paths");
    let sc = dir.join("s.ron");
    std::fs::write(&sc, SHEARED).unwrap();
    let folder = dir.join("a-folder");
    std::fs::create_dir_all(&folder).unwrap();
    let out = dir.join("out");
    let (s, o) = (sc.to_str().unwrap(), out.to_str().unwrap());
    let summary = out.join("summary.json");
    let cases: [(&[&str], &str); 4] = [
        (&["--mcap", s], "would overwrite the scenario file"),
        (
            &["--mcap", summary.to_str().unwrap()],
            "would overwrite the run's summary.json",
        ),
        (
            &["--mcap", folder.to_str().unwrap()],
            "in place of an existing folder",
        ),
        (
            &["--mcap", "x.mcap", "--scene-fps", "1e9"],
            "--scene-fps = 1000000000 makes",
        ),
    ];
    for (flags, needle) in cases {
        let mut args = vec!["run", s, "--out", o, "--quiet"];
        args.extend(flags);
        refused(&shearbox(&args), needle);
        assert_eq!(std::fs::read_to_string(&sc).unwrap(), SHEARED, "{flags:?}");
        assert!(!out.exists(), "{flags:?} made the output folder");
        assert!(folder.read_dir().unwrap().next().is_none(), "{flags:?}");
    }
}
