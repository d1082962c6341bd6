//! The `hal` process: the servo HAL task over the simulator's joints (on a robot, over the servo
//! bus). Each tick of the clock it applies that tick's command, or counts it missing: after 3 of
//! its own ticks without one (aic dead or stalled) it holds the standing pose until commands
//! return. E-stop holds at once, survives any restart (`gaitctl estop` keeps it in the state
//! directory) and is left only by `resume`, through the soft start.

use super::bus::{Bus, Inbox, Outbox};
use super::config::StackConfig;
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use crate::tasks::hal::{HalConfig, HalTask};
use hal::robot::RobotFile;
use ipc_schema::Process;
use ipc_schema::frames::{HalState, MotorCommand, ServoFeedback, Tick, TickDone};
use ipc_schema::sim_frames::{JointTargets, SimJoints, TargetsKind};
use ipc_schema::supervision::{Control, ControlKind};
use sim::JointState;
use std::time::{Duration, Instant};

struct Servos {
    out: Outbox<JointTargets>,
    inbox: Inbox<SimJoints>,
    request: JointTargets,
    last: SimJoints,
    joints: Vec<JointState>,
}

impl Servos {
    /// Sends targets and waits for the simulator's answer to exactly this request.
    fn exchange(
        &mut self,
        kind: TargetsKind,
        tick: u64,
        targets: &[f64],
        wake: &super::bus::Wake,
        health: &mut Health,
        patience: Duration,
    ) -> Result<bool, ServiceError> {
        self.request.seq += 1;
        self.request.tick = tick;
        self.request.kind = kind as u32;
        self.request.n = targets.len() as u32;
        self.request.targets[..targets.len()].copy_from_slice(targets);
        self.out.send(&self.request)?;
        let asked = Instant::now();
        loop {
            while let Some(f) = self.inbox.try_recv()? {
                if f.seq == 0 && self.request.seq != 0 {
                    // A simulator that (re)started: our request may have died with its
                    // predecessor. Ask again.
                    self.out.send(&self.request)?;
                    continue;
                }
                if f.seq == self.request.seq {
                    self.last = f;
                    for (i, j) in self.joints.iter_mut().enumerate() {
                        *j = JointState {
                            position: f.position[i],
                            velocity: f.velocity[i],
                            effort: f.effort[i],
                        };
                    }
                    health.waiting_for(None);
                    return Ok(true);
                }
            }
            if stopping() {
                return Ok(false);
            }
            self.out.refresh();
            if asked.elapsed() > patience {
                health.waiting_for(Some(Process::Sim));
                health.publish_due();
            }
            wake.wait(Duration::from_millis(20));
        }
    }

    /// Whether a simulator's power-up frame (seq 0) arrived since the last answer.
    fn restarted(&mut self) -> Result<bool, ServiceError> {
        let mut hello = false;
        while let Some(f) = self.inbox.try_recv()? {
            hello |= f.seq == 0;
        }
        Ok(hello)
    }

