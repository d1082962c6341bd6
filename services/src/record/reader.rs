//! Reading a run back: one MCAP file, or a run's directory of numbered files
//! (`run-0001.mcap`, `run-0002.mcap`, … one per recorder start), in order. Every record is
//! checked before it is used ([`super::check`]): a damaged chunk is skipped and reported by
//! number and byte offset with what it held; a file that lost its end (a SIGKILLed recorder)
//! is read to its last complete record, and said to be cut, not damaged.

use super::check::{
    self, Cut, DATA_END_RECORD, Damage, FOOTER_BODY, Framed, Held, Part, RECORD_HEADER,
    SummaryRecords,
};
use mcap::records::{Record, op};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Why a run cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The path cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A directory without recordings.
    #[error("{0} holds no recording (run-NNNN.mcap)")]
    Empty(PathBuf),
    /// Not an MCAP file at all.
    #[error("{path} is not an MCAP file: {message}")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        message: String,
    },
}

/// A run's file name: `run-NNNN.mcap`.
pub fn file_name(number: u32) -> String {
    format!("run-{number:04}.mcap")
}

/// The number of a run's file, from its name: [`file_name`]'s inverse.
///
/// ```
/// use services::record::reader::{file_name, file_number};
/// assert_eq!(file_number(file_name(12).as_ref()), Some(12));
/// assert_eq!(file_number("walk.mcap".as_ref()), None);
/// ```
pub fn file_number(path: &Path) -> Option<u32> {
    let name = path.file_name()?.to_str()?;
    name.strip_prefix("run-")?
        .strip_suffix(".mcap")?
        .parse()
        .ok()
}

/// The files of a run, in order: `path` itself if it is a file.
pub fn files_of(path: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let io = |source| ReadError::Io {
        path: path.into(),
        source,
    };
    if !path.is_dir() {
        std::fs::metadata(path).map_err(io)?;
        return Ok(vec![path.into()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| file_number(p).is_some())
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(ReadError::Empty(path.into()));
    }
    Ok(files)
}

/// What a visitor is shown, in file order.
pub enum Item<'a> {
    /// A message.
    Message {
        /// Its channel's topic.
        topic: &'a str,
        /// Its channel's `source` metadata (the replay log it comes from), or "".
        source: &'a str,
        /// Its sequence number.
        sequence: u32,
        /// Its log time, ns.
        log_ns: u64,
        /// Its publish time, ns.
        publish_ns: u64,
        /// Its bytes.
        data: &'a [u8],
    },
    /// An attachment.
    Attachment {
        /// Its name.
        name: &'a str,
        /// Its log time, ns.
        log_ns: u64,
        /// Its bytes.
        data: &'a [u8],
    },
    /// A metadata record.
    Metadata {
        /// Its name.
        name: &'a str,
        /// Its pairs.
        pairs: &'a BTreeMap<String, String>,
    },
    /// Damage, where it is in the file: the messages it held are not shown.
    Damaged(&'a Damage),
}

/// What reading one file found.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct FileSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages read, per topic.
    pub messages: BTreeMap<String, u64>,
    /// Chunks read whole and intact.
    pub chunks: u64,
    /// What is damaged, in file order.
    pub damage: Vec<Damage>,
    /// Where it ends early (a SIGKILLed recorder), if it does.
    pub cut: Option<Cut>,
    /// What could not be checked, and why.
    pub unchecked: Vec<String>,
}

impl FileSummary {
    /// No damage (a cut file may be intact over what it holds).
    pub fn is_intact(&self) -> bool {
        self.damage.is_empty()
    }

    /// What a reader of this file misses, one sentence each: its damage, where it was cut.
    pub fn problems(&self) -> Vec<String> {
        let path = self.path.display();
        let mut lines: Vec<String> = self
            .damage
            .iter()
            .map(|d| format!("{path}: {d}: skipped"))
            .collect();
        if let Some(cut) = &self.cut {
            lines.push(format!(
                "{path}: {cut} (a killed recorder, or a copy cut short): read to its last complete record"
            ));
        }
        lines
    }
}

