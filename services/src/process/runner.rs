//! The one loop of every process: it owns the stop flag, the operators' controls, the wait, the
//! housekeeping, the patience and the heartbeat, and hands the shell one [`Event`] at a time.
//!
//! The wait is iceoryx2's WaitSet with the process's wake-up listener attached once; each pass
//! waits once (one `epoll_wait`), drains the listener without blocking, and re-arms nothing. The
//! realtime clock's deadlines ([`Wait::Until`]) are absolute `clock_nanosleep`s instead: the
//! WaitSet's timers were measured ~0.6 ms late (shared/notes/iceoryx2.md).
//!
//! A process whose parent died (a SIGKILLed `gaitctl up`) stops: nothing supervises it any
//! more, and a stack nobody can stop must not go on walking.

use super::error::ProcessError;
use super::health::{Health, monotonic_ns};
use super::lifecycle::{Event, Flow, Identity, Lifecycle, StopReason, Wait};
use super::notify::Notifier;
use crate::stack::bus::{Bus, Inbox, Wake};
use crate::stack::config::StackConfig;
use iceoryx2::prelude::*;
use ipc_schema::Process;
use ipc_schema::supervision::Control;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How often the shell gets [`Event::Interval`] and the heartbeat is considered: at the first
/// wake-up this long after the last, or after twice this long with no wake-up at all (a
/// process whose frames flow never wakes for housekeeping alone).
pub const HOUSEKEEPING: Duration = Duration::from_millis(20);

/// Housekeeping passes between two checks that the supervisor still lives.
const PARENT_CHECK_EVERY: u32 = 5;

static STOP: AtomicBool = AtomicBool::new(false);

/// Installs the SIGINT/SIGTERM handler (once per process); [`stopping`] turns true on either.
pub fn install_stop_handler() {
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
}

/// Whether SIGINT or SIGTERM arrived.
pub fn stopping() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// What the runner lends a shell in every call: its heartbeat and the stack's patience.
pub struct Context {
    /// The heartbeat (counters, latencies, state, whom it waits for).
    pub health: Health,
    /// Whether it serves: a unit of work handled, or the shell said so ([`Context::serving`]).
    serving: bool,
    /// Units of work handled and peers answered: a spinning wait stops when it moves.
    progress: u64,
    patience: Duration,
    /// The peer waited for, since when, and whether it was reported overdue.
    waiting: Option<(Process, Instant, bool)>,
}

impl Context {
    /// A context for the process `who` in `bus`'s domain, with the stack's patience.
    pub fn new(bus: &Bus, who: Identity, patience: Duration) -> Result<Self, ProcessError> {
        Ok(Context {
            health: Health::new(bus, who.process(), who.name())?,
            serving: false,
            progress: 0,
            patience,
            waiting: None,
        })
    }

    /// One unit of work done (a tick, a sample): counted with its latency, and whatever the
    /// process waited for has answered.
    pub fn handled(&mut self, k: u64, latency_ns: u64) {
        self.health.handled(k, latency_ns);
        self.serving = true;
        self.answered();
    }

    /// It serves though no unit of work came yet (a learner with nothing to fit): systemd may
    /// be told `READY=1`.
    pub fn serving(&mut self) {
        self.serving = true;
    }

    /// The awaited peer answered: its patience starts again at the next wait.
    pub fn answered(&mut self) {
        self.progress += 1;
        self.waiting = None;
        self.health.waiting_for(None);
    }

    /// Starts the patience for `wait` if it waits for a new peer (the same peer: it goes on).
    fn begin(&mut self, wait: Wait) {
        match (wait, &self.waiting) {
            (Wait::For(peer), Some((p, _, _))) if *p == peer => {}
            (Wait::For(peer), _) => self.waiting = Some((peer, Instant::now(), false)),
            _ => {}
        }
    }

    /// Since when it waits for the peer it waits for, if any.
    fn waiting_since(&self) -> Option<Instant> {
        self.waiting.map(|(_, since, _)| since)
    }

    /// The peer waited for that has just become overdue (once per wait), said in the heartbeat.
    fn overdue(&mut self, wait: Wait) -> Option<Process> {
        self.begin(wait);
        let (peer, since, reported) = self.waiting.as_mut()?;
        if *reported || since.elapsed() <= self.patience || wait != Wait::For(*peer) {
            return None;
        }
        *reported = true;
        let peer = *peer;
        self.health.waiting_for(Some(peer));
        Some(peer)
    }
}

