//! The HAL's shell over the simulator's joints, or on a robot over the servo bus the robot
//! file names (hal::connect): ticks and commands in; joint targets to the servos, then servo
//! feedback and `tick_done` out. The simulator answers each request over the bus; a real bus
//! answers within the call ([`DirectBus`]), so the same phases run for both.
//!
//! Each tick waits for its command until it arrives, a newer tick arrives (realtime), or the
//! aic that sent the last one is found dead (its pid is in every command, checked at each
//! housekeeping). While an aic lives the HAL waits for it, however long: lockstep stays
//! deterministic even while the aic waits for a model.

use super::deadman::DeadmanSwitch;
use super::task::{CommandVerdict, CommandWait, HalConfig, HalTask, ServoLink, SimAnswer};
use crate::faults::{hal_faults, sim_faults};
use crate::process::clock::shell::{lockstep_clock, newest_tick};
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, StopReason, Wait};
use crate::stack::bus::{Bus, Inbox, Outbox};
use crate::stack::config::StackConfig;
use hal::robot::RobotFile;
use hal::robot::backends::{AlarmPolicy, ServoBusConfig};
use hal::servo::JointState;
use hal::servo::{JointReading, ServoBus, ServoCommand, StopPolicy, TickReport};
use ipc_schema::Process;
use ipc_schema::faults::FaultTable;
use ipc_schema::frames::{HalState, MotorCommand, ServoFeedback, Tick, TickDone};
use ipc_schema::sim_frames::{JointTargets, SimJoints, TargetsKind};
use ipc_schema::supervision::ControlKind;
use std::time::{Duration, Instant};

/// A command this late makes the HAL check that the aic which sent the last one still lives
/// (in realtime a command follows its tick within about 0.1 ms).
const LATE_COMMAND: Duration = Duration::from_millis(5);

/// A soft-start step on a real bus: one tick.
const STEP: Duration = Duration::from_millis(10);

/// Where the HAL is in its work.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Waiting for the servos' state at power-up.
    PowerUp,
    /// A soft-start request is out.
    SoftStart,
    /// The `Start` request for tick k is out (the simulator does not step on it).
    Starting(u64),
    /// Between ticks.
    Idle,
    /// Tick k waits for its command, since the instant given.
    Command(Tick, Instant),
    /// Tick k's targets are out.
    Stepping(u64),
    /// A simulator restarted between ticks: its `Start` request is out.
    Restarting,
}

/// A robot's servo bus, driven from the HAL's own loop.
struct DirectBus {
    /// No `gaitctl hw` drives the bus meanwhile.
    _lock: hal::connect::BusLock,
    bus: Box<dyn ServoBus>,
    readings: Vec<JointReading>,
    /// The last request's readings are in and not yet taken.
    answered: bool,
    /// What the clock's table asks of the servos' torque this tick.
    torque_limit: Vec<f64>,
    /// Bit n: joint n shut itself down (an AX alarm): its leg limp until `gaitctl resume`.
    shut_down: u32,
    on_alarm: AlarmPolicy,
    on_stop: StopPolicy,
    /// Ticks' bus reports not yet logged (postprocess).
    pending: TickReport,
    /// Soft-start steps are one per tick's length apart.
    last_step: Option<Instant>,
    warnings: Vec<String>,
    /// Reads, unanswered reads, corrupted answers since start.
    totals: (u64, u64, u64),
    /// When `servos.json` was last written.
    saved: Option<Instant>,
    names: Vec<String>,
    /// To the thread that writes `servos.json`.
    status_out: std::sync::mpsc::Sender<Vec<u8>>,
}

