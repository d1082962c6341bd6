//! The lifecycle every process of the stack implements (copper-rs's task lifecycle, dora's
//! `Event` dispatch): constructed with its ports (new), [`Lifecycle::start`] once,
//! [`Lifecycle::on`] for each event, [`Lifecycle::postprocess`] after the events of one wake-up,
//! and [`Lifecycle::stop`] once. The [`runner`](super::runner) owns the loop; a shell never waits
//! or sleeps itself, it says what it waits for ([`Lifecycle::wait`]).

use super::error::ProcessError;
use super::runner::Context;
use ipc_schema::Process;
use ipc_schema::supervision::Control;

/// What a shell is told.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// Frames may have arrived: the process's wake-up event fired (spurious wakes are harmless:
    /// a shell looks at its inboxes and finds nothing).
    Wake,
    /// An operator's command from `aicgait/control` (processes with [`Lifecycle::CONTROLS`]).
    Control(Control),
    /// The time the shell asked for ([`Wait::Until`]) has come.
    Due,
    /// Housekeeping, every [`super::runner::HOUSEKEEPING`]: a peer's liveness, a retry.
    Interval,
    /// The peer the shell waits for ([`Wait::For`]) has not answered within the stack's
    /// patience; sent once per wait, after the heartbeat says so.
    Overdue(Process),
}

/// What a shell waits for between events.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// A frame that this peer owes: named in the heartbeat once the patience has passed.
    For(Process),
    /// Frames from anyone, owed by nobody in particular.
    Frames,
    /// An absolute CLOCK_MONOTONIC time in ns (the realtime clock's deadline).
    Until(u64),
}

/// Whether the process goes on after an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Wait for the next event.
    Continue,
    /// Stop: the runner calls [`Lifecycle::stop`] and the process ends with status 0.
    Stop,
}

/// Why a process stops.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT or SIGTERM (the supervisor, systemd, Ctrl-C).
    Signal,
    /// The process that started it died: nobody supervises this process any more.
    Orphaned,
    /// The shell itself asked to stop (the clock at `until_tick`).
    Finished,
}

/// Who a process is: one of the stack's own, or one of yours (a logger, a bridge to another
/// system) that joins a running stack's domain under a name of its own. A process of yours
/// publishes a heartbeat no tool lists, and nobody wakes it: it looks at its inboxes at each
/// housekeeping ([`Event::Interval`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Identity {
    /// One of the stack's processes.
    Stack(Process),
    /// A process of yours, by its node's name.
    Own(&'static str),
}

impl Identity {
    /// Its node's and its wake-up event's name.
    pub fn name(self) -> &'static str {
        match self {
            Identity::Stack(p) => p.name(),
            Identity::Own(name) => name,
        }
    }

    /// The stack's process it is, if it is one.
    pub fn process(self) -> Option<Process> {
        match self {
            Identity::Stack(p) => Some(p),
            Identity::Own(_) => None,
        }
    }
}

/// One process of the stack, as the runner drives it.
pub trait Lifecycle: Sized {
    /// Which process this is: its node, its wake-up event and its heartbeat.
    const IDENTITY: Identity;
    /// Whether it reads operators' commands (`aicgait/control`).
    const CONTROLS: bool = false;

    /// Before the first event: the first frames of a process that publishes at power-up.
    fn start(&mut self, _cx: &mut Context) -> Result<Flow, ProcessError> {
        Ok(Flow::Continue)
    }

    /// Handles one event; everything on the tick's path happens here.
    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError>;

    /// What it waits for now (asked before every wait).
    fn wait(&self) -> Wait;

    /// After the events of one wake-up: best-effort work (status frames, log lines).
    fn postprocess(&mut self, _cx: &mut Context) -> Result<(), ProcessError> {
        Ok(())
    }

    /// Connects subscribers that appeared since (a restarted peer) to every outbox, so that
    /// a publisher that is idle still hands them its history.
    fn refresh(&self);

    /// What it does now, for systemd's `STATUS=` line (a stage, an increment); the runner
    /// adds the tick, the tick rate and whom it waits for.
    fn describe(&self) -> String {
        String::new()
    }

    /// Once, at the end: what must be left behind (a last checkpoint, a report).
    fn stop(&mut self, _cx: &mut Context, _why: StopReason) -> Result<(), ProcessError> {
        Ok(())
    }
}
