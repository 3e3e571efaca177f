//! Damaged and cut logs, and logs of runs that ended badly: a replay (and resume, and export)
//! says what is missing or damaged and where, with exit code 2, never exit 0 nor a false
//! verification failure; a killed run keeps what it had; a full disk is named.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use shearbox::app::replay;
use shearbox::app::replay::Checkpoint;
use shearbox::app::run;
use shearbox::app::run::{Control, RunError};
use shearbox::io::log::{LogError, LogSpec, writer};

mod common;
use common::logs::{SHEARED, quick, refused, spec, stopped_log, verify};
use common::{scenario, scratch_dir, shearbox, stderr};

/// The scenario of the command-line tests: fast, and sheared for as long as it is given.
const SMALL: &str = "(method: MD, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
  drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1, warmup: 2.0, measure: 5.0)";

/// Bytes of a record's opcode and length.
const HEADER: usize = 9;

/// The layout of a finished log's end: where its summary section starts (just after the
/// data-end record), where its footer record starts, and its summary records (byte, opcode).
struct Tail {
    summary: usize,
    footer: usize,
    records: Vec<(usize, u8)>,
}

fn tail(buf: &[u8]) -> Tail {
    let footer = buf.len() - mcap::MAGIC.len() - HEADER - 20;
    assert_eq!(buf[footer], 0x02, "a footer");
    let body = &buf[footer + HEADER..];
    let summary = u64::from_le_bytes(body[..8].try_into().unwrap()) as usize;
    assert!(summary > 0, "a summary section");
    let mut records = Vec::new();
    let mut at = summary;
    while at < footer {
        let len = u64::from_le_bytes(buf[at + 1..at + HEADER].try_into().unwrap()) as usize;
        records.push((at, buf[at]));
        at += HEADER + len;
    }
    assert_eq!(at, footer);
    Tail {
        summary,
        footer,
        records,
    }
}

impl Tail {
    /// The first summary record with opcode `op`.
    fn first(&self, op: u8) -> usize {
        self.records.iter().find(|r| r.1 == op).expect("a record").0
    }

    /// Write the summary CRC the altered bytes have, so that only the structure shows the
    /// alteration.
    fn seal(&self, buf: &mut [u8]) {
        let crc = crc32fast::hash(&buf[self.summary..self.footer + HEADER + 16]);
        buf[self.footer + HEADER + 16..self.footer + HEADER + 20]
            .copy_from_slice(&crc.to_le_bytes());
    }
}

fn add(buf: &mut [u8], at: usize, k: u64) {
    let v = u64::from_le_bytes(buf[at..at + 8].try_into().unwrap());
    buf[at..at + 8].copy_from_slice(&(v + k).to_le_bytes());
}

/// A finished log of the sheared system in several chunks.
fn finished(dir: &Path, compression: shearbox::scenario::Compress) -> PathBuf {
    let path = dir.join("good.mcap");
    let spec = LogSpec {
        compression,
        // Frames at 200 per time unit fill several 1 MiB chunks.
        scene_fps: 200.0,
        ..spec(&path)
    };
    run::run_logged(&scenario(SHEARED), &Control::default(), &spec).unwrap();
    path
}

