//! Writing a log: the MCAP file, its schemas, channels and metadata, and its atomic finish.
//!
//! Messages stream into compressed chunks of about 1 MiB written straight to the file, so
//! memory stays bounded by one chunk whatever the run's length. The file is written as
//! `<name>.partial` and renamed once its summary and footer are written; a killed process leaves
//! only the `.partial` file, which `replay` reads up to its last complete chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};

use super::encode::{self, BINARY_ENCODING, COLLISION_LAYOUT, STATE_LAYOUT};
use super::scene::{Painter, SCENE_SCHEMA, SCENE_SCHEMA_TEXT};
use super::{Compress, LogError, LogSpec, Sink};
use crate::md::Simulation;
use crate::observe::{XX, XY, YY, ZZ};
use crate::report::Moments;
use crate::run::Phased;
use crate::scenario::Scenario;

/// zstd level: 1 is several times faster than the default 3 and compresses these payloads
/// (smooth f64 bit patterns, repetitive JSON) nearly as well.
const ZSTD_LEVEL: u32 = 1;

/// JSON Schema of `/observables` messages.
const OBSERVABLES_SCHEMA_TEXT: &str = r#"{
  "title": "shearbox.Observables",
  "description": "Observables of one measurement bin [t0, t], per unit mass density (paper units when shear_rate = 1)",
  "type": "object",
  "properties": {
    "t0": {"type": "number", "description": "bin start"},
    "t": {"type": "number", "description": "bin end"},
    "warmup": {"type": "boolean", "description": "bin lies in the warm-up"},
    "temperature": {"type": "number", "description": "T = <C.C>/3, time-averaged over the bin"},
    "p_xx": {"type": "number"}, "p_yy": {"type": "number"}, "p_zz": {"type": "number"},
    "p_xy": {"type": "number", "description": "total (kinetic + collisional) shear stress"},
    "collision_rate": {"type": "number", "description": "collisions per particle per unit time"},
    "kinetic_energy": {"type": "number", "description": "sum of C.C/2 at the bin end"},
    "energy_residual": {"type": "number", "description": "bin's energy-identity residual"},
    "exact": {"type": "object", "description": "the bin's sums as the run holds them (shortest round-trip decimals), from which --resume continues the measurement"}
  },
  "required": ["t0", "t", "warmup", "temperature", "p_xx", "p_yy", "p_zz", "p_xy", "collision_rate", "kinetic_energy", "energy_residual", "exact"]
}
"#;

/// How the run behind a log ended, for its end record.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// It ran to its end, or was stopped early (`partial`).
    Ran {
        /// Stopped before the scenario's end.
        partial: bool,
    },
    /// It failed with this error.
    Failed(String),
}

/// The [`Sink`] writing an MCAP file.
pub struct FileSink {
    writer: Writer<BufWriter<File>>,
    path: PathBuf,
    partial_path: PathBuf,
    state: u16,
    collisions: Option<u16>,
    observables: u16,
    scene: Option<u16>,
    /// Next sequence number per channel, by channel id.
    sequence: BTreeMap<u16, u32>,
    shown: usize,
    painter: Painter,
    text: String,
}

impl FileSink {
    /// Create `<spec.path>.partial` and write the header, metadata, schemas and channels.
    pub fn create(
        spec: &LogSpec,
        sc: &Scenario,
        resumed_from: Option<&Path>,
    ) -> Result<Self, LogError> {
        let path = spec.path.clone();
        let partial_path = partial_name(&path);
        let file = File::create(&partial_path).map_err(|e| LogError::Create {
            path: partial_path.display().to_string(),
            reason: e.to_string(),
        })?;
        let fail = write_error(&path);
        let options = WriteOptions::new()
            .compression(match spec.compression {
                Compress::Zstd => Some(Compression::Zstd),
                Compress::Lz4 => Some(Compression::Lz4),
                Compress::None => None,
            })
            .compression_level(ZSTD_LEVEL)
            // One thread: the logged run's cost shows in its own time, not on another core.
            .compression_threads(0)
            .profile("shearbox")
            .library(format!("shearbox {}", env!("CARGO_PKG_VERSION")));
        let mut writer = options
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(&fail)?;
        let mut run = BTreeMap::from([
            ("scenario".to_string(), sc.to_ron_string()),
            ("version".into(), env!("CARGO_PKG_VERSION").into()),
            ("seed".into(), sc.seed.to_string()),
            ("state_every".into(), spec.state_every.to_string()),
            ("scene_fps".into(), spec.scene_fps.to_string()),
            ("collisions".into(), spec.collisions.to_string()),
            (
                "state_layout".into(),
                format!("{} v{}", encode::STATE_SCHEMA, encode::STATE_VERSION),
            ),
        ]);
        if let Some(from) = resumed_from {
            run.insert("resumed_from".into(), from.display().to_string());
        }
        writer
            .write_metadata(&Metadata {
                name: super::RUN_METADATA.into(),
                metadata: run,
            })
            .map_err(&fail)?;
        let mut channel = |topic: &str, schema: (&str, &str, &str), encoding: &str| {
            let id = writer
                .add_schema(schema.0, schema.1, schema.2.as_bytes())
                .map_err(&fail)?;
            writer
                .add_channel(id, topic, encoding, &BTreeMap::new())
                .map_err(&fail)
        };
        let binary = |name, layout| (name, BINARY_ENCODING, layout);
        let state = channel(
            super::STATE_TOPIC,
            binary(encode::STATE_SCHEMA, STATE_LAYOUT),
            BINARY_ENCODING,
        )?;
        let collisions = if spec.collisions {
            Some(channel(
                super::COLLISION_TOPIC,
                binary(encode::COLLISION_SCHEMA, COLLISION_LAYOUT),
                BINARY_ENCODING,
            )?)
        } else {
            None
        };
        let observables = channel(
            super::OBSERVABLES_TOPIC,
            (
                "shearbox.Observables",
                "jsonschema",
                OBSERVABLES_SCHEMA_TEXT,
            ),
            "json",
        )?;
        let scene = if spec.scene_fps > 0.0 {
            Some(channel(
                super::SCENE_TOPIC,
                (SCENE_SCHEMA, "jsonschema", SCENE_SCHEMA_TEXT),
                "json",
            )?)
        } else {
            None
        };
        Ok(FileSink {
            writer,
            path,
            partial_path,
            state,
            collisions,
            observables,
            scene,
            sequence: BTreeMap::new(),
            shown: spec.scene_particles.unwrap_or(usize::MAX),
            painter: Painter::new(2.0 * crate::run::RADIUS),
            text: String::new(),
        })
    }

