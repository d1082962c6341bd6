//! A process of your own, written with the lifecycle every process of the stack has: it joins a
//! running stack's domain under its own name, and logs the clock's tick and the aic's status
//! once a simulated second until it has seen `TICKS` ticks. The runner owns the loop (the wait,
//! housekeeping, the stop signal); the process only says what each event means.
//!
//! ```sh
//! gaitctl up --sim --clock lockstep --domain lab &
//! cargo run --release -p services --example tick_logger -- lab 2000
//! gaitctl down --domain lab
//! ```

use ipc_schema::frames::Tick;
use ipc_schema::supervision::AicStatus;
use services::control::client::Stack;
use services::process::runner::{self, Context};
use services::process::{Event, Flow, Identity, Lifecycle, ProcessError, Wait};
use services::stack::bus::{Bus, Inbox};
use services::stack::config::StackConfig;
use services::stack::domain::Domain;
use std::time::{Duration, Instant};

/// The logger: its ports, and what it has seen.
struct TickLogger {
    ticks: Inbox<Tick>,
    status: Inbox<AicStatus>,
    first: Option<u64>,
    last: Option<u64>,
    logged: u64,
    until: u64,
    deadline: Instant,
}

impl TickLogger {
    /// New: its ports on the stack's bus (the runner opened the bus under its name).
    fn new(bus: &Bus, until: u64) -> Result<Self, ProcessError> {
        Ok(TickLogger {
            ticks: bus.inbox()?,
            status: bus.inbox()?,
            first: None,
            last: None,
            logged: 0,
            until,
            deadline: Instant::now() + Duration::from_secs(120),
        })
    }

    fn seen(&self) -> u64 {
        match (self.first, self.last) {
            (Some(a), Some(b)) => b - a,
            _ => 0,
        }
    }
}

impl Lifecycle for TickLogger {
    const IDENTITY: Identity = Identity::Own("tick-logger");

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        // Nobody wakes a process of yours: it looks at its inboxes at each housekeeping.
        if !matches!(event, Event::Wake | Event::Interval) {
            return Ok(Flow::Continue);
        }
        while let Some(t) = self.ticks.try_recv()? {
            self.first.get_or_insert(t.k);
            self.last = Some(t.k);
            cx.handled(t.k, 0);
        }
        if self.seen() >= self.until {
            return Ok(Flow::Stop);
        }
        if Instant::now() > self.deadline {
            eprintln!(
                "tick-logger: only {} ticks in 120 s: is the stack walking?",
                self.seen()
            );
            std::process::exit(1);
        }
        Ok(Flow::Continue)
    }

    fn wait(&self) -> Wait {
        Wait::Frames
    }

    /// Best-effort work after the events: a line per simulated second of the aic's status.
    fn postprocess(&mut self, _cx: &mut Context) -> Result<(), ProcessError> {
        let Some(k) = self.last else { return Ok(()) };
        if k / 100 > self.logged {
            self.logged = k / 100;
            if let Some(s) = self.status.latest()? {
                println!(
                    "tick {k:>6}: stage {} increment {}, {} model(s), free energy {:.3}, {:.2} m to the goal",
                    ["babble", "track", "deploy"][(s.stage as usize).min(2)],
                    s.increment,
                    s.models,
                    s.free_energy,
                    s.goal_distance
                );
            }
        }
        Ok(())
    }

    fn refresh(&self) {}

    fn stop(
        &mut self,
        _cx: &mut Context,
        _why: services::process::StopReason,
    ) -> Result<(), ProcessError> {
        println!("tick-logger: saw {} ticks", self.seen());
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let domain = args.next().ok_or("usage: tick_logger DOMAIN [TICKS]")?;
    let until: u64 = args.next().map_or(Ok(1000), |s| s.parse())?;
    services::process::quiet_iceoryx2();
    runner::install_stop_handler();
    // The running stack's configuration, found by its domain (waiting for it to come up).
    let domain = Domain::new(&domain)?;
    let t0 = Instant::now();
    let stack = loop {
        match Stack::find(&domain) {
            Ok(s) => break s,
            Err(e) if t0.elapsed() > Duration::from_secs(60) => return Err(e.into()),
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    };
    let cfg = StackConfig::load(stack.state_dir())?;
    runner::run(&cfg, |_, bus| TickLogger::new(bus, until))?;
    Ok(())
}
