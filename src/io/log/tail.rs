//! The end of a log after its data section: the summary section, the footer and the closing
//! magic, checked against the data section the reading went through.
//!
//! Foxglove and other indexed readers go by the summary section alone (chunk indexes,
//! statistics, summary offsets), so a log whose data reads well but whose end is cut or
//! damaged is not a sound log. The checks are those that cost next to nothing beside reading
//! the data: every record parses and belongs in the summary section; it repeats the data
//! section's schemas and channels; its indexes point at the chunks, message indexes and
//! metadata records the reading passed and describe them as they are; its statistics count
//! what the reading counted; each summary offset points at the group it names; the footer's
//! offsets are where the summary section and its offsets are; the data section's and the
//! summary section's CRCs match; the file ends with the closing magic.

use std::collections::BTreeMap;
use std::io::{self, Read};

use mcap::records::{self, Record, op};

use super::read::{RECORD_HEADER, next};

/// Problems listed in full; more are counted.
const LISTED: usize = 3;

/// A chunk as the data section holds it.
struct Chunk {
    start: u64,
    length: u64,
    header: records::ChunkHeader,
    /// The message index records after it: their offsets by channel, and their total length.
    indexes: BTreeMap<u16, u64>,
    index_length: u64,
}

/// What the reading saw of the data section, for its summary to be compared with.
pub(super) struct Seen {
    /// CRC of the bytes so far, from the file's start.
    crc: crc32fast::Hasher,
    /// In file order.
    chunks: Vec<Chunk>,
    schemas: BTreeMap<u16, (records::SchemaHeader, Vec<u8>)>,
    channels: BTreeMap<u16, records::Channel>,
    /// Offset, length and name of each metadata record.
    metadata: Vec<(u64, u64, String)>,
    /// Offset and length of each attachment.
    attachments: Vec<(u64, u64)>,
    /// Messages by channel.
    messages: BTreeMap<u16, u64>,
    /// Earliest and latest log time of a message.
    times: Option<(u64, u64)>,
}

