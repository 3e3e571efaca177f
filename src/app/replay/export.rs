//! Getting data out of a log (`shearbox replay --export`, `--observables`): the logged states
//! in a time window as CSV or XYZ frames, and the run's observables recomputed from the logged
//! bins of a time window.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::Record;

use super::resume::exact_bin;
use crate::app::run::{self, Measurement, Outcome};
use crate::io::log::read::{self, Fault};
use crate::io::log::writer::partial_name;
use crate::io::log::{LogError, encode};
use crate::scenario::Scenario;

/// Formats of exported frames (`replay --format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
    /// The window `[from, to]`; refused unless both are numbers and `from <= to`.
    pub fn new(from: f64, to: f64) -> Result<Self, LogError> {
        if from.is_nan() || to.is_nan() || from > to {
            return Err(LogError::Window {
                reason: format!(
                    "--from {from} --to {to} holds no time; give numbers with --from <= --to"
                ),
            });
        }
        Ok(Window { from, to })
    }

    fn holds(&self, t0: f64, t1: f64) -> bool {
        t0 >= self.from && t1 <= self.to
    }

    /// The error of a window that held none of the log's `what`, which spanned `span`.
    fn missed(&self, what: &str, span: (f64, f64)) -> LogError {
        let (lo, hi) = span;
        let within = if lo <= hi {
            format!("the log's {what} span t = {lo} .. {hi}")
        } else {
            format!("the log has no {what}")
        };
        LogError::Window {
            reason: format!(
                "no logged {what} lie within t = {} .. {} ({within}); choose a window within it",
                self.from, self.to
            ),
        }
    }
}

/// Widen `span` to take in `t0..t1`.
fn widen(span: &mut (f64, f64), t0: f64, t1: f64) {
    span.0 = span.0.min(t0);
    span.1 = span.1.max(t1);
}

/// Hand the log's messages on `topic` (up to its last complete chunk) to `visit` in order, and
/// return its scenario and why the reading stopped short, if it did. The file is streamed:
/// memory does not grow with the log.
fn each_message(
    path: &Path,
    topic: &str,
    visit: impl FnMut(&[u8]) -> Result<(), LogError>,
) -> Result<(Scenario, Option<String>), LogError> {
    each_message_unnamed(path, topic, visit).map_err(|e| e.in_file(path))
}

fn each_message_unnamed(
    path: &Path,
    topic: &str,
    mut visit: impl FnMut(&[u8]) -> Result<(), LogError>,
) -> Result<(Scenario, Option<String>), LogError> {
    let shown = path.display().to_string();
    let foreign = |reason: String| LogError::Foreign {
        path: shown.clone(),
        reason,
    };
    let (mut file, _) = read::open(path)?;
    let (mut scenario, mut channel) = (None, None);
    let fault = read::each_record(&mut file, |record| match record {
        Record::Channel(c) if c.topic == topic => {
            channel = Some(c.id);
            Ok(())
        }
        Record::Metadata(m) if m.name == crate::io::log::RUN_METADATA => {
            let text = m.metadata.get("scenario").cloned().unwrap_or_default();
            let sc = Scenario::from_recorded(&text, "the log's metadata")
                .map_err(|e| foreign(format!("its scenario does not read back: {e}")))?;
            scenario = Some(sc);
            Ok(())
        }
        Record::Message { header, data } if Some(header.channel_id) == channel => visit(&data),
        _ => Ok(()),
    })?;
    let lacking = |missing: &str| Fault::lacking(fault.as_ref(), &shown, missing, "");
    let scenario = scenario.ok_or_else(|| lacking("no \"shearbox\" metadata record"))?;
    if channel.is_none() {
        return Err(lacking(&format!("no {topic} channel")));
    }
    Ok((scenario, fault.map(|f| f.why)))
}

