//! Helpers of the MCAP test crates: a sheared scenario, its log spec, reading and rewriting
//! logs, and the check of a refused command.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Output;

use std::sync::atomic::Ordering;

use shearbox::app::replay;
use shearbox::app::replay::{ReplayOptions, Resimulate};
use shearbox::app::run;
use shearbox::app::run::{Control, Outcome};
use shearbox::io::log::{LogError, LogSpec};

use super::{scenario, stderr};

/// A small sheared system under drag, 2.5 time units long.
pub const SHEARED: &str = "(method: MD, particles: 200, volume_fraction: 0.05, shear_rate: 1.0,
  drag_time: Some(5.0), initial_temperature: 50.0, seed: 3, warmup: 0.5, measure: 2.0)";

/// A log of every collision with a state every 100.
pub fn spec(path: &Path) -> LogSpec {
    LogSpec {
        state_every: 100,
        collisions: true,
        ..LogSpec::new(path)
    }
}

/// Log, at `path`, a run of [`SHEARED`] stopped at its first poll of the stop flag (every 4096
/// events and at every bin end), inside its first bin, made long enough for that (no warm-up, so
/// that no bin ends sooner); a state every `state_every` collisions, and every collision.
pub fn stopped_log(path: &Path, state_every: u64) -> Outcome {
    let mut sc = scenario(SHEARED);
    sc.warmup = 0.0;
    sc.measure = 8.0;
    sc.sample_interval = Some(8.0);
    let control = Control::default();
    control.stop.store(true, Ordering::Relaxed);
    let spec = LogSpec {
        state_every,
        ..spec(path)
    };
    run::run_logged(&sc, &control, &spec).unwrap().0
}

/// Replay with the re-simulation.
pub fn verify(path: &Path) -> Result<replay::Replay, LogError> {
    replay::replay(
        path,
        ReplayOptions {
            resimulate: Resimulate::All,
            threads: None,
        },
    )
}

/// Replay with the checks and the audit only (`--quick`).
pub fn quick(path: &Path) -> Result<replay::Replay, LogError> {
    replay::replay(
        path,
        ReplayOptions {
            resimulate: Resimulate::None,
            threads: None,
        },
    )
}

/// The payloads of `topic`, in order.
pub fn messages(path: &Path, topic: &str) -> Vec<Vec<u8>> {
    let buf = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| m.data.into_owned())
        .collect()
}

/// Exit code 2 and one line on standard error containing `needle`, without a panic.
pub fn refused(o: &Output, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.contains(needle), "{needle:?} not in: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Copy a log record by record, letting `edit` change any message.
pub fn rewrite(from: &Path, to: &Path, mut edit: impl FnMut(&str, usize, &mut Vec<u8>)) {
    let buf = std::fs::read(from).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().expect("a summary");
    let mut out =
        mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(to).unwrap())).unwrap();
    for index in &summary.metadata_indexes {
        out.write_metadata(&mcap::read::metadata(&buf, index).unwrap())
            .unwrap();
    }
    let mut seen = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let mut m = m.unwrap();
        let k = seen.entry(m.channel.topic.clone()).or_insert(0usize);
        let mut data = m.data.into_owned();
        edit(&m.channel.topic, *k, &mut data);
        *k += 1;
        m.data = Cow::Owned(data);
        out.write(&m).unwrap();
    }
    out.finish().unwrap();
}
