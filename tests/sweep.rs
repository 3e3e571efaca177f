//! `shearbox sweep` and `shearbox plot` as a user meets them: points run and are reduced, replicas
//! combine, a ramp continues from the previous state, a rerun skips finished work, Ctrl-C keeps
//! finished points, and bad sweep files get one line and exit code 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{json, shearbox, stderr};

use shearbox::app::run;
use shearbox::app::sweep::Figure;
use shearbox::scenario::Scenario;

fn scratch(name: &str) -> PathBuf {
    let dir = common::scratch("sweep", name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const BASE: &str = "base: (method: MD, particles: 120, volume_fraction: 0.01, shear_rate: 1.0,
    drag_time: Some(10.0), initial_temperature: 3000.0, seed: 3, warmup: 1.0, measure: 4.0)";

fn sweep_file(dir: &Path, rest: &str) -> PathBuf {
    let p = dir.join("sweep.ron");
    std::fs::write(&p, format!("Sweep(\n{BASE},\n{rest})\n")).unwrap();
    p
}

fn run(file: &Path, out: &Path) -> Output {
    shearbox(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ])
}

#[test]
fn a_sweep_reduces_replicas_writes_csv_and_figures_and_resumes() {
    let dir = scratch("grid");
    let file = sweep_file(
        &dir,
        r#"grid: { "drag_time": [8.0, 16.0] }, start: Theory, replicas: 2"#,
    );
    let out = dir.join("out");
    let o = run(&file, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("2 of 2 points finished (4 runs now, 0 found done)"));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    for col in [
        "drag_time",
        "stokes",
        "viscosity_ratio",
        "viscosity_ratio_stderr",
        "n1",
        "n2",
    ] {
        assert!(header.contains(&col), "no {col} in {header:?}");
    }
    for ext in ["png", "svg"] {
        for fig in ["fig1", "fig2"] {
            let f = out.join(format!("{fig}.{ext}"));
            assert!(std::fs::metadata(&f).unwrap().len() > 1000, "{f:?}");
        }
    }
    // The point's summary is its two replicas reduced together.
    let point = out.join("points/001_drag_time=16.0");
    let s = json(&point.join("summary.json"));
    let r0 = json(&point.join("replica-0.json"));
    let r1 = json(&point.join("replica-1.json"));
    assert_eq!(s["seeds"], serde_json::json!([3, 4]));
    let collisions =
        |r: &serde_json::Value| r["measurement"]["counters"]["collisions"].as_u64().unwrap();
    assert_eq!(
        s["collisions"].as_u64().unwrap(),
        collisions(&r0) + collisions(&r1)
    );
    // Started at the theory's ignited temperature for St = 16, not the base's 3000.
    let t0 = r0["scenario"]["initial_temperature"].as_f64().unwrap();
    assert!(t0 > 8000.0 && t0 < 9500.0, "{t0}");

    let again = run(&file, &out);
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(
        stderr(&again).contains("(0 runs now, 4 found done)"),
        "{}",
        stderr(&again)
    );
    assert_eq!(std::fs::read_to_string(out.join("sweep.csv")).unwrap(), csv);

    // A replica file of an older build records the retired `blocks`: it still counts as done.
    let replica = point.join("replica-0.json");
    let mut old = json(&replica);
    old["scenario"]["blocks"] = serde_json::json!(20);
    std::fs::write(&replica, old.to_string()).unwrap();
    let older = run(&file, &out);
    assert!(
        stderr(&older).contains("(0 runs now, 4 found done)"),
        "{}",
        stderr(&older)
    );

    // Changing a point's scenario reruns that point only.
    let file = sweep_file(
        &dir,
        r#"grid: { "drag_time": [8.0, 17.0] }, start: Theory, replicas: 2"#,
    );
    let changed = run(&file, &out);
    assert!(
        stderr(&changed).contains("(2 runs now, 2 found done)"),
        "{}",
        stderr(&changed)
    );
    assert_eq!(figure_files(&out), Figure::Rheology.files());

    // A sweep of one Stokes number draws no figure: the earlier sweep's figures are removed
    // with it, and its point folders stay for a later sweep of the same points.
    let file = sweep_file(
        &dir,
        r#"grid: { "drag_time": [8.0] }, start: Theory, replicas: 2"#,
    );
    let single = run(&file, &out);
    assert!(single.status.success(), "{}", stderr(&single));
    assert!(
        stderr(&single).contains("(0 runs now, 2 found done)"),
        "{}",
        stderr(&single)
    );
    assert!(figure_files(&out).is_empty(), "{:?}", figure_files(&out));
    assert!(out.join("points/001_drag_time=17.0/summary.json").exists());
}