    fn put(&mut self, channel_id: u16, t: f64, data: &[u8]) -> Result<(), LogError> {
        let seq = self.sequence.entry(channel_id).or_insert(0);
        *seq = seq.wrapping_add(1);
        let time = encode::log_time(t);
        let header = MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(write_error(&self.path))
    }

    /// Write the end record, summary and footer, and rename the file to its final name.
    pub fn finish(mut self, sim: &Simulation, ending: Ending) -> Result<PathBuf, LogError> {
        let fail = write_error(&self.path);
        let (partial, error) = match ending {
            Ending::Ran { partial } => (partial, String::new()),
            Ending::Failed(e) => (true, e),
        };
        let end = BTreeMap::from([
            ("partial".to_string(), partial.to_string()),
            ("error".into(), error),
            ("time".into(), sim.now().to_string()),
            ("collisions".into(), sim.counters().collisions.to_string()),
            ("events".into(), sim.counters().events.to_string()),
        ]);
        self.writer
            .write_metadata(&Metadata {
                name: super::END_METADATA.into(),
                metadata: end,
            })
            .map_err(&fail)?;
        self.writer.finish().map_err(&fail)?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| fail_io(&self.path, e.error()))?;
        file.sync_all().map_err(|e| fail_io(&self.path, &e))?;
        std::fs::rename(&self.partial_path, &self.path).map_err(|e| fail_io(&self.path, &e))?;
        Ok(self.path)
    }
}

impl Sink for FileSink {
    fn state(&mut self, t: f64, data: &[u8]) -> Result<(), LogError> {
        self.put(self.state, t, data)
    }

    fn collision(&mut self, t: f64, data: &[u8; encode::COLLISION_BYTES]) -> Result<(), LogError> {
        match self.collisions {
            Some(id) => self.put(id, t, data),
            None => Ok(()),
        }
    }

    fn scene(&mut self, sim: &Simulation, t: f64) -> Result<(), LogError> {
        let Some(id) = self.scene else { return Ok(()) };
        let mut text = std::mem::take(&mut self.text);
        self.painter.frame(sim, t, self.shown, &mut text);
        let written = self.put(id, t, text.as_bytes());
        self.text = text;
        written
    }

    fn observables(&mut self, sim: &Simulation, bin: &Phased) -> Result<(), LogError> {
        let n = sim.particles().len();
        let m = Moments::of(&[&bin.bin], n, &sim.setup().flow);
        let p = m.total();
        let json = serde_json::json!({
            "t0": bin.bin.t0,
            "t": bin.bin.t1,
            "warmup": bin.warmup,
            "temperature": m.temperature(),
            "p_xx": p[XX],
            "p_yy": p[YY],
            "p_zz": p[ZZ],
            "p_xy": p[XY],
            "collision_rate": m.collision_rate,
            "kinetic_energy": bin.bin.energy_end,
            "energy_residual": bin.bin.energy_residual(&sim.setup().flow),
            "exact": bin,
        });
        let text = json.to_string();
        self.put(self.observables, bin.bin.t1, text.as_bytes())
    }
}

/// `<path>.partial`.
pub fn partial_name(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

fn write_error(path: &Path) -> impl Fn(mcap::McapError) -> LogError + use<> {
    let path = path.display().to_string();
    move |e| LogError::Write {
        path: path.clone(),
        reason: e.to_string(),
    }
}

fn fail_io(path: &Path, e: &std::io::Error) -> LogError {
    LogError::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}