/// Visits every intact message, attachment and metadata record of the run at `path`, and
/// each damage, in order.
///
/// ```no_run
/// use services::record::reader::{self, Item};
/// let files = reader::read("run/".as_ref(), |item| {
///     if let Item::Damaged(d) = item {
///         eprintln!("{d}");
///     }
/// })?;
/// assert!(files.iter().all(|f| f.is_intact()));
/// # Ok::<(), reader::ReadError>(())
/// ```
pub fn read(path: &Path, mut visit: impl FnMut(Item<'_>)) -> Result<Vec<FileSummary>, ReadError> {
    let mut summaries = Vec::new();
    for file in files_of(path)? {
        summaries.push(read_file(&file, &mut visit)?);
    }
    Ok(summaries)
}

/// The last intact message on `topic` in the file at `path`, without reading all of it: the
/// records' headers are walked to the last complete one, then chunks are opened from the end
/// until one holds such a message (a restarted recorder's state, in a file of hours).
pub fn last_message(path: &Path, topic: &str) -> Result<Option<Vec<u8>>, ReadError> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |source| ReadError::Io {
        path: path.into(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut chunks = Vec::new();
    let mut at = mcap::MAGIC.len() as u64;
    let mut header = [0u8; RECORD_HEADER];
    while at + RECORD_HEADER as u64 <= len {
        file.seek(SeekFrom::Start(at)).map_err(io)?;
        file.read_exact(&mut header).map_err(io)?;
        // A chunk being written has a placeholder length until it is closed.
        let size = check::u64_at(&header, 1).and_then(|l| l.checked_add(RECORD_HEADER as u64));
        let Some(size) = size.filter(|s| at.checked_add(*s).is_some_and(|end| end <= len)) else {
            break;
        };
        if header[0] == op::DATA_END {
            break;
        }
        if header[0] == op::CHUNK {
            chunks.push((at, size));
        }
        at += size;
    }
    let mut open = |&(at, size): &(u64, u64)| -> Result<Vec<Record<'static>>, ReadError> {
        let mut record = vec![0; size as usize];
        file.seek(SeekFrom::Start(at)).map_err(io)?;
        file.read_exact(&mut record).map_err(io)?;
        Ok(check::open_chunk(&record).unwrap_or_default())
    };
    // The channel is defined in the first chunk it has a message in, usually the first.
    let mut id = None;
    for chunk in &chunks {
        id = open(chunk)?.iter().find_map(|r| match r {
            Record::Channel(c) if c.topic == topic => Some(c.id),
            _ => None,
        });
        if id.is_some() {
            break;
        }
    }
    let Some(id) = id else { return Ok(None) };
    for chunk in chunks.iter().rev() {
        let last = open(chunk)?.into_iter().rev().find_map(|r| match r {
            Record::Message { header, data } if header.channel_id == id => Some(data),
            _ => None,
        });
        if let Some(data) = last {
            return Ok(Some(data.into_owned()));
        }
    }
    Ok(None)
}

fn read_file(path: &Path, visit: &mut impl FnMut(Item<'_>)) -> Result<FileSummary, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.into(),
        source,
    })?;
    let magic_len = bytes.len().min(mcap::MAGIC.len());
    if bytes[..magic_len] != mcap::MAGIC[..magic_len] {
        return Err(ReadError::NotMcap {
            path: path.into(),
            message: "it does not start with MCAP's magic bytes".into(),
        });
    }
    let mut scan = Scan {
        bytes: &bytes,
        summary: FileSummary {
            path: path.into(),
            ..FileSummary::default()
        },
        channels: HashMap::new(),
        held: Held::default(),
        in_summary: None,
        summary_records: SummaryRecords::default(),
        pending: None,
        hint: summary_hint(&bytes),
    };
    scan.run(magic_len, visit);
    Ok(scan.summary)
}

/// What the footer's summary says, read before the data and trusted only to go on after
/// damage: record offsets (chunks, their message indexes, the data end) to resume at after a
/// record whose framing is damaged, and the channels (a damaged chunk may be where one was
/// first defined). Empty when the file has no readable footer.
#[derive(Default)]
struct SummaryHint {
    resync: Vec<usize>,
    /// Where the chunks start, in order.
    chunks: Vec<usize>,
    channels: HashMap<u16, (String, String)>,
}

