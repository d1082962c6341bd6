//! The clock's rules: the tick frame, lockstep readiness, the realtime grid.

use ipc_schema::Process;
use ipc_schema::frames::{Tick, TickDone};

/// Δt: one tick, in ns.
pub const DT_NS: u64 = 10_000_000;

/// The frame of tick `k` in a gait period of `period_ticks`, after `skipped` missed ticks.
pub fn tick_at(k: u64, period_ticks: u32, skipped: u32) -> Tick {
    Tick {
        k,
        t_ns: k * DT_NS,
        p: ((k + 1) % u64::from(period_ticks)) as u32,
        skipped,
        publish_ns: 0,
    }
}

/// The in-process harness's clock: k advances by one per call.
///
/// ```
/// use services::process::clock::Clock;
/// let mut clock = Clock::new(124, 125);
/// let t = clock.tick();
/// assert_eq!((t.k, t.p), (124, 0)); // a period starts at p = 0
/// assert_eq!(clock.tick().k, 125);
/// ```
#[derive(Clone, Debug)]
pub struct Clock {
    next: u64,
    period_ticks: u32,
}

impl Clock {
    /// Starting at tick `first` (0 for a fresh run; a checkpoint's next tick to continue).
    pub fn new(first: u64, period_ticks: u32) -> Self {
        Clock {
            next: first,
            period_ticks,
        }
    }

    /// The next tick.
    pub fn tick(&mut self) -> Tick {
        let t = tick_at(self.next, self.period_ticks, 0);
        self.next += 1;
        t
    }
}

/// Lockstep: which tick the HAL and the pose reader are each ready for (from their
/// `tick_done`), and so which tick may start. A recording stack's first tick also waits for
/// the recorder to have opened its streams: a recorder that connects late misses the start of
/// each stream, and frames before a stream's first have no gap to count them as dropped (seen
/// in CI: the first 351 ticks of the loop's streams, at the lockstep's 1000 ticks a second).
///
/// ```
/// use ipc_schema::{Process, frames::TickDone};
/// use services::process::clock::Readiness;
/// let mut r = Readiness::default();
/// let done = |k, p: Process| TickDone { k, source: p as u32, ..TickDone::default() };
/// r.done(&done(7, Process::Hal));
/// assert_eq!((r.start_next(), r.missing()), (None, Process::Pose));
/// r.done(&done(7, Process::Pose));
/// assert_eq!(r.start_next(), Some(7));
/// assert_eq!(r.start_next(), None, "each tick starts once");
///
/// // Recording: tick 0 waits for the recorder; a restarted clock (tick 7) does not.
/// let mut r = Readiness::recording();
/// r.done(&done(0, Process::Hal));
/// r.done(&done(0, Process::Pose));
/// assert_eq!((r.start_next(), r.missing()), (None, Process::Recorder));
/// r.done(&done(0, Process::Recorder));
/// assert_eq!(r.start_next(), Some(0));
/// ```
#[derive(Clone, Debug, Default)]
pub struct Readiness {
    hal: Option<u64>,
    pose: Option<u64>,
    started: Option<u64>,
    /// Recording: whether the recorder has opened its streams (None: the stack does not record).
    recorder: Option<bool>,
}

impl Readiness {
    /// A recording stack's: the first tick waits for the recorder too.
    pub fn recording() -> Self {
        Readiness {
            recorder: Some(false),
            ..Readiness::default()
        }
    }

    /// A peer finished its part: it is ready for tick `d.k`. Frames of other sources are
    /// ignored; an older one never moves a peer back.
    pub fn done(&mut self, d: &TickDone) {
        let slot = match Process::from_index(d.source) {
            Some(Process::Hal) => &mut self.hal,
            Some(Process::Pose) => &mut self.pose,
            Some(Process::Recorder) => {
                self.recorder = self.recorder.map(|_| true);
                return;
            }
            _ => return,
        };
        *slot = Some(slot.map_or(d.k, |r| r.max(d.k)));
    }

    /// Both peers have reported at least once (and the recorder, before the run's first tick).
    pub fn both_up(&self) -> bool {
        self.hal.is_some() && self.pose.is_some() && !self.first_tick_waits()
    }

    /// The run's first tick is next, and the recorder has not opened its streams yet.
    fn first_tick_waits(&self) -> bool {
        self.recorder == Some(false) && (self.hal == Some(0) || self.pose == Some(0))
    }

    /// The tick both are ready for, if it has not started yet (it counts as started now). A
    /// restarted clock continues after the last tick both finished.
    pub fn start_next(&mut self) -> Option<u64> {
        let ready = self.hal?.min(self.pose?);
        if self.started.is_some_and(|s| ready <= s) || self.first_tick_waits() {
            return None;
        }
        self.started = Some(ready);
        Some(ready)
    }

    /// Whom the next tick waits for.
    pub fn missing(&self) -> Process {
        match (self.hal, self.pose) {
            (None, _) => Process::Hal,
            (_, None) => Process::Pose,
            _ if self.first_tick_waits() => Process::Recorder,
            (Some(h), Some(p)) if h <= p => Process::Hal,
            _ => Process::Pose,
        }
    }
}

/// Realtime: tick k is due at t0 + k·Δt. After an overrun the due tick is sent and the ticks
/// in between are counted as skipped.
///
/// ```
/// use services::process::clock::{RealtimeGrid, DT_NS};
/// let mut grid = RealtimeGrid::new(1_000, 1_000); // t0 = 1 µs, now = t0
/// assert_eq!(grid.deadline(), 1_000);
/// assert_eq!(grid.on_due(1_000 + 5), (0, 0));
/// // 3.5 ticks late: ticks 1 and 2 are skipped, tick 3 is sent.
/// assert_eq!(grid.on_due(1_000 + 3 * DT_NS + DT_NS / 2), (3, 2));
/// assert_eq!(grid.deadline(), 1_000 + 4 * DT_NS);
/// ```
#[derive(Clone, Debug)]
pub struct RealtimeGrid {
    t0: u64,
    next: u64,
}

impl RealtimeGrid {
    /// The grid of origin `t0` (kept across restarts), starting at the tick due at `now`.
    pub fn new(t0: u64, now: u64) -> Self {
        RealtimeGrid {
            t0,
            next: now.saturating_sub(t0) / DT_NS,
        }
    }

    /// When the next tick is due (CLOCK_MONOTONIC ns).
    pub fn deadline(&self) -> u64 {
        self.t0 + self.next * DT_NS
    }

    /// When tick `k` was due.
    pub fn due_at(&self, k: u64) -> u64 {
        self.t0 + k * DT_NS
    }

    /// Woken at `now` (never before the deadline, but maybe long after): the tick to send and
    /// how many were skipped.
    pub fn on_due(&mut self, now: u64) -> (u64, u64) {
        let due = now.saturating_sub(self.t0) / DT_NS;
        let skipped = due.saturating_sub(self.next);
        let k = due.max(self.next);
        self.next = k + 1;
        (k, skipped)
    }
}
