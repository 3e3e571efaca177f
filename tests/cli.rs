//! The command line as a user meets it: shipped scenarios run, mistakes get one clear line and
//! exit code 2, and nothing half-written is left behind.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{shearbox, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch("cli", name)
}

/// A user error: exit code 2, one line naming `needle`, no panic, no result files.
fn refused(o: &Output, needle: &str, out: &Path) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.contains(needle), "{needle:?} not in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !out.join("summary.json").exists(),
        "a result file was written"
    );
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const GOOD: &str = "(method: MD, particles: 200, volume_fraction: 0.05, shear_rate: 1.0,
  drag_time: Some(5.0), initial_temperature: 50.0, seed: 1, warmup: 0.5, measure: 2.0)";

#[test]
fn runs_a_scenario_and_writes_results() {
    let dir = scratch("good");
    let sc = write(&dir, "s.ron", GOOD);
    let out = dir.join("out");
    let o = shearbox(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "seed=4",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["seed"], 4);
    assert_eq!(summary["partial"], false);
    for key in [
        "temperature",
        "temperature_stderr",
        "stress",
        "stress_kinetic",
        "stress_collisional",
        "stress_stderr",
        "compressibility",
        "collision_rate",
        "viscosity_ratio",
        "n1",
        "n2",
        "energy_balance",
        "stokes",
        "state",
        "events",
        "collisions",
        "events_per_second",
        "collisions_per_second",
        "wall_seconds",
        "partial",
        "version",
        "seed",
        "scenario",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert!(csv.lines().count() > 10);
    assert!(
        !std::fs::read_dir(&out).unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains("partial"))
    );
}

#[test]
fn mistyped_field_is_named() {
    let dir = scratch("typo");
    let sc = write(
        &dir,
        "s.ron",
        &GOOD.replace("volume_fraction", "volume_fracton"),
    );
    let out = dir.join("out");
    let o = shearbox(&["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    refused(&o, "volume_fracton", &out);
    assert!(stderr(&o).contains("volume_fraction"), "no suggestion");
}

#[test]
fn unphysical_values_are_refused() {
    let dir = scratch("range");
    let sc = write(&dir, "s.ron", GOOD);
    let out = dir.join("out");
    for (set, field) in [
        ("volume_fraction=0.0", "volume_fraction"),
        ("volume_fraction=0.6", "volume_fraction"),
        ("volume_fraction=-0.1", "volume_fraction"),
        ("particles=1", "particles"),
        ("drag_time=Some(-1.0)", "drag_time"),
        ("voluem_fraction=0.1", "voluem_fraction"),
        ("particles=many", "particles"),
    ] {
        let o = shearbox(&[
            "run",
            sc.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--set",
            set,
        ]);
        refused(&o, field, &out);
    }
}

#[test]
fn unparsable_ron_is_located() {
    let dir = scratch("syntax");
    let sc = write(
        &dir,
        "s.ron",
        "(method: MD, particles: 200,, volume_fraction: 0.05",
    );
    let out = dir.join("out");
    let o = shearbox(&["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    refused(&o, "s.ron:1:", &out);
}

/// A byte-order mark, which some editors write first and do not show, is not an error.
#[test]
fn a_byte_order_mark_is_read_past() {
    let dir = scratch("bom");
    let sc = write(&dir, "s.ron", &format!("\u{feff}{GOOD}"));
    let out = dir.join("out");
    let o = shearbox(&["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sweep = write(
        &dir,
        "sweep.ron",
        &format!("\u{feff}Sweep(base: {GOOD}, grid: {{ \"seed\": [1, 2] }})"),
    );
    let out = dir.join("sweep-out");
    let o = shearbox(&[
        "sweep",
        sweep.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn missing_scenario_file_is_named() {
    let dir = scratch("missing");
    let out = dir.join("out");
    let o = shearbox(&["run", "no/such/file.ron", "--out", out.to_str().unwrap()]);
    refused(&o, "no/such/file.ron", &out);
}

#[test]
fn unwritable_output_is_refused_before_running() {
    let dir = scratch("unwritable");
    let sc = write(&dir, "s.ron", GOOD);
    // A regular file where the output folder should be: no user can write under it, root included.
    let blocker = write(&dir, "blocker", "");
    let out = blocker.join("out");
    let o = shearbox(&["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    refused(&o, "blocker", &out);
}

#[test]
fn shipped_scenarios_are_valid() {
    for name in ["quickstart.ron", "equilibrium.ron"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name);
        shearbox::scenario::Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn interrupt_leaves_a_partial_summary() {
    let dir = scratch("interrupt");
    let sc = write(
        &dir,
        "s.ron",
        &GOOD.replace("measure: 2.0", "measure: 1000000.0"),
    );
    let out = dir.join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args(["run", sc.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["partial"], true);
    assert!(
        summary["temperature"].as_f64().is_some(),
        "nothing measured: {summary}"
    );
}

#[test]
fn theory_prints_a_table() {
    let o = shearbox(&["theory", "ignited", "--st", "5:10:6", "--csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = String::from_utf8(o.stdout).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..6], ["St", "phi", "Theta", "T", "N1", "N2"]);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 6);
    // St = 10 (docs/physics.md §8): Theta = 0.87158, N1 = 0.1932, N2 = -0.01203.
    let last = &rows[5];
    assert_eq!((last[0], last[1]), (10.0, 0.01));
    assert!((last[2] - 0.87158).abs() < 5e-6 && (last[4] - 0.1932).abs() < 5e-5);
    assert!((last[5] + 0.01203).abs() < 5e-6);
}

#[test]
fn theory_refuses_a_bad_range() {
    let out = scratch("theory-range");
    for (args, needle) in [
        (&["theory", "ignited", "--st", "5:50:x"][..], "5:50:x"),
        (
            &["theory", "roots", "--phi", "0:1e-1:log30"][..],
            "0:1e-1:log30",
        ),
        (&["theory", "roots", "--phi", "2"][..], "phi"),
        (
            &["theory", "ignited", "--phi", "0.9"][..],
            "between 0 and 0.6",
        ),
        (&["theory", "critical", "--st", "10"][..], "--st"),
    ] {
        let o = shearbox(args);
        refused(&o, needle, &out);
        assert!(o.stdout.is_empty(), "half a table was printed");
    }
}

/// Every file under `scenarios/` is built into the binary: `shearbox example` lists it and
/// `shearbox example NAME` prints it unchanged; an unknown name gets one line and exit code 2.
#[test]
fn every_shipped_file_is_an_example() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("validate")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "ron") {
                files.push(p);
            }
        }
    }
    let listed = String::from_utf8(shearbox(&["example"]).stdout).unwrap();
    for path in &files {
        let name = path
            .strip_prefix(&root)
            .unwrap()
            .with_extension("")
            .display()
            .to_string();
        assert!(
            listed
                .lines()
                .any(|l| l.split_whitespace().next() == Some(name.as_str())),
            "{name} is not listed"
        );
        let o = shearbox(&["example", &name]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert_eq!(o.stdout, std::fs::read(path).unwrap(), "{name}");
    }
    let o = shearbox(&["example", "no-such-example"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1);
}
