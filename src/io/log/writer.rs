//! Writing a log: the MCAP file, its schemas, channels and metadata, and its atomic finish.
//!
//! The run hands copies of what it logs to a writer thread through a queue of a few jobs; the
//! thread encodes them into compressed chunks of about 1 MiB written straight to the file, so
//! memory stays bounded by the queue and one chunk whatever the run's length; a chunk is also
//! closed once it has been open for [`CHUNK_SECONDS`]. The file is written as `<name>.partial`
//! and renamed once its summary and footer are written; a killed process leaves only the
//! `.partial` file, which `replay` reads up to its last complete chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TryRecvError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};

use super::encode::{self, BINARY_ENCODING, COLLISION_LAYOUT, STATE_LAYOUT};
use super::file::{Flushing, fail_io, write_error};
use super::scene::{Painter, SCENE_SCHEMA, SCENE_SCHEMA_TEXT};
use super::{Compress, LogError, LogSpec, Sink};
use crate::Vec3;
use crate::md::{Setup, Simulation, Snapshot};
use crate::measure::observe::Phased;
use crate::measure::observe::{XX, XY, YY, ZZ};
use crate::measure::report::Moments;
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

/// Summary fields the end record repeats, so that a replay can recompute them from the bins on
/// `/observables` and compare.
pub const SUMMARY_CHECKS: [&str; 2] = ["energy_identity_residual", "energy_balance"];

/// How the run behind a log ended, for its end record.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// It ran to its end, or was stopped early (`partial`), with this summary.
    Ran {
        /// Stopped before the scenario's end.
        partial: bool,
        /// The run's summary (see [`SUMMARY_CHECKS`]).
        summary: serde_json::Value,
    },
    /// It failed with this error.
    Failed(String),
}

/// Particles' stored states (position, peculiar velocity, time), as a frame is painted from.
type Stored = Vec<(Vec3, Vec3, f64)>;

/// Work for the writer thread, in file order.
enum Job {
    State {
        setup: Setup,
        origin: f64,
        snapshot: Box<Snapshot>,
    },
    Scene {
        t: f64,
        setup: Setup,
        stored: Stored,
    },
    Observables {
        t: f64,
        text: String,
    },
    Collisions(Vec<(f64, [u8; encode::COLLISION_BYTES])>),
}

/// Memory the jobs waiting for the writer thread may take: enough for a few states, so that
/// the run rarely waits while the writer compresses, and bounded whatever the system's size.
const QUEUE_BYTES: usize = 64 << 20;
/// Fewest and most jobs waiting (a state at N = 10^4 is 1.5 MB: 16 of them).
const QUEUE: (usize, usize) = (2, 16);
/// How long the writer thread sleeps when it finds the queue empty: short next to the time
/// the queue takes to fill (16 states of 10^4 particles take the run about 0.2 s).
const IDLE: Duration = Duration::from_millis(1);
/// Longest wall-clock time a message waits in an open chunk: the chunk is then closed and
/// written out even if far from its 1 MiB, so that a killed run keeps all but its last
/// seconds (a small run may never fill a chunk). Only where chunks end depends on it, never
/// the run or the messages; a few more chunks cost a few hundred bytes each.
pub const CHUNK_SECONDS: Duration = Duration::from_secs(2);
/// Collisions sent to the writer thread at once.
const COLLISION_BATCH: usize = 4096;

/// Channel ids of a log.
#[derive(Debug, Clone, Copy)]
struct Channels {
    state: u16,
    collisions: Option<u16>,
    observables: u16,
    scene: Option<u16>,
}

/// The writer thread's side: encodes, compresses and writes.
struct Encoder {
    writer: Writer<BufWriter<Flushing>>,
    path: PathBuf,
    channels: Channels,
    /// Next sequence number per channel, by channel id.
    sequence: BTreeMap<u16, u32>,
    painter: Painter,
    bytes: Vec<u8>,
    text: String,
    /// Encoded snapshots go back to the run's side to be filled again.
    spares: Sender<Box<Snapshot>>,
    /// And so do painted frames.
    scene_spares: Sender<Stored>,
    /// When the first message not yet written out was put into the open chunk.
    unwritten: Option<Instant>,
}