/// The replay of `bytes`, written to `dir/name`, reads every state but reports `needle` as
/// damage, and the command line refuses it with exit code 2.
fn damaged(dir: &Path, name: &str, bytes: &[u8], states: usize, needle: &str) {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let found = quick(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let why = found
        .truncated
        .clone()
        .unwrap_or_else(|| panic!("{name}: not noticed"));
    assert!(why.contains(needle), "{name}: {needle:?} not in {why:?}");
    assert_eq!(
        found.states, states,
        "{name}: the data section reads in full"
    );
    let o = shearbox(&["replay", "--quick", path.to_str().unwrap()]);
    refused(&o, needle);
}

#[test]
fn a_log_cut_after_its_data_end_record_is_reported() {
    let dir = scratch_dir("faults", "cut-tail");
    let path = finished(&dir, shearbox::scenario::Compress::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    let full = verify(&path).unwrap();
    assert_eq!(full.truncated, None);
    let t = tail(&bytes);
    let at = |b: usize| format!("byte {b}");
    damaged(
        &dir,
        "no-summary.mcap",
        &bytes[..t.summary],
        full.states,
        &format!(
            "ends after its data-end record (at {})",
            at(t.summary - HEADER - 4)
        ),
    );
    let chunk_index = t.first(0x08);
    damaged(
        &dir,
        "half-summary.mcap",
        &bytes[..chunk_index + 20],
        full.states,
        &format!("the record at {} is cut short", at(chunk_index)),
    );
    damaged(
        &dir,
        "no-footer.mcap",
        &bytes[..t.footer],
        full.states,
        "without its footer",
    );
    damaged(
        &dir,
        "no-magic.mcap",
        &bytes[..bytes.len() - 3],
        full.states,
        &format!("closing magic at {}", at(bytes.len() - 8)),
    );
    let mut longer = bytes.clone();
    longer.extend_from_slice(b"more");
    damaged(
        &dir,
        "trailing.mcap",
        &longer,
        full.states,
        &format!("4 bytes after its closing magic (at {})", at(bytes.len())),
    );

    // Resume and export read the same way, and say so.
    let cut = dir.join("no-summary.mcap");
    let cp = Checkpoint::read(&cut).unwrap();
    assert!(cp.truncated.unwrap().contains("data-end record"));
    let every = replay::export::Window {
        from: f64::NEG_INFINITY,
        to: f64::INFINITY,
    };
    let (_, _, why) = replay::export::observables(&cut, every).unwrap();
    assert!(why.unwrap().contains("data-end record"));
}

#[test]
fn damage_in_the_summary_section_is_reported_with_its_byte() {
    let dir = scratch_dir("faults", "summary");
    let path = finished(&dir, shearbox::scenario::Compress::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    let states = quick(&path).unwrap().states;
    let t = tail(&bytes);
    let at = |b: usize| format!("at byte {b}");

    // Any flipped byte fails the summary CRC.
    let statistics = t.first(0x0B);
    let mut flipped = bytes.clone();
    flipped[statistics + HEADER] ^= 4;
    damaged(&dir, "crc.mcap", &flipped, states, "summary section's CRC");

    // With the CRC made to fit, the structure shows each alteration.
    let cases: Vec<(&str, u8, usize, u64, String)> = vec![
        // Its message count.
        ("statistics", 0x0B, 0, 1, "the data section has".into()),
        // The chunk start offset, after the start and end times.
        ("chunk-index", 0x08, 16, 1, "no chunk".into()),
        // The group start.
        ("summary-offset", 0x0E, 1, 1, "summary offset".into()),
        // The metadata record's offset.
        ("metadata-index", 0x0D, 0, 1, "metadata index".into()),
        // A letter of the channel's topic.
        ("channel", 0x04, 2 + 2 + 4 + 3, 1, "channel".into()),
        // A letter of the schema's name.
        ("schema", 0x03, 2 + 4 + 1, 1, "schema".into()),
    ];
    for (name, op, offset, k, needle) in cases {
        let record = t.first(op);
        let mut altered = bytes.clone();
        add(&mut altered, record + HEADER + offset, k);
        assert_ne!(altered, bytes);
        t.seal(&mut altered);
        let path = dir.join(format!("{name}.mcap"));
        std::fs::write(&path, &altered).unwrap();
        let why = quick(&path).unwrap().truncated.expect(name);
        assert!(why.contains(&needle), "{name}: {needle:?} not in {why:?}");
        assert!(
            why.contains(&at(record)),
            "{name}: {} not in {why:?}",
            at(record)
        );
        refused(
            &shearbox(&["replay", "--quick", path.to_str().unwrap()]),
            &needle,
        );
    }

    // The footer's own fields.
    let mut moved = bytes.clone();
    add(&mut moved, t.footer + HEADER, 1);
    t.seal(&mut moved);
    damaged(&dir, "footer.mcap", &moved, states, "summary_start");
    let mut moved = bytes.clone();
    add(&mut moved, t.footer + HEADER + 8, 1);
    t.seal(&mut moved);
    damaged(
        &dir,
        "footer-offsets.mcap",
        &moved,
        states,
        "summary_offset_start",
    );
    let mut magic = bytes.clone();
    let last = magic.len() - 1;
    magic[last] ^= 1;
    damaged(&dir, "magic.mcap", &magic, states, "closing magic");
}

#[test]
fn a_damaged_first_chunk_is_named_not_taken_for_a_foreign_file() {
    let dir = scratch_dir("faults", "first-chunk");
    for (compression, name) in [
        (shearbox::scenario::Compress::None, "plain"),
        (shearbox::scenario::Compress::Zstd, "zstd"),
    ] {
        let path = finished(&dir, compression);
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(summary.chunk_indexes.len() > 2);
        let first = &summary.chunk_indexes[0];
        let start = first.chunk_start_offset as usize;
        let length = first.chunk_length as usize;
        let mut flipped = bytes.clone();
        flipped[start + length / 2] ^= 0x10;
        let cut = &bytes[..start + length / 2];
        for (kind, file, needle) in [
            (
                "flip",
                &flipped[..],
                format!("chunk at byte {start} is damaged"),
            ),
            (
                "cut",
                cut,
                format!("the record at byte {start} is cut short"),
            ),
        ] {
            let bad = dir.join(format!("{name}-{kind}.mcap"));
            std::fs::write(&bad, file).unwrap();
            let err = quick(&bad).unwrap_err();
            let text = err.to_string();
            assert!(!matches!(err, LogError::Foreign { .. }), "{text}");
            assert!(err.is_user_error(), "{text}");
            assert!(text.contains(&needle), "{needle:?} not in {text}");
            assert!(text.contains("nothing before it is readable"), "{text}");
            let b = bad.to_str().unwrap();
            refused(&shearbox(&["replay", b]), &needle);
            let sc = dir.join("s.ron");
            std::fs::write(&sc, SHEARED).unwrap();
            let out = dir.join("out");
            refused(
                &shearbox(&[
                    "run",
                    sc.to_str().unwrap(),
                    "--resume",
                    b,
                    "--out",
                    out.to_str().unwrap(),
                    "--quiet",
                ]),
                &needle,
            );
            let csv = dir.join("frames.csv");
            refused(
                &shearbox(&["replay", b, "--export", csv.to_str().unwrap()]),
                &needle,
            );
        }
    }
}

#[test]
fn a_stopped_run_cut_before_its_end_record_is_truncated_not_a_failed_verification() {
    let dir = scratch_dir("faults", "stopped-cut");
    let path = dir.join("stopped.mcap");
    stopped_log(&path, 100);
    let full = verify(&path).unwrap();
    let last = full.collisions;
    assert!(
        !last.is_multiple_of(100),
        "the run stopped between two scheduled states"
    );
    let bytes = std::fs::read(&path).unwrap();
    let name = b"shearbox.end";
    let found = bytes.windows(name.len()).position(|w| w == name).unwrap();
    // The metadata record's opcode, length and name length come before its name.
    let end = found - HEADER - 4;
    assert_eq!(bytes[end], 0x0C, "a metadata record");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..end]).unwrap();
    let found = verify(&cut).expect("the states before the stop verify");
    assert!(found.truncated.is_some());
    assert_eq!(found.end, None);
    assert_eq!(found.states, full.states);
    let r = found.reproduced.unwrap();
    assert_eq!(
        r.of,
        found.states - 2,
        "the stopping point is not re-simulated"
    );
    let c = cut.to_str().unwrap();
    refused(
        &shearbox(&["replay", c, "--resimulate", "all"]),
        "is truncated",
    );
    refused(&shearbox(&["replay", c]), "is truncated");
}

#[test]
fn a_completed_run_cut_before_its_end_record_re_simulates_its_last_segment() {
    let dir = scratch_dir("faults", "completed-cut");
    let path = dir.join("run.mcap");
    run::run_logged(&scenario(SHEARED), &Control::default(), &spec(&path)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let name = b"shearbox.end";
    let end = bytes.windows(name.len()).position(|w| w == name).unwrap() - HEADER - 4;
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..end]).unwrap();
    let found = verify(&cut).unwrap();
    assert!(found.truncated.is_some());
    assert_eq!(found.span.1, 2.5, "the last state is the scenario's end");
    let r = found.reproduced.unwrap();
    assert_eq!(r.of, found.states - 1);
    assert_eq!(r.states, found.states);
}

