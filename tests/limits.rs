//! Inputs that could never finish, or would finish with meaningless numbers, are refused
//! before anything runs or stopped with a reason; large honest ones announce their cost; no
//! written summary holds a result that is absurd without a warning.

use std::path::PathBuf;
use std::process::Output;
use std::time::{Duration, Instant};

mod common;
use common::{SMALL, json, shearbox, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch_dir("limits", name)
}

fn run(name: &str, sets: &[&str]) -> (Output, PathBuf, Duration) {
    let dir = scratch(name);
    let sc = dir.join("small.ron");
    std::fs::write(&sc, SMALL).unwrap();
    let out = dir.join("out");
    let mut args = vec![
        "run".to_owned(),
        sc.display().to_string(),
        "--out".to_owned(),
        out.display().to_string(),
    ];
    for s in sets {
        args.extend(["--set".to_owned(), s.to_string()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let start = Instant::now();
    let o = shearbox(&args);
    (o, out, start.elapsed())
}

/// Each of these once ran without end (or grew memory without bound); now each is refused at
/// once with one line naming the field to change, and no folder.
#[test]
fn unfinishable_inputs_are_refused_naming_the_field() {
    let cases: [(&[&str], &str); 14] = [
        (&["particles=3", "volume_fraction=0.24"], "particles >= 4"),
        (
            &["particles=10", "initial_temperature=1e300"],
            "initial_temperature",
        ),
        (&["particles=10", "shear_rate=1e300"], "shear_rate"),
        (&["particles=10", "drag_time=Some(1e-300)"], "drag_time"),
        (&["volume_fraction=1e-308"], "volume_fraction"),
        (&["shear_rate=1e308"], "shear_rate"),
        (&["shear_rate=1e100"], "shear_rate"),
        (&["drag_time=Some(1e-308)"], "drag_time"),
        (&["drag_time=Some(1e200)"], "drag_time"),
        (&["initial_temperature=1e300"], "initial_temperature"),
        (&["measure=1.8e19"], "measure"),
        (&["measure=1e-9"], "sample_interval"),
        (&["sample_interval=Some(1e-9)"], "sample_interval"),
        (&["method=DSMC", "time_step=Some(1e-308)"], "time_step"),
    ];
    for (k, (sets, field)) in cases.into_iter().enumerate() {
        let (o, out, took) = run(&format!("refused-{k}"), sets);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{sets:?}: {err}");
        assert!(err.contains(field), "{sets:?}: {field} not in {err}");
        assert!(took < Duration::from_secs(5), "{sets:?} took {took:?}");
        assert!(!out.exists(), "{sets:?} left a folder");
    }
}

/// Inelastic collapse and spheres pinned together by a drag much faster than the shear pile
/// events up without end, and a drag time far below the run's time resolution stalls its clock:
/// the run stops soon, partial, saying why, and exits 2. A collapse that has closed (spheres
/// cooled by drag to the mean flow, restitution 0.8) serves contacts that find the spheres no
/// longer approaching, at one instant and without a collision: a pile-up too, not a stall.
#[test]
fn event_pile_ups_stop_the_run_with_a_reason() {
    let closed: &[&str] = &[
        "restitution=0.8",
        "volume_fraction=0.02",
        "drag_time=Some(1.0)",
        "initial_temperature=10.0",
        "measure=50.0",
    ];
    for (k, (sets, halt, why)) in [
        (&["restitution=0.01"][..], "pile_up", "pile-up"),
        (&["drag_time=Some(0.01)"], "pile_up", "pile-up"),
        (closed, "pile_up", "contacts without approach"),
        (
            &["drag_time=Some(1e-30)"],
            "stalled",
            "without the clock advancing",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let set = sets.join(" ");
        let (o, out, took) = run(&format!("pile-up-{k}"), sets);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(why), "{set}: {err}");
        assert!(took < Duration::from_secs(60), "{set} took {took:?}");
        let summary = json(&out.join("summary.json"));
        assert_eq!(summary["partial"], true, "{set}");
        assert_eq!(summary["stopped_by"], halt, "{set}");
    }
}

/// A shear too weak to measure gives a warning with the absurd energy balance, in the output
/// and in the summary.
#[test]
fn an_unbalanced_run_warns() {
    let (o, out, _) = run("weak-shear", &["shear_rate=1e-300"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("energy_balance = "), "{err}");
    let summary = json(&out.join("summary.json"));
    let warned = summary["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|w| w.as_str().unwrap().contains("energy_balance = "));
    assert!(warned, "{summary}");
}

/// A steady run does not raise the energy-balance warning.
#[test]
fn a_balanced_run_does_not_warn() {
    let (o, _, _) = run(
        "balanced",
        &["initial_temperature=60.0", "warmup=40.0", "measure=40.0"],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("energy_balance = "), "{err}");
}

/// A run expected to take long says how long before it starts.
#[test]
fn a_large_run_announces_its_cost() {
    let (o, _, _) = run(
        "announce",
        &[
            "particles=2000",
            "initial_temperature=1e12",
            "max_events=Some(5000)",
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("expected about"), "{err}");
}

/// A retired field is refused, not silently reinterpreted.
#[test]
fn blocks_is_refused() {
    let (o, out, _) = run("blocks", &["blocks=10000"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("blocks") && err.contains("retired"), "{err}");
    assert!(!out.exists());
}

/// A sweep that varies a column the table always has writes it once.
#[test]
fn sweep_columns_are_unique() {
    let dir = scratch("columns");
    let file = dir.join("sweep.ron");
    std::fs::write(
        &file,
        format!(
            "Sweep(base: {}, points: [{{ \"particles\": 100 }}, {{ \"particles\": 120 }}])",
            SMALL.replace("measure: 5.0", "measure: 1.0")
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
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let mut unique = header.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), header.len(), "{header:?}");
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row.len(), header.len());
    let at = header.iter().position(|c| *c == "particles").unwrap();
    assert_eq!(row[at], "100");
}

/// A critical-point protocol whose observation time could never be simulated is refused
/// before any run starts.
#[test]
fn an_endless_observation_time_is_refused() {
    let dir = scratch("observation");
    let file = dir.join("protocol.ron");
    std::fs::write(
        &file,
        "Critical(
    base: (method: DSMC, particles: 100, volume_fraction: 0.001, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 0.0, seed: 9, warmup: 0.0, measure: 1.0),
    seeds: 2,
    sample_interval: 5.0,
    observation_times: [1e308],
    bisection_steps: 1,
    upper: [(stokes: 10.0, particles: [100], volume_fractions: [0.001, 0.004])],
    lower: [],
)",
    )
    .unwrap();
    let out = dir.join("out");
    let start = Instant::now();
    let o = shearbox(&[
        "critical",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(start.elapsed() < Duration::from_secs(5));
}

/// Every particle's first prediction horizon falls at one time, so a large system started
/// without a warm-up has more than N events at one instant: the watchdog must not take that for
/// a stalled clock.
#[test]
fn a_large_system_without_warmup_is_not_taken_for_a_stall() {
    let (o, out, _) = run(
        "large-start",
        &[
            "particles=100000",
            "volume_fraction=0.01",
            "shear_rate=1.0",
            "drag_time=Some(10.0)",
            "initial_temperature=3000.0",
            "warmup=0.0",
            "measure=0.6",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&out.join("summary.json"))["partial"], false);
}

/// A system whose state alone is larger than the machine's free memory is refused before
/// anything is allocated or made: one line naming `particles`, exit 2, no folder.
#[test]
fn a_system_too_large_for_memory_is_refused_before_the_run() {
    for (k, sets) in [
        &["particles=100000000000", "warmup=0.0", "measure=0.01"][..],
        &[
            "method=DSMC",
            "particles=1000000000000",
            "warmup=0.0",
            "measure=0.01",
        ],
    ]
    .into_iter()
    .enumerate()
    {
        let (o, out, took) = run(&format!("memory-{k}"), sets);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{sets:?}: {err}");
        assert!(
            err.contains("GB of memory") && err.contains("lower particles"),
            "{err}"
        );
        assert!(took < Duration::from_secs(5), "{sets:?} took {took:?}");
        assert!(!out.exists(), "{sets:?} left a folder");
    }
}