/// Write the states of the log at `path` within `window` to `out` (as `<out>.partial`, renamed
/// when complete, removed on an error), each as soon as it is read. Returns the number of
/// frames written, and why the reading stopped before the end of the log, if it did (a file
/// cut short is exported up to its last complete chunk).
pub fn export_frames(
    path: &Path,
    window: Window,
    format: Format,
    out: &Path,
) -> Result<(usize, Option<String>), LogError> {
    let partial: PathBuf = partial_name(out);
    let fail = |e: std::io::Error| LogError::Export {
        path: out.display().to_string(),
        reason: e.to_string(),
    };
    // The export is written as `<out>.partial`, which may be the log too (a killed writer's).
    let log = std::fs::canonicalize(path).ok();
    if [out, &partial]
        .iter()
        .any(|p| p.exists() && std::fs::canonicalize(p).ok() == log)
    {
        return Err(LogError::Export {
            path: out.display().to_string(),
            reason: "it is the log being read, which the export would replace".into(),
        });
    }
    let mut w = BufWriter::new(File::create(&partial).map_err(fail)?);
    let mut frames = 0;
    let mut span = (f64::INFINITY, f64::NEG_INFINITY);
    let written = (|| {
        if format == Format::Csv {
            writeln!(w, "t,particle,x,y,z,cx,cy,cz").map_err(fail)?;
        }
        let (_, truncated) = each_message(path, crate::io::log::STATE_TOPIC, |data| {
            let f = encode::decode_state(data)?;
            widen(&mut span, f.time, f.time);
            if window.holds(f.time, f.time) {
                frames += 1;
                write_frame(&mut w, &f, format).map_err(fail)?;
            }
            Ok(())
        })?;
        if frames == 0 {
            return Err(window.missed("states", span));
        }
        w.into_inner()
            .map_err(|e| fail(e.into_error()))?
            .sync_all()
            .map_err(fail)?;
        std::fs::rename(&partial, out).map_err(fail)?;
        Ok(truncated)
    })();
    if written.is_err() {
        // What was written is not the export asked for; the error says why.
        let _ = std::fs::remove_file(&partial);
    }
    written.map(|truncated| (frames, truncated))
}

/// Write the state `f` as one frame of `format`.
fn write_frame(w: &mut impl Write, f: &encode::StateFrame, format: Format) -> std::io::Result<()> {
    if format == Format::Xyz {
        writeln!(w, "{}", f.particles.len())?;
        writeln!(w, "t = {} box_side = {}", f.time, f.box_side)?;
    }
    for (p, (r, c)) in f.particles.iter().enumerate() {
        match format {
            Format::Csv => writeln!(
                w,
                "{},{p},{},{},{},{},{},{}",
                f.time, r.x, r.y, r.z, c.x, c.y, c.z
            ),
            Format::Xyz => writeln!(w, "P {} {} {}", r.x, r.y, r.z),
        }?;
    }
    Ok(())
}

/// The run's summary recomputed from the logged bins that lie within `window` (its averages
/// cover those outside the warm-up), the number of bins in the window, and why the reading
/// stopped before the end of the log, if it did.
pub fn observables(
    path: &Path,
    window: Window,
) -> Result<(Outcome, usize, Option<String>), LogError> {
    let mut bins = Vec::new();
    let mut span = (f64::INFINITY, f64::NEG_INFINITY);
    let (sc, truncated) = each_message(path, crate::io::log::OBSERVABLES_TOPIC, |data| {
        let b = exact_bin(data)?;
        widen(&mut span, b.bin.t0, b.bin.t1);
        if window.holds(b.bin.t0, b.bin.t1) {
            bins.push(b);
        }
        Ok(())
    })?;
    if bins.is_empty() {
        return Err(window.missed("bins", span));
    }
    let count = bins.len();
    let m = Measurement::of_bins(sc.seed, bins, window.from);
    Ok((
        run::summarize(&sc, &run::setup(&sc), &[m]),
        count,
        truncated,
    ))
}
