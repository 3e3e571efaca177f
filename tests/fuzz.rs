//! A fault campaign that stays: a few hundred mutated scenario files, `--set` values, sweep
//! files, critical-point protocols and MCAP logs, drawn from a fixed seed, each given to the
//! release binary. Every input must end (on its own, or within a few seconds of Ctrl-C if it is
//! an honest long run) with exit code 0, 1, 2 or 130, without a panic, with a one-line error,
//! and without a NaN or an infinity in any summary it wrote.
//!
//! `SHEARBOX_FUZZ_CASES=N` draws N inputs of each kind instead of the default.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

mod common;

/// How long an input may run before it is sent Ctrl-C.
const PATIENCE: Duration = Duration::from_secs(4);
/// How long it may take to stop after Ctrl-C.
const GRACE: Duration = Duration::from_secs(8);

const SCENARIO: &str = "(
    method: MD,
    particles: 60,
    volume_fraction: 0.01,
    shear_rate: 1.0,
    drag_time: Some(10.0),
    initial_temperature: 300.0,
    restitution: 1.0,
    seed: 1,
    warmup: 0.5,
    measure: 2.0,
    sample_interval: None,
    max_events: None,
)";

const SWEEP: &str = "Sweep(
    base: (method: DSMC, particles: 200, volume_fraction: 0.01, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 50.0, seed: 2, warmup: 1.0, measure: 4.0),
    replicas: 2,
    points: [{ \"drag_time\": 8.0 }, { \"drag_time\": 12.0, \"particles\": 100 }],
)";

const PROTOCOL: &str = "Critical(
    base: (method: DSMC, particles: 100, volume_fraction: 0.001, shear_rate: 1.0,
           drag_time: Some(10.0), initial_temperature: 0.0, seed: 9, warmup: 0.0, measure: 1.0),
    seeds: 2,
    sample_interval: 5.0,
    observation_times: [10.0, 20.0],
    bisection_steps: 1,
    upper: [(stokes: 10.0, particles: [100], volume_fractions: [0.001, 0.004])],
    lower: [(volume_fraction: 0.01, particles: [100], stokes: [4.0, 6.0], seeds: Some(1))],
)";

/// Values that have broken parsers and engines: edges of f64 and integers, wrong types.
const VALUES: [&str; 34] = [
    "0",
    "0.0",
    "-0.0",
    "-1.0",
    "1e-308",
    "1e308",
    "5e-324",
    "1.7976931348623157e308",
    "NaN",
    "inf",
    "-inf",
    "1e-9",
    "1e9",
    "1e19",
    "18446744073709551616",
    "-1",
    "2",
    "3",
    "0.5",
    "1.0",
    "1e-300",
    "1e300",
    "None",
    "Some(1e-308)",
    "Some(1e200)",
    "Some(0.01)",
    "Some(-1.0)",
    "Some(NaN)",
    "\"x\"",
    "[]",
    "()",
    "MD",
    "DSMC",
    "Some(Some(1.0))",
];

/// Values of the right type and a sensible size, so that some mutated files run.
const PLAUSIBLE: [f64; 8] = [1e-3, 0.05, 0.5, 1.0, 2.0, 7.0, 30.0, 200.0];

/// Fields of scenarios, with a few that do not exist.
const FIELDS: [&str; 18] = [
    "method",
    "particles",
    "volume_fraction",
    "shear_rate",
    "drag_time",
    "initial_temperature",
    "restitution",
    "seed",
    "warmup",
    "measure",
    "sample_interval",
    "max_events",
    "time_step",
    "enskog",
    "nonlinear_drag",
    "blocks",
    "output",
    "partcles",
];

