//! The clock's shell: `tick_done` frames in, ticks out; in realtime, its origin t0 in the state
//! directory (`clock.json`, so a restarted clock keeps the same grid) and its lateness report.
//!
//! The clock also keeps the fault book: a tool's request taken before tick k is stamped to act
//! from tick k + 1, and the table goes out before tick k, so every process that applies a fault
//! has the table before any frame of the tick it starts at (docs/DESIGN.md §2, "Faults").

use super::lateness::Lateness;
use super::task::{Readiness, RealtimeGrid, tick_at};
use crate::faults::FaultBook;
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, StopReason, Wait};
use crate::stack::bus::{Bus, BusError, Inbox, Outbox};
use crate::stack::config::{ClockMode, StackConfig};
use crate::stack::state_dir::StateDir;
use ipc_schema::Process;
use ipc_schema::faults::{FaultRequest, FaultTable};
use ipc_schema::frames::{Tick, TickDone};
use std::path::PathBuf;

/// The `clock` process.
pub struct ClockShell {
    mode: ClockMode,
    period_ticks: u32,
    until_tick: Option<u64>,
    state_dir: PathBuf,
    ticks: Outbox<Tick>,
    done: Inbox<TickDone>,
    ready: Readiness,
    /// Realtime, once both peers are up.
    grid: Option<RealtimeGrid>,
    lateness: Lateness,
    /// The last overrun, to be logged off the tick's path: (tick, skipped, ms late).
    overrun: Option<(u64, u64, f64)>,
    book: FaultBook,
    requests: Inbox<FaultRequest>,
    faults_out: Outbox<FaultTable>,
    /// Legs and joints of the robot, to check a requested fault against.
    robot_size: (usize, usize),
    /// The book's revision last written to the state directory.
    saved_revision: u64,
    /// Requests refused since the last postprocess, to be logged off the tick's path.
    refused: Vec<String>,
}

/// Whom a `tick_done` wakes: the clock in lockstep (it waits for both), nobody in realtime (it
/// sleeps to deadlines).
pub fn lockstep_clock(cfg: &StackConfig) -> &'static [Process] {
    match cfg.clock {
        ClockMode::Lockstep => &[Process::Clock],
        ClockMode::Realtime => &[],
    }
}

/// The newest tick in `ticks` after `after` (all of them with None), draining the inbox: a
/// reader that fell behind in realtime skips to it (the clock counts the skipped ticks).
pub fn newest_tick(ticks: &Inbox<Tick>, after: Option<u64>) -> Result<Option<Tick>, BusError> {
    let mut newest = None;
    while let Some(t) = ticks.try_recv()? {
        if after.is_none_or(|a| t.k > a) {
            newest = Some(t);
        }
    }
    Ok(newest)
}

