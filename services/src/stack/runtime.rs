//! What every process shell shares: the stop flag (SIGINT/SIGTERM through ctrlc), the heartbeat
//! with its tick latency statistics, and the error a service stops with.

use super::bus::{Bus, BusError, Outbox};
use super::config::ConfigError;
use ipc_schema::Process;
use ipc_schema::supervision::{Heartbeat, NO_PEER};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Setup(String),
    #[error("{0}")]
    Run(String),
}

static STOP: AtomicBool = AtomicBool::new(false);

/// Installs the SIGINT/SIGTERM handler (once per process); [`stopping`] turns true on either.
pub fn install_stop_handler() {
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
}

pub fn stopping() -> bool {
    STOP.load(Ordering::SeqCst)
}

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
    pub fn new(bus: &Bus, process: Process) -> Result<Health, BusError> {
        Ok(Health {
            out: bus.outbox(&[])?,
            hb: Heartbeat {
                process: process as u32,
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

    pub fn handled(&mut self, k: u64, latency_ns: u64) {
        self.hb.last_tick = k;
        self.hb.ticks += 1;
        self.latencies[self.next] = latency_ns;
        self.next = (self.next + 1) % WINDOW;
        self.filled = (self.filled + 1).min(WINDOW);
    }

    pub fn rejected(&mut self) {
        self.hb.rejected += 1;
    }

    pub fn missed(&mut self, n: u64) {
        self.hb.deadline_misses += n;
    }

    pub fn set_state(&mut self, state: u32) {
        self.changed |= self.hb.state != state;
        self.hb.state = state;
    }

    pub fn heartbeat_mut(&mut self) -> &mut Heartbeat {
        &mut self.hb
    }

    /// Records whom this process waits for (None: nobody), and says so in its log once.
    pub fn waiting_for(&mut self, peer: Option<Process>) {
        let w = peer.map_or(NO_PEER, |p| p as u32);
        if w != self.hb.waiting_for {
            if let Some(p) = peer {
                let me = Process::from_index(self.hb.process).map_or("?", Process::name);
                eprintln!("{me}: waiting for `{}`, which does not answer", p.name());
            }
            self.changed = true;
            self.hb.waiting_for = w;
        }
    }

    /// Publishes about twice a second, and at once after a change of state.
    pub fn publish_due(&mut self) {
        let due = self
            .last_sent
            .is_none_or(|t| t.elapsed() >= Duration::from_millis(500));
        if due || self.changed {
            self.publish();
        }
    }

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