impl DirectBus {
    fn open(robot: &RobotFile, state_dir: &std::path::Path) -> Result<Option<Self>, ProcessError> {
        let Some(lock) = hal::connect::lock_bus(robot)? else {
            return Ok(None);
        };
        let Some((bus, warnings)) = hal::connect::servo_bus(robot, hal::connect::Open::Drive)?
        else {
            return Ok(None);
        };
        let (on_alarm, on_stop) = match &robot.servo_bus {
            ServoBusConfig::Dynamixel(d) => (d.on_alarm, d.on_stop),
            ServoBusConfig::Hebi(h) => (AlarmPolicy::Limp, h.on_stop),
            ServoBusConfig::Sim => unreachable!("opened a bus"),
        };
        let n = robot.joint_count();
        Ok(Some(DirectBus {
            _lock: lock,
            bus,
            readings: vec![JointReading::default(); n],
            answered: false,
            torque_limit: vec![f64::INFINITY; n],
            shut_down: 0,
            on_alarm,
            on_stop,
            pending: TickReport::default(),
            last_step: None,
            warnings,
            totals: (0, 0, 0),
            saved: None,
            names: robot.joint_names(),
            status_out: crate::atomic::writer_thread(
                crate::stack::state_dir::StateDir::at(state_dir).servos(),
                "hal",
            ),
        }))
    }

    /// One request: a step moves the servos; a start only reads where they are.
    fn request(
        &mut self,
        kind: TargetsKind,
        targets: &[f64],
        torque_off: u32,
    ) -> Result<(), ProcessError> {
        if kind == TargetsKind::SoftStart {
            self.last_step = Some(Instant::now());
        }
        if kind != TargetsKind::Start {
            let command = ServoCommand {
                targets,
                torque_off,
                torque_limit: &self.torque_limit,
            };
            let r = self.bus.exchange(&command, &mut self.readings)?;
            self.shut_down |= r.new_shutdowns;
            let p = &mut self.pending;
            p.read += r.read;
            p.timeouts += r.timeouts;
            p.corrupted += r.corrupted;
            p.new_errors |= r.new_errors;
            p.new_shutdowns |= r.new_shutdowns;
            let t = &mut self.totals;
            t.0 += u64::from(r.read);
            t.1 += u64::from(r.timeouts);
            t.2 += u64::from(r.corrupted);
        }
        self.answered = true;
        Ok(())
    }

    /// The servos as they are now, for `servos.json`.
    fn status(&self) -> super::ServoStatus {
        super::ServoStatus {
            reads: self.totals.0,
            timeouts: self.totals.1,
            corrupted: self.totals.2,
            joints: self
                .names
                .iter()
                .zip(&self.readings)
                .enumerate()
                .map(|(j, (name, r))| super::JointStatus {
                    joint: name.clone(),
                    age_ticks: r.age_ticks,
                    errors: r.errors.to_string(),
                    shut_down: r.shut_down,
                    warning: self.bus.joint_warning(j),
                })
                .collect(),
        }
    }

    /// A soft-start step came less than a tick ago.
    fn too_early(&self) -> bool {
        self.last_step.is_some_and(|t| t.elapsed() < STEP)
    }

    /// The legs whose servos shut down, as a limp mask by leg.
    fn limp_legs(&self) -> u32 {
        (0..6)
            .filter(|l| self.shut_down & (0b111 << (3 * l)) != 0)
            .fold(0, |m, l| m | 1 << l)
    }
}

/// The `hal` process.
pub struct HalShell {
    cfg: StackConfig,
    robot: RobotFile,
    task: Option<HalTask>,
    link: ServoLink,
    wait: CommandWait,
    phase: Phase,
    ticks: Inbox<Tick>,
    commands: Inbox<MotorCommand>,
    feedback_out: Outbox<ServoFeedback>,
    done_out: Outbox<TickDone>,
    targets_out: Outbox<JointTargets>,
    joints_in: Inbox<SimJoints>,
    faults_in: Inbox<FaultTable>,
    /// The clock's fault table, the newest read at each tick.
    faults: Box<FaultTable>,
    /// Whether the table has arrived: no tick is taken before it.
    faults_seen: bool,
    /// The servos' last answer.
    last: SimJoints,
    joints: Vec<JointState>,
    targets: Vec<f64>,
    /// The last tick handled.
    handled: Option<u64>,
    /// A tick that arrived while the one before waited for its command (realtime).
    pending_tick: Option<Tick>,
    /// The state of the last tick, to log the change into a safe hold once.
    last_state: HalState,
    /// A safe hold began at this tick: logged off the tick's path.
    held_at: Option<u64>,
    /// When the current tick started, for its latency.
    t0: u64,
    /// On a robot: its servo bus.
    direct: Option<DirectBus>,
    /// The operator's dead-man switch, when the stack has one.
    deadman: Option<DeadmanSwitch>,
}