fn cases() -> usize {
    std::env::var("SHEARBOX_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(80)
}

/// A byte-level or token-level mutation of `text`.
fn mutate(text: &str, rng: &mut Xoshiro256PlusPlus) -> String {
    let mut s = text.to_owned();
    for _ in 0..rng.random_range(0..=2) {
        let at = rng.random_range(0..=s.len());
        let at = (0..=at).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
        match rng.random_range(0..7) {
            0 => s.truncate(at),
            1 => {
                let tokens = b"(),:[]{}\"0.e-";
                s.insert(at, tokens[rng.random_range(0..tokens.len())] as char);
            }
            2 => {
                let end = (at + rng.random_range(1..8)).min(s.len());
                let end = (end..=s.len()).find(|&i| s.is_char_boundary(i)).unwrap();
                s.replace_range(at..end, "");
            }
            3 | 4 => {
                // Replace the value of a random field.
                let field = FIELDS[rng.random_range(0..FIELDS.len())];
                let value = if rng.random_range(0..2) == 0 {
                    VALUES[rng.random_range(0..VALUES.len())].to_owned()
                } else {
                    format!("{:?}", PLAUSIBLE[rng.random_range(0..PLAUSIBLE.len())])
                };
                if let Some(p) = s.find(&format!("{field}:")) {
                    let start = p + field.len() + 1;
                    let end = s[start..].find([',', '\n']).map_or(s.len(), |e| start + e);
                    s.replace_range(start..end, &format!(" {value}"));
                } else if let Some(p) = s.rfind(')') {
                    s.insert_str(p, &format!(", {field}: {value}"));
                }
            }
            5 => {
                let dup = s[at..].lines().next().unwrap_or("").to_owned();
                s.insert_str(at, &dup);
            }
            _ => {
                let deep = rng.random_range(1..2000);
                s.insert_str(at, &"(".repeat(deep));
            }
        }
    }
    s
}

/// A valid scenario with every field drawn over a wide range (log-uniform where it spans
/// decades), small enough to run in seconds unless it is degenerate: it exercises the engine
/// where the mutations exercise the parser.
fn random_scenario(rng: &mut Xoshiro256PlusPlus) -> String {
    let mut log_uniform = |lo: f64, hi: f64| (rng.random_range(lo.ln()..hi.ln())).exp();
    let method = if log_uniform(1.0, 4.0) < 2.0 {
        "MD"
    } else {
        "DSMC"
    };
    let particles = log_uniform(2.0, 300.0) as usize;
    let phi = log_uniform(1e-5, 0.4);
    let shear = [0.0, log_uniform(1e-3, 1e3)][(log_uniform(1.0, 8.0) > 1.5) as usize];
    let drag = log_uniform(1e-3, 1e4);
    let drag = if drag > 1e3 {
        "None".into()
    } else {
        format!("Some({drag:?})")
    };
    let temperature = [0.0, log_uniform(1e-6, 1e6)][(log_uniform(1.0, 8.0) > 1.5) as usize];
    let restitution = 1.0 - log_uniform(1e-3, 1.0) + 1e-3;
    let measure = log_uniform(1e-3, 20.0);
    let warmup = log_uniform(1e-3, 20.0);
    let interval = log_uniform(measure / 1000.0, measure);
    let seed = log_uniform(1.0, 1e9) as u64;
    format!(
        "(method: {method}, particles: {particles}, volume_fraction: {phi:?}, shear_rate: {shear:?}, drag_time: {drag}, initial_temperature: {temperature:?}, restitution: {:?}, seed: {seed}, warmup: {warmup:?}, measure: {measure:?}, sample_interval: Some({interval:?}))",
        restitution.min(1.0)
    )
}

/// One input's exit code (`None`: killed), and its verdict: `None` if it behaved.
fn judge(name: &str, child: Child, out: &Path) -> (Option<i32>, Option<String>) {
    let mut code = None;
    let verdict = verdict(name, child, out, &mut code);
    (code, verdict)
}

fn verdict(name: &str, mut child: Child, out: &Path, exit: &mut Option<i32>) -> Option<String> {
    let start = Instant::now();
    let mut interrupted = false;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        let waited = start.elapsed();
        if !interrupted && waited > PATIENCE {
            let _ = Command::new("kill")
                .args(["-INT", &child.id().to_string()])
                .status();
            interrupted = true;
        }
        if waited > PATIENCE + GRACE {
            let _ = child.kill();
            let _ = child.wait();
            return Some(format!("{name}: hung (no exit {GRACE:?} after Ctrl-C)"));
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let code = status.code();
    *exit = code;
    if !matches!(code, Some(0 | 1 | 2 | 130)) {
        return Some(format!("{name}: exit {code:?}: {err}"));
    }
    if err.contains("panicked") || err.contains("RUST_BACKTRACE") {
        return Some(format!("{name}: panic: {err}"));
    }
    if code != Some(0) {
        let last = err.trim_end().lines().last().unwrap_or("");
        if !last.starts_with("error: ") || err.matches("error: ").count() != 1 {
            return Some(format!("{name}: the error is not one last line: {err}"));
        }
    }
    for summary in summaries(out) {
        let text = std::fs::read_to_string(&summary).unwrap_or_default();
        if text.contains("NaN") || text.contains("Infinity") || text.contains("inf,") {
            return Some(format!(
                "{name}: {} holds a non-finite number",
                summary.display()
            ));
        }
    }
    None
}

fn summaries(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return found;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            found.extend(summaries(&p));
        } else if p.file_name().is_some_and(|n| n == "summary.json") {
            found.push(p);
        }
    }
    found
}