impl Seen {
    pub(super) fn new() -> Self {
        let mut crc = crc32fast::Hasher::new();
        crc.update(mcap::MAGIC);
        Seen {
            crc,
            chunks: Vec::new(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            metadata: Vec::new(),
            attachments: Vec::new(),
            messages: BTreeMap::new(),
            times: None,
        }
    }

    /// Add the top-level record `op` with `body` to the data section's CRC.
    pub(super) fn hash(&mut self, op: u8, body: &[u8]) {
        hash(&mut self.crc, op, body);
    }

    /// Note the chunk between bytes `start` and `end`, with `header`.
    pub(super) fn chunk(&mut self, start: usize, end: usize, header: &records::ChunkHeader) {
        self.chunks.push(Chunk {
            start: start as u64,
            length: (end - start) as u64,
            header: header.clone(),
            indexes: BTreeMap::new(),
            index_length: 0,
        });
    }

    /// Note the top-level record (not a chunk) between bytes `start` and `end`.
    pub(super) fn top(&mut self, start: usize, end: usize, record: &Record<'_>) {
        let (start, length) = (start as u64, (end - start) as u64);
        match record {
            Record::MessageIndex(index) => {
                if let Some(chunk) = self.chunks.last_mut() {
                    chunk.indexes.insert(index.channel_id, start);
                    chunk.index_length += length;
                }
            }
            Record::Metadata(m) => self.metadata.push((start, length, m.name.clone())),
            Record::Attachment { .. } => self.attachments.push((start, length)),
            other => self.inner(other),
        }
    }

    /// Note a record inside a chunk.
    pub(super) fn inner(&mut self, record: &Record<'_>) {
        match record {
            Record::Schema { header, data } => {
                self.schemas
                    .entry(header.id)
                    .or_insert_with(|| (header.clone(), data.to_vec()));
            }
            Record::Channel(c) => {
                self.channels.entry(c.id).or_insert_with(|| c.clone());
            }
            Record::Message { header, .. } => {
                *self.messages.entry(header.channel_id).or_insert(0) += 1;
                let t = header.log_time;
                let (first, last) = self.times.get_or_insert((t, t));
                *first = (*first).min(t);
                *last = (*last).max(t);
            }
            _ => {}
        }
    }
}

fn hash(crc: &mut crc32fast::Hasher, op: u8, body: &[u8]) {
    crc.update(&[op]);
    crc.update(&(body.len() as u64).to_le_bytes());
    crc.update(body);
}

/// The name of a record kind (and of a summary group).
fn kind(opcode: u8) -> String {
    match opcode {
        op::HEADER => "header".into(),
        op::FOOTER => "footer".into(),
        op::SCHEMA => "schema".into(),
        op::CHANNEL => "channel".into(),
        op::MESSAGE => "message".into(),
        op::CHUNK => "chunk".into(),
        op::MESSAGE_INDEX => "message index".into(),
        op::CHUNK_INDEX => "chunk index".into(),
        op::ATTACHMENT => "attachment".into(),
        op::ATTACHMENT_INDEX => "attachment index".into(),
        op::STATISTICS => "statistics".into(),
        op::METADATA => "metadata".into(),
        op::METADATA_INDEX => "metadata index".into(),
        op::SUMMARY_OFFSET => "summary offset".into(),
        op::DATA_END => "data-end".into(),
        other => format!("opcode {other:#04x}"),
    }
}

/// Check the rest of the file `file`, read up to the end of its data-end record at byte `at`
/// (the record itself starts at `data_end` and carries `data_crc`), against what the reading
/// saw. Returns what is missing or damaged, and where; `None` for a sound end.
pub(super) fn check(
    file: &mut impl Read,
    data_end: usize,
    at: usize,
    data_crc: u32,
    seen: Seen,
) -> Option<String> {
    let mut problems = Vec::new();
    if data_crc != 0 && seen.crc.clone().finalize() != data_crc {
        problems.push(format!(
            "the data section's CRC in its data-end record at byte {data_end} does not match its bytes"
        ));
    }
    let mut summary = Summary {
        seen: &seen,
        problems,
        indexed: vec![None; seen.chunks.len()],
        metadata_indexed: vec![false; seen.metadata.len()],
        groups: Vec::new(),
        offsets: Vec::new(),
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        statistics: false,
    };
    let start = at;
    let mut at = at;
    let mut crc = crc32fast::Hasher::new();
    let mut body = Vec::new();
    let (footer_at, footer) = loop {
        let opcode = match next(file, at, &mut body) {
            Ok(Some(opcode)) => opcode,
            Ok(None) if at == start => {
                return Some(format!(
                    "the file ends after its data-end record (at byte {data_end}), without its summary section and footer"
                ));
            }
            Ok(None) => return Some(format!("the file ends at byte {at} without its footer")),
            Err(why) => return Some(why),
        };
        let record_at = at;
        at += RECORD_HEADER + body.len();
        // The summary CRC covers the footer up to the CRC itself.
        let hashed = if opcode == op::FOOTER {
            &body[..body.len().min(16)]
        } else {
            &body[..]
        };
        crc.update(&[opcode]);
        crc.update(&(body.len() as u64).to_le_bytes());
        crc.update(hashed);
        let record = match mcap::parse_record(opcode, &body) {
            Ok(r) => r,
            Err(e) => {
                return Some(format!(
                    "the {} record at byte {record_at} does not parse: {e}",
                    kind(opcode)
                ));
            }
        };
        if let Record::Footer(f) = record {
            break (record_at, f);
        }
        summary.record(record_at as u64, (at - record_at) as u64, record);
    };
    let mut problems = summary.finish(start as u64, footer_at as u64, &footer);
    let computed = crc.finalize();
    if footer.summary_crc != 0 && footer.summary_crc != computed {
        problems.insert(
            0,
            format!(
                "the summary section's CRC (in the footer at byte {footer_at}) does not match its bytes"
            ),
        );
    }
    problems.extend(magic(file, at));
    match problems.len() {
        0 => None,
        n if n <= LISTED => Some(problems.join("; ")),
        n => Some(format!(
            "{}; and {} more problems",
            problems[..LISTED].join("; "),
            n - LISTED
        )),
    }
}

/// The closing magic at byte `at`, and nothing after it.
fn magic(file: &mut impl Read, at: usize) -> Option<String> {
    let failed = |e: io::Error| {
        Some(format!(
            "the closing magic at byte {at} cannot be read: {e}"
        ))
    };
    let mut magic = Vec::with_capacity(mcap::MAGIC.len());
    if let Err(e) = file.take(mcap::MAGIC.len() as u64).read_to_end(&mut magic) {
        return failed(e);
    }
    if magic.len() < mcap::MAGIC.len() {
        return Some(format!(
            "the closing magic at byte {at} is cut short ({} of {} bytes)",
            magic.len(),
            mcap::MAGIC.len()
        ));
    }
    if magic != mcap::MAGIC {
        return Some(format!("the closing magic at byte {at} is not MCAP's"));
    }
    match io::copy(file, &mut io::sink()) {
        Ok(0) => None,
        Ok(n) => Some(format!(
            "the file goes on for {n} bytes after its closing magic (at byte {})",
            at + mcap::MAGIC.len()
        )),
        Err(e) => failed(e),
    }
}

/// The summary section as it is read, record by record.
struct Summary<'a> {
    seen: &'a Seen,
    problems: Vec<String>,
    /// The chunk index of each chunk of the data section, by its byte.
    indexed: Vec<Option<u64>>,
    metadata_indexed: Vec<bool>,
    /// Runs of records of one kind: opcode, start, end.
    groups: Vec<(u8, u64, u64)>,
    /// Summary offsets, by their byte.
    offsets: Vec<(u64, records::SummaryOffset)>,
    schemas: BTreeMap<u16, u64>,
    channels: BTreeMap<u16, u64>,
    statistics: bool,
}