impl Encoder {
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
        self.unwritten.get_or_insert_with(Instant::now);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(write_error(&self.path))
    }

    /// Close the open chunk and write it out if its first message has waited
    /// [`CHUNK_SECONDS`].
    fn write_out_if_due(&mut self) -> Result<(), LogError> {
        if self.unwritten.is_some_and(|t| t.elapsed() >= CHUNK_SECONDS) {
            self.unwritten = None;
            self.writer.flush().map_err(write_error(&self.path))?;
        }
        Ok(())
    }

    /// Encode and write jobs until the run's end of the queue is dropped.
    ///
    /// The thread polls rather than blocks: handing a job to a blocked thread makes the sender
    /// wake it, a system call that in a virtual machine costs the run tens of microseconds per
    /// job (an inter-processor interrupt). Polling moves that cost to this thread, which sleeps
    /// [`IDLE`] whenever the queue is empty and then takes everything queued meanwhile.
    fn run(mut self, jobs: Receiver<Job>) -> Result<Self, LogError> {
        loop {
            let job = match jobs.try_recv() {
                Ok(job) => job,
                Err(TryRecvError::Empty) => {
                    self.write_out_if_due()?;
                    std::thread::sleep(IDLE);
                    continue;
                }
                Err(TryRecvError::Disconnected) => break,
            };
            match job {
                Job::State {
                    setup,
                    origin,
                    snapshot,
                } => {
                    let mut bytes = std::mem::take(&mut self.bytes);
                    encode::encode_snapshot(&setup, origin, &snapshot, &mut bytes);
                    self.put(self.channels.state, snapshot.now, &bytes)?;
                    self.bytes = bytes;
                    // The run may have finished and dropped its end; then the memory just goes.
                    let _ = self.spares.send(snapshot);
                }
                Job::Scene { t, setup, stored } => {
                    let Some(id) = self.channels.scene else {
                        continue;
                    };
                    let mut text = std::mem::take(&mut self.text);
                    self.painter.frame(&setup, &stored, t, &mut text);
                    self.put(id, t, text.as_bytes())?;
                    self.text = text;
                    let _ = self.scene_spares.send(stored);
                }
                Job::Observables { t, text } => {
                    self.put(self.channels.observables, t, text.as_bytes())?;
                }
                Job::Collisions(batch) => {
                    let Some(id) = self.channels.collisions else {
                        continue;
                    };
                    for (t, data) in batch {
                        self.put(id, t, &data)?;
                    }
                }
            }
            self.write_out_if_due()?;
        }
        Ok(self)
    }
}

/// The [`Sink`] writing an MCAP file.
///
/// The run only copies what it logs; encoding, compression and writing happen on a writer
/// thread fed through a short queue, so on a machine with a spare core a logged run takes
/// nearly the time of the unlogged one.
pub struct FileSink {
    jobs: Option<SyncSender<Job>>,
    /// Snapshots the writer thread is done with (at most the queue's length and two more).
    spares: Receiver<Box<Snapshot>>,
    /// Frames' particle states the writer thread is done with.
    scene_spares: Receiver<Stored>,
    thread: Option<JoinHandle<Result<Encoder, LogError>>>,
    /// The thread syncing what is written so far ([`Flushing`]).
    flusher: Option<JoinHandle<()>>,
    path: PathBuf,
    partial_path: PathBuf,
    collisions: Vec<(f64, [u8; encode::COLLISION_BYTES])>,
    logs_collisions: bool,
    logs_scene: bool,
    shown: usize,
}

impl FileSink {
    /// Create `<spec.path>.partial`, write the header, metadata (naming the log a resumed run
    /// continues), schemas and channels, and start the writer thread.
    pub fn create(
        spec: &LogSpec,
        sc: &Scenario,
        resumed_from: Option<&Path>,
    ) -> Result<Self, LogError> {
        let path = spec.path.clone();
        let partial_path = partial_name(&path);
        let file = File::create(&partial_path).map_err(|e| match fail_io(&path, &e) {
            full @ LogError::DiskFull { .. } => full,
            _ => LogError::Create {
                path: partial_path.display().to_string(),
                reason: e.to_string(),
            },
        })?;
        let started = Self::start(spec, sc, resumed_from, file, path, partial_path.clone());
        if started.is_err() {
            let _ = std::fs::remove_file(&partial_path);
        }
        started
    }

