//! The `cpg` process: the clock. Lockstep: tick k + 1 starts when the HAL and the pose reader
//! have both published the state that becomes γ_{k+1}. Realtime: tick k is due at t0 + k·Δt
//! (absolute deadlines with clock_nanosleep); after an overrun it skips to the tick that is due
//! and counts the ticks it missed, so k and p follow wall time and never drift.

use super::bus::Bus;
use super::config::{ClockMode, StackConfig};
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use ipc_schema::Process;
use ipc_schema::frames::{Tick, TickDone};
use std::time::{Duration, Instant};

const DT_NS: u64 = 10_000_000;

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    let preset = cfg.preset()?;
    let period = u64::from(preset.period_ticks());
    let bus = Bus::open(&cfg.domain()?, Process::Cpg)?;
    let ticks = bus.outbox::<Tick>(&[Process::Aic, Process::Hal])?;
    let done = bus.inbox::<TickDone>()?;
    let wake = bus.wake(Process::Cpg.name())?;
    let mut health = Health::new(&bus, Process::Cpg)?;
    let tick_of = |k: u64, skipped: u32| Tick {
        k,
        t_ns: k * DT_NS,
        p: ((k + 1) % period) as u32,
        skipped,
    };
    // What the HAL and the pose reader have finished: the next tick each is ready for.
    let mut ready = [None::<u64>; 2];
    let take_done = |ready: &mut [Option<u64>; 2]| -> Result<(), ServiceError> {
        while let Some(d) = done.try_recv()? {
            let slot = match Process::from_index(d.source) {
                Some(Process::Hal) => 0,
                Some(Process::Pose) => 1,
                _ => continue,
            };
            ready[slot] = Some(ready[slot].map_or(d.k, |r: u64| r.max(d.k)));
        }
        Ok(())
    };
    let patience = Duration::from_millis(cfg.patience_ms);
    match cfg.clock {
        ClockMode::Lockstep => {
            // A restarted clock continues after the last tick both peers finished.
            let mut k = None;
            loop {
                if stopping() {
                    return Ok(());
                }
                let waited = Instant::now();
                loop {
                    take_done(&mut ready)?;
                    if let [Some(h), Some(p)] = ready {
                        let next = h.min(p);
                        if k.is_none_or(|k| next > k) {
                            k = Some(next);
                            break;
                        }
                    }
                    if stopping() {
                        return Ok(());
                    }
                    if waited.elapsed() > patience {
                        let missing = match ready {
                            [None, _] => Process::Hal,
                            [_, None] => Process::Pose,
                            [Some(h), Some(p)] if h <= p => Process::Hal,
                            _ => Process::Pose,
                        };
                        health.waiting_for(Some(missing));
                    }
                    ticks.refresh();
                    health.publish_due();
                    wake.wait(Duration::from_millis(20));
                }
                health.waiting_for(None);
                let k = k.expect("set above");
                if cfg.until_tick.is_some_and(|end| k >= end) {
                    health.publish();
                    return Ok(());
                }
                let t0 = monotonic_ns();
                ticks.send(&tick_of(k, 0))?;
                health.handled(k, monotonic_ns() - t0);
                health.publish_due();
            }
        }
        ClockMode::Realtime => {
            // Wait until the peers are up, then keep wall time from a t0 that survives restarts.
            while !matches!(ready, [Some(_), Some(_)]) {
                if stopping() {
                    return Ok(());
                }
                take_done(&mut ready)?;
                health.publish_due();
                wake.wait(Duration::from_millis(20));
            }
            let t0 = realtime_origin(cfg)?;
            let mut next = (monotonic_ns() - t0) / DT_NS;
            let mut lateness = Lateness::default();
            let result = loop {
                if stopping() {
                    break Ok(());
                }
                take_done(&mut ready)?;
                let due_at = t0 + next * DT_NS;
                sleep_until(due_at);
                let now = monotonic_ns();
                let due = (now.saturating_sub(t0)) / DT_NS;
                let skipped = due.saturating_sub(next);
                if skipped > 0 {
                    health.missed(skipped);
                    // One line per overrun: a host stall shows as one episode, however long.
                    eprintln!(
                        "cpg: tick {due}: {skipped} tick(s) skipped, {:.1} ms late",
                        (now - (t0 + next * DT_NS)) as f64 / 1e6
                    );
                }
                let k = due.max(next);
                if cfg.until_tick.is_some_and(|end| k >= end) {
                    health.publish();
                    break Ok(());
                }
                ticks.send(&tick_of(k, skipped.min(u64::from(u32::MAX)) as u32))?;
                let late = monotonic_ns() - (t0 + k * DT_NS);
                lateness.add(late, skipped);
                health.handled(k, late);
                health.publish_due();
                next = k + 1;
            };
            let path = cfg.state_dir.join("clock-report.json");
            let _ = crate::atomic::write(
                &path,
                &serde_json::to_vec_pretty(&lateness.report()).expect("serialises"),
            );
            result
        }
    }
}

/// The realtime clock's t0 (CLOCK_MONOTONIC ns), kept in the state directory so a restarted
/// clock keeps the same grid.
fn realtime_origin(cfg: &StackConfig) -> Result<u64, ServiceError> {
    let path = cfg.state_dir.join("clock.json");
    if let Ok(text) = std::fs::read_to_string(&path)
        && let Ok(t0) = text.trim().parse::<u64>()
        && t0 <= monotonic_ns()
    {
        return Ok(t0);
    }
    let t0 = monotonic_ns();
    crate::atomic::write(&path, t0.to_string().as_bytes())
        .map_err(|e| ServiceError::Setup(format!("cannot write {}: {e}", path.display())))?;
    Ok(t0)
}

fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: clock_nanosleep reads the timespec we own; EINTR just returns early and the caller
    // recomputes the due tick.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// Every realtime tick's lateness (publish time minus due time), in 1 µs buckets up to 50 ms.
struct Lateness {
    buckets: Vec<u64>,
    max_ns: u64,
    ticks: u64,
    skipped: u64,
}

impl Default for Lateness {
    fn default() -> Self {
        Lateness {
            buckets: vec![0; 50_001],
            max_ns: 0,
            ticks: 0,
            skipped: 0,
        }
    }
}

/// `clock-report.json`, written by a realtime clock when it stops.
#[derive(serde::Serialize)]
pub struct LatenessReport {
    pub ticks: u64,
    pub skipped: u64,
    pub lateness_us_p50: u64,
    pub lateness_us_p99: u64,
    pub lateness_us_max: f64,
}

impl Lateness {
    fn add(&mut self, late_ns: u64, skipped: u64) {
        let us = (late_ns / 1000).min(self.buckets.len() as u64 - 1) as usize;
        self.buckets[us] += 1;
        self.max_ns = self.max_ns.max(late_ns);
        self.ticks += 1;
        self.skipped += skipped;
    }

    fn quantile(&self, q: f64) -> u64 {
        let target = (self.ticks as f64 * q).ceil() as u64;
        let mut seen = 0;
        for (us, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= target.max(1) {
                return us as u64;
            }
        }
        self.buckets.len() as u64 - 1
    }

    fn report(&self) -> LatenessReport {
        LatenessReport {
            ticks: self.ticks,
            skipped: self.skipped,
            lateness_us_p50: self.quantile(0.5),
            lateness_us_p99: self.quantile(0.99),
            lateness_us_max: self.max_ns as f64 / 1e3,
        }
    }
}
