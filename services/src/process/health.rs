//! A process's heartbeat (`aicgait/heartbeat`): its counters, the latency of its last 1000
//! ticks, its state and whom it waits for, published about twice a second by the runner.

use crate::stack::bus::{Bus, BusError, Outbox};
use ipc_schema::Process;
use ipc_schema::supervision::{Heartbeat, NO_PEER};
use std::time::{Duration, Instant};

/// CLOCK_MONOTONIC in ns, comparable across the processes of one machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

const WINDOW: usize = 1000;

/// A process's heartbeat: counters, the latency of its last 1000 ticks, and what it waits for.
pub struct Health {
    name: &'static str,
    out: Outbox<Heartbeat>,
    hb: Heartbeat,
    latencies: Box<[u64; WINDOW]>,
    scratch: Box<[u64; WINDOW]>,
    filled: usize,
    next: usize,
    last_sent: Option<Instant>,
    changed: bool,
    /// (time, ticks) at the previous heartbeat, for the tick rate.
    rate_from: Option<(u64, u64)>,
}

impl Health {
    /// The heartbeat of `process` (`None`: a process of yours, called `name`), publishing on
    /// `bus`.
    pub fn new(
        bus: &Bus,
        process: Option<Process>,
        name: &'static str,
    ) -> Result<Health, BusError> {
        Ok(Health {
            name,
            out: bus.outbox(&[])?,
            hb: Heartbeat {
                process: process.map_or(NO_PEER, |p| p as u32),
                pid: std::process::id(),
                waiting_for: NO_PEER,
                ..Heartbeat::default()
            },
            latencies: Box::new([0; WINDOW]),
            scratch: Box::new([0; WINDOW]),
            filled: 0,
            next: 0,
            last_sent: None,
            changed: true,
            rate_from: None,
        })
    }

    /// A tick (or sample) handled, with how long it took.
    pub fn handled(&mut self, k: u64, latency_ns: u64) {
        self.hb.last_tick = k;
        self.hb.ticks += 1;
        self.latencies[self.next] = latency_ns;
        self.next = (self.next + 1) % WINDOW;
        self.filled = (self.filled + 1).min(WINDOW);
    }

    /// A frame refused (malformed, stale, from the future).
    pub fn rejected(&mut self) {
        self.hb.rejected += 1;
    }

    /// `n` frames refused at once (a pose source's count since the last tick).
    pub fn rejected_n(&mut self, n: u64) {
        self.hb.rejected += n;
    }

    /// Deadlines missed (ticks skipped, ticks without a command).
    pub fn missed(&mut self, n: u64) {
        self.hb.deadline_misses += n;
    }

    /// The process's own state (the HAL's [`ipc_schema::frames::HalState`]).
    pub fn set_state(&mut self, state: u32) {
        self.changed |= self.hb.state != state;
        self.hb.state = state;
    }

    /// The frame as last published (or about to be).
    pub fn heartbeat(&self) -> &Heartbeat {
        &self.hb
    }

    /// The frame itself, for fields only one process has.
    pub fn heartbeat_mut(&mut self) -> &mut Heartbeat {
        &mut self.hb
    }

    /// Records whom this process waits for (None: nobody), and says so in its log once.
    pub fn waiting_for(&mut self, peer: Option<Process>) {
        let w = peer.map_or(NO_PEER, |p| p as u32);
        if w != self.hb.waiting_for {
            if let Some(p) = peer {
                let me = self.name;
                eprintln!("{me}: waiting for `{}`, which does not answer", p.name());
            }
            self.changed = true;
            self.hb.waiting_for = w;
        }
    }

    /// Publishes about twice a second, and at once after a change of state; whether it did.
    pub fn publish_due(&mut self) -> bool {
        let due = self
            .last_sent
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(500));
        if due || self.changed {
            self.publish();
        }
        due || self.changed
    }

    /// Publishes now.
    pub fn publish(&mut self) {
        let n = self.filled;
        if n > 0 {
            self.scratch[..n].copy_from_slice(&self.latencies[..n]);
            let s = &mut self.scratch[..n];
            let p50 = n / 2;
            let p99 = (n * 99 / 100).min(n - 1);
            self.hb.latency_ns_p99 = *s.select_nth_unstable(p99).1;
            self.hb.latency_ns_p50 = *s[..=p99].select_nth_unstable(p50.min(p99)).1;
        }
        let now = monotonic_ns();
        if let Some((t, ticks)) = self.rate_from
            && now > t
        {
            self.hb.tick_rate_hz = (self.hb.ticks - ticks) as f64 * 1e9 / (now - t) as f64;
        }
        self.rate_from = Some((now, self.hb.ticks));
        self.hb.t_ns = now;
        let _ = self.out.send(&self.hb);
        self.last_sent = Some(Instant::now());
        self.changed = false;
    }
}

/// The process exists and has not ended (a zombie, ended but not yet reaped by its parent,
/// counts as ended).
pub fn is_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists; EPERM says it does, another
    // user's (a stack that user runs).
    if unsafe { libc::kill(pid as i32, 0) } != 0
        && std::io::Error::last_os_error().raw_os_error() != Some(libc::EPERM)
    {
        return false;
    }
    // /proc/<pid>/stat: "pid (comm) S ..."; the state follows the last ')'.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, rest)| rest.trim_start().starts_with('Z'))
        })
        .is_none_or(|zombie| !zombie)
}

/// Whom a process waits for, by name, as its heartbeat `h` says (`None`: nobody).
pub fn waiting_for(h: &ipc_schema::supervision::Heartbeat) -> Option<&'static str> {
    (h.waiting_for != ipc_schema::supervision::NO_PEER).then(|| {
        ipc_schema::Process::from_index(h.waiting_for).map_or("?", ipc_schema::Process::name)
    })
}