impl HalShell {
    /// Ports and the robot file.
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let (robot, _) = RobotFile::open(&cfg.robot)?;
        let n = robot.joint_count();
        let direct = match cfg.hardware {
            true => DirectBus::open(&robot, &cfg.state_dir)?,
            false => None,
        };
        let deadman = match &cfg.deadman {
            Some(d) => Some(
                DeadmanSwitch::bind(&d.bind, d.seconds, monotonic_ns(), cfg.state().deadman())
                    .map_err(|source| ProcessError::Deadman {
                        bind: d.bind.clone(),
                        source,
                    })?,
            ),
            None => None,
        };
        Ok(HalShell {
            direct,
            deadman,
            cfg: cfg.clone(),
            robot,
            task: None,
            link: ServoLink::default(),
            wait: CommandWait::default(),
            phase: Phase::PowerUp,
            ticks: bus.inbox()?,
            commands: bus.inbox()?,
            // The aic reads feedback at its tick: a frame that woke it would wake it for
            // nothing. The clock sleeps to deadlines in realtime.
            feedback_out: bus.outbox(&[])?,
            done_out: bus.outbox(lockstep_clock(cfg))?,
            targets_out: bus.outbox(&[Process::Sim])?,
            joints_in: bus.inbox()?,
            faults_in: bus.inbox()?,
            faults: Box::default(),
            faults_seen: false,
            last: SimJoints::default(),
            joints: vec![JointState::default(); n],
            targets: vec![0.0; n],
            handled: None,
            pending_tick: None,
            last_state: HalState::SoftStart,
            held_at: None,
            t0: 0,
        })
    }

    fn task(&mut self) -> &mut HalTask {
        self.task.as_mut().expect("made at power-up")
    }

    /// One step of the HAL's state machine into `targets` (no allocation: on the tick's path).
    fn step_targets(&mut self, command: Option<&MotorCommand>) {
        let task = self.task.as_mut().expect("made at power-up");
        self.targets
            .copy_from_slice(task.step(command, self.last.tilt));
    }

    fn positions(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.position).collect()
    }

    fn send_request(&mut self, kind: TargetsKind, tick: u64) -> Result<(), ProcessError> {
        let torque_off = self.task.as_ref().map_or(0, HalTask::torque_off);
        if let Some(d) = &mut self.direct {
            return d.request(kind, &self.targets, torque_off);
        }
        let request = self.link.request(kind, tick, &self.targets, torque_off);
        self.targets_out.send(request)?;
        Ok(())
    }

    /// The servos' frames: the answer to the pending request, if it came.
    fn answered(&mut self) -> Result<bool, ProcessError> {
        if let Some(d) = &mut self.direct {
            if !std::mem::take(&mut d.answered) {
                return Ok(false);
            }
            for (j, r) in self.joints.iter_mut().zip(&d.readings) {
                *j = r.state;
            }
            return Ok(true);
        }
        while let Some(f) = self.joints_in.try_recv()? {
            match self.link.on_joints(&f) {
                SimAnswer::Answer => {
                    self.read_joints(&f);
                    return Ok(true);
                }
                SimAnswer::Resend => {
                    let request = *self.link.pending().expect("a request is pending");
                    self.targets_out.send(&request)?;
                }
                SimAnswer::Restarted if self.phase == Phase::Idle => {
                    // Have it publish the state (and camera sample) of the tick the clock
                    // waits for.
                    let next = self.handled.map_or(0, |h| h + 1);
                    self.send_request(TargetsKind::Start, next)?;
                    self.phase = Phase::Restarting;
                }
                SimAnswer::Restarted | SimAnswer::Stale => {}
            }
        }
        Ok(false)
    }

    fn read_joints(&mut self, f: &SimJoints) {
        self.last = *f;
        for (i, j) in self.joints.iter_mut().enumerate() {
            *j = JointState {
                position: f.position[i],
                velocity: f.velocity[i],
                effort: f.effort[i],
            };
        }
    }

    /// Power-up: the servos' state (the simulator keeps it in its service's history).
    fn power_up(&mut self) -> Result<bool, ProcessError> {
        if let Some(d) = &mut self.direct {
            d.bus.read_all(&mut d.readings)?;
            for (j, r) in self.joints.iter_mut().zip(&d.readings) {
                *j = r.state;
            }
            return self.powered_up().map(|()| true);
        }
        let Some(f) = self.joints_in.latest()? else {
            return Ok(false);
        };
        if f.n as usize != self.joints.len() {
            return Err(ProcessError::JointCount {
                robot: self.cfg.robot.clone(),
                expected: self.joints.len(),
                found: f.n as usize,
            });
        }
        self.link.powered_up(&f);
        self.read_joints(&f);
        self.powered_up()?;
        Ok(true)
    }

    /// The task from the joints as measured at power-up, and the soft start.
    fn powered_up(&mut self) -> Result<(), ProcessError> {
        let mut task = HalTask::new(&self.robot, HalConfig::default(), &self.positions());
        if let Some(s) = self.cfg.scenario()? {
            task.set_estops(&s.estops(self.cfg.scenario_origin));
        }
        // `gaitctl estop` leaves its flag in the state directory before it tells the HAL: a
        // HAL that (re)starts while it is set stays stopped.
        if self.cfg.state().estop().exists() {
            task.estop();
        }
        self.targets = self.positions();
        self.task = Some(task);
        self.soft_start_or_start()
    }

    /// The next soft-start request, or (ramp done) the `Start` request of the first tick.
    fn soft_start_or_start(&mut self) -> Result<(), ProcessError> {
        if self.task().state() == HalState::SoftStart {
            self.step_targets(None);
            self.phase = Phase::SoftStart;
            return self.send_request(TargetsKind::SoftStart, 0);
        }
        // The first tick: after the last one the clock sent, or the stack's first.
        let k = match self.ticks.latest()? {
            Some(t) => t.k + 1,
            None => crate::process::aic::checkpoint::first_tick(&self.cfg)?,
        };
        self.phase = Phase::Starting(k);
        self.send_request(TargetsKind::Start, k)
    }

    /// Feedback and `tick_done` for tick `next`.
    fn publish(&mut self, next: u64) -> Result<(), ProcessError> {
        let delay = hal_faults(&self.faults, next).feedback_delay;
        let task = self.task.as_mut().expect("made at power-up");
        let feedback = task.feedback(next, &self.joints, delay);
        self.feedback_out.send(&feedback)?;
        self.done_out.send(&TickDone {
            k: next,
            source: Process::Hal as u32,
            _pad: 0,
            publish_ns: 0,
        })?;
        Ok(())
    }

    /// Tick `tick`'s command, if it came; rejected frames are counted.
    fn command_for(
        &mut self,
        k: u64,
        cx: &mut Context,
    ) -> Result<Option<MotorCommand>, ProcessError> {
        let mut found = None;
        while let Some(c) = self.commands.try_recv()? {
            match self.wait.take(&c, k, self.joints.len()) {
                CommandVerdict::ThisTick => found = Some(c),
                CommandVerdict::Late | CommandVerdict::Invalid => cx.health.rejected(),
                CommandVerdict::Early => {}
            }
        }
        Ok(found)
    }

    /// Tick k with or without its command: the targets go out.
    fn apply(
        &mut self,
        k: u64,
        command: Option<MotorCommand>,
        cx: &mut Context,
    ) -> Result<(), ProcessError> {
        if command.is_some() {
            cx.health.heartbeat_mut().last_command_tick = k;
            cx.answered();
        } else if self.task().state() != HalState::SoftStart {
            // The HAL's deadline misses: ticks the aic's command did not arrive for.
            cx.health.missed(1);
        }
        let mut faults = hal_faults(&self.faults, k);
        if let Some(d) = &mut self.direct {
            // The simulator's faults act on the real servos here: the torque limit.
            let n = d.torque_limit.len();
            d.torque_limit
                .copy_from_slice(&sim_faults(&self.faults, k).torque_limit[..n]);
            if d.limp_legs() != 0
                && d.on_alarm == AlarmPolicy::Hold
                && self.last_state != HalState::EStop
            {
                self.task.as_mut().expect("made at power-up").estop();
            }
            faults.limp |= d.limp_legs();
            // An e-stop on a robot whose file says `on_stop = "torque_off"`: every leg limp.
            if d.on_stop == StopPolicy::TorqueOff && self.last_state == HalState::EStop {
                faults.limp = 0b11_1111;
            }
        }
        self.check_deadman(k);
        let task = self.task.as_mut().expect("made at power-up");
        task.at_tick(k, &self.joints);
        task.set_faults(faults, &self.joints);
        self.step_targets(command.as_ref());
        let state = self.task().state();
        if state == HalState::SafeHold && self.last_state != HalState::SafeHold {
            let hb = cx.health.heartbeat_mut();
            hb.hold_tick = k;
            hb.hold_last_command_tick = hb.last_command_tick;
            self.held_at = Some(k);
        }
        self.last_state = state;
        cx.health.set_state(state as u32);
        self.phase = Phase::Stepping(k);
        self.send_request(TargetsKind::Step, k)
    }

    /// At tick k: the operator's heartbeat silent too long holds the robot, as an e-stop.
    fn check_deadman(&mut self, k: u64) {
        let Some(d) = &mut self.deadman else {
            return;
        };
        let now = monotonic_ns();
        d.listen(now);
        if let Some(silence) = d.rule.check(now) {
            self.task.as_mut().expect("made at power-up").estop();
            eprintln!(
                "hal: dead-man: no operator heartbeat for {:.2} s at tick {k}: holding the standing pose; `gaitctl resume` once it is back",
                silence as f64 / 1e9
            );
        }
    }

    /// Whether `resume` may lift a hold: never while the dead-man's heartbeat is missing.
    fn resume_allowed(&mut self) -> bool {
        let Some(d) = &mut self.deadman else {
            return true;
        };
        let now = monotonic_ns();
        d.listen(now);
        let ok = d.rule.may_resume(now);
        if !ok {
            eprintln!("hal: resume refused: no operator heartbeat (the dead-man switch)");
        }
        ok
    }

    /// Takes one step of work if it can; false when it must wait.
    fn advance(&mut self, cx: &mut Context) -> Result<bool, ProcessError> {
        match self.phase {
            Phase::PowerUp => self.power_up(),
            // A real bus answers at once: its ramp goes one step per tick's length, as the
            // slew limit assumes (the clock's ticks wake the HAL meanwhile).
            Phase::SoftStart if self.direct.as_ref().is_some_and(DirectBus::too_early) => Ok(false),
            Phase::SoftStart => Ok(self.answered()? && {
                self.soft_start_or_start()?;
                true
            }),
            Phase::Starting(k) => Ok(self.answered()? && {
                self.publish(k)?;
                self.handled = k.checked_sub(1);
                self.phase = Phase::Idle;
                cx.answered();
                true
            }),
            Phase::Restarting => Ok(self.answered()? && {
                self.phase = Phase::Idle;
                true
            }),
            Phase::Idle => {
                self.answered()?; // a simulator that restarted between ticks
                if self.phase != Phase::Idle {
                    return Ok(true);
                }
                let tick = match self.pending_tick.take() {
                    Some(t) => Some(t),
                    None => newest_tick(&self.ticks, self.handled)?,
                };
                // The table this tick needs was published before the tick; a (re)started HAL
                // waits for it (the clock hands it over at its next housekeeping).
                while self.faults_in.recv_into(&mut self.faults)? {
                    self.faults_seen = true;
                }
                if !self.faults_seen {
                    if let Some(t) = tick {
                        self.pending_tick = Some(t);
                    }
                    return Ok(false);
                }
                Ok(tick.is_some_and(|t| {
                    self.t0 = monotonic_ns();
                    self.phase = Phase::Command(t, Instant::now());
                    true
                }))
            }
            Phase::Command(tick, since) => {
                let command = self.command_for(tick.k, cx)?;
                if command.is_none() {
                    if let Some(t) = newest_tick(&self.ticks, Some(tick.k))? {
                        self.pending_tick = Some(t);
                    } else if self.wait.waits_for_aic()
                        && !self
                            .task()
                            .proceeds_without_command(since.elapsed().as_millis() as u64)
                    {
                        return Ok(false);
                    }
                }
                self.apply(tick.k, command, cx)?;
                Ok(true)
            }
            Phase::Stepping(k) => Ok(self.answered()? && {
                self.publish(k + 1)?;
                self.handled = Some(k);
                self.phase = Phase::Idle;
                cx.handled(k, monotonic_ns() - self.t0);
                true
            }),
        }
    }

    fn run(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        while self.advance(cx)? {}
        if let Some(task) = &self.task {
            cx.health.set_state(task.state() as u32);
        }
        Ok(Flow::Continue)
    }
}

