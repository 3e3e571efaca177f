//! Helpers shared by the test crates.

// Each test crate uses its own subset of these.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

use shearbox::scenario::Scenario;

pub mod logs;

/// Run the built `shearbox` binary from the crate root.
pub fn shearbox(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("binary runs")
}

/// A fresh, not yet created, folder under the system's temporary folder, unique to this test
/// process.
pub fn scratch(suite: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("shearbox-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A scenario from RON text, validated.
pub fn scenario(text: &str) -> Scenario {
    let s = Scenario::from_ron_str(text, "test").expect("valid scenario");
    s.validate().expect("valid scenario");
    s
}

/// Like [`scratch`], created.
pub fn scratch_dir(suite: &str, name: &str) -> PathBuf {
    let dir = scratch(suite, name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small sheared MD run under drag: 200 spheres, 7 time units, about 36,000 events.
pub const SMALL: &str = "(method: MD, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
  drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1, warmup: 2.0, measure: 5.0)";

/// A JSON file, parsed; panics naming the file if it cannot be read.
pub fn json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// `sweep.csv` with its wall-clock column blanked.
pub fn sweep_table(dir: &std::path::Path) -> String {
    csv_without_wall_clock(&dir.join("sweep.csv"))
}

/// A CSV file's text with its `wall_seconds` column emptied.
pub fn csv_without_wall_clock(path: &std::path::Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let wall = header.iter().position(|c| *c == "wall_seconds");
    let mut out = header.join(",") + "\n";
    for line in lines {
        let mut cells: Vec<&str> = line.split(',').collect();
        if let Some(w) = wall {
            cells[w] = "";
        }
        out += &(cells.join(",") + "\n");
    }
    out
}

/// A reduced figures 1–2 sweep: five Stokes numbers, two replicas each, about a second each.
pub const FIG12_SMALL: &str = "Sweep(
    base: (method: MD, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 3000.0, seed: 1, warmup: 5.0, measure: 20.0),
    points: [{ \"drag_time\": 5.0 }, { \"drag_time\": 7.0 }, { \"drag_time\": 10.0 },
             { \"drag_time\": 20.0 }, { \"drag_time\": 50.0 }],
    start: Theory,
    replicas: 2,
)";

/// A reduced figure 9 protocol (the base of `scenarios/fig9.ron`, two particle numbers at
/// St = 10, one quenching case): 17 ensembles, a few seconds.
pub const FIG9_SMALL: &str = "Critical(
    base: (method: DSMC, particles: 1000, volume_fraction: 0.001, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 0.0, seed: 9, warmup: 0.0, measure: 1.0),
    seeds: 4,
    sample_interval: 5.0,
    observation_times: [100.0, 300.0],
    bisection_steps: 2,
    upper: [(stokes: 10.0, particles: [100, 300],
             volume_fractions: [0.0002, 0.0004, 0.0008, 0.0016, 0.0032, 0.0064])],
    lower: [(volume_fraction: 0.001, particles: [100], stokes: [4.0, 5.0, 6.0], seeds: Some(2))],
)";

/// The tables of a `shearbox critical` folder, apart from wall-clock fields.
pub fn critical_tables(dir: &std::path::Path) -> String {
    ["critical.csv", "ensembles.csv"]
        .iter()
        .map(|f| std::fs::read_to_string(dir.join(f)).expect("table written"))
        .chain(std::iter::once(csv_without_wall_clock(
            &dir.join("runs.csv"),
        )))
        .collect()
}