/// Runs the process `S` (built by `new` from the stack's configuration and its bus) until it is
/// stopped. Creates the node, the context and the WaitSet; then start, events, stop.
pub fn run<S: Lifecycle>(
    cfg: &StackConfig,
    new: impl FnOnce(&StackConfig, &Bus) -> Result<S, ProcessError>,
) -> Result<(), ProcessError> {
    if let Some(p) = S::IDENTITY.process() {
        super::sched::apply(cfg, p);
    }
    let bus = Bus::open_named(&cfg.domain()?, S::IDENTITY.name())?;
    let mut cx = Context::new(&bus, S::IDENTITY, Duration::from_millis(cfg.patience_ms))?;
    let wake = bus.wake(S::IDENTITY.name())?;
    let controls = S::CONTROLS.then(|| bus.inbox::<Control>()).transpose()?;
    let parent = expected_parent();
    let mut shell = new(cfg, &bus)?;
    let waitset = WaitSetBuilder::new()
        // ctrlc owns SIGINT/SIGTERM (shared/notes/iceoryx2.md, "Signals").
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ProcessError::WaitSet)?;
    let _attached = waitset
        .attach_notification(wake.listener())
        .map_err(ProcessError::Attach)?;
    let mut notifier = Notifier::from_env();
    let spin_for = match cfg.wait {
        crate::stack::config::WaitPolicy::Spin(us) => Some(Duration::from_micros(us.into())),
        crate::stack::config::WaitPolicy::Event => None,
    };
    let mut flow = shell.start(&mut cx)?;
    let mut event = Event::Wake; // look at the inboxes once before the first wait
    let mut last_housekeeping = Instant::now();
    let mut passes: u32 = 0;
    let why = loop {
        if stopping() {
            break StopReason::Signal;
        }
        if flow == Flow::Stop {
            break StopReason::Finished;
        }
        notifier.pass();
        flow = dispatch(&mut shell, &mut cx, controls.as_ref(), event)?;
        if cx.serving && !notifier.is_ready() {
            notifier.ready(&status_line(&shell, &cx));
        }
        if flow == Flow::Continue && last_housekeeping.elapsed() >= HOUSEKEEPING {
            last_housekeeping = Instant::now();
            passes = passes.wrapping_add(1);
            if passes.is_multiple_of(PARENT_CHECK_EVERY) && parent_pid() != parent {
                eprintln!(
                    "{}: the process that started it (pid {parent}) is gone: stopping",
                    S::IDENTITY.name()
                );
                break StopReason::Orphaned;
            }
            flow = housekeep(&mut shell, &mut cx, &mut notifier)?;
        }
        shell.postprocess(&mut cx)?;
        if flow == Flow::Stop {
            continue;
        }
        let wait = shell.wait();
        cx.begin(wait);
        if let Some(f) = spin(&mut shell, &mut cx, spin_for, wait)? {
            (flow, event) = (f, Event::Wake);
            continue;
        }
        event = block(
            &waitset,
            &wake,
            wait,
            next_housekeeping(&cx, last_housekeeping),
        )?;
    };
    notifier.stopping();
    shell.stop(&mut cx, why)?;
    cx.health.publish();
    linger_for_the_recorder(cfg, S::IDENTITY.process());
    Ok(())
}

/// Once per [`HOUSEKEEPING`]: the shell's refresh and interval, a peer overdue, systemd's
/// status line.
fn housekeep<S: Lifecycle>(
    shell: &mut S,
    cx: &mut Context,
    notifier: &mut Notifier,
) -> Result<Flow, ProcessError> {
    shell.refresh();
    let mut flow = shell.on(Event::Interval, cx)?;
    if let Some(peer) = cx.overdue(shell.wait())
        && flow == Flow::Continue
    {
        flow = shell.on(Event::Overdue(peer), cx)?;
    }
    if cx.health.publish_due() && notifier.enabled() {
        notifier.status(&status_line(shell, cx));
    }
    Ok(flow)
}

/// "babbling, increment 2; tick 4100 at 100.0 Hz, p99 84 µs": what systemd shows of it.
fn status_line<S: Lifecycle>(shell: &S, cx: &Context) -> String {
    let hb = cx.health.heartbeat();
    let mut line = shell.describe();
    if !line.is_empty() {
        line.push_str("; ");
    }
    line.push_str(&format!(
        "tick {} at {:.1} Hz, p99 {} µs",
        hb.last_tick,
        hb.tick_rate_hz,
        hb.latency_ns_p99 / 1000
    ));
    if let Some(peer) = super::health::waiting_for(hb) {
        line.push_str(&format!(", waiting for {peer}"));
    }
    line
}