impl ClockShell {
    /// Ports and the preset's period.
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let (robot, _) = hal::robot::RobotFile::open(&cfg.robot)?;
        let robot_size = (robot.legs.len(), robot.joint_count());
        let book = match FaultBook::load(&cfg.state().faults(), robot_size.0, robot_size.1) {
            Ok(book) => book,
            Err(e) => {
                let path = cfg.state().faults();
                let aside = path.with_extension("json.refused");
                let _ = std::fs::rename(&path, &aside);
                eprintln!(
                    "clock: {e}; set aside as {}, starting without faults",
                    aside.display()
                );
                FaultBook::default()
            }
        };
        Ok(ClockShell {
            mode: cfg.clock,
            period_ticks: cfg.preset()?.period_ticks(),
            until_tick: cfg.until_tick,
            state_dir: cfg.state_dir.clone(),
            // On a robot the pose reader polls its source at each tick.
            ticks: bus.outbox(if cfg.hardware {
                &[Process::Aic, Process::Hal, Process::Pose]
            } else {
                &[Process::Aic, Process::Hal]
            })?,
            done: bus.inbox()?,
            ready: if cfg.record.is_some() {
                Readiness::recording()
            } else {
                Readiness::default()
            },
            grid: None,
            lateness: Lateness::default(),
            overrun: None,
            saved_revision: book.table().revision,
            book,
            requests: bus.inbox()?,
            // A change wakes the processes that apply faults (rare: an operator's drill).
            faults_out: bus.outbox(&[Process::Hal, Process::Pose, Process::Sim])?,
            robot_size,
            refused: Vec::with_capacity(16),
        })
    }

    /// Tools' fault requests, stamped to act from tick `k + 1`; the table goes out (before
    /// tick k) if it changed.
    fn take_fault_requests(&mut self, k: u64) -> Result<(), ProcessError> {
        let revision = self.book.table().revision;
        let (legs, joints) = self.robot_size;
        while let Some(r) = self.requests.try_recv()? {
            if let Err(e) = self.book.request(&r, k + 1, legs, joints)
                && self.refused.len() < self.refused.capacity()
            {
                self.refused.push(e.to_string());
            }
        }
        if self.book.table().revision != revision {
            self.faults_out.send(self.book.table())?;
        }
        Ok(())
    }

    fn take_done(&mut self) -> Result<(), ProcessError> {
        while let Some(d) = self.done.try_recv()? {
            self.ready.done(&d);
        }
        Ok(())
    }

    /// Sends tick `k`, unless it is the end.
    fn send(&mut self, k: u64, skipped: u64) -> Result<Flow, ProcessError> {
        if self.until_tick.is_some_and(|end| k >= end) {
            return Ok(Flow::Stop);
        }
        self.take_fault_requests(k)?;
        let skipped = skipped.min(u64::from(u32::MAX)) as u32;
        self.ticks.send(&tick_at(k, self.period_ticks, skipped))?;
        Ok(Flow::Continue)
    }

    fn lockstep(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        self.take_done()?;
        let Some(k) = self.ready.start_next() else {
            return Ok(Flow::Continue);
        };
        let t0 = monotonic_ns();
        let flow = self.send(k, 0)?;
        cx.handled(k, monotonic_ns() - t0);
        Ok(flow)
    }

    fn realtime_due(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        let Some(grid) = &mut self.grid else {
            return Ok(Flow::Continue);
        };
        let next_due = grid.deadline();
        let (k, skipped) = grid.on_due(monotonic_ns());
        let due_at = grid.due_at(k);
        if skipped > 0 {
            cx.health.missed(skipped);
            self.overrun = Some((k, skipped, (monotonic_ns() - next_due) as f64 / 1e6));
        }
        let flow = self.send(k, skipped)?;
        let late = monotonic_ns().saturating_sub(due_at);
        self.lateness.add(late, skipped);
        cx.handled(k, late);
        Ok(flow)
    }

    /// Realtime: once both peers are up, the grid from the origin that survives restarts.
    fn realtime_start(&mut self) -> Result<(), ProcessError> {
        self.take_done()?;
        if self.grid.is_none() && self.ready.both_up() {
            let now = monotonic_ns();
            self.grid = Some(RealtimeGrid::new(self.origin(now)?, now));
        }
        Ok(())
    }

    /// t0 from `clock.json`, or `now` (written there).
    fn origin(&self, now: u64) -> Result<u64, ProcessError> {
        let path = StateDir::at(&self.state_dir).clock();
        if let Ok(text) = std::fs::read_to_string(&path)
            && let Ok(t0) = text.trim().parse::<u64>()
            && t0 <= now
        {
            return Ok(t0);
        }
        crate::atomic::write(&path, now.to_string().as_bytes())
            .map_err(|source| ProcessError::StateFile { path, source })?;
        Ok(now)
    }
}

impl Lifecycle for ClockShell {
    const IDENTITY: crate::process::Identity = crate::process::Identity::Stack(Process::Clock);

    fn start(&mut self, _cx: &mut Context) -> Result<Flow, ProcessError> {
        // The table in force, for processes that (re)start before the next change.
        self.faults_out.send(self.book.table())?;
        Ok(Flow::Continue)
    }

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match (event, self.mode) {
            (Event::Wake, ClockMode::Lockstep) => self.lockstep(cx),
            (Event::Wake | Event::Interval, ClockMode::Realtime) => {
                self.realtime_start()?;
                Ok(Flow::Continue)
            }
            (Event::Due, ClockMode::Realtime) => self.realtime_due(cx),
            _ => Ok(Flow::Continue),
        }
    }

    fn wait(&self) -> Wait {
        match (&self.grid, self.mode) {
            (Some(grid), ClockMode::Realtime) => Wait::Until(grid.deadline()),
            (None, ClockMode::Realtime) => Wait::Frames,
            (_, ClockMode::Lockstep) => Wait::For(self.ready.missing()),
        }
    }

    fn postprocess(&mut self, _cx: &mut Context) -> Result<(), ProcessError> {
        // One line per overrun: a host stall shows as one episode, however long.
        if let Some((k, skipped, ms)) = self.overrun.take() {
            eprintln!("clock: tick {k}: {skipped} tick(s) skipped, {ms:.1} ms late");
        }
        for why in self.refused.drain(..) {
            eprintln!("clock: fault refused: {why}");
        }
        let revision = self.book.table().revision;
        if revision != self.saved_revision {
            match self.book.save(&StateDir::at(&self.state_dir).faults()) {
                Ok(()) => self.saved_revision = revision,
                Err(e) => eprintln!("clock: cannot keep the faults in the state directory: {e}"),
            }
        }
        Ok(())
    }

    fn refresh(&self) {
        self.ticks.refresh();
        self.faults_out.refresh();
    }

    fn stop(&mut self, _cx: &mut Context, _why: StopReason) -> Result<(), ProcessError> {
        if self.mode == ClockMode::Realtime {
            let path = StateDir::at(&self.state_dir).clock_report();
            let report = serde_json::to_vec_pretty(&self.lateness.report()).expect("serialises");
            let _ = crate::atomic::write(&path, &report);
        }
        Ok(())
    }
}
