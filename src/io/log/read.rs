//! Reading every record of a log once, without copies: the pass over the whole file that
//! replay's checks, export and resume make.
//!
//! `mcap`'s readers copy the file into their own buffer, zero and stream-decompress each
//! chunk, and hand out owned records, so each byte of a log was moved four times before it was
//! looked at. Here the file is streamed one top-level record at a time into a buffer reused
//! from record to record (memory does not grow with the log, and reading the file overlaps
//! with the work on what was read), a chunk is decompressed in one call into another reused
//! buffer, its CRC checked, and each record is parsed by `mcap::parse_record` borrowed from
//! those buffers. After the data section, the summary section, footer and closing magic are
//! read and checked against it (module `tail`).

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use mcap::records::Record;

use super::LogError;
use super::tail::{self, Seen};

/// Bytes of a record's opcode and length.
pub(super) const RECORD_HEADER: usize = 9;

/// Chunks larger than this (uncompressed) are taken as corrupt rather than allocated: the
/// writer makes chunks of about 1 MiB.
const CHUNK_LIMIT: u64 = 1 << 32;

/// Open the log at `path` for [`each_record`], past its magic; also returns its size in bytes.
/// A file that cannot be opened, or does not start with the MCAP magic, is a
/// [`LogError::Read`].
pub fn open(path: &Path) -> Result<(BufReader<File>, u64), LogError> {
    let unreadable = |reason: String| LogError::Read {
        path: path.display().to_string(),
        reason,
    };
    let io = |e: std::io::Error| unreadable(e.to_string());
    let file = File::open(path).map_err(io)?;
    let bytes = file.metadata().map_err(io)?.len();
    let mut file = BufReader::with_capacity(1 << 16, file);
    let mut magic = Vec::with_capacity(mcap::MAGIC.len());
    (&mut file)
        .take(mcap::MAGIC.len() as u64)
        .read_to_end(&mut magic)
        .map_err(io)?;
    if magic != mcap::MAGIC {
        return Err(unreadable(
            "not an MCAP file (no MCAP magic at the start)".into(),
        ));
    }
    Ok((file, bytes))
}

/// Why a reading stopped short of a whole, sound file.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// What is cut short, missing or damaged, and at which byte.
    pub why: String,
    /// Whether the data section was read in full first, so that the fault lies after it.
    pub data_complete: bool,
}

impl Fault {
    /// The error of a log at `path` whose reading stopped at `fault` (if it did) without
    /// finding `missing`: where the data section broke off, if it did, for only a file whose
    /// data section reads in full can be known to lack it; else a foreign file's (`detail`
    /// added).
    pub fn lacking(fault: Option<&Fault>, path: &str, missing: &str, detail: &str) -> LogError {
        match fault {
            Some(f) if !f.data_complete => LogError::Broken {
                path: path.to_string(),
                reason: f.why.clone(),
                missing: missing.to_string(),
            },
            _ => LogError::Foreign {
                path: path.to_string(),
                reason: format!("{missing}{detail}"),
            },
        }
    }
}