/// The names of the figure files in `dir`, in the order [`Figure::files`] gives them.
fn figure_files(dir: &Path) -> Vec<&'static str> {
    Figure::ALL
        .iter()
        .flat_map(|f| f.files())
        .copied()
        .filter(|name| dir.join(name).exists())
        .collect()
}

#[test]
fn a_ramp_continues_each_point_from_the_previous_state() {
    let dir = scratch("ramp");
    let file = sweep_file(&dir, r#"grid: { "drag_time": [12.0, 9.0] }, mode: Ramp"#);
    let out = dir.join("out");
    let o = run(&file, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let first = json(&out.join("points/000_drag_time=12.0/replica-0.json"));
    let second = json(&out.join("points/001_drag_time=9.0/replica-0.json"));
    let end = first["measurement"]["end"].as_f64().unwrap();
    assert_eq!(second["measurement"]["start"].as_f64().unwrap(), end);
    // Continuing the first point's final state under the second point's scenario reproduces the
    // second point's measurement bit for bit.
    let state: run::FinalState = serde_json::from_value(first["final_state"].clone()).unwrap();
    let sc: Scenario = serde_json::from_value(second["scenario"].clone()).unwrap();
    let mut sim = run::build_from(&sc, &state).unwrap();
    let m = run::measure(&sc, &mut sim, &run::Control::default()).unwrap();
    let stored: run::Measurement = serde_json::from_value(second["measurement"].clone()).unwrap();
    assert_eq!(m.bins, stored.bins);
    assert_eq!(m.counters, stored.counters);
    assert_eq!(
        stored.end,
        end + 5.0,
        "warmup + measure after the first point"
    );
}

#[test]
fn bad_sweeps_get_one_line_and_exit_code_2() {
    let dir = scratch("bad");
    for (rest, needle) in [
        (r#"grid: { "drag_time": [] }"#, "empty"),
        (r#"grid: { "drag_tme": [5.0] }"#, "drag_tme"),
        (r#"grid: { "particles": [2.5] }"#, "particles"),
        (r#"points: []"#, "no points"),
        (r#"grid: { "seed": [1] }, mode: Rmp"#, "Rmp"),
        (
            r#"points: [{ "seed": 1 }, { "seed": 2, "seed": 3 }]"#,
            "`seed` is given twice",
        ),
        (
            r#"grid: { "seed": [1], "drag_time": [5.0], "seed": [2] }"#,
            "`seed` is given twice",
        ),
    ] {
        let file = sweep_file(&dir, rest);
        let out = dir.join("out");
        let o = run(&file, &out);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{rest}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{rest}: {err}");
        assert!(err.contains(needle), "{rest}: {needle:?} not in {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists(), "{rest}: output written");
    }
    let o = shearbox(&["plot", dir.join("nowhere").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("sweep.csv"), "{}", stderr(&o));
}

#[test]
fn interrupt_keeps_finished_points_and_a_rerun_finishes() {
    let dir = scratch("interrupt");
    // One quick point and one that cannot finish before the interrupt.
    let file = sweep_file(
        &dir,
        r#"points: [{ "measure": 1.0 }, { "measure": 100000.0 }]"#,
    );
    let out = dir.join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args([
            "sweep",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(2500));
    assert!(
        Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("1 of 2 points finished"),
        "{}",
        stderr(&o)
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert!(
        !out.join("points/001_measure=100000.0/replica-0.json")
            .exists()
    );
    // Shorten the long point and rerun: the finished one is skipped.
    let file = sweep_file(&dir, r#"points: [{ "measure": 1.0 }, { "measure": 2.0 }]"#);
    let o = run(&file, &out);
    assert!(
        stderr(&o).contains("(1 runs now, 1 found done)"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_figure_sweep_is_valid_and_covers_the_papers_stokes_numbers() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/fig1-2.ron");
    let s = shearbox::app::sweep::Sweep::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let st: Vec<f64> = s
        .points
        .iter()
        .map(|p| p.scenario.stokes().unwrap())
        .collect();
    assert_eq!(st, [5.0, 5.5, 6.0, 7.0, 8.0, 10.0, 15.0, 20.0, 30.0, 50.0]);
    for p in &s.points {
        assert_eq!(p.scenario.volume_fraction, 0.01);
        let theory = shearbox::theory::ignited::state(
            p.scenario.stokes().unwrap(),
            0.01,
            shearbox::theory::Coefficients::Rederived,
        )
        .unwrap();
        assert_eq!(p.scenario.initial_temperature, theory.t, "{}", p.label);
    }
}

#[test]
fn a_dsmc_ramp_in_volume_fraction_continues_bit_for_bit() {
    let dir = scratch("phi-ramp");
    let file = dir.join("phi.ron");
    std::fs::write(
        &file,
        "Sweep(
            base: (method: DSMC, particles: 2000, volume_fraction: 0.001, shear_rate: 1.0,
                   drag_time: Some(10.0), initial_temperature: 2000.0, seed: 3, warmup: 5.0,
                   measure: 20.0),
            grid: { \"volume_fraction\": [0.004, 0.002] },
            mode: Ramp,
        )",
    )
    .unwrap();
    let out = dir.join("out");
    let o = run(&file, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let first = json(&out.join("points/000_volume_fraction=0.004/replica-0.json"));
    let second = json(&out.join("points/001_volume_fraction=0.002/replica-0.json"));
    let end = first["measurement"]["end"].as_f64().unwrap();
    assert_eq!(second["measurement"]["start"].as_f64().unwrap(), end);
    let state: run::FinalState = serde_json::from_value(first["final_state"].clone()).unwrap();
    let sc: Scenario = serde_json::from_value(second["scenario"].clone()).unwrap();
    assert_eq!(sc.volume_fraction, 0.002);
    let mut system = run::System::from_state(&sc, &state).unwrap();
    let m = system.measure(&sc, &run::Control::default()).unwrap();
    let stored: run::Measurement = serde_json::from_value(second["measurement"].clone()).unwrap();
    assert!(m.counters.collisions > 1000, "{:?}", m.counters);
    assert_eq!(m.bins, stored.bins);
    assert_eq!(m.counters, stored.counters);
    // The same ramp in MD is refused: its box side is set by phi.
    std::fs::write(
        dir.join("md.ron"),
        std::fs::read_to_string(&file)
            .unwrap()
            .replace("method: DSMC", "method: MD"),
    )
    .unwrap();
    let o = run(&dir.join("md.ron"), &dir.join("md"));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("volume_fraction"), "{}", stderr(&o));
}

#[test]
fn a_point_that_sets_the_initial_temperature_starts_a_new_chain_of_the_ramp() {
    let dir = scratch("chains");
    let file = dir.join("chains.ron");
    std::fs::write(
        &file,
        "Sweep(
            base: (method: DSMC, particles: 1000, volume_fraction: 0.001, shear_rate: 1.0,
                   drag_time: Some(10.0), initial_temperature: 2000.0, seed: 5, warmup: 5.0,
                   measure: 10.0),
            points: [
                { \"volume_fraction\": 0.004, \"initial_temperature\": 0.0 },
                { \"volume_fraction\": 0.002 },
                { \"volume_fraction\": 0.002, \"initial_temperature\": 3000.0 },
                { \"volume_fraction\": 0.004 },
                { \"volume_fraction\": 0.003, \"initial_temperature\": 2500.0 },
            ],
            replicas: 2,
            mode: Ramp,
        )",
    )
    .unwrap();
    let out = dir.join("out");
    let o = run(&file, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let record =
        |label: &str, k: usize| json(&out.join(format!("points/{label}/replica-{k}.json")));
    let labels = [
        "000_initial_temperature=0.0_volume_fraction=0.004",
        "001_volume_fraction=0.002",
        "002_initial_temperature=3000.0_volume_fraction=0.002",
        "003_volume_fraction=0.004",
        "004_initial_temperature=2500.0_volume_fraction=0.003",
    ];
    for k in 0..2 {
        // Chain starts run their own scenario from scratch, exactly as a lone run would.
        for label in [labels[0], labels[2], labels[4]] {
            let r = record(label, k);
            let sc: Scenario = serde_json::from_value(r["scenario"].clone()).unwrap();
            let alone = run::System::build(&sc)
                .unwrap()
                .measure(&sc, &run::Control::default())
                .unwrap();
            let stored: run::Measurement =
                serde_json::from_value(r["measurement"].clone()).unwrap();
            assert_eq!(stored.start, 0.0, "{label}");
            assert_eq!(alone.bins, stored.bins, "{label}");
        }
        // The others continue the point before them in their chain, bit for bit.
        for (from, to) in [(labels[0], labels[1]), (labels[2], labels[3])] {
            let (a, b) = (record(from, k), record(to, k));
            let state: run::FinalState = serde_json::from_value(a["final_state"].clone()).unwrap();
            let sc: Scenario = serde_json::from_value(b["scenario"].clone()).unwrap();
            let m = run::System::from_state(&sc, &state)
                .unwrap()
                .measure(&sc, &run::Control::default())
                .unwrap();
            let stored: run::Measurement =
                serde_json::from_value(b["measurement"].clone()).unwrap();
            assert_eq!(stored.start, a["measurement"]["end"].as_f64().unwrap());
            assert_eq!(m.bins, stored.bins, "{to}");
        }
    }
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at = header
        .iter()
        .position(|h| *h == "chain")
        .expect("a chain column");
    let chains: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(at).unwrap())
        .collect();
    assert_eq!(chains, ["0", "0", "1", "1", "2"]);
    // A changed chain start reruns the whole of its chain, and nothing else.
    let before = record(labels[3], 0);
    let kept = record(labels[1], 0);
    std::fs::write(
        &file,
        std::fs::read_to_string(&file)
            .unwrap()
            .replace("3000.0", "3100.0"),
    )
    .unwrap();
    let o = run(&file, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let after = record(labels[3], 0);
    assert_eq!(after["after"][0]["initial_temperature"], 3100.0);
    assert_ne!(after["measurement"], before["measurement"]);
    assert_eq!(record(labels[1], 0), kept);
    assert!(
        stderr(&o).contains("(4 runs now, 6 found done)"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_nonlinear_drag_sweep_ramps_both_ways_at_four_points_a_decade() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/fig10.ron");
    let s = shearbox::app::sweep::Sweep::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.figure, Some(shearbox::app::sweep::Figure::Nonlinear));
    let chain = |c: usize| -> Vec<&shearbox::app::sweep::Point> {
        s.points.iter().filter(|p| p.chain == c).collect()
    };
    let (up, down) = (chain(0), chain(1));
    assert_eq!(up[0].scenario.initial_temperature, 0.0);
    assert!(down[0].scenario.initial_temperature > 1e4);
    for (ramp, rising) in [(&up, true), (&down, false)] {
        for w in ramp.windows(2) {
            let ratio = w[1].scenario.volume_fraction / w[0].scenario.volume_fraction;
            let step = if rising { ratio } else { 1.0 / ratio };
            assert!(
                step > 1.0 && step < 10f64.powf(0.25),
                "{} to {}",
                w[0].label,
                w[1].label
            );
        }
    }
    for p in &s.points {
        assert_eq!(p.scenario.nonlinear_drag, Some(1000.0), "{}", p.label);
        assert_eq!(p.scenario.stokes(), Some(10.0), "{}", p.label);
    }
    let singles = s.chains() - 2;
    assert!(singles >= 2 * 7, "independent starts: {singles}");
    let f14 = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/fig14.ron");
    let s = shearbox::app::sweep::Sweep::load(&f14).unwrap_or_else(|e| panic!("{e}"));
    let methods: Vec<_> = s.points.iter().map(|p| p.scenario.method).collect();
    assert_eq!(
        methods,
        [
            shearbox::scenario::Method::MD,
            shearbox::scenario::Method::DSMC
        ]
    );
    assert!(s.points.iter().all(|p| p.scenario.stokes() == Some(5.02)
        && p.scenario.volume_fraction == 0.01
        && (p.scenario.velocity_distribution
            || p.scenario.method == shearbox::scenario::Method::DSMC)));
}