    fn positions(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.position).collect()
    }
}

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    let (robot, _) = RobotFile::open(&cfg.robot).map_err(|e| ServiceError::Setup(e.to_string()))?;
    let domain = cfg.domain()?;
    let bus = Bus::open(&domain, Process::Hal)?;
    let ticks = bus.inbox::<Tick>()?;
    let commands = bus.inbox::<MotorCommand>()?;
    let control = bus.inbox::<Control>()?;
    let feedback_out = bus.outbox::<ServoFeedback>(&[Process::Aic])?;
    let done_out = bus.outbox::<TickDone>(&[Process::Cpg])?;
    let wake = bus.wake(Process::Hal.name())?;
    let mut health = Health::new(&bus, Process::Hal)?;
    health.heartbeat_mut().hold_tick = u64::MAX;
    let patience = Duration::from_millis(cfg.patience_ms);
    let n = robot.joint_count();
    let mut servos = Servos {
        out: bus.outbox::<JointTargets>(&[Process::Sim])?,
        inbox: bus.inbox::<SimJoints>()?,
        request: JointTargets::default(),
        last: SimJoints::default(),
        joints: vec![JointState::default(); n],
    };
    // The servos' state at power-up: the simulator keeps it in its service's history.
    let started = Instant::now();
    loop {
        if stopping() {
            return Ok(());
        }
        if let Some(f) = servos.inbox.latest()? {
            servos.request.seq = f.seq;
            servos.last = f;
            for (i, j) in servos.joints.iter_mut().enumerate() {
                j.position = f.position[i];
            }
            break;
        }
        if started.elapsed() > patience {
            health.waiting_for(Some(Process::Sim));
        }
        health.publish_due();
        wake.wait(Duration::from_millis(20));
    }
    if servos.last.n as usize != n {
        return Err(ServiceError::Setup(format!(
            "the simulator reports {} joints, the robot file {} has {n}",
            servos.last.n, cfg.robot
        )));
    }
    let mut hal = HalTask::new(&robot, HalConfig::default(), &servos.positions());
    // `gaitctl estop` leaves its flag in the state directory before it tells the HAL: a HAL
    // that (re)starts while it is set stays stopped.
    if super::client::estop_flag(&cfg.state_dir).exists() {
        hal.estop();
    }
    // Soft start, before the first tick (a restarted HAL ramps from where the joints are).
    let mut targets = servos.positions();
    while hal.state() == HalState::SoftStart {
        targets.copy_from_slice(hal.step(None, servos.last.tilt));
        if !servos.exchange(
            TargetsKind::SoftStart,
            0,
            &targets,
            &wake,
            &mut health,
            patience,
        )? {
            return Ok(());
        }
    }
    // The first tick: after the last one the clock sent, or the stack's first.
    let mut k = match ticks.latest()? {
        Some(t) => t.k + 1,
        None => super::aic::first_tick(cfg)?,
    };
    // (The simulator does not step on `Start`: the targets only fill the frame.)
    if !servos.exchange(
        TargetsKind::Start,
        k,
        &targets,
        &wake,
        &mut health,
        patience,
    )? {
        return Ok(());
    }
    let publish = |servos: &Servos, hal: &HalTask, next: u64| -> Result<(), ServiceError> {
        feedback_out.send(&hal.feedback(next, &servos.joints))?;
        done_out.send(&TickDone {
            k: next,
            source: Process::Hal as u32,
            _pad: 0,
        })?;
        Ok(())
    };
    publish(&servos, &hal, k)?;
    let mut pending_tick: Option<Tick> = None;
    let mut handled: Option<u64> = k.checked_sub(1);
    let mut last_state = hal.state();
    let mut ever_commanded = false;
    let mut aic_pid: Option<u32> = None;
    while !stopping() {
        // Operators first: e-stop acts at once.
        while let Some(c) = control.try_recv()? {
            match ControlKind::from_u32(c.kind) {
                Some(ControlKind::EStop) => hal.estop(),
                Some(ControlKind::Resume) => hal.resume(&servos.positions()),
                _ => {}
            }
        }
        health.set_state(hal.state() as u32);
        // The clock's next tick.
        let tick = match pending_tick.take() {
            Some(t) => t,
            None => match newest_tick(&ticks, handled)? {
                Some(t) => t,
                None => {
                    // A simulator restarted between ticks: have it publish the state (and the
                    // camera sample) of the tick the clock waits for.
                    if servos.restarted()? {
                        let next = handled.map_or(k, |h| h + 1);
                        if !servos.exchange(
                            TargetsKind::Start,
                            next,
                            &targets,
                            &wake,
                            &mut health,
                            patience,
                        )? {
                            break;
                        }
                    }
                    feedback_out.refresh();
                    done_out.refresh();
                    health.publish_due();
                    wake.wait(Duration::from_millis(20));
                    continue;
                }
            },
        };
        let t0 = monotonic_ns();
        k = tick.k;
        // This tick's command: until it arrives, a newer tick arrives (realtime), or the aic
        // that sent the last one is found dead (its pid is in every command). Before the first
        // command the HAL waits for the aic to come up; after its death it waits for nobody, so
        // it keeps ticking and holds after 3 ticks, until a command (even a stale one) shows
        // that an aic is back. While an aic lives the HAL waits for it, however long: lockstep
        // stays deterministic even while the aic waits for a model.
        let mut command = None;
        let waiting = Instant::now();
        let mut checked = Instant::now();
        loop {
            // E-stop acts at once, even while the aic is slow (waiting for a model, say).
            while let Some(c) = control.try_recv()? {
                match ControlKind::from_u32(c.kind) {
                    Some(ControlKind::EStop) => hal.estop(),
                    Some(ControlKind::Resume) => hal.resume(&servos.positions()),
                    _ => {}
                }
            }
            if hal.state() == HalState::EStop {
                health.set_state(hal.state() as u32);
                health.publish_due();
                if waiting.elapsed() > Duration::from_millis(20) {
                    break; // hold now; the aic's command, when it comes, is late
                }
            }
            while let Some(c) = commands.try_recv()? {
                let valid = c.n as usize == n && c.v[..n].iter().all(|v| v.is_finite());
                if !valid {
                    health.rejected();
                    continue;
                }
                aic_pid = (c.sender != 0).then_some(c.sender);
                ever_commanded = true;
                if c.tick == k {
                    command = Some(c);
                } else if c.tick < k {
                    health.rejected(); // late: the HAL has moved on
                }
            }
            if command.is_some() || stopping() {
                break;
            }
            if let Some(t) = newest_tick(&ticks, Some(k))? {
                pending_tick = Some(t);
                break;
            }
            if ever_commanded && aic_pid.is_none() {
                break;
            }
            if checked.elapsed() >= Duration::from_millis(20) {
                checked = Instant::now();
                // A restarted aic needs this tick's feedback from the history.
                feedback_out.refresh();
                if aic_pid.is_some_and(|pid| !super::supervisor::is_alive(pid)) {
                    aic_pid = None;
                    break;
                }
                if waiting.elapsed() > patience {
                    health.waiting_for(Some(Process::Aic));
                    health.publish_due();
                }
            }
            wake.wait(Duration::from_millis(5));
        }
        if command.is_some() {
            health.heartbeat_mut().last_command_tick = k;
            health.waiting_for(None);
        } else if hal.state() != HalState::SoftStart {
            // The HAL's deadline misses: ticks the aic's command did not arrive for.
            health.missed(1);
        }
        targets.copy_from_slice(hal.step(command.as_ref(), servos.last.tilt));
        if hal.state() == HalState::SafeHold && last_state != HalState::SafeHold {
            let hb = health.heartbeat_mut();
            hb.hold_tick = k;
            hb.hold_last_command_tick = hb.last_command_tick;
            eprintln!("hal: no command for 3 ticks, holding the standing pose (tick {k})");
        }
        last_state = hal.state();
        health.set_state(hal.state() as u32);
        if !servos.exchange(TargetsKind::Step, k, &targets, &wake, &mut health, patience)? {
            break;
        }
        publish(&servos, &hal, k + 1)?;
        handled = Some(k);
        health.handled(k, monotonic_ns() - t0);
        health.publish_due();
    }
    health.publish();
    Ok(())
}

/// The newest tick after `k` (realtime ticks the HAL could not keep up with are skipped; the
/// clock counts them).
fn newest_tick(ticks: &Inbox<Tick>, after: Option<u64>) -> Result<Option<Tick>, ServiceError> {
    let mut newest = None;
    while let Some(t) = ticks.try_recv()? {
        if after.is_none_or(|a| t.k > a) {
            newest = Some(t);
        }
    }
    Ok(newest)
}
