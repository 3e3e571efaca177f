//! How the MD engine's cost per collision grows with N: collisions per second, events and cell
//! transits per collision, and state bytes per particle, at N = 10^4, 10^5 and 10^6, for the three
//! cases of docs/performance.md ("Scaling with N").
//!
//! `cargo bench --bench scaling` prints one table row per case and size. Each system is built
//! from its scenario file, melted by as many events as it has particles (at least 2 x 10^5), and
//! then timed over a fixed number of events, so that a run under callgrind counts the same work.
//! `SCALING_SIZES=10000,100000` limits the sizes; `SCALING_EVENTS` sets the timed events.

use std::path::Path;
use std::time::Instant;

use shearbox::app::run;
use shearbox::scenario::Scenario;

/// Timed events per system when `SCALING_EVENTS` is not set.
const EVENTS: u64 = 2_000_000;

/// The cases: a name, the scenario file and its overrides.
const CASES: [(&str, &str, &[&str]); 3] = [
    (
        "phi 0.01, St 10, shear + drag, T0 3000",
        "scenarios/quickstart.ron",
        &[],
    ),
    (
        "phi 0.3, ballistic equilibrium",
        "scenarios/equilibrium.ron",
        &[],
    ),
    (
        "phi 0.01, ballistic equilibrium",
        "scenarios/equilibrium.ron",
        &["volume_fraction=0.01"],
    ),
];

fn env_list(name: &str, default: &[u64]) -> Vec<u64> {
    std::env::var(name).map_or_else(
        |_| default.to_vec(),
        |s| {
            s.split(',')
                .map(|v| v.trim().parse().expect("a whole number"))
                .collect()
        },
    )
}

/// CPU seconds this thread has run, from `/proc/thread-self/stat` (Linux; `None` elsewhere):
/// on a shared machine the wall clock also counts the time other processes held the core.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the 14th and 15th.
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux target.
    Some(ticks / 100.0)
}

fn main() {
    // Criterion's `cargo bench` passes `--bench`; a filter argument selects cases by name.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let sizes = env_list("SCALING_SIZES", &[10_000, 100_000, 1_000_000]);
    let events = env_list("SCALING_EVENTS", &[EVENTS])[0];
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!(
        "| case | N | collisions/s | collisions/CPU s | events/collision | transits/collision | state bytes/particle |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, file, extra) in CASES {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        for &n in &sizes {
            let mut overrides: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
            overrides.extend([format!("particles={n}"), "warmup=0.0".into()]);
            let sc = Scenario::load(&root.join(file), &overrides).expect("bench scenario loads");
            let mut sim = run::build(&sc).expect("bench system builds");
            for _ in 0..sim.len().max(200_000) {
                sim.step();
            }
            let before = sim.counters();
            let (start, cpu) = (Instant::now(), cpu_seconds());
            for _ in 0..events {
                sim.step();
            }
            let wall = start.elapsed().as_secs_f64();
            let cpu = cpu.and_then(|c| Some(cpu_seconds()? - c)).unwrap_or(wall);
            let after = sim.counters();
            let collisions = (after.collisions - before.collisions) as f64;
            println!(
                "| {name} | {} | {:.3e} | {:.3e} | {:.2} | {:.2} | {} |",
                sim.len(),
                collisions / wall,
                collisions / cpu,
                (after.events - before.events) as f64 / collisions,
                (after.transits - before.transits) as f64 / collisions,
                sim.state_bytes() / sim.len(),
            );
        }
    }
}
