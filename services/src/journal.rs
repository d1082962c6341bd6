//! The learner's babbling journal (docs/DESIGN.md §6): append-only JSON Lines, one record per
//! period sample, `{"crc": "crc32:…", "record": {…}}` with the CRC-32 of the record's JSON text,
//! fsynced after every record.
//!
//! Opening reads every record back. The first record that is incomplete (no newline), not JSON
//! or fails its checksum ends what is trusted: it and everything after it are reported and cut
//! off (the file is truncated to the last good record), never misread. An append that fails
//! (disk full) is rolled back to the last good record, so what was journaled stays intact.
//!
//! ```
//! use services::journal::{Journal, Record};
//! let dir = std::env::temp_dir().join(format!("journal-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("journal.jsonl");
//! let (mut j, recovered) = Journal::open(&path).unwrap();
//! assert!(recovered.records.is_empty());
//! let r = Record { increment: 1, index: 0, last: false, tick: 249, base_gait: vec![0.0; 2], ubar: vec![0.1, 0.2], y: vec![0.3] };
//! j.append(&r).unwrap();
//! let (_, recovered) = Journal::open(&path).unwrap();
//! assert_eq!(recovered.records, vec![r]);
//! # std::fs::remove_dir_all(&dir).unwrap();
//! ```

use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// One babbling sample: (ū, y) over a whole period, with the gait it was babbled around.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Record {
    /// The increment, from 1.
    pub increment: u32,
    /// 0-based within the increment.
    pub index: u32,
    /// The increment's last sample (its model is fitted now).
    pub last: bool,
    /// The tick at which it was recorded.
    pub tick: u64,
    /// The base gait babbled around (N·C).
    pub base_gait: Vec<f64>,
    /// The period's ū (N·C).
    pub ubar: Vec<f64>,
    /// The period's y (M·C).
    pub y: Vec<f64>,
}

/// A journal line: `{"crc": "crc32:…", "record": {…}}`, the CRC over the record's JSON text.
#[derive(Serialize, Deserialize)]
struct Line {
    crc: String,
    record: Record,
}

/// What opening found.
#[derive(Debug, Default, PartialEq)]
pub struct Recovered {
    /// The whole records, in order.
    pub records: Vec<Record>,
    /// Bytes cut off the end, and why (None: the journal was whole).
    pub dropped_bytes: u64,
    /// Why the end was cut.
    pub dropped_reason: Option<String>,
}

/// Why the journal cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// It cannot be opened.
    #[error("cannot open the journal {path}: {source}")]
    Open {
        /// The journal.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// A record cannot be appended (a full disk, say: see [`JournalError::is_no_space`]).
    #[error("cannot append to the journal {path}: {source}")]
    Append {
        /// The journal.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
}

impl JournalError {
    /// True when the disk (or the file's size limit) is full: journaling resumes once space
    /// returns.
    pub fn is_no_space(&self) -> bool {
        match self {
            JournalError::Append { source, .. } | JournalError::Open { source, .. } => {
                matches!(
                    source.raw_os_error(),
                    Some(libc::ENOSPC) | Some(libc::EFBIG)
                ) || source.kind() == io::ErrorKind::StorageFull
            }
        }
    }
}

fn crc(record: &Record) -> String {
    crate::files::crc32_label(&serde_json::to_vec(record).expect("record serialises"))
}

/// The babbling journal: one fsynced JSON line per sample, each with its CRC.
pub struct Journal {
    path: PathBuf,
    file: File,
    /// Length of the trusted prefix.
    len: u64,
}

impl Journal {
    /// Opens (or creates) the journal, cutting a torn or damaged tail.
    pub fn open(path: &Path) -> Result<(Journal, Recovered), JournalError> {
        let err = |source| JournalError::Open {
            path: path.into(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(err)?;
        let mut text = Vec::new();
        file.read_to_end(&mut text).map_err(err)?;
        let mut recovered = Recovered::default();
        let mut good = 0usize;
        let mut number = 0;
        while good < text.len() {
            number += 1;
            let Some(end) = text[good..].iter().position(|&b| b == b'\n') else {
                recovered.dropped_reason =
                    Some(format!("record {number} is incomplete (torn write)"));
                break;
            };
            let line = &text[good..good + end];
            let parsed: Result<Line, _> = serde_json::from_slice(line);
            match parsed {
                Ok(l) if crc(&l.record) == l.crc => {
                    recovered.records.push(l.record);
                    good += end + 1;
                }
                Ok(l) => {
                    recovered.dropped_reason = Some(format!(
                        "record {number} fails its checksum ({} recorded, {} computed)",
                        l.crc,
                        crc(&l.record)
                    ));
                    break;
                }
                Err(e) => {
                    recovered.dropped_reason =
                        Some(format!("record {number} is not a record: {e}"));
                    break;
                }
            }
        }
        recovered.dropped_bytes = (text.len() - good) as u64;
        if recovered.dropped_bytes > 0 {
            file.set_len(good as u64).map_err(err)?;
            file.sync_all().map_err(err)?;
        }
        file.seek(SeekFrom::Start(good as u64)).map_err(err)?;
        Ok((
            Journal {
                path: path.into(),
                file,
                len: good as u64,
            },
            recovered,
        ))
    }

    /// Appends one record and fsyncs it. On failure the file is cut back to its last good
    /// record and the record is not journaled (the caller keeps it and tries again later).
    pub fn append(&mut self, record: &Record) -> Result<(), JournalError> {
        let mut bytes = serde_json::to_vec(&Line {
            record: record.clone(),
            crc: crc(record),
        })
        .expect("record serialises");
        bytes.push(b'\n');
        let result = self
            .file
            .write_all(&bytes)
            .and_then(|()| self.file.sync_data());
        match result {
            Ok(()) => {
                self.len += bytes.len() as u64;
                Ok(())
            }
            Err(source) => {
                let _ = self.file.set_len(self.len);
                let _ = self.file.seek(SeekFrom::Start(self.len));
                Err(JournalError::Append {
                    path: self.path.clone(),
                    source,
                })
            }
        }
    }

    /// The file's length, bytes.
    pub fn len_bytes(&self) -> u64 {
        self.len
    }
}
