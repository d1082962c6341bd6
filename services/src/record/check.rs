//! What can be wrong with a recording, and the checks that find it: every chunk's CRC and its
//! header against its contents, the data section's CRC, the summary's CRC and its agreement
//! with the data. A file that ends early (a SIGKILLed recorder) is *cut*, not damaged: it is
//! read to its last complete record.

use mcap::records::{self, Record, op};
use serde::Serialize;
use std::collections::BTreeMap;

/// The part of a file that is damaged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    /// A chunk, numbered from 0 in file order.
    Chunk(u32),
    /// A record outside the chunks (its opcode as read).
    Record(u8),
    /// The data section as a whole (its CRC).
    DataSection,
    /// The summary section, or the footer that points to it.
    Summary,
    /// The 8 bytes after the footer.
    EndMagic,
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Part::Chunk(i) => write!(f, "chunk {i}"),
            Part::Record(op) => write!(f, "a record (opcode {op:#04x})"),
            Part::DataSection => f.write_str("the data section"),
            Part::Summary => f.write_str("the summary"),
            Part::EndMagic => f.write_str("the end magic"),
        }
    }
}

/// Damage found in a file: where, what is wrong, and what it cost.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Damage {
    /// What is damaged.
    pub part: Part,
    /// Its first byte in the file.
    pub offset: u64,
    /// What is wrong with it.
    pub reason: String,
    /// The messages it held that cannot be read, per topic (a chunk's, from its message index).
    pub lost: BTreeMap<String, u64>,
    /// Whether what it holds was skipped (false: damage around records that checked out).
    pub skipped: bool,
}

impl Damage {
    /// Whether messages of `topic` may be among those it cost: a damaged chunk's, when its
    /// message index lists them or cannot be read.
    pub fn may_hold(&self, topic: &str) -> bool {
        self.skipped
            && matches!(self.part, Part::Chunk(_))
            && (self.lost.is_empty() || self.lost.contains_key(topic))
    }
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} at byte {}: {}", self.part, self.offset, self.reason)?;
        if !self.lost.is_empty() {
            let held: Vec<String> = self.lost.iter().map(|(t, n)| format!("{t} {n}")).collect();
            write!(f, " (it held {})", held.join(", "))?;
        }
        Ok(())
    }
}

/// Where a file that lost its end stops being readable.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Cut {
    /// The byte after the last complete record.
    pub offset: u64,
    /// Bytes after it: an incomplete record.
    pub tail: u64,
    /// Whether the data section was complete (the recorder was killed writing the summary).
    pub data_complete: bool,
}

impl std::fmt::Display for Cut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.data_complete {
            write!(f, "cut in its summary, at byte {}", self.offset)
        } else {
            write!(
                f,
                "cut at byte {} ({} bytes of an incomplete record after its last complete one)",
                self.offset, self.tail
            )
        }
    }
}

/// A record's opcode and length, before its body.
pub(super) const RECORD_HEADER: usize = 1 + 8;
/// A footer's body: summary start, summary offset start, summary CRC.
pub(super) const FOOTER_BODY: usize = 8 + 8 + 4;
/// A data end record, header and CRC.
pub(super) const DATA_END_RECORD: usize = RECORD_HEADER + 4;

/// The size of a chunk record's header before its compressed bytes.
fn chunk_header_len(compression_len: usize) -> usize {
    8 + 8 + 8 + 4 + 4 + compression_len + 8
}

pub(super) fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    let b = bytes.get(at..at.checked_add(8)?)?;
    Some(u64::from_le_bytes(b.try_into().ok()?))
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes(b.try_into().ok()?))
}

/// One step of walking a file's records.
pub(super) enum Framed<'a> {
    /// A whole record: its opcode, its body, the offset after it.
    Record(u8, &'a [u8], usize),
    /// The file ends here or inside a record that looks whole.
    End,
    /// The bytes at this offset are not a record MCAP or our writer would write.
    Bad(String),
}

