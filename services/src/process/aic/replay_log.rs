//! The aic's replay log: every input its task took, in order, and every command it gave, so
//! that `gaitctl replay --verify` re-runs the controller over exactly those inputs and checks
//! the commands bit for bit, however many frames the recorder dropped.
//!
//! A log is a sequence of records, `[kind: u32][len: u32][payload: len bytes]`, little-endian.
//! Each incarnation of the aic (its first start, each restart from its checkpoint) begins with
//! a [`Start`] record saying everything the task was built from; the frames in the payloads
//! are the frames' own bytes ([`Frame::as_bytes`]). The task appends to a buffer it
//! preallocated (no allocation per tick); its shell hands the bytes to a writer thread in
//! post-processing, as it does the checkpoint, and the harness hands them to its recording.

use super::task::SensorLimits;
use gait::Preset;
use gait::reference::Strategy;
use gait::world_model::Checkpoint;
use ipc_schema::frames::{ModelFrame, MotorCommand, Odometry, ServoFeedback, Tick};
use ipc_schema::wire::Frame;
use serde::{Deserialize, Serialize};

/// The record kinds, as the log's `kind` field carries them.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// [`Start`], as JSON.
    Start = 1,
    /// `[k: u64]` and a [`ServoFeedback`] offered at tick k.
    Feedback = 2,
    /// `[k: u64]` and an [`Odometry`] offered at tick k.
    Odometry = 3,
    /// The [`Tick`] the first half of the tick ran on.
    Observe = 4,
    /// A [`ModelFrame`] offered by the learner.
    Offer = 5,
    /// The [`Tick`] and the [`MotorCommand`] its second half gave.
    Act = 6,
    /// The operator's goal, `[x: f64][y: f64]`.
    Goal = 7,
    /// The operator's strategy, as JSON.
    Strategy = 8,
}

impl Kind {
    fn from_u32(v: u32) -> Option<Self> {
        use Kind::*;
        [
            Start, Feedback, Odometry, Observe, Offer, Act, Goal, Strategy,
        ]
        .into_iter()
        .find(|k| *k as u32 == v)
    }
}

/// What an incarnation of the aic was built from.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Start {
    /// `aicgait-replay`.
    pub format: String,
    /// 1.
    pub version: u32,
    /// The preset, whole (a replay needs no preset file).
    pub preset: Preset,
    /// The controller as it started (a checkpoint: world model, state, ablation, seed).
    pub checkpoint: Checkpoint,
    /// The strategy at start.
    pub strategy: Strategy,
    /// The goal at start (odometry frame).
    pub goal: (f64, f64),
    /// The ranges and ages frames are judged by.
    pub limits: SensorLimits,
    /// A scenario's goal and strategy changes still to come: (tick, goal or strategy).
    pub aim_changes: Vec<(u64, Aim)>,
    /// The process's pid (0 in the harness).
    pub pid: u32,
}

/// A scenario's change of aim, as a replay log keeps it.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum Aim {
    /// A new goal (odometry frame).
    Goal((f64, f64)),
    /// A new strategy.
    Strategy(Strategy),
}

/// The log's format name and version.
pub const FORMAT: &str = "aicgait-replay";
/// The log's version.
pub const VERSION: u32 = 1;

/// One record, read back.
// Records are decoded one at a time and consumed at once: boxing the frames would only add an
// allocation per record.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum Input {
    /// An incarnation starts.
    Start(Box<Start>),
    /// A feedback frame offered at tick k.
    Feedback(u64, ServoFeedback),
    /// An odometry frame offered at tick k.
    Odometry(u64, Odometry),
    /// The first half of a tick.
    Observe(Tick),
    /// A model offered.
    Offer(Box<ModelFrame>),
    /// The second half of a tick, and the command it gave.
    Act(Tick, MotorCommand),
    /// The operator's goal.
    Goal((f64, f64)),
    /// The operator's strategy.
    Strategy(Strategy),
}

/// Why a replay log cannot be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LogError {
    /// The bytes end inside a record.
    #[error("record {index} is cut short at byte {offset}")]
    Truncated {
        /// The record's index.
        index: usize,
        /// Where it starts.
        offset: usize,
    },
    /// A kind this version does not know.
    #[error("record {index} has unknown kind {kind}")]
    Kind {
        /// The record's index.
        index: usize,
        /// Its kind.
        kind: u32,
    },
    /// A payload that is not what its kind says.
    #[error("record {index} ({kind:?}): {message}")]
    Payload {
        /// The record's index.
        index: usize,
        /// Its kind.
        kind: Kind,
        /// What is wrong.
        message: String,
    },
}

/// The task's side: records appended to a preallocated buffer.
#[derive(Debug, Default)]
pub struct InputLog {
    buf: Vec<u8>,
    on: bool,
}

/// Room for the records between two drains (a tick's are about 800 bytes); a model offer
/// grows it once.
const CAPACITY: usize = 1 << 16;

/// A shell hands its records over once they are this many bytes (half the room): its writer
/// thread wakes every 40 ticks or so, not every tick. What a SIGKILL loses of the log.
pub const HAND_OVER: usize = CAPACITY / 2;

impl InputLog {
    /// Starts logging with `start`.
    pub fn start(&mut self, start: &Start) {
        self.on = true;
        let json = serde_json::to_vec(start).expect("a start serialises");
        self.record(Kind::Start, &[&json]);
        // Room for the ticks to come beyond the start record (which holds a whole checkpoint).
        self.buf.reserve(CAPACITY);
    }