fn summary_hint(bytes: &[u8]) -> SummaryHint {
    let mut hint = SummaryHint::default();
    let footer_at = bytes
        .len()
        .saturating_sub(mcap::MAGIC.len() + RECORD_HEADER + FOOTER_BODY);
    let Framed::Record(op::FOOTER, body, _) = check::frame(bytes, footer_at) else {
        return hint;
    };
    let Ok(Record::Footer(footer)) = mcap::read::parse_record(op::FOOTER, body) else {
        return hint;
    };
    let start = footer.summary_start as usize;
    hint.resync.push(start.saturating_sub(DATA_END_RECORD));
    let mut at = start;
    while at < footer_at {
        let Framed::Record(opcode, body, next) = check::frame(bytes, at) else {
            break;
        };
        match mcap::read::parse_record(opcode, body) {
            Ok(Record::ChunkIndex(c)) => {
                hint.chunks.push(c.chunk_start_offset as usize);
                hint.resync.push(c.chunk_start_offset as usize);
                hint.resync
                    .push((c.chunk_start_offset + c.chunk_length) as usize);
            }
            Ok(Record::Channel(c)) => {
                let source = c.metadata.get("source").cloned().unwrap_or_default();
                hint.channels.insert(c.id, (c.topic, source));
            }
            _ => {}
        }
        at = next;
    }
    hint.resync.sort_unstable();
    hint
}

/// A channel by id: as defined in the data read so far, or in the summary.
fn channel<'c>(
    read: &'c HashMap<u16, (String, String)>,
    hint: &'c SummaryHint,
    id: u16,
) -> Option<&'c (String, String)> {
    read.get(&id).or_else(|| hint.channels.get(&id))
}

/// One file's walk, record by record.
struct Scan<'b> {
    bytes: &'b [u8],
    summary: FileSummary,
    channels: HashMap<u16, (String, String)>,
    held: Held,
    /// Where the summary section starts, once the data end is read.
    in_summary: Option<usize>,
    summary_records: SummaryRecords,
    /// A damaged chunk, collecting what its message index says it held.
    pending: Option<Damage>,
    hint: SummaryHint,
}

impl<'b> Scan<'b> {
    fn run(&mut self, mut at: usize, visit: &mut impl FnMut(Item<'_>)) {
        loop {
            match self.step(at) {
                Framed::Record(opcode, body, next) => {
                    if opcode != op::MESSAGE_INDEX {
                        self.settle(visit);
                    }
                    match self.record(opcode, at, body, next, visit) {
                        Ok(true) => at = next,
                        Ok(false) => break,
                        Err(reason) => {
                            let part = self.part_at(at);
                            self.damaged(part, at, reason, visit);
                            at = next;
                        }
                    }
                }
                Framed::End => {
                    self.settle(visit);
                    self.cut(at);
                    break;
                }
                Framed::Bad(reason) => {
                    self.settle(visit);
                    let part = self.part_at(at);
                    self.damaged(part, at, reason, visit);
                    match self.hint.resync.iter().find(|&&p| p > at) {
                        Some(&p) => at = p,
                        None => {
                            self.unreadable(at);
                            break;
                        }
                    }
                }
            }
        }
        self.settle(visit);
    }

    /// The record at `at`, refused when it cannot be what stands there: an opcode its section
    /// does not hold, not the chunk the summary indexes there, or (in a finished file) running
    /// past the end.
    fn step(&self, at: usize) -> Framed<'b> {
        let framed = check::frame(self.bytes, at);
        let opcode = match framed {
            Framed::Record(opcode, ..) => opcode,
            Framed::End if self.ends_with_magic() => {
                return Framed::Bad(format!(
                    "its length runs past the end of the file, which ends complete (in MCAP's magic bytes) at byte {}",
                    self.bytes.len()
                ));
            }
            _ => return framed,
        };
        if self.hint.chunks.contains(&at) && opcode != op::CHUNK {
            return Framed::Bad(format!(
                "the summary indexes a chunk here, its opcode reads {opcode:#04x}"
            ));
        }
        let section_holds = match self.in_summary {
            None => [
                op::SCHEMA,
                op::CHANNEL,
                op::MESSAGE,
                op::CHUNK,
                op::MESSAGE_INDEX,
            ]
            .into_iter()
            .chain([op::ATTACHMENT, op::METADATA, op::DATA_END])
            .chain((at == mcap::MAGIC.len()).then_some(op::HEADER))
            .any(|o| o == opcode),
            Some(_) => opcode != op::HEADER && opcode != op::DATA_END && opcode != op::MESSAGE,
        };
        if !section_holds {
            return Framed::Bad(format!(
                "opcode {opcode:#04x} does not belong in the {}",
                if self.in_summary.is_some() {
                    "summary"
                } else {
                    "data section"
                }
            ));
        }
        framed
    }