/// The record at `at`.
pub(super) fn frame(bytes: &[u8], at: usize) -> Framed<'_> {
    let Some(&opcode) = bytes.get(at) else {
        return Framed::End;
    };
    if !(op::HEADER..=op::DATA_END).contains(&opcode) {
        return Framed::Bad(format!("opcode {opcode:#04x} is no MCAP record's"));
    }
    let Some(len) = u64_at(bytes, at + 1) else {
        return Framed::End;
    };
    let start = at + RECORD_HEADER;
    // The chunk a killed writer had open: mcap writes its length when it closes it.
    if opcode == op::CHUNK && len == u64::MAX {
        return Framed::End;
    }
    if opcode == op::CHUNK
        && let Some(reason) = chunk_length_disagrees(bytes, start, len)
    {
        return Framed::Bad(reason);
    }
    match usize::try_from(len).ok().and_then(|l| start.checked_add(l)) {
        Some(end) if end <= bytes.len() => Framed::Record(opcode, &bytes[start..end], end),
        // Longer than any file we write: a damaged length, not a cut.
        _ if len > 1 << 40 => Framed::Bad(format!("a record length of {len} bytes")),
        _ => Framed::End,
    }
}

/// A chunk record's length against its own header's sizes, when those are in the file.
fn chunk_length_disagrees(bytes: &[u8], start: usize, len: u64) -> Option<String> {
    let compression_len = u32_at(bytes, start + 28)? as usize;
    if compression_len > 16 {
        return Some(format!("a compression name of {compression_len} bytes"));
    }
    let header_len = chunk_header_len(compression_len);
    let compressed = u64_at(bytes, start + header_len - 8)?;
    let expected = (header_len as u64).checked_add(compressed);
    (expected != Some(len)).then(|| {
        format!("its record is {len} bytes long, its header says {header_len} + {compressed}")
    })
}

/// The largest chunk a reader decompresses: the mcap crate allocates what a header says, and
/// our writers' chunks hold a second of a stack's streams or 1 MiB of a harness's messages.
pub const MAX_CHUNK: u64 = 64 << 20;

/// A chunk's records, decompressed and checked before any is parsed: its CRC (a damaged
/// length inside it would otherwise be believed), its sizes, and the time range its header
/// gives against its messages'. `record` is the whole chunk record, opcode and length first.
pub(super) fn open_chunk(record: &[u8]) -> Result<Vec<Record<'static>>, String> {
    let Some(body) = record.get(RECORD_HEADER..) else {
        return Err(format!("a chunk record of {} bytes", record.len()));
    };
    let header = match mcap::read::parse_record(op::CHUNK, body) {
        Ok(Record::Chunk { header, .. }) => header,
        Ok(_) => unreachable!("parsed as a chunk"),
        Err(e) => return Err(e.to_string()),
    };
    if header.uncompressed_size > MAX_CHUNK {
        return Err(format!(
            "its header says {} bytes uncompressed, more than any chunk a recorder writes ({MAX_CHUNK})",
            header.uncompressed_size
        ));
    }
    let records = chunk_records(record).map_err(|e| e.to_string())?;
    let times = records.iter().filter_map(|r| match r {
        Record::Message { header, .. } => Some(header.log_time),
        _ => None,
    });
    let held = times.fold(None, |acc: Option<(u64, u64)>, t| {
        Some(acc.map_or((t, t), |(a, b)| (a.min(t), b.max(t))))
    });
    let declared = (header.message_start_time, header.message_end_time);
    match held {
        Some(held) if held != declared => Err(format!(
            "its header says messages from {} to {} ns, it holds messages from {} to {} ns",
            declared.0, declared.1, held.0, held.1
        )),
        _ => Ok(records),
    }
}

/// The records inside a chunk record, through mcap's reader with its CRC checked first.
fn chunk_records(mut record: &[u8]) -> mcap::McapResult<Vec<Record<'static>>> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(MAX_CHUNK as usize),
    );
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(record.len());
                reader.insert(n).copy_from_slice(&record[..n]);
                reader.notify_read(n);
                record = &record[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                records.push(mcap::parse_record(opcode, data)?.into_owned());
            }
        }
    }
    Ok(records)
}

/// What the summary section says, to check against what the data section held.
#[derive(Default)]
pub(super) struct SummaryRecords {
    pub chunks: Vec<records::ChunkIndex>,
    pub statistics: Option<records::Statistics>,
}

impl SummaryRecords {
    /// Takes one record of the summary section.
    pub fn take(&mut self, record: Record<'_>) {
        match record {
            Record::ChunkIndex(c) => self.chunks.push(c),
            Record::Statistics(s) => self.statistics = Some(s),
            _ => {}
        }
    }
}