/// With a recorder, a process keeps its ports 2 s after its last frame: iceoryx2 drops
/// the frames a subscriber has not yet received when their publisher goes (iceoryx2 issue #39),
/// and the recorder, which polls, would lose a stack's last 50 ms without ever seeing a gap.
fn linger_for_the_recorder(cfg: &StackConfig, process: Option<Process>) {
    if cfg.record.is_some() && process != Some(Process::Recorder) {
        let poll = crate::process::recorder::shell::POLL;
        // 40 polls: the recorder runs at nice 10 and, on a loaded machine, polls late (with 20,
        // a CI run lost a stack's last 95 odometry frames unseen).
        std::thread::sleep(Duration::from_nanos(40 * poll));
    }
}

/// When to wake for housekeeping if nothing else comes: after twice [`HOUSEKEEPING`] (a process
/// whose frames flow does it at a wake-up it has anyway), but [`HOUSEKEEPING`] after a wait for a
/// peer began, and every [`HOUSEKEEPING`] while it goes on, so that a dead peer is noticed as
/// soon as before (the HAL holds within 3 ticks of the aic's death).
fn next_housekeeping(cx: &Context, last: Instant) -> Instant {
    match cx.waiting_since() {
        Some(since) if since + HOUSEKEEPING > Instant::now() => {
            (last + 2 * HOUSEKEEPING).min(since + HOUSEKEEPING)
        }
        Some(_) => last + HOUSEKEEPING,
        None => last + 2 * HOUSEKEEPING,
    }
}

/// The `spin:µs` wait policy: before blocking, the shell looks at its inboxes for that long
/// (no system call: iceoryx2's subscribers are shared memory). The flow once work came or the
/// shell stopped; None when the time ran out, and the process blocks on its event. A
/// realtime clock sleeps to its deadline as before.
fn spin<S: Lifecycle>(
    shell: &mut S,
    cx: &mut Context,
    spin_for: Option<Duration>,
    wait: Wait,
) -> Result<Option<Flow>, ProcessError> {
    let Some(spin_for) = spin_for.filter(|_| !matches!(wait, Wait::Until(_))) else {
        return Ok(None);
    };
    let (start, t0) = (cx.progress, Instant::now());
    while t0.elapsed() < spin_for {
        let flow = shell.on(Event::Wake, cx)?;
        if flow == Flow::Stop || cx.progress != start {
            return Ok(Some(flow));
        }
        std::hint::spin_loop();
    }
    Ok(None)
}

/// The operators' controls first (an e-stop acts before anything else), then the event.
fn dispatch<S: Lifecycle>(
    shell: &mut S,
    cx: &mut Context,
    controls: Option<&Inbox<Control>>,
    event: Event,
) -> Result<Flow, ProcessError> {
    if let Some(inbox) = controls {
        while let Some(c) = inbox.try_recv()? {
            if shell.on(Event::Control(c), cx)? == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
    }
    shell.on(event, cx)
}

/// Waits once: for a wake-up (at the latest until `until`, for housekeeping), or until an
/// absolute deadline. After a deadline nothing is drained: nobody wakes a process that sleeps
/// to deadlines (the housekeeping's wait takes whatever did).
fn block(
    waitset: &WaitSet<ipc::Service>,
    wake: &Wake,
    wait: Wait,
    until: Instant,
) -> Result<Event, ProcessError> {
    if let Wait::Until(t_ns) = wait {
        sleep_until(t_ns);
        return Ok(Event::Due);
    }
    let timeout = until.saturating_duration_since(Instant::now());
    if !timeout.is_zero() {
        waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map_err(ProcessError::Wait)?;
    }
    wake.drain();
    Ok(Event::Wake)
}

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (returns early on a signal; callers recompute).
pub fn sleep_until(t_ns: u64) {
    if t_ns <= monotonic_ns() {
        return;
    }
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: clock_nanosleep reads the timespec we own; EINTR just returns early.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// Set by the supervisor for each process it starts: its own pid. A process whose parent is
/// no longer that pid (or that never had it: the supervisor died before the process ran) is
/// orphaned.
pub const SUPERVISOR_PID_VAR: &str = "AICGAIT_SUPERVISOR_PID";

fn parent_pid() -> i32 {
    // SAFETY: getppid has no preconditions.
    unsafe { libc::getppid() }
}

/// The parent this process must keep: the supervisor that started it, or whoever did.
fn expected_parent() -> i32 {
    std::env::var(SUPERVISOR_PID_VAR)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(parent_pid)
}