    /// What is damaged at `at`: the summary, a chunk (by the summary's index, or by the
    /// opcode), or some other record.
    fn part_at(&self, at: usize) -> Part {
        if self.in_summary.is_some() {
            return Part::Summary;
        }
        if let Some(i) = self.hint.chunks.iter().position(|&c| c == at) {
            return Part::Chunk(i as u32);
        }
        match self.bytes[at] {
            op::CHUNK => Part::Chunk(self.held.chunks.len() as u32),
            opcode => Part::Record(opcode),
        }
    }

    /// A file that ends in the magic bytes was finished: no record of it can be cut short.
    fn ends_with_magic(&self) -> bool {
        self.bytes.len() >= 2 * mcap::MAGIC.len() && self.bytes.ends_with(mcap::MAGIC)
    }

    /// Takes one whole record; false once the file is complete.
    fn record(
        &mut self,
        opcode: u8,
        at: usize,
        body: &[u8],
        next: usize,
        visit: &mut impl FnMut(Item<'_>),
    ) -> Result<bool, String> {
        if opcode == op::FOOTER {
            self.footer(at, body, next, visit);
            return Ok(false);
        }
        if self.in_summary.is_some() {
            let record = mcap::read::parse_record(opcode, body).map_err(|e| e.to_string())?;
            self.summary_records.take(record);
            return Ok(true);
        }
        match opcode {
            op::CHUNK => self.chunk(at, next, visit),
            op::DATA_END => self.data_end(at, body, visit)?,
            _ => {
                let record = mcap::read::parse_record(opcode, body).map_err(|e| e.to_string())?;
                self.take(record, at, visit);
            }
        }
        Ok(true)
    }

    fn chunk(&mut self, at: usize, next: usize, visit: &mut impl FnMut(Item<'_>)) {
        let index = self.held.chunks.len() as u32;
        self.held.chunks.push((at as u64, (next - at) as u64));
        match check::open_chunk(&self.bytes[at..next]) {
            Ok(records) => {
                self.summary.chunks += 1;
                for r in records {
                    self.take(r, at, visit);
                }
            }
            Err(reason) => {
                self.pending = Some(Damage {
                    part: Part::Chunk(index),
                    offset: at as u64,
                    reason,
                    lost: BTreeMap::new(),
                    skipped: true,
                })
            }
        }
    }

    /// One record of the data section (at `at`, or in the chunk at `at`), shown to the visitor.
    fn take(&mut self, record: Record<'_>, at: usize, visit: &mut impl FnMut(Item<'_>)) {
        match record {
            Record::Channel(c) => {
                let source = c.metadata.get("source").cloned().unwrap_or_default();
                self.channels.insert(c.id, (c.topic, source));
            }
            Record::Message { header, data } => {
                *self.held.messages.entry(header.channel_id).or_default() += 1;
                let Some((topic, source)) = channel(&self.channels, &self.hint, header.channel_id)
                else {
                    return;
                };
                *self.summary.messages.entry(topic.clone()).or_default() += 1;
                visit(Item::Message {
                    topic,
                    source,
                    sequence: header.sequence,
                    log_ns: header.log_time,
                    publish_ns: header.publish_time,
                    data: &data,
                });
            }
            // What a damaged chunk held, from the message index after it.
            Record::MessageIndex(index) => {
                if let Some(d) = &mut self.pending {
                    let id = index.channel_id;
                    let topic = channel(&self.channels, &self.hint, id)
                        .map_or_else(|| format!("channel {id}"), |c| c.0.clone());
                    *d.lost.entry(topic).or_default() += index.records.len() as u64;
                }
            }
            Record::Attachment { header, data, .. } => visit(Item::Attachment {
                name: &header.name,
                log_ns: header.log_time,
                data: &data,
            }),
            Record::Metadata(m) if m.name == super::writer::CRC_RECORD => {
                self.crc_record(&m.metadata, at, visit)
            }
            Record::Metadata(m) => visit(Item::Metadata {
                name: &m.name,
                pairs: &m.metadata,
            }),
            _ => {}
        }
    }

    /// A writer's CRC of the bytes before it: damage there that no other check found is
    /// reported as the first chunk's in those bytes (its compressed framing).
    fn crc_record(
        &mut self,
        pairs: &BTreeMap<String, String>,
        at: usize,
        visit: &mut impl FnMut(Item<'_>),
    ) {
        match check::crc_record_disagrees(self.bytes, pairs) {
            Ok(None) => {}
            Err(reason) => self.damaged(Part::Record(op::METADATA), at, reason, visit),
            Ok(Some((range, reason))) => {
                let contains = |offset: u64| range.contains(&(offset as usize));
                if self.summary.damage.iter().any(|d| contains(d.offset)) {
                    return;
                }
                let chunk = self.held.chunks.iter().position(|c| contains(c.0));
                let (part, offset) = match chunk {
                    Some(i) => (Part::Chunk(i as u32), self.held.chunks[i].0 as usize),
                    None => (self.part_at(range.start), range.start),
                };
                let d = Damage {
                    part,
                    offset: offset as u64,
                    reason,
                    lost: BTreeMap::new(),
                    skipped: false,
                };
                self.report(d, visit);
            }
        }
    }

    /// The data end: the data section's CRC, when nothing in it was found damaged already.
    fn data_end(
        &mut self,
        at: usize,
        body: &[u8],
        visit: &mut impl FnMut(Item<'_>),
    ) -> Result<(), String> {
        let Record::DataEnd(end) =
            mcap::read::parse_record(op::DATA_END, body).map_err(|e| e.to_string())?
        else {
            unreachable!("parsed as a data end")
        };
        self.in_summary = Some(at + RECORD_HEADER + body.len());
        let computed = crc32fast::hash(&self.bytes[..at]);
        if end.data_section_crc != 0
            && computed != end.data_section_crc
            && self.summary.damage.is_empty()
        {
            let reason = format!(
                "its CRC is {computed:#010x}, the data end says {:#010x}: a record between the chunks is damaged",
                end.data_section_crc
            );
            self.damaged(Part::DataSection, 0, reason, visit);
        }
        Ok(())
    }

    /// The footer: the summary's CRC and agreement with the data, then the end magic.
    fn footer(&mut self, at: usize, body: &[u8], next: usize, visit: &mut impl FnMut(Item<'_>)) {
        let Some(summary_at) = self.in_summary else {
            unreachable!("the data section holds no footer (step refuses it)")
        };
        let data_damaged = !self.summary.damage.is_empty();
        let reason = check::footer_disagrees(self.bytes, at, body, summary_at).or_else(|| {
            let summary = std::mem::take(&mut self.summary_records);
            // Damage in the data explains any disagreement already.
            (!data_damaged)
                .then(|| check::summary_disagrees(&summary, &self.held))
                .flatten()
        });
        if let Some(reason) = reason {
            self.damaged(Part::Summary, summary_at, reason, visit);
        }
        let rest = &self.bytes[next..];
        // A footer of the wrong length is damaged (it swallowed the magic), not cut.
        if body.len() == FOOTER_BODY
            && rest.len() < mcap::MAGIC.len()
            && mcap::MAGIC.starts_with(rest)
        {
            // Cut while writing its last 8 bytes: everything was checked.
            self.summary.cut = Some(Cut {
                offset: next as u64,
                tail: rest.len() as u64,
                data_complete: true,
            });
        } else if rest != mcap::MAGIC {
            let reason = format!(
                "{} bytes after the footer, expected MCAP's 8 magic bytes",
                self.bytes.len() - next
            );
            self.damaged(Part::EndMagic, next, reason, visit);
        }
    }

    /// A damaged chunk's report, once its message index is read.
    fn settle(&mut self, visit: &mut impl FnMut(Item<'_>)) {
        if let Some(d) = self.pending.take() {
            self.report(d, visit);
        }
    }

    fn damaged(&mut self, part: Part, at: usize, reason: String, visit: &mut impl FnMut(Item<'_>)) {
        let d = Damage {
            part,
            offset: at as u64,
            reason,
            lost: BTreeMap::new(),
            skipped: !matches!(part, Part::DataSection | Part::Summary | Part::EndMagic),
        };
        self.report(d, visit);
    }

    fn report(&mut self, d: Damage, visit: &mut impl FnMut(Item<'_>)) {
        visit(Item::Damaged(&d));
        self.summary.damage.push(d);
    }

    fn cut(&mut self, at: usize) {
        let data_complete = self.in_summary.is_some();
        self.summary.cut = Some(Cut {
            offset: at as u64,
            tail: (self.bytes.len() - at) as u64,
            data_complete,
        });
        if !data_complete {
            self.summary
                .unchecked
                .push("the data section's CRC: the file was cut before its data end".into());
        }
        self.summary
            .unchecked
            .push("the summary: the file was cut before its footer".into());
    }

    fn unreadable(&mut self, at: usize) {
        self.summary.unchecked.push(format!(
            "everything from byte {at}: a damaged record's length hides where the next one starts"
        ));
    }
}
