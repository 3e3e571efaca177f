//! What a result folder holds after each kind of stop: stop signals end a run as Ctrl-C does
//! (partial results, a finished log), whatever the bin size; a folder is written as a whole set
//! or not at all, even on a full disk; a later run leaves no file of an earlier one; two runs
//! cannot write one folder at once; a refused run creates no folder.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{SMALL, json, shearbox, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch_dir("faults", name)
}

fn small(dir: &Path) -> PathBuf {
    let p = dir.join("small.ron");
    std::fs::write(&p, SMALL).unwrap();
    p
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args(args)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

fn signal(child: &Child, name: &str) {
    let sent = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
}

/// Wait for `child`, failing if it takes longer than `limit`.
fn finish(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("still running {limit:?} after the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".partial"))
                .collect()
        })
        .unwrap_or_default()
}

/// Every stop signal, sent to a run with short bins (fewer than 4096 events each), is seen at
/// the next poll: partial results and a finished log are written, and the exit code is
/// 128 + the signal's number with a message that agrees with `partial`.
#[test]
fn stop_signals_end_a_run_with_its_partial_results() {
    let dir = scratch("signals");
    let sc = small(&dir);
    for (name, code) in [("INT", 130), ("TERM", 143), ("HUP", 129), ("XCPU", 152)] {
        let out = dir.join(name);
        let log = out.join("run.mcap");
        let child = spawn(&[
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--mcap",
            log.to_str().unwrap(),
            "--set",
            "measure=1500.0",
            "--set",
            "sample_interval=Some(0.02)",
        ]);
        std::thread::sleep(Duration::from_millis(1500));
        signal(&child, name);
        let o = finish(child, Duration::from_secs(10));
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "SIG{name}: {err}");
        assert!(err.contains(&format!("SIG{name}")), "{err}");
        let summary = json(&out.join("summary.json"));
        assert_eq!(summary["partial"], true, "SIG{name}");
        assert_eq!(summary["stopped_by"], "signal", "SIG{name}");
        assert!(summary["simulated_time"].as_f64().unwrap() < 1000.0);
        assert!(log.exists(), "SIG{name}: the log was not finished");
        assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
        let replay = shearbox(&["replay", log.to_str().unwrap(), "--quick"]);
        assert!(replay.status.success(), "{}", stderr(&replay));
    }
}

/// `max_events` stops a run with short bins within one poll, and says so.
#[test]
fn max_events_stops_within_one_poll() {
    let dir = scratch("max-events");
    let sc = small(&dir);
    let out = dir.join("out");
    let o = shearbox(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "max_events=Some(10)",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("max_events"), "{err}");
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["partial"], true);
    assert_eq!(summary["stopped_by"], "max_events");
    // One bin of this run holds about 400 events; the whole run 36,000.
    assert!(summary["events"].as_u64().unwrap() < 1000, "{summary}");
    // Stopped in the warm-up: nothing measured, which is no time at all (not -0).
    assert_eq!(summary["measured_time"].to_string(), "0.0", "{summary}");
}

/// A run with a cap inside a sweep leaves its point unfinished, and the sweep exits non-zero
/// naming the cause.
#[test]
fn a_sweep_with_unfinished_points_fails() {
    let dir = scratch("sweep-unfinished");
    let file = dir.join("sweep.ron");
    std::fs::write(
        &file,
        format!(
            "Sweep(base: {SMALL}, points: [{{ \"drag_time\": 10.0 }}, {{ \"drag_time\": 8.0, \"max_events\": 100 }}])"
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let o = shearbox(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("1 of 2 points") && err.contains("max_events"),
        "{err}"
    );
    assert_eq!(json(&out.join("sweep.json"))["complete"], false);
}

/// A later run into the same folder leaves no file of an earlier one.
#[test]
fn a_later_run_removes_the_earlier_runs_files() {
    let dir = scratch("stale");
    let sc = small(&dir);
    let out = dir.join("out");
    let run = |method: &str| {
        shearbox(&[
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            &format!("method={method}"),
        ])
    };
    let o = run("DSMC");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("distribution.csv").exists());
    let o = run("MD");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !out.join("distribution.csv").exists(),
        "stale DSMC file kept"
    );
    assert_eq!(json(&out.join("summary.json"))["scenario"]["method"], "MD");
}

