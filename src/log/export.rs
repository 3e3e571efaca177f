//! Getting data out of a log (`shearbox replay --export`, `--observables`): the logged states
//! in a time window as CSV or XYZ frames, and the run's observables recomputed from the logged
//! bins of a time window.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::replay::records;
use super::resume::exact_bin;
use super::writer::partial_name;
use super::{LogError, encode};
use crate::run::{self, Measurement, Outcome};
use crate::scenario::Scenario;

/// Formats of exported frames (`replay --format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// One row per particle and state: t,particle,x,y,z,cx,cy,cz.
    Csv,
    /// XYZ frames: the particle count, a comment line with the time and box side, then
    /// "P x y z" per particle.
    Xyz,
}

/// A closed time window `[from, to]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Start.
    pub from: f64,
    /// End.
    pub to: f64,
}

impl Window {
    fn holds(&self, t0: f64, t1: f64) -> bool {
        t0 >= self.from && t1 <= self.to
    }
}

/// The log's messages on `topic` (up to its last complete chunk) and its scenario.
fn read(path: &Path, topic: &str) -> Result<(Scenario, Vec<Vec<u8>>), LogError> {
    let shown = path.display().to_string();
    let buf = std::fs::read(path).map_err(|e| LogError::Read {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    let foreign = |reason: String| LogError::Foreign {
        path: shown.clone(),
        reason,
    };
    if !buf.starts_with(mcap::MAGIC) {
        return Err(foreign(
            "not an MCAP file (no MCAP magic at the start)".into(),
        ));
    }
    let (mut scenario, mut channel, mut found) = (None, None, Vec::new());
    for record in records(&buf).map_while(Result::ok) {
        match record {
            mcap::records::Record::Channel(c) if c.topic == topic => channel = Some(c.id),
            mcap::records::Record::Metadata(m) if m.name == super::RUN_METADATA => {
                let text = m.metadata.get("scenario").cloned().unwrap_or_default();
                let sc = Scenario::from_ron_str(&text, "the log's metadata")
                    .map_err(|e| foreign(format!("its scenario does not read back: {e}")))?;
                scenario = Some(sc);
            }
            mcap::records::Record::Message { header, data }
                if Some(header.channel_id) == channel =>
            {
                found.push(data.into_owned());
            }
            _ => {}
        }
    }
    let scenario = scenario.ok_or_else(|| foreign("no \"shearbox\" metadata record".into()))?;
    if channel.is_none() {
        return Err(foreign(format!("no {topic} channel")));
    }
    Ok((scenario, found))
}

/// Write the states of the log at `path` within `window` to `out` (as `<out>.partial`, renamed
/// when complete). Returns the number of frames written.
pub fn export_frames(
    path: &Path,
    window: Window,
    format: Format,
    out: &Path,
) -> Result<usize, LogError> {
    let (_, states) = read(path, super::STATE_TOPIC)?;
    let partial: PathBuf = partial_name(out);
    let fail = |e: std::io::Error| LogError::Create {
        path: out.display().to_string(),
        reason: e.to_string(),
    };
    let mut w = BufWriter::new(File::create(&partial).map_err(fail)?);
    if format == Format::Csv {
        writeln!(w, "t,particle,x,y,z,cx,cy,cz").map_err(fail)?;
    }
    let mut frames = 0;
    for data in &states {
        let f = encode::decode_state(data)?;
        if !window.holds(f.time, f.time) {
            continue;
        }
        frames += 1;
        if format == Format::Xyz {
            writeln!(w, "{}", f.particles.len()).map_err(fail)?;
            writeln!(w, "t = {} box_side = {}", f.time, f.box_side).map_err(fail)?;
        }
        for (p, (r, c)) in f.particles.iter().enumerate() {
            match format {
                Format::Csv => writeln!(
                    w,
                    "{},{p},{},{},{},{},{},{}",
                    f.time, r.x, r.y, r.z, c.x, c.y, c.z
                ),
                Format::Xyz => writeln!(w, "P {} {} {}", r.x, r.y, r.z),
            }
            .map_err(fail)?;
        }
    }
    w.into_inner()
        .map_err(|e| fail(e.into_error()))?
        .sync_all()
        .map_err(fail)?;
    std::fs::rename(&partial, out).map_err(fail)?;
    Ok(frames)
}

/// The run's summary recomputed from the logged bins that lie within `window` (its averages
/// cover those outside the warm-up), and the number of bins in the window.
pub fn observables(path: &Path, window: Window) -> Result<(Outcome, usize), LogError> {
    let (sc, messages) = read(path, super::OBSERVABLES_TOPIC)?;
    let mut bins = Vec::new();
    for data in &messages {
        let b = exact_bin(data)?;
        if window.holds(b.bin.t0, b.bin.t1) {
            bins.push(b);
        }
    }
    let count = bins.len();
    let m = Measurement::of_bins(sc.seed, bins, window.from);
    Ok((run::summarize(&sc, &run::setup(&sc), &[m]), count))
}
