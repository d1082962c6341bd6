//! Reading a run back: one MCAP file, or a run's directory of numbered files
//! (`run-0001.mcap`, `run-0002.mcap`, … one per recorder start), in order. A file that lost its
//! end (a SIGKILLed recorder) is read to its last complete chunk, and said so.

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
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("run-") && n.ends_with(".mcap"))
        })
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
}

/// What reading one file found.
#[derive(Clone, Debug, Default)]
pub struct FileSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Where it ended early (a SIGKILLed recorder), if it did.
    pub cut_short: Option<String>,
}

/// Visits every message, attachment and metadata record of the run at `path`, in order.
pub fn read(path: &Path, mut visit: impl FnMut(Item<'_>)) -> Result<Vec<FileSummary>, ReadError> {
    let mut summaries = Vec::new();
    for file in files_of(path)? {
        summaries.push(read_file(&file, &mut visit)?);
    }
    Ok(summaries)
}

fn read_file(path: &Path, visit: &mut impl FnMut(Item<'_>)) -> Result<FileSummary, ReadError> {
    use mcap::records::Record;
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.into(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap {
            path: path.into(),
            message: "it does not start with MCAP's magic bytes".into(),
        });
    }
    let options = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
    let records = mcap::read::ChunkFlattener::new_with_options(&bytes, options).map_err(|e| {
        ReadError::NotMcap {
            path: path.into(),
            message: e.to_string(),
        }
    })?;
    let mut topics: HashMap<u16, (String, String)> = HashMap::new();
    let mut summary = FileSummary {
        path: path.into(),
        ..FileSummary::default()
    };
    for record in records {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                summary.cut_short = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Channel(c) => {
                let source = c.metadata.get("source").cloned().unwrap_or_default();
                topics.insert(c.id, (c.topic, source));
            }
            Record::Message { header, data } => {
                let Some((topic, source)) = topics.get(&header.channel_id) else {
                    continue;
                };
                *summary.messages.entry(topic.clone()).or_default() += 1;
                visit(Item::Message {
                    topic,
                    source,
                    sequence: header.sequence,
                    log_ns: header.log_time,
                    publish_ns: header.publish_time,
                    data: &data,
                });
            }
            Record::Attachment { header, data, .. } => visit(Item::Attachment {
                name: &header.name,
                log_ns: header.log_time,
                data: &data,
            }),
            Record::Metadata(m) => visit(Item::Metadata {
                name: &m.name,
                pairs: &m.metadata,
            }),
            // The summary repeats what the data section had.
            Record::DataEnd(_) => break,
            _ => {}
        }
    }
    Ok(summary)
}
