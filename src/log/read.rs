//! Reading every record of a log once, without copies: the pass over the whole file that
//! replay's checks make.
//!
//! `mcap`'s readers copy the file into their own buffer, zero and stream-decompress each
//! chunk, and hand out owned records, so each byte of a log was moved four times before it was
//! looked at. Here a chunk is decompressed in one call into a buffer reused from chunk to
//! chunk, its CRC checked, and each record is parsed by `mcap::parse_record` borrowed from the
//! file or that buffer.

use std::io::Read;

use mcap::records::Record;

/// Bytes of a record's opcode and length.
const RECORD_HEADER: usize = 9;

/// Chunks larger than this (uncompressed) are taken as corrupt rather than allocated: the
/// writer makes chunks of about 1 MiB.
const CHUNK_LIMIT: u64 = 1 << 32;

/// Hand every record of the MCAP file `buf` (magic checked by the caller) to `visit` in file
/// order, chunks unpacked, up to and including the data-end record. Returns why reading
/// stopped early (a record cut short or damaged, a chunk that does not decompress or fails its
/// CRC), or `None` if it reached the data-end record; `visit`'s first error ends the reading.
pub(super) fn each_record<E>(
    buf: &[u8],
    mut visit: impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<Option<String>, E> {
    let mut at = mcap::MAGIC.len();
    let mut chunk = Vec::new();
    let mut zstd = None;
    loop {
        let (op, body) = match frame(buf, at) {
            Ok(Some(r)) => r,
            Ok(None) => return Ok(Some("the file ends without its data-end record".into())),
            Err(why) => return Ok(Some(why)),
        };
        let start = at;
        at += RECORD_HEADER + body.len();
        let record = match mcap::parse_record(op, body) {
            Ok(r) => r,
            Err(e) => return Ok(Some(format!("record at byte {start}: {e}"))),
        };
        match record {
            Record::Chunk { header, data } => {
                let records = match unpack(&header, &data, &mut chunk, &mut zstd) {
                    Ok(records) => records,
                    Err(why) => return Ok(Some(format!("chunk at byte {start}: {why}"))),
                };
                let mut inner = 0;
                while let Some((op, body)) = match frame(records, inner) {
                    Ok(r) => r,
                    Err(why) => return Ok(Some(format!("chunk at byte {start}: {why}"))),
                } {
                    inner += RECORD_HEADER + body.len();
                    match mcap::parse_record(op, body) {
                        Ok(r) => visit(r)?,
                        Err(e) => return Ok(Some(format!("chunk at byte {start}: {e}"))),
                    }
                }
            }
            Record::DataEnd(_) => {
                visit(record)?;
                return Ok(None);
            }
            other => visit(other)?,
        }
    }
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