impl Lifecycle for HalShell {
    const IDENTITY: crate::process::Identity = crate::process::Identity::Stack(Process::Hal);
    const CONTROLS: bool = true;

    fn describe(&self) -> String {
        let state = match self.task.as_ref().map(HalTask::state) {
            None => "powering up",
            Some(HalState::SoftStart) => "soft start",
            Some(HalState::Running) => "running",
            Some(HalState::SafeHold) => "holding: no command",
            Some(HalState::EStop) => "e-stop: holding until resume",
            Some(HalState::Fall) => "fallen: holding until resume",
        };
        match &self.direct {
            Some(d) if d.shut_down != 0 => format!("{state}, servos shut down {:#x}", d.shut_down),
            _ => state.into(),
        }
    }

    fn start(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        cx.health.heartbeat_mut().hold_tick = u64::MAX;
        Ok(Flow::Continue)
    }

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match event {
            Event::Control(c) if self.task.is_some() => {
                match ControlKind::from_u32(c.kind) {
                    Some(ControlKind::EStop) => self.task().estop(),
                    Some(ControlKind::Resume) if !self.resume_allowed() => {}
                    Some(ControlKind::Resume) => {
                        if let Some(d) = &mut self.direct
                            && d.shut_down != 0
                        {
                            d.bus.enable(d.shut_down)?;
                            eprintln!("hal: servos re-enabled after their shutdown");
                            d.shut_down = 0;
                        }
                        let measured = self.positions();
                        self.task().resume(&measured);
                    }
                    _ => {}
                }
                self.run(cx)
            }
            Event::Interval => {
                // Checking reads /proc: only for a command that is late, never on a tick whose
                // command is on its way.
                if let Phase::Command(_, since) = self.phase
                    && since.elapsed() >= LATE_COMMAND
                    && let Some(pid) = self.wait.aic_pid()
                    && !crate::process::health::is_alive(pid)
                {
                    self.wait.aic_died();
                }
                self.run(cx)
            }
            Event::Wake => self.run(cx),
            Event::Control(_) | Event::Due | Event::Overdue(_) => Ok(Flow::Continue),
        }
    }

    fn wait(&self) -> Wait {
        match self.phase {
            // A real bus answers within the call: between steps the HAL waits for ticks.
            _ if self.direct.is_some() && !matches!(self.phase, Phase::Command(..)) => Wait::Frames,
            Phase::PowerUp
            | Phase::SoftStart
            | Phase::Starting(_)
            | Phase::Stepping(_)
            | Phase::Restarting => Wait::For(Process::Sim),
            Phase::Command(..) if self.wait.waits_for_aic() => Wait::For(Process::Aic),
            Phase::Command(..) | Phase::Idle => Wait::Frames,
        }
    }

    fn postprocess(&mut self, _cx: &mut Context) -> Result<(), ProcessError> {
        if let Some(d) = &mut self.deadman {
            d.save();
        }
        if let Some(k) = self.held_at.take() {
            eprintln!("hal: no command for 3 ticks, holding the standing pose (tick {k})");
        }
        if let Some(d) = &mut self.direct {
            for w in d.warnings.drain(..) {
                eprintln!("hal: {w}");
            }
            // Shutdowns and new errors are said as they come; the counts once a second.
            let (errors, shutdowns) = (d.pending.new_errors, d.pending.new_shutdowns);
            (d.pending.new_errors, d.pending.new_shutdowns) = (0, 0);
            for j in (0..d.names.len()).filter(|j| (errors | shutdowns) & (1 << j) != 0) {
                let why = d
                    .bus
                    .joint_warning(j)
                    .unwrap_or_else(|| format!("errors: {}", d.readings[j].errors));
                let then = if d.readings[j].shut_down {
                    ": its leg is limp until `gaitctl resume`"
                } else {
                    ""
                };
                eprintln!("hal: {} {why}{then}", d.names[j]);
            }
            if d.saved
                .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
            {
                d.saved = Some(Instant::now());
                let r = std::mem::take(&mut d.pending);
                if r.timeouts + r.corrupted > 0 {
                    eprintln!(
                        "hal: servo bus: {} reads unanswered, {} answers corrupted in the last second",
                        r.timeouts, r.corrupted
                    );
                }
                // The file is written (and fsynced) off the loop's thread.
                let json = serde_json::to_vec_pretty(&d.status()).expect("serialises");
                let _ = d.status_out.send(json);
            }
        }
        Ok(())
    }

    fn refresh(&self) {
        // A restarted aic needs this tick's feedback from the history.
        self.feedback_out.refresh();
        self.done_out.refresh();
        self.targets_out.refresh();
    }

    fn stop(&mut self, _cx: &mut Context, why: StopReason) -> Result<(), ProcessError> {
        if why == StopReason::Orphaned && self.task.is_some() {
            self.hold_standing_pose();
        }
        if let Some(d) = &mut self.direct {
            d.bus.stop(d.on_stop)?;
        }
        Ok(())
    }
}

impl HalShell {
    /// Nobody supervises the stack any more: walk the joints to the standing pose (slew-limited,
    /// as in e-stop) before the process ends, as far as the servos still answer.
    fn hold_standing_pose(&mut self) {
        self.task().estop();
        let stand = self.robot.standing_pose();
        let k = self.handled.map_or(0, |h| h + 1);
        for _ in 0..50 {
            self.step_targets(None);
            if self.send_request(TargetsKind::SoftStart, k).is_err() {
                return;
            }
            let asked = Instant::now();
            while !matches!(self.answered(), Ok(true)) {
                if asked.elapsed() > Duration::from_millis(200) {
                    eprintln!("hal: the servos do not answer; stopping where they are");
                    return;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            if self.targets == stand {
                eprintln!("hal: holding the standing pose");
                return;
            }
        }
    }
}