impl Summary<'_> {
    fn record(&mut self, at: u64, length: u64, record: Record<'_>) {
        let opcode = record.opcode();
        match self.groups.last_mut() {
            Some((o, _, end)) if *o == opcode => *end = at + length,
            _ => self.groups.push((opcode, at, at + length)),
        }
        let problem = match record {
            Record::Schema { header, data } => {
                self.schemas.insert(header.id, at);
                match self.seen.schemas.get(&header.id) {
                    Some((h, d)) if *h == header && **d == *data => None,
                    Some(_) => Some(format!(
                        "the schema record at byte {at} differs from schema {} of the data section",
                        header.id
                    )),
                    None => Some(format!(
                        "the schema record at byte {at} is schema {}, which the data section does not define",
                        header.id
                    )),
                }
            }
            Record::Channel(c) => {
                self.channels.insert(c.id, at);
                match self.seen.channels.get(&c.id) {
                    Some(known) if *known == c => None,
                    Some(_) => Some(format!(
                        "the channel record at byte {at} differs from channel {} of the data section",
                        c.id
                    )),
                    None => Some(format!(
                        "the channel record at byte {at} is channel {}, which the data section does not define",
                        c.id
                    )),
                }
            }
            Record::Statistics(s) => {
                self.statistics = true;
                self.statistics(at, &s)
            }
            Record::ChunkIndex(index) => self.chunk_index(at, &index),
            Record::MetadataIndex(index) => {
                let found = self.seen.metadata.iter().position(|m| m.0 == index.offset);
                match found {
                    Some(k)
                        if self.seen.metadata[k].1 == index.length
                            && self.seen.metadata[k].2 == index.name =>
                    {
                        self.metadata_indexed[k] = true;
                        None
                    }
                    Some(_) => Some(format!(
                        "the metadata index at byte {at} describes the metadata record at byte {} wrongly",
                        index.offset
                    )),
                    None => Some(format!(
                        "the metadata index at byte {at} points to byte {}, where no metadata record starts",
                        index.offset
                    )),
                }
            }
            Record::AttachmentIndex(index) => {
                let known = (index.offset, index.length);
                (!self.seen.attachments.contains(&known)).then(|| {
                    format!(
                        "the attachment index at byte {at} points to byte {}, where no attachment of {} bytes starts",
                        index.offset, index.length
                    )
                })
            }
            Record::SummaryOffset(offset) => {
                self.offsets.push((at, offset));
                None
            }
            Record::Unknown { opcode, .. } if opcode >= 0x80 => None,
            other => Some(format!(
                "a {} record at byte {at} does not belong in the summary section",
                kind(other.opcode())
            )),
        };
        self.problems.extend(problem);
    }

    fn statistics(&self, at: u64, s: &records::Statistics) -> Option<String> {
        let seen = self.seen;
        let total: u64 = seen.messages.values().sum();
        let counts = [
            ("messages", s.message_count, total),
            ("chunks", s.chunk_count.into(), seen.chunks.len() as u64),
            ("schemas", s.schema_count.into(), seen.schemas.len() as u64),
            (
                "channels",
                s.channel_count.into(),
                seen.channels.len() as u64,
            ),
            (
                "metadata records",
                s.metadata_count.into(),
                seen.metadata.len() as u64,
            ),
            (
                "attachments",
                s.attachment_count.into(),
                seen.attachments.len() as u64,
            ),
        ];
        if let Some((what, said, found)) = counts.iter().find(|c| c.1 != c.2) {
            return Some(format!(
                "the statistics record at byte {at} counts {said} {what}, the data section has {found}"
            ));
        }
        if s.channel_message_counts != seen.messages {
            return Some(format!(
                "the statistics record at byte {at} counts the messages of each channel as {:?}, the data section has {:?}",
                s.channel_message_counts, seen.messages
            ));
        }
        let times = seen.times.unwrap_or((0, 0));
        if (s.message_start_time, s.message_end_time) != times {
            return Some(format!(
                "the statistics record at byte {at} has messages from {} to {} ns, the data section from {} to {}",
                s.message_start_time, s.message_end_time, times.0, times.1
            ));
        }
        None
    }

    fn chunk_index(&mut self, at: u64, index: &records::ChunkIndex) -> Option<String> {
        let chunks = &self.seen.chunks;
        let start = index.chunk_start_offset;
        let Ok(k) = chunks.binary_search_by_key(&start, |c| c.start) else {
            return Some(format!(
                "the chunk index at byte {at} points to byte {start}, where no chunk starts"
            ));
        };
        if let Some(before) = self.indexed[k] {
            return Some(format!(
                "the chunk index at byte {at} indexes the chunk at byte {start} again (first at byte {before})"
            ));
        }
        self.indexed[k] = Some(at);
        let c = &chunks[k];
        let h = &c.header;
        let fields = [
            ("length", index.chunk_length, c.length),
            (
                "message start time",
                index.message_start_time,
                h.message_start_time,
            ),
            (
                "message end time",
                index.message_end_time,
                h.message_end_time,
            ),
            ("compressed size", index.compressed_size, h.compressed_size),
            (
                "uncompressed size",
                index.uncompressed_size,
                h.uncompressed_size,
            ),
            (
                "message index length",
                index.message_index_length,
                c.index_length,
            ),
        ];
        if let Some((what, said, is)) = fields.iter().find(|f| f.1 != f.2) {
            return Some(format!(
                "the chunk index at byte {at} gives the chunk at byte {start} a {what} of {said}; it has {is}"
            ));
        }
        if index.compression != h.compression {
            return Some(format!(
                "the chunk index at byte {at} gives the chunk at byte {start} compression {:?}; it has {:?}",
                index.compression, h.compression
            ));
        }
        if index.message_index_offsets != c.indexes {
            return Some(format!(
                "the chunk index at byte {at} points to message indexes {:?} of the chunk at byte {start}; they are at {:?}",
                index.message_index_offsets, c.indexes
            ));
        }
        None
    }

    /// The checks that need the whole summary section, which starts at byte `start` and ends
    /// with `footer` at byte `footer_at`; returns every problem found.
    fn finish(mut self, start: u64, footer_at: u64, footer: &records::Footer) -> Vec<String> {
        let seen = self.seen;
        let mut late = Vec::new();
        if let Some(k) = self.indexed.iter().position(Option::is_none) {
            let n = self.indexed.iter().filter(|i| i.is_some()).count();
            late.push(format!(
                "the summary section indexes {n} of the {} chunks (none for the chunk at byte {})",
                seen.chunks.len(),
                seen.chunks[k].start
            ));
        }
        if let Some(k) = self.metadata_indexed.iter().position(|i| !i) {
            late.push(format!(
                "the summary section has no metadata index for the metadata record at byte {}",
                seen.metadata[k].0
            ));
        }
        if let Some(id) = seen
            .schemas
            .keys()
            .find(|id| !self.schemas.contains_key(id))
        {
            late.push(format!(
                "the summary section does not repeat schema {id} of the data section"
            ));
        }
        if let Some(c) = seen
            .channels
            .values()
            .find(|c| !self.channels.contains_key(&c.id))
        {
            late.push(format!(
                "the summary section does not repeat channel {} ({}) of the data section",
                c.id, c.topic
            ));
        }
        if !self.statistics {
            late.push("the summary section has no statistics record".into());
        }
        let groups: Vec<_> = self
            .groups
            .iter()
            .filter(|g| g.0 != op::SUMMARY_OFFSET)
            .copied()
            .collect();
        for (at, offset) in &self.offsets {
            let (o, from, length) = (offset.group_opcode, offset.group_start, offset.group_length);
            let says = format!(
                "the summary offset at byte {at} puts the {} group at bytes {from}..{}",
                kind(o),
                from.saturating_add(length)
            );
            match groups.iter().find(|g| g.0 == o) {
                Some(g) if (g.1, g.2) == (from, from.saturating_add(length)) => {}
                Some(g) => late.push(format!("{says}; it is at bytes {}..{}", g.1, g.2)),
                None => late.push(format!("{says}; the summary section has no such group")),
            }
        }
        if let Some(g) = groups
            .iter()
            .find(|g| !self.offsets.iter().any(|o| o.1.group_opcode == g.0))
        {
            late.push(format!(
                "no summary offset points to the {} group at byte {}",
                kind(g.0),
                g.1
            ));
        }
        let summary_start = if footer_at > start { start } else { 0 };
        if footer.summary_start != summary_start {
            late.push(format!(
                "the footer at byte {footer_at} gives summary_start = {}; the summary section starts at byte {summary_start}",
                footer.summary_start
            ));
        }
        let offsets_start = self.offsets.first().map_or(0, |o| o.0);
        if footer.summary_offset_start != offsets_start {
            late.push(format!(
                "the footer at byte {footer_at} gives summary_offset_start = {}; the summary offsets start at byte {offsets_start}",
                footer.summary_offset_start
            ));
        }
        self.problems.extend(late);
        self.problems
    }
}