/// Hand every record of the MCAP file `file` (read past its magic, as [`open`] leaves it) to
/// `visit` in file order, chunks unpacked, up to and including the data-end record, then check
/// the rest of the file against what was read (module `tail`). Returns why the reading
/// stopped early (a record cut short or damaged, a chunk that does not decompress or fails its
/// CRC, a read that fails) or what is wrong after the data section, or `None` for a sound file;
/// `visit`'s first error ends the reading.
pub fn each_record<E>(
    file: &mut impl Read,
    mut visit: impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<Option<Fault>, E> {
    let stop = |why: String| {
        Ok(Some(Fault {
            why,
            data_complete: false,
        }))
    };
    let mut at = mcap::MAGIC.len();
    let (mut body, mut chunk) = (Vec::new(), Vec::new());
    let mut zstd = None;
    let mut seen = Seen::new();
    loop {
        let op = match next(file, at, &mut body) {
            Ok(Some(op)) => op,
            Ok(None) => {
                return stop(format!(
                    "the file ends at byte {at} without its data-end record"
                ));
            }
            Err(why) => return stop(why),
        };
        let start = at;
        at += RECORD_HEADER + body.len();
        let record = match mcap::parse_record(op, &body) {
            Ok(r) => r,
            Err(e) => return stop(format!("the record at byte {start} is damaged: {e}")),
        };
        match record {
            Record::Chunk { header, data } => {
                let damaged = |why| stop(format!("chunk at byte {start} is damaged: {why}"));
                seen.chunk(start, at, &header);
                let records = match unpack(&header, &data, &mut chunk, &mut zstd) {
                    Ok(records) => records,
                    Err(why) => return damaged(why),
                };
                let mut inner = 0;
                while let Some((op, body)) = match frame(records, inner) {
                    Ok(r) => r,
                    Err(why) => return damaged(why),
                } {
                    inner += RECORD_HEADER + body.len();
                    match mcap::parse_record(op, body) {
                        Ok(r) => {
                            seen.inner(&r);
                            visit(r)?
                        }
                        Err(e) => return damaged(e.to_string()),
                    }
                }
            }
            Record::DataEnd(end) => {
                visit(record)?;
                let found = tail::check(file, start, at, end.data_section_crc, seen);
                return Ok(found.map(|why| Fault {
                    why,
                    data_complete: true,
                }));
            }
            other => {
                seen.top(start, at, &other);
                visit(other)?
            }
        }
        // After the record is done with: the data-end record is not part of the CRC.
        seen.hash(op, &body);
    }
}

/// Read the top-level record at byte `at` of the file into `body`, and return its opcode;
/// `None` at the end of the file.
pub(super) fn next(
    file: &mut impl Read,
    at: usize,
    body: &mut Vec<u8>,
) -> Result<Option<u8>, String> {
    let cut = || format!("the record at byte {at} is cut short");
    let failed = |e: std::io::Error| format!("the record at byte {at} cannot be read: {e}");
    let mut header = [0; RECORD_HEADER];
    let mut got = 0;
    while got < RECORD_HEADER {
        match file.read(&mut header[got..]) {
            Ok(0) if got == 0 => return Ok(None),
            Ok(0) => return Err(cut()),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(failed(e)),
        }
    }
    let len = u64::from_le_bytes(header[1..].try_into().expect("8 bytes"));
    body.clear();
    // Grows with what is there rather than with what the length claims.
    let read = file.take(len).read_to_end(body).map_err(failed)?;
    if read as u64 != len {
        return Err(cut());
    }
    Ok(Some(header[0]))
}

/// The opcode and body of the record at byte `at` of `buf`; `None` at its end.
fn frame(buf: &[u8], at: usize) -> Result<Option<(u8, &[u8])>, String> {
    if at == buf.len() {
        return Ok(None);
    }
    let cut = || format!("the record at byte {at} is cut short");
    let header = buf.get(at..at + RECORD_HEADER).ok_or_else(cut)?;
    let len = u64::from_le_bytes(header[1..].try_into().expect("8 bytes"));
    let body = usize::try_from(len)
        .ok()
        .and_then(|len| buf.get(at + RECORD_HEADER..(at + RECORD_HEADER).checked_add(len)?))
        .ok_or_else(cut)?;
    Ok(Some((header[0], body)))
}

/// A chunk's records: `data` itself if uncompressed, else decompressed into `out` (reusing
/// its allocation); checked against the chunk's size and CRC.
fn unpack<'a>(
    header: &mcap::records::ChunkHeader,
    data: &'a [u8],
    out: &'a mut Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Result<&'a [u8], String> {
    let size = header.uncompressed_size;
    if size > CHUNK_LIMIT {
        return Err(format!("{size} bytes uncompressed is not a log's chunk"));
    }
    let records = match header.compression.as_str() {
        "" => data,
        compression => {
            out.clear();
            out.reserve(size as usize);
            if compression == "zstd" {
                let decoder = match zstd {
                    Some(d) => d,
                    None => {
                        zstd.insert(zstd::bulk::Decompressor::new().map_err(|e| e.to_string())?)
                    }
                };
                decoder
                    .decompress_to_buffer(data, out)
                    .map_err(|e| format!("zstd: {e}"))?;
            } else if compression == "lz4" {
                lz4::Decoder::new(data)
                    .and_then(|mut d| d.read_to_end(out))
                    .map_err(|e| format!("lz4: {e}"))?;
            } else {
                return Err(format!("unsupported compression {compression:?}"));
            }
            out.as_slice()
        }
    };
    if records.len() as u64 != size {
        return Err(format!(
            "{} bytes uncompressed, its header says {size}",
            records.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(records) != header.uncompressed_crc {
        return Err("its CRC does not match its records".into());
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use std::borrow::Cow;
    use std::collections::BTreeMap;
    use std::io::Cursor;
    use std::sync::Arc;

    use super::*;

    /// A small MCAP file with a few zstd chunks of messages.
    fn file() -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .chunk_size(Some(4096))
            .create(&mut out)
            .unwrap();
        let channel = Arc::new(mcap::Channel {
            id: 1,
            topic: "/t".into(),
            schema: None,
            message_encoding: "raw".into(),
            metadata: BTreeMap::new(),
        });
        for k in 0..100u32 {
            w.write(&mcap::Message {
                channel: Arc::clone(&channel),
                sequence: k,
                log_time: k.into(),
                publish_time: k.into(),
                data: Cow::Owned(k.to_le_bytes().repeat(100)),
            })
            .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        out.into_inner()
    }

    /// Hands out at most one byte per read, as a slow pipe may.
    struct Trickle<'a>(&'a [u8]);

    impl Read for Trickle<'_> {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            let n = self.0.len().min(out.len()).min(1);
            out[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }

    /// The sequence numbers of the messages read, and why the reading stopped.
    fn read(file: &mut impl Read) -> (Vec<u32>, Option<Fault>) {
        let mut seen = Vec::new();
        let stopped = each_record(file, |record| {
            if let Record::Message { header, .. } = record {
                seen.push(header.sequence);
            }
            Ok::<_, ()>(())
        })
        .unwrap();
        (seen, stopped)
    }

    #[test]
    fn a_file_cut_anywhere_reads_its_whole_records_and_says_where_it_stopped() {
        let bytes = file();
        let body = &bytes[mcap::MAGIC.len()..];
        let (all, stopped) = read(&mut &body[..]);
        assert_eq!(all, (0..100).collect::<Vec<_>>());
        assert_eq!(stopped, None);
        assert_eq!(read(&mut Trickle(body)), (all.clone(), None));
        let (mut before, mut ended) = (0, false);
        for cut in (0..body.len()).step_by(97) {
            let (seen, stopped) = read(&mut &body[..cut]);
            let trickled = read(&mut Trickle(&body[..cut]));
            assert_eq!(trickled, (seen.clone(), stopped.clone()), "{cut}");
            assert_eq!(seen, all[..seen.len()], "{cut}");
            assert!(seen.len() >= before, "{cut}");
            before = seen.len();
            let Fault { why, data_complete } = stopped.expect("a cut is noticed");
            if data_complete {
                // Cut in the summary section, the footer or the magic.
                ended = true;
                assert_eq!(seen, all, "{cut}");
                assert!(
                    why.contains("is cut short")
                        || why.contains("without its summary section")
                        || why.contains("without its footer"),
                    "{cut}: {why}"
                );
            } else {
                assert!(!ended, "{cut}: {why}");
                assert!(
                    why.contains("is cut short") || why.contains("without its data-end record"),
                    "{cut}: {why}"
                );
            }
        }
        assert!(ended, "some cuts keep the data-end record");
    }
}