/// What the data section held, as the summary counts it.
#[derive(Default)]
pub(super) struct Held {
    /// Chunks: offset and record length.
    pub chunks: Vec<(u64, u64)>,
    /// Messages per channel id.
    pub messages: BTreeMap<u16, u64>,
}

/// Where the summary and what was read disagree, if they do.
pub(super) fn summary_disagrees(summary: &SummaryRecords, held: &Held) -> Option<String> {
    let indexed: Vec<(u64, u64)> = summary
        .chunks
        .iter()
        .map(|c| (c.chunk_start_offset, c.chunk_length))
        .collect();
    if indexed != held.chunks {
        return Some(format!(
            "its chunk index lists {} chunks, the data section holds {} (or at other offsets)",
            indexed.len(),
            held.chunks.len()
        ));
    }
    let Some(stats) = &summary.statistics else {
        return Some("it has no statistics record".into());
    };
    let total: u64 = held.messages.values().sum();
    if stats.message_count != total || stats.chunk_count as usize != held.chunks.len() {
        return Some(format!(
            "its statistics count {} messages in {} chunks, the data section holds {total} in {}",
            stats.message_count,
            stats.chunk_count,
            held.chunks.len()
        ));
    }
    let counted: BTreeMap<u16, u64> = stats
        .channel_message_counts
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(c, n)| (*c, *n))
        .collect();
    (counted != held.messages)
        .then(|| "its per-channel message counts differ from the data's".into())
}

/// A footer's check: its CRC over the summary, and where it says the summary starts.
pub(super) fn footer_disagrees(
    bytes: &[u8],
    footer_at: usize,
    body: &[u8],
    summary_at: usize,
) -> Option<String> {
    if body.len() != FOOTER_BODY {
        return Some(format!(
            "a footer of {} bytes, where MCAP's has {FOOTER_BODY}",
            body.len()
        ));
    }
    let footer: records::Footer = match mcap::read::parse_record(op::FOOTER, body) {
        Ok(Record::Footer(f)) => f,
        Ok(_) => unreachable!("parsed as a footer"),
        Err(e) => return Some(e.to_string()),
    };
    if footer.summary_start != 0 && footer.summary_start != summary_at as u64 {
        return Some(format!(
            "the footer says the summary starts at byte {}, it starts at {summary_at}",
            footer.summary_start
        ));
    }
    if footer.summary_crc == 0 {
        return None;
    }
    let from = if footer.summary_start == 0 {
        footer_at
    } else {
        summary_at
    };
    // The CRC covers the summary and the footer up to its own CRC field.
    let computed = crc32fast::hash(&bytes[from..footer_at + RECORD_HEADER + FOOTER_BODY - 4]);
    (computed != footer.summary_crc).then(|| {
        format!(
            "its CRC is {computed:#010x}, the footer says {:#010x}",
            footer.summary_crc
        )
    })
}

/// A writer's [`super::writer::CRC_RECORD`] checked against the bytes it covers: Err with
/// what is wrong, Ok(None) when they agree, Ok(Some(range, reason)) when the bytes do not.
pub(super) fn crc_record_disagrees(
    bytes: &[u8],
    pairs: &BTreeMap<String, String>,
) -> Result<Option<(std::ops::Range<usize>, String)>, String> {
    let number = |key: &str| -> Result<u64, String> {
        pairs
            .get(key)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("its `{key}` is not a number"))
    };
    let (from, to, crc) = (number("from")?, number("to")?, number("crc32")?);
    let written = super::writer::crc_pairs(from, to, crc as u32);
    if crc > u64::from(u32::MAX) || written.get("check") != pairs.get("check") {
        return Err("its numbers do not match its own check".into());
    }
    let range = from as usize..to as usize;
    let Some(covered) = bytes.get(range.clone()) else {
        return Err(format!("it covers bytes {from}..{to}, past the file's end"));
    };
    let computed = crc32fast::hash(covered);
    Ok((computed != crc as u32).then(|| {
        let reason = format!(
            "bytes {from}..{to} (it and its message index) have CRC32 {computed:#010x}, the writer's {} record says {crc:#010x}: damage its own CRC (of its uncompressed records) does not cover",
            super::writer::CRC_RECORD
        );
        (range, reason)
    }))
}