    /// Write the start of the log into `file` and start the writer thread.
    fn start(
        spec: &LogSpec,
        sc: &Scenario,
        resumed_from: Option<&Path>,
        file: File,
        path: PathBuf,
        partial_path: PathBuf,
    ) -> Result<Self, LogError> {
        let fail = write_error(&path);
        let options = WriteOptions::new()
            .compression(match spec.compression {
                Compress::Zstd => Some(Compression::Zstd),
                Compress::Lz4 => Some(Compression::Lz4),
                Compress::None => None,
            })
            .compression_level(ZSTD_LEVEL)
            // The writer thread compresses; more threads would only compete with the run.
            .compression_threads(0)
            .profile("shearbox")
            .library(format!("shearbox {}", env!("CARGO_PKG_VERSION")));
        let (flushing, flusher) = Flushing::start(file).map_err(|e| fail_io(&partial_path, &e))?;
        let mut writer = options
            .create(BufWriter::with_capacity(1 << 20, flushing))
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
        let (spare_sender, spares) = mpsc::channel();
        let (scene_spare_sender, scene_spares) = mpsc::channel();
        let encoder = Encoder {
            writer,
            path: path.clone(),
            channels: Channels {
                state,
                collisions,
                observables,
                scene,
            },
            sequence: BTreeMap::new(),
            painter: Painter::new(2.0 * crate::physics::RADIUS),
            bytes: Vec::new(),
            text: String::new(),
            spares: spare_sender,
            scene_spares: scene_spare_sender,
            unwritten: None,
        };
        let depth = QUEUE_BYTES / encode::state_bytes(sc.particles);
        let (jobs, queue) = sync_channel(depth.clamp(QUEUE.0, QUEUE.1));
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || encoder.run(queue))
            .map_err(|e| fail_io(&path, &e))?;
        Ok(FileSink {
            jobs: Some(jobs),
            spares,
            scene_spares,
            thread: Some(thread),
            flusher: Some(flusher),
            path,
            partial_path,
            collisions: Vec::new(),
            logs_collisions: spec.collisions,
            logs_scene: spec.scene_fps > 0.0,
            shown: spec.scene_particles.unwrap_or(usize::MAX),
        })
    }

    /// Queue `job` after any collisions still held back.
    fn send(&mut self, job: Job) -> Result<(), LogError> {
        if !self.collisions.is_empty() && !matches!(job, Job::Collisions(_)) {
            let batch = std::mem::take(&mut self.collisions);
            self.send(Job::Collisions(batch))?;
        }
        let sent = match &self.jobs {
            Some(jobs) => jobs.send(job).is_ok(),
            None => false,
        };
        if sent { Ok(()) } else { Err(self.stop()) }
    }

    /// Stop the writer thread and take back its encoder, or the error it stopped with.
    fn join(&mut self) -> Result<Encoder, LogError> {
        if !self.collisions.is_empty() {
            let batch = std::mem::take(&mut self.collisions);
            if let Some(jobs) = &self.jobs {
                // A failed send shows as the thread's error below.
                let _ = jobs.send(Job::Collisions(batch));
            }
        }
        self.jobs = None;
        let lost = || LogError::Write {
            path: self.path.display().to_string(),
            reason: "the writer thread stopped".into(),
        };
        match self.thread.take() {
            Some(thread) => thread.join().map_err(|_| lost())?,
            None => Err(lost()),
        }
    }

    /// The error the writer thread stopped with.
    fn stop(&mut self) -> LogError {
        match self.join() {
            Ok(_) => LogError::Write {
                path: self.path.display().to_string(),
                reason: "the writer thread stopped".into(),
            },
            Err(e) => e,
        }
    }

    /// Write the end record, summary and footer, and rename the file to its final name.
    pub fn finish(mut self, sim: &Simulation, ending: Ending) -> Result<PathBuf, LogError> {
        let fail = write_error(&self.path);
        let mut encoder = self.join()?;
        let (partial, error, summary) = match ending {
            Ending::Ran { partial, summary } => (partial, String::new(), summary),
            Ending::Failed(e) => (true, e, serde_json::Value::Null),
        };
        let mut end = BTreeMap::from([
            ("partial".to_string(), partial.to_string()),
            ("error".into(), error),
            ("time".into(), sim.now().to_string()),
            ("collisions".into(), sim.counters().collisions.to_string()),
            ("events".into(), sim.counters().events.to_string()),
        ]);
        for key in SUMMARY_CHECKS {
            if let Some(v) = summary.get(key) {
                end.insert(key.into(), v.to_string());
            }
        }
        encoder
            .writer
            .write_metadata(&Metadata {
                name: super::END_METADATA.into(),
                metadata: end,
            })
            .map_err(&fail)?;
        encoder.writer.finish().map_err(&fail)?;
        let Flushing { file, .. } = encoder
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| fail_io(&self.path, e.error()))?;
        if let Some(flusher) = self.flusher.take() {
            // Its channel closed with the `Flushing` above; it ends after its current sync.
            let _ = flusher.join();
        }
        file.sync_all().map_err(|e| fail_io(&self.path, &e))?;
        std::fs::rename(&self.partial_path, &self.path).map_err(|e| fail_io(&self.path, &e))?;
        Ok(self.path)
    }
}

impl Sink for FileSink {
    fn state(&mut self, setup: &Setup, origin: f64, snapshot: Snapshot) -> Result<(), LogError> {
        self.send(Job::State {
            setup: *setup,
            origin,
            snapshot: Box::new(snapshot),
        })
    }

    fn spare(&mut self) -> Option<Snapshot> {
        self.spares.try_recv().ok().map(|b| *b)
    }

    fn collision(&mut self, t: f64, data: &[u8; encode::COLLISION_BYTES]) -> Result<(), LogError> {
        if !self.logs_collisions {
            return Ok(());
        }
        self.collisions.push((t, *data));
        if self.collisions.len() == COLLISION_BATCH {
            let batch = std::mem::take(&mut self.collisions);
            self.send(Job::Collisions(batch))?;
        }
        Ok(())
    }

    fn scene(&mut self, sim: &Simulation, t: f64) -> Result<(), LogError> {
        if !self.logs_scene {
            return Ok(());
        }
        let n = sim.len().min(self.shown);
        let mut stored = self.scene_spares.try_recv().unwrap_or_default();
        stored.clear();
        stored.extend((0..n).map(|p| sim.stored(p)));
        self.send(Job::Scene {
            t,
            setup: *sim.setup(),
            stored,
        })
    }

    fn observables(&mut self, sim: &Simulation, bin: &Phased) -> Result<(), LogError> {
        let n = sim.len();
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
        self.send(Job::Observables {
            t: bin.bin.t1,
            text: json.to_string(),
        })
    }
}

/// `<path>.partial`.
pub fn partial_name(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}