#[test]
fn a_small_run_killed_keeps_its_chunks_and_resumes() {
    let dir = scratch_dir("faults", "killed");
    let sc = dir.join("s.ron");
    std::fs::write(&sc, SMALL).unwrap();
    let path = dir.join("run.mcap");
    let args = |out: &Path, mcap: &Path| {
        [
            "run".to_string(),
            sc.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
            "--mcap".into(),
            mcap.display().to_string(),
            "--state-every".into(),
            "20000".into(),
            "--scene-fps".into(),
            "0".into(),
        ]
    };
    // It would run for minutes; in the seconds it is given it logs less than the 1 MiB that
    // closes a chunk by size.
    let mut child = Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args(args(&dir.join("out"), &path))
        .args(["--set", "measure=100000"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(4500));
    assert!(child.try_wait().unwrap().is_none(), "still running");
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = writer::partial_name(&path);

    let found = quick(&partial).expect("its complete chunks read");
    assert!(found.states > 0, "{}", found.states);
    let why = found.truncated.clone().expect("it is cut short");
    assert!(
        why.contains("without its data-end record") || why.contains("is cut short"),
        "{why}"
    );
    refused(
        &shearbox(&["replay", "--quick", partial.to_str().unwrap()]),
        "is truncated",
    );

    let cp = Checkpoint::read(&partial).unwrap();
    assert!(cp.snapshot.now > 0.0);
    let events = cp.snapshot.counters.events;
    let cont = dir.join("cont.mcap");
    let mut again = args(&dir.join("out2"), &cont).to_vec();
    again.extend([
        "--resume".into(),
        partial.display().to_string(),
        "--set".into(),
        "measure=100000".into(),
        "--set".into(),
        format!("max_events={}", events + 50_000),
    ]);
    let again: Vec<&str> = again.iter().map(String::as_str).collect();
    let o = shearbox(&again);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("resumed at t = "), "{}", stderr(&o));
    let o = shearbox(&["replay", cont.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A tmpfs of `size` mounted on `dir` while it lives.
struct Mounted(PathBuf);

impl Mounted {
    fn new(dir: &Path, size: &str) -> Option<Self> {
        let uid = Command::new("id").arg("-u").output().ok()?;
        if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
            return None;
        }
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .ok()?
            .success();
        ok.then(|| Mounted(dir.to_path_buf()))
    }
}

impl Drop for Mounted {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_is_named_and_leaves_no_partial_file() {
    let dir = scratch_dir("faults", "full");
    let small = dir.join("small");
    std::fs::create_dir_all(&small).unwrap();
    let Some(_mounted) = Mounted::new(&small, "2m") else {
        eprintln!("skipped: a small tmpfs needs root and mount -t tmpfs");
        return;
    };
    let sc = dir.join("s.ron");
    std::fs::write(&sc, SMALL).unwrap();
    let path = small.join("run.mcap");
    // About 12 MB of log.
    let o = shearbox(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
        "--quiet",
        "--mcap",
        path.to_str().unwrap(),
        "--state-every",
        "100",
        "--set",
        "measure=100",
    ]);
    refused(
        &o,
        &format!(
            "the disk is full (No space left on device) while writing {}; free space or choose another --mcap",
            path.display()
        ),
    );
    let left: Vec<_> = std::fs::read_dir(&small).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");

    // A run being stopped keeps what its log holds.
    let filler = small.join("filler");
    std::fs::write(&filler, vec![0u8; 2 * 1024 * 1024 - 64 * 1024]).ok();
    let control = Control::default();
    control
        .stop
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let spec = LogSpec {
        scene_fps: 200.0,
        ..LogSpec::new(&path)
    };
    let mut long = scenario(SMALL);
    long.measure = 100.0;
    let err = run::run_logged(&long, &control, &spec).unwrap_err();
    assert!(matches!(err, RunError::Log(_)), "{err}");
    assert!(err.to_string().contains("the disk is full"), "{err}");
    assert!(writer::partial_name(&path).exists());
}
