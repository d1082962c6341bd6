//! Fault drills (`gaitctl fault`, scenarios): the table of faults every process that applies
//! one reads, and the requests that change it. The clock owns the table: it stamps each
//! request with the tick it takes effect at, so every process starts and ends a fault at the
//! same tick, and lockstep drills are deterministic.

use iceoryx2::prelude::ZeroCopySend;

/// Faults the table holds, active and recently ended together.
pub const FAULTS_MAX: usize = 16;

/// A fault without an end (until cleared).
pub const OPEN_END: u64 = u64::MAX;

/// What a [`FaultEntry`] does, and which process applies it.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// HAL: a leg held at its standing pose (`mode` 0) or limp, torque off (`mode` 1);
    /// `target` is the leg.
    Paralyse = 1,
    /// Pose reader: the stream delivers nothing.
    PoseDropout = 2,
    /// Pose reader: Gaussian noise, `args[0]` m/s on the velocity, `args[1]` rad/s on the
    /// angular velocity.
    PoseNoise = 3,
    /// Pose reader: a constant offset, `args[0..3]` m/s, `args[3..6]` rad/s (camera axes).
    PoseBias = 4,
    /// Pose reader: the stream `target` ticks late.
    PoseLatency = 5,
    /// HAL: feedback `target` ticks late.
    FeedbackLatency = 6,
    /// Simulator: joint `target` gives at most `args[0]` N·m.
    TorqueLimit = 7,
    /// Simulator: the body turned about the vertical by `args[0]` rad, once, at the start.
    Turn = 8,
    /// Simulator: the body moved by `args[0]`, `args[1]` m (world x, y), once, at the start.
    Push = 9,
}

impl FaultKind {
    /// The kind a frame's number stands for.
    pub fn from_u32(k: u32) -> Option<Self> {
        use FaultKind::*;
        [
            Paralyse,
            PoseDropout,
            PoseNoise,
            PoseBias,
            PoseLatency,
            FeedbackLatency,
            TorqueLimit,
            Turn,
            Push,
        ]
        .into_iter()
        .find(|f| *f as u32 == k)
    }
}

/// Who set a fault.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultSource {
    /// `gaitctl fault`.
    Cli = 0,
    /// A scenario file.
    Scenario = 1,
}

/// One fault and its window of ticks, [start_tick, end_tick).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_FaultEntry_v5")]
pub struct FaultEntry {
    /// Its id, from 1 (0: an empty slot).
    pub id: u32,
    /// A [`FaultKind`].
    pub kind: u32,
    /// The leg, joint or tick count the kind names (see [`FaultKind`]).
    pub target: u32,
    /// Paralyse: 0 hold, 1 limp.
    pub mode: u32,
    /// The first tick it acts at.
    pub start_tick: u64,
    /// The first tick it no longer acts at ([`OPEN_END`]: until cleared).
    pub end_tick: u64,
    /// A [`FaultSource`].
    pub source: u32,
    /// Padding.
    pub _pad: u32,
    /// The request that set it ([`FaultRequest::nonce`]).
    pub nonce: u64,
    /// The kind's numbers (see [`FaultKind`]).
    pub args: [f64; 6],
}

impl FaultEntry {
    /// Whether it acts at tick `k`.
    pub fn active_at(&self, k: u64) -> bool {
        self.id != 0 && self.start_tick <= k && k < self.end_tick
    }
}

/// The clock's table of faults, published (with history) whenever it changes, before the tick
/// the change takes effect at.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("aicgait_FaultTable_v5")]
pub struct FaultTable {
    /// Bumped on every change.
    pub revision: u64,
    /// The nonce of the last request refused (table full, bad fault); 0: none.
    pub refused_nonce: u64,
    /// The id the next fault gets.
    pub next_id: u32,
    /// Entries in use, from the front.
    pub count: u32,
    /// Active and recently ended faults, oldest first.
    pub entries: [FaultEntry; FAULTS_MAX],

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

impl Default for FaultTable {
    fn default() -> Self {
        FaultTable {
            revision: 0,
            refused_nonce: 0,
            next_id: 1,
            count: 0,
            entries: [FaultEntry::default(); FAULTS_MAX],
            publish_ns: 0,
        }
    }
}

impl FaultTable {
    /// The entries in use (a bad `count` is cut to the table's size).
    pub fn entries(&self) -> &[FaultEntry] {
        &self.entries[..(self.count as usize).min(FAULTS_MAX)]
    }

    /// The faults acting at tick `k`.
    pub fn active(&self, k: u64) -> impl Iterator<Item = &FaultEntry> {
        self.entries().iter().filter(move |e| e.active_at(k))
    }
}

/// What a [`FaultRequest`] asks.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultOp {
    /// Add [`FaultRequest::fault`] from the next tick for `duration_ticks`.
    Add = 1,
    /// End fault [`FaultRequest::id`] at the next tick.
    Clear = 2,
    /// End every fault at the next tick.
    ClearAll = 3,
}

impl FaultOp {
    /// The op a frame's number stands for.
    pub fn from_u32(k: u32) -> Option<Self> {
        Some(match k {
            1 => FaultOp::Add,
            2 => FaultOp::Clear,
            3 => FaultOp::ClearAll,
            _ => return None,
        })
    }
}

/// A tool's request to the clock.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_FaultRequest_v5")]
pub struct FaultRequest {
    /// A [`FaultOp`].
    pub op: u32,
    /// Clear: the fault's id.
    pub id: u32,
    /// Names the request: the table shows it in the entry it made (or as refused).
    pub nonce: u64,
    /// Add: how long, ticks ([`OPEN_END`]: until cleared).
    pub duration_ticks: u64,
    /// Add: the fault (its id and ticks are the clock's to set).
    pub fault: FaultEntry,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

const _: () = assert!(std::mem::size_of::<FaultEntry>() == 16 + 16 + 8 + 8 + 48);
const _: () = assert!(std::mem::size_of::<FaultTable>() == 24 + FAULTS_MAX * 96 + 8);
const _: () = assert!(std::mem::size_of::<FaultRequest>() == 24 + 96 + 8);
