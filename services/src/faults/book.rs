//! The clock's book of faults: the table it publishes, changed only by stamping requests with
//! ticks, and its stored form in the state directory's `faults.json`.

use super::{Fault, FaultError};
use ipc_schema::faults::{FAULTS_MAX, FaultOp, FaultRequest, FaultSource, FaultTable, OPEN_END};
use serde::{Deserialize, Serialize};

/// One fault of the book in its stored form (`faults.json`, `fault list --json`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Stored {
    /// Its id.
    pub id: u32,
    /// The fault.
    pub fault: Fault,
    /// The first tick it acts at.
    pub start_tick: u64,
    /// The first tick it no longer acts at (None: until cleared).
    pub end_tick: Option<u64>,
    /// "cli" or "scenario".
    pub source: String,
}

/// The clock's book of faults: the table it publishes, changed only by stamping requests
/// with ticks. Pure: the clock's shell and the harness both use it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultBook {
    table: FaultTable,
}

impl FaultBook {
    /// The table, as published.
    pub fn table(&self) -> &FaultTable {
        &self.table
    }

    /// Adds `fault` for [start, start + duration) (None: until cleared); its id. Makes room
    /// by dropping the oldest fault that has ended by `start`.
    pub fn add(
        &mut self,
        fault: Fault,
        start: u64,
        duration: Option<u64>,
        source: FaultSource,
        nonce: u64,
    ) -> Result<u32, FaultError> {
        let count = self.table.count as usize;
        if count >= FAULTS_MAX {
            let ended = self
                .table
                .entries()
                .iter()
                .position(|e| e.end_tick <= start);
            let i = ended.ok_or(FaultError::TableFull)?;
            self.table.entries.copy_within(i + 1.., i);
            self.table.count -= 1;
        }
        let mut e = fault.to_entry();
        e.id = self.table.next_id;
        e.start_tick = start;
        e.end_tick = duration.map_or(OPEN_END, |d| start.saturating_add(d.max(1)));
        e.source = source as u32;
        e.nonce = nonce;
        self.table.entries[self.table.count as usize] = e;
        self.table.count += 1;
        self.table.next_id += 1;
        self.table.revision += 1;
        Ok(e.id)
    }

    /// Ends fault `id` at tick `at` (no later than it was to end).
    pub fn clear(&mut self, id: u32, at: u64) -> Result<(), FaultError> {
        let n = self.table.count as usize;
        let e = self.table.entries[..n]
            .iter_mut()
            .find(|e| e.id == id && e.end_tick > at)
            .ok_or(FaultError::NoSuchFault(id))?;
        e.end_tick = at.max(e.start_tick);
        self.table.revision += 1;
        Ok(())
    }

    /// Ends every fault at tick `at`; how many were active.
    pub fn clear_all(&mut self, at: u64) -> usize {
        let n = self.table.count as usize;
        let mut cleared = 0;
        for e in self.table.entries[..n]
            .iter_mut()
            .filter(|e| e.end_tick > at)
        {
            e.end_tick = at.max(e.start_tick);
            cleared += 1;
        }
        if cleared > 0 {
            self.table.revision += 1;
        }
        cleared
    }

    /// A tool's request, taking effect at tick `at`, validated against the robot. A refused
    /// one is named in the table ([`FaultTable::refused_nonce`]).
    pub fn request(
        &mut self,
        r: &FaultRequest,
        at: u64,
        legs: usize,
        joints: usize,
    ) -> Result<(), FaultError> {
        let outcome = match FaultOp::from_u32(r.op) {
            Some(FaultOp::Add) => Fault::from_entry(&r.fault).and_then(|f| {
                f.validate(legs, joints)?;
                let duration = (r.duration_ticks != OPEN_END).then_some(r.duration_ticks);
                self.add(f, at, duration, FaultSource::Cli, r.nonce)
                    .map(|_| ())
            }),
            Some(FaultOp::Clear) => self.clear(r.id, at),
            Some(FaultOp::ClearAll) => {
                self.clear_all(at);
                Ok(())
            }
            None => Err(FaultError::UnknownKind(r.op)),
        };
        if outcome.is_err() {
            self.table.refused_nonce = r.nonce;
        }
        // Every request is answered with a new revision, even one that changed nothing.
        self.table.revision += 1;
        outcome
    }

    /// The stored form of every fault.
    pub fn stored(&self) -> Vec<Stored> {
        stored(&self.table)
    }

    /// The book from its stored form (`faults.json`), each fault checked against the robot.
    pub fn from_stored(faults: &[Stored], legs: usize, joints: usize) -> Result<Self, FaultError> {
        let mut book = FaultBook::default();
        for s in faults.iter().rev().take(FAULTS_MAX).rev() {
            s.fault.validate(legs, joints)?;
            let source = if s.source == "scenario" {
                FaultSource::Scenario
            } else {
                FaultSource::Cli
            };
            let n = book.table.count as usize;
            let mut e = s.fault.to_entry();
            (e.id, e.start_tick, e.source) = (s.id, s.start_tick, source as u32);
            e.end_tick = s.end_tick.unwrap_or(OPEN_END);
            book.table.entries[n] = e;
            book.table.count += 1;
            book.table.next_id = book.table.next_id.max(s.id + 1);
        }
        book.table.revision = 1;
        Ok(book)
    }
}

/// Why the book's file was not taken.
#[derive(Debug, thiserror::Error)]
pub enum BookFileError {
    /// Not JSON of the book's form.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        source: serde_json::Error,
    },
    /// A fault that does not fit the robot.
    #[error("{path}: {source}")]
    Fault {
        /// The file.
        path: std::path::PathBuf,
        /// Which fault, and why.
        source: FaultError,
    },
}

impl FaultBook {
    /// The book in its file `path` (the state directory's `faults.json`; empty if there is
    /// none). The clock writes it on every change, and a restarted clock starts from it, so
    /// active faults survive the restart of any process.
    pub fn load(path: &std::path::Path, legs: usize, joints: usize) -> Result<Self, BookFileError> {
        let path = path.to_path_buf();
        let Ok(text) = std::fs::read(&path) else {
            return Ok(FaultBook::default());
        };
        let stored: Vec<Stored> =
            serde_json::from_slice(&text).map_err(|source| BookFileError::Parse {
                path: path.clone(),
                source,
            })?;
        Self::from_stored(&stored, legs, joints)
            .map_err(|source| BookFileError::Fault { path, source })
    }

    /// Writes the book into its file `path` (atomically).
    pub fn save(&self, path: &std::path::Path) -> std::io::Result<()> {
        let json = serde_json::to_vec_pretty(&self.stored()).expect("serialises");
        crate::atomic::write(path, &json)
    }
}

/// The stored form of a table's faults (entries that do not parse are left out).
pub fn stored(table: &FaultTable) -> Vec<Stored> {
    table
        .entries()
        .iter()
        .filter_map(|e| {
            Some(Stored {
                id: e.id,
                fault: Fault::from_entry(e).ok()?,
                start_tick: e.start_tick,
                end_tick: (e.end_tick != OPEN_END).then_some(e.end_tick),
                source: if e.source == FaultSource::Scenario as u32 {
                    "scenario".into()
                } else {
                    "cli".into()
                },
            })
        })
        .collect()
}