/// A folder in the place of one of the result files, or of its temporary name, is refused
/// before the run, naming it, and the previous run's set is left whole; an output folder that
/// is a file is named as such.
#[test]
fn a_folder_in_the_way_of_a_result_file_is_refused_before_the_run() {
    let dir = scratch("in-the-way");
    let sc = small(&dir);
    let out = dir.join("out");
    // A log beside the folder shows whether the run went ahead.
    let log = dir.join("run.mcap");
    let run = |out: &Path| {
        shearbox(&[
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--mcap",
            log.to_str().unwrap(),
        ])
    };
    let o = run(&out);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_file(&log).unwrap();
    let summary = std::fs::read(out.join("summary.json")).unwrap();
    for blocked in ["timeseries.csv", "summary.json.partial"] {
        let _ = std::fs::remove_file(out.join(blocked));
        std::fs::create_dir_all(out.join(blocked).join("x")).unwrap();
        let o = run(&out);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(&format!("{blocked} is a folder")), "{err}");
        assert!(!log.exists(), "the run went ahead: {err}");
        assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), summary);
        std::fs::remove_dir_all(out.join(blocked)).unwrap();
    }
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = run(&file);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("a-file is a file"), "{}", stderr(&o));
}

/// While a run writes a folder, a second run into it is refused, naming the first one's
/// process; the first one is unharmed.
#[test]
fn two_runs_cannot_share_a_folder() {
    let dir = scratch("lock");
    let sc = small(&dir);
    let out = dir.join("out");
    let first = spawn(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "measure=1500.0",
    ]);
    std::thread::sleep(Duration::from_millis(800));
    let second = shearbox(&["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let err = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains("another shearbox run") && err.contains(&first.id().to_string()),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    signal(&first, "INT");
    let o = finish(first, Duration::from_secs(10));
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert_eq!(json(&out.join("summary.json"))["partial"], true);
}

/// A run refused after its arguments were read (a log path that cannot be written) leaves no
/// output folder behind.
#[test]
fn a_refused_run_creates_no_folder() {
    let dir = scratch("refused");
    let sc = small(&dir);
    let out = dir.join("never");
    let blocker = dir.join("blocker");
    std::fs::write(&blocker, "").unwrap();
    let log = blocker.join("run.mcap");
    let o = shearbox(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--mcap",
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!out.exists(), "an empty output folder was left");
}

/// A small tmpfs for the disk-full tests, or `None` (with a message) where one cannot be
/// mounted (not root, or no mount permission).
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(name: &str, bytes: usize) -> Option<Self> {
        let dir = scratch(name);
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={bytes}")])
            .arg("tmpfs")
            .arg(&dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!(
                "skipped: cannot mount a tmpfs at {} (needs root)",
                dir.display()
            );
            return None;
        }
        Some(Tmpfs(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// On a full disk a run fails saying so, and its folder keeps the previous run's complete set
/// (or, if new, is not left behind), with no temporary files.
#[test]
fn a_full_disk_leaves_the_folder_untouched() {
    let Some(disk) = Tmpfs::mount("disk-full", 2 << 20) else {
        return;
    };
    let dir = scratch("disk-full-input");
    let sc = small(&dir);
    let out = disk.0.join("r");
    let run = |interval: &str, out: &Path| {
        shearbox(&[
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            &format!("sample_interval=Some({interval})"),
        ])
    };
    let o = run("0.01", &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let before: Vec<Vec<u8>> = ["summary.json", "timeseries.csv"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    // About 3 MB of time series: more than the disk holds.
    let o = run("0.0007", &out);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("disk is full"), "{err}");
    let after: Vec<Vec<u8>> = ["summary.json", "timeseries.csv"]
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap())
        .collect();
    assert!(before == after, "the folder mixes two runs");
    assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
    // A fresh folder on the full disk is not left behind.
    let filler = disk.0.join("filler");
    let _ = std::fs::write(&filler, vec![0u8; 2 << 20]);
    let fresh = disk.0.join("fresh");
    let o = run("0.01", &fresh);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("disk is full"), "{}", stderr(&o));
    assert!(!fresh.join("summary.json.partial").exists());
    assert!(!fresh.join("summary.json").exists());
}