    /// Whether it logs.
    pub fn is_on(&self) -> bool {
        self.on
    }

    /// Appends one record made of `parts`.
    pub fn record(&mut self, kind: Kind, parts: &[&[u8]]) {
        if !self.on {
            return;
        }
        let len: usize = parts.iter().map(|p| p.len()).sum();
        self.buf.extend_from_slice(&(kind as u32).to_le_bytes());
        self.buf.extend_from_slice(&(len as u32).to_le_bytes());
        for p in parts {
            self.buf.extend_from_slice(p);
        }
    }

    /// Moves the records so far to the end of `out`.
    pub fn drain_into(&mut self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.buf);
        self.buf.clear();
    }

    /// Swaps the records so far for `spare`'s (emptied) room: a shell hands the bytes to its
    /// writer thread without copying or allocating.
    pub fn swap(&mut self, spare: &mut Vec<u8>) {
        spare.clear();
        std::mem::swap(&mut self.buf, spare);
    }

    /// Puts records that could not be handed over back in front of any made since.
    pub fn swap_back(&mut self, records: &mut Vec<u8>) {
        records.extend_from_slice(&self.buf);
        std::mem::swap(&mut self.buf, records);
    }

    /// Whether records wait to be drained.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Bytes of records waiting to be drained.
    pub fn len(&self) -> usize {
        self.buf.len()
    }
}

/// Splits `bytes` into whole records; also returns how many bytes they took (a partial record
/// at the end, a writer's unfinished one, is left for later).
pub fn split(bytes: &[u8]) -> (Vec<&[u8]>, usize) {
    let mut records = Vec::new();
    let mut at = 0;
    while bytes.len() >= at + 8 {
        let len = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().expect("4 bytes")) as usize;
        if bytes.len() < at + 8 + len {
            break;
        }
        records.push(&bytes[at..at + 8 + len]);
        at += 8 + len;
    }
    (records, at)
}

/// Reads one record (as [`split`] yields them); `index` names it in errors.
pub fn decode(record: &[u8], index: usize) -> Result<Input, LogError> {
    if record.len() < 8 {
        return Err(LogError::Truncated { index, offset: 0 });
    }
    let word = |at: usize| u32::from_le_bytes(record[at..at + 4].try_into().expect("4 bytes"));
    let (kind, len) = (word(0), word(4) as usize);
    let kind = Kind::from_u32(kind).ok_or(LogError::Kind { index, kind })?;
    let payload = record
        .get(8..8 + len)
        .ok_or(LogError::Truncated { index, offset: 0 })?;
    let bad = |message: String| LogError::Payload {
        index,
        kind,
        message,
    };
    let frame = |bytes: &[u8], name: &str| bad(format!("{} bytes are not a {name}", bytes.len()));
    let tick_of = |bytes: &[u8]| {
        bytes
            .get(..8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
            .ok_or_else(|| bad("no tick".into()))
    };
    Ok(match kind {
        Kind::Start => {
            let start: Start =
                serde_json::from_slice(payload).map_err(|e| bad(format!("start: {e}")))?;
            if start.format != FORMAT || start.version != VERSION {
                return Err(bad(format!(
                    "format {} version {}, expected {FORMAT} {VERSION}",
                    start.format, start.version
                )));
            }
            Input::Start(Box::new(start))
        }
        Kind::Feedback => Input::Feedback(
            tick_of(payload)?,
            ServoFeedback::from_bytes(&payload[8..])
                .ok_or_else(|| frame(&payload[8..], "ServoFeedback"))?,
        ),
        Kind::Odometry => Input::Odometry(
            tick_of(payload)?,
            Odometry::from_bytes(&payload[8..]).ok_or_else(|| frame(&payload[8..], "Odometry"))?,
        ),
        Kind::Observe => {
            Input::Observe(Tick::from_bytes(payload).ok_or_else(|| frame(payload, "Tick"))?)
        }
        Kind::Offer => {
            if payload.len() != size_of::<ModelFrame>() {
                return Err(frame(payload, "ModelFrame"));
            }
            let mut m = ModelFrame::boxed_zero();
            // Copied field by field through the byte view: the frame is too large to move
            // through the stack.
            let view = ModelFrame::from_bytes_into(payload, &mut m);
            debug_assert!(view);
            Input::Offer(m)
        }
        Kind::Act => {
            let t = size_of::<Tick>();
            let tick = payload
                .get(..t)
                .and_then(Tick::from_bytes)
                .ok_or_else(|| frame(payload, "Tick and MotorCommand"))?;
            let command = MotorCommand::from_bytes(&payload[t..])
                .ok_or_else(|| frame(payload, "Tick and MotorCommand"))?;
            Input::Act(tick, command)
        }
        Kind::Goal => {
            if payload.len() != 16 {
                return Err(bad(format!("{} bytes, expected 16", payload.len())));
            }
            let f = |at: usize| f64::from_le_bytes(payload[at..at + 8].try_into().expect("8"));
            Input::Goal((f(0), f(8)))
        }
        Kind::Strategy => Input::Strategy(
            serde_json::from_slice(payload).map_err(|e| bad(format!("strategy: {e}")))?,
        ),
    })
}