fn spawn(args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_shearbox"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// An input to try: its name, the files to write first, and the command line.
struct Input {
    name: String,
    files: Vec<(PathBuf, Vec<u8>)>,
    args: Vec<String>,
    out: PathBuf,
}

fn inputs(dir: &Path, log: &[u8]) -> Vec<Input> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x5EED_F00D);
    let n = cases();
    let mut all = Vec::new();
    let path = |k: &str| dir.join(k);
    let s = |p: &Path| p.display().to_string();
    for k in 0..n {
        let (file, out) = (
            path(&format!("scenario-{k}.ron")),
            path(&format!("out-s{k}")),
        );
        all.push(Input {
            name: format!("scenario {k}"),
            files: vec![(file.clone(), mutate(SCENARIO, &mut rng).into_bytes())],
            args: vec![
                "run".into(),
                s(&file),
                "--out".into(),
                s(&out),
                "--quiet".into(),
            ],
            out,
        });
    }
    for k in 0..n {
        let (file, out) = (path(&format!("set-{k}.ron")), path(&format!("out-o{k}")));
        let mut args = vec![
            "run".into(),
            s(&file),
            "--out".into(),
            s(&out),
            "--quiet".into(),
        ];
        for _ in 0..rng.random_range(1..=2) {
            let field = FIELDS[rng.random_range(0..FIELDS.len())];
            let value = VALUES[rng.random_range(0..VALUES.len())];
            args.extend(["--set".into(), format!("{field}={value}")]);
        }
        all.push(Input {
            name: format!("override {k}: {:?}", &args[5..]),
            files: vec![(file, SCENARIO.as_bytes().to_vec())],
            args,
            out,
        });
    }
    for k in 0..n {
        let (file, out) = (path(&format!("random-{k}.ron")), path(&format!("out-r{k}")));
        all.push(Input {
            name: format!("random scenario {k}"),
            files: vec![(file.clone(), random_scenario(&mut rng).into_bytes())],
            args: vec![
                "run".into(),
                s(&file),
                "--out".into(),
                s(&out),
                "--quiet".into(),
            ],
            out,
        });
    }
    for k in 0..n / 2 {
        let (file, out) = (path(&format!("sweep-{k}.ron")), path(&format!("out-w{k}")));
        all.push(Input {
            name: format!("sweep {k}"),
            files: vec![(file.clone(), mutate(SWEEP, &mut rng).into_bytes())],
            args: vec![
                "sweep".into(),
                s(&file),
                "--out".into(),
                s(&out),
                "--quiet".into(),
            ],
            out,
        });
    }
    for k in 0..n / 2 {
        let (file, out) = (
            path(&format!("protocol-{k}.ron")),
            path(&format!("out-c{k}")),
        );
        all.push(Input {
            name: format!("protocol {k}"),
            files: vec![(file.clone(), mutate(PROTOCOL, &mut rng).into_bytes())],
            args: vec![
                "critical".into(),
                s(&file),
                "--out".into(),
                s(&out),
                "--quiet".into(),
            ],
            out,
        });
    }
    for k in 0..n {
        let file = path(&format!("log-{k}.mcap"));
        let mut bytes = log.to_vec();
        match rng.random_range(0..3) {
            0 => bytes.truncate(rng.random_range(0..bytes.len())),
            1 => {
                for _ in 0..rng.random_range(1..4) {
                    let at = rng.random_range(0..bytes.len());
                    bytes[at] ^= 1 << rng.random_range(0..8);
                }
            }
            _ => {
                let at = rng.random_range(0..bytes.len());
                let len = rng.random_range(1..64).min(bytes.len() - at);
                bytes.drain(at..at + len);
            }
        }
        let out = path(&format!("out-l{k}"));
        let args = match k % 3 {
            0 => vec!["replay".into(), s(&file), "--quick".into()],
            1 => vec!["replay".into(), s(&file), "--observables".into()],
            _ => vec![
                "replay".into(),
                s(&file),
                "--export".into(),
                s(&out.join("states.csv")),
            ],
        };
        all.push(Input {
            name: format!("log {k}"),
            files: vec![(file, bytes)],
            args,
            out,
        });
    }
    all
}

#[test]
fn mutated_inputs_end_cleanly() {
    let dir = common::scratch_dir("fuzz", "campaign");
    let scenario = dir.join("log.ron");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let log = dir.join("base.mcap");
    let made = common::shearbox(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        dir.join("base").to_str().unwrap(),
        "--mcap",
        log.to_str().unwrap(),
        "--state-every",
        "50",
        "--collisions",
        "--quiet",
    ]);
    assert!(made.status.success(), "{}", common::stderr(&made));
    let all = inputs(&dir, &std::fs::read(&log).unwrap());
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let codes = Mutex::new(std::collections::BTreeMap::<String, usize>::new());
    let started = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..std::thread::available_parallelism().map_or(2, |n| n.get()) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(input) = all.get(k) else { break };
                    for (path, bytes) in &input.files {
                        std::fs::write(path, bytes).unwrap();
                    }
                    let child = spawn(&input.args);
                    let (code, verdict) = judge(&input.name, child, &input.out);
                    let kind = input.name.split(' ').next().unwrap_or_default();
                    *codes
                        .lock()
                        .unwrap()
                        .entry(format!("{kind} exit {code:?}"))
                        .or_default() += 1;
                    if let Some(f) = verdict {
                        failures.lock().unwrap().push(f);
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    eprintln!(
        "{} inputs in {:.1} s, {} failures; {:?}",
        all.len(),
        started.elapsed().as_secs_f64(),
        failures.len(),
        codes.into_inner().unwrap()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    std::fs::remove_dir_all(&dir).unwrap();
}
