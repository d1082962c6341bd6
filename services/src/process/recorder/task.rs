//! The recorder's rules: which file comes next, where each tailed file was read to, and how
//! many frames of each stream it missed.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Where the recorder is: what a restarted recorder goes on from. Written as the last message
/// of each chunk (`/recorder/state`), so it says exactly what the file holds: a SIGKILL loses
/// the open chunk and the state that counted it together.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct RecorderState {
    /// The number of the file being written (the next start writes the one after).
    pub file: u32,
    /// Bytes of each tailed file (replay logs, process logs) already in a recording.
    pub offsets: BTreeMap<String, u64>,
    /// Records of each replay log already in a recording (the next one's index).
    #[serde(default)]
    pub records: BTreeMap<String, u32>,
    /// Per stream, the last sequence number seen (a tick, or a frame counter).
    pub gaps: Gaps,
}

impl RecorderState {
    /// The state after a (re)start: the next file.
    pub fn restarted(mut self) -> Self {
        self.file += 1;
        self
    }
}

/// Frames of a stream the recorder never saw, from the gaps in their sequence numbers. The
/// clock's skipped ticks (realtime overruns) are not drops: no frame was ever sent for them.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Gaps {
    /// Per stream, the last sequence number.
    pub last: BTreeMap<String, u64>,
    /// Per stream, frames missed.
    pub dropped: BTreeMap<String, u64>,
    /// Ticks the clock skipped so far.
    pub skipped: u64,
    /// Per stream, the clock's skipped count when it was last seen.
    pub skipped_at: BTreeMap<String, u64>,
}

impl Gaps {
    /// Frame `seq` of `stream` arrived; returns how many were missed before it. A number that
    /// does not go forward (a restarted sender repeating its last period) misses nothing.
    ///
    /// ```
    /// use services::process::recorder::Gaps;
    /// let mut g = Gaps::default();
    /// assert_eq!(g.seen("odometry", 10), 0);
    /// assert_eq!(g.seen("odometry", 11), 0);
    /// assert_eq!(g.seen("odometry", 15), 3);
    /// assert_eq!(g.seen("odometry", 12), 0, "repeated after a restart");
    /// g.clock_skipped(2);
    /// assert_eq!(g.seen("odometry", 18), 0, "16 and 17 were skipped by the clock");
    /// assert_eq!(g.dropped["odometry"], 3);
    /// ```
    pub fn seen(&mut self, stream: &str, seq: u64) -> u64 {
        let skipped = self.skipped;
        let since = self
            .skipped_at
            .insert(stream.into(), skipped)
            .unwrap_or(skipped);
        let missed = match self.last.get(stream) {
            Some(&last) if seq > last + 1 => (seq - last - 1).saturating_sub(skipped - since),
            _ => 0,
        };
        if self.last.get(stream).is_none_or(|&last| seq > last) {
            self.last.insert(stream.into(), seq);
        }
        if missed > 0 {
            *self.dropped.entry(stream.into()).or_default() += missed;
        }
        missed
    }

    /// The clock skipped `ticks` more ticks.
    pub fn clock_skipped(&mut self, ticks: u64) {
        self.skipped += ticks;
    }
}
