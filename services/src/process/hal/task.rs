//! The servo HAL task: turns the aic's normalised commands into joint targets, safely.
//!
//! - Soft start: from the pose the servos report, a ramp to the standing pose.
//! - Every target is the robot file's mapping (stand + scale·v, clamped to the limits), then
//!   slew-limited per tick.
//! - Safe hold: when commands stop for `command_timeout` of its own ticks (aic dead or
//!   stalled), it holds the standing pose until a command arrives.
//! - E-stop holds at once and is left only by `resume`, through the soft start.
//! - Fall: tilt beyond `fall_tilt` stops the gait and holds.
//! - Faults ([`HalFaults`]): a held leg's targets go to its standing pose through the slew
//!   limit whatever the aic sends; a limp leg's servos are asked for torque off, their targets
//!   following the measured angles (so torque comes back without a jump); feedback can be
//!   delayed by up to [`MAX_LATENCY_TICKS`].

use crate::faults::{HalFaults, MAX_LATENCY_TICKS};
use hal::robot::RobotFile;
use hal::servo::JointState;
use ipc_schema::frames::{HalState, MotorCommand, ServoFeedback};
use ipc_schema::sim_frames::{JointTargets, SimJoints, TargetsKind};

/// The HAL's safety settings.
#[derive(Clone, Debug, PartialEq)]
pub struct HalConfig {
    /// Ticks of the ramp from the measured pose to the standing pose.
    pub soft_start_ticks: u32,
    /// rad per tick: the AX-18A's no-load speed, ~10 rad/s.
    pub slew_per_tick: f64,
    /// Ticks without a command before the safe hold.
    pub command_timeout: u32,
    /// rad from upright.
    pub fall_tilt: f64,
    /// How long a tick in e-stop waits for the aic's command before it holds without it (the
    /// command, when it comes, is late), ms.
    pub estop_grace_ms: u64,
}

impl Default for HalConfig {
    fn default() -> Self {
        HalConfig {
            soft_start_ticks: 100,
            slew_per_tick: 0.1,
            command_timeout: 3,
            fall_tilt: 0.8,
            estop_grace_ms: 20,
        }
    }
}

/// The HAL's state machine over one robot: soft start, running, safe hold, e-stop, fall.
///
/// ```
/// use services::process::hal::{HalConfig, HalTask};
/// use ipc_schema::frames::{HalState, MotorCommand};
/// let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).unwrap();
/// let stand = robot.standing_pose();
/// let mut task = HalTask::new(&robot, HalConfig { soft_start_ticks: 1, ..HalConfig::default() }, &stand);
/// task.step(None, 0.0); // the soft start's one tick
/// assert_eq!(task.state(), HalState::Running);
/// let mut command = MotorCommand { n: 18, ..MotorCommand::default() };
/// command.v[..18].fill(0.0); // v = 0: the standing pose
/// assert_eq!(task.step(Some(&command), 0.0), stand.as_slice());
/// ```
pub struct HalTask {
    robot: RobotFile,
    cfg: HalConfig,
    state: HalState,
    targets: Vec<f64>,
    ramp_from: Vec<f64>,
    ramp_tick: u32,
    missed: u32,
    mapped: Vec<f64>,
    /// The standing pose, computed once: the tick path does not allocate.
    stand: Vec<f64>,
    faults: HalFaults,
    /// The joints' measured angles at the last [`HalTask::set_faults`].
    measured: Vec<f64>,
    /// The feedback of the last ticks, by tick modulo its length (feedback latency).
    sent: Vec<ServoFeedback>,
    /// A scenario's e-stops (true) and resumes (false) still to come, by tick (soonest last).
    estops: Vec<(u64, bool)>,
}

impl HalTask {
    /// Starts in soft start from the measured pose.
    pub fn new(robot: &RobotFile, cfg: HalConfig, measured: &[f64]) -> Self {
        HalTask {
            robot: robot.clone(),
            cfg,
            state: HalState::SoftStart,
            targets: measured.to_vec(),
            ramp_from: measured.to_vec(),
            ramp_tick: 0,
            missed: 0,
            mapped: vec![0.0; measured.len()],
            stand: robot.standing_pose(),
            faults: HalFaults::default(),
            measured: measured.to_vec(),
            sent: vec![
                ServoFeedback {
                    tick: u64::MAX,
                    ..ServoFeedback::default()
                };
                MAX_LATENCY_TICKS as usize + 1
            ],
            estops: Vec::new(),
        }
    }

    /// A scenario's e-stops and resumes (absolute ticks).
    pub fn set_estops(&mut self, events: &[(u64, crate::scenario::Action)]) {
        self.estops = events
            .iter()
            .filter_map(|(k, a)| match a {
                crate::scenario::Action::EStop => Some((*k, true)),
                crate::scenario::Action::Resume => Some((*k, false)),
                _ => None,
            })
            .collect();
        self.estops.sort_by_key(|e| std::cmp::Reverse(e.0));
    }

    /// Tick `k` begins: a scenario's e-stop or resume due by then acts (a resume from the
    /// joints as measured).
    pub fn at_tick(&mut self, k: u64, joints: &[JointState]) {
        while self.estops.last().is_some_and(|e| e.0 <= k) {
            if self.estops.pop().is_some_and(|e| e.1) {
                self.estop();
            } else {
                for (m, j) in self.measured.iter_mut().zip(joints) {
                    *m = j.position;
                }
                let measured = std::mem::take(&mut self.measured);
                self.resume(&measured);
                self.measured = measured;
            }
        }
    }

    /// The faults of the coming tick, and the joints as measured now (a limp leg's targets
    /// follow them).
    pub fn set_faults(&mut self, faults: HalFaults, joints: &[JointState]) {
        self.faults = faults;
        for (m, j) in self.measured.iter_mut().zip(joints) {
            *m = j.position;
        }
    }

    /// Bit n: joint n's torque off (its leg is limp).
    pub fn torque_off(&self) -> u32 {
        (0..self.stand.len() / 3)
            .filter(|l| self.faults.limp & (1 << l) != 0)
            .fold(0, |mask, l| mask | (0b111 << (3 * l)))
    }

    /// Where the state machine is.
    pub fn state(&self) -> HalState {
        self.state
    }

    /// Holds the standing pose at once (slew-limited), until [`HalTask::resume`].
    pub fn estop(&mut self) {
        self.state = HalState::EStop;
    }

    /// Whether tick processing may go on without the aic's command after waiting `waited_ms`
    /// for it: only in e-stop, after the grace (the command changes nothing then).
    pub fn proceeds_without_command(&self, waited_ms: u64) -> bool {
        self.state == HalState::EStop && waited_ms >= self.cfg.estop_grace_ms
    }

    /// The settings it runs with.
    pub fn config(&self) -> &HalConfig {
        &self.cfg
    }

    /// Leaves e-stop (or a fall) through the soft start from the measured pose.
    pub fn resume(&mut self, measured: &[f64]) {
        if matches!(self.state, HalState::EStop | HalState::Fall) {
            self.ramp_from.copy_from_slice(measured);
            self.ramp_tick = 0;
            self.state = HalState::SoftStart;
        }
    }

    /// One HAL tick: this tick's command if one arrived, the body's tilt; the joint targets to
    /// send to the servos.
    pub fn step(&mut self, command: Option<&MotorCommand>, tilt: f64) -> &[f64] {
        if tilt > self.cfg.fall_tilt && self.state != HalState::EStop {
            self.state = HalState::Fall;
        }
        let stand = &self.stand;
        match self.state {
            HalState::SoftStart => {
                self.ramp_tick += 1;
                let f = f64::from(self.ramp_tick) / f64::from(self.cfg.soft_start_ticks.max(1));
                for ((t, a), b) in self.targets.iter_mut().zip(&self.ramp_from).zip(stand) {
                    *t = a + (b - a) * f.min(1.0);
                }
                if self.ramp_tick >= self.cfg.soft_start_ticks {
                    self.state = HalState::Running;
                    self.missed = 0;
                }
                return &self.targets;
            }
            HalState::EStop | HalState::Fall => {
                self.mapped.copy_from_slice(stand);
            }
            HalState::Running | HalState::SafeHold => match command {
                Some(c) => {
                    self.missed = 0;
                    self.state = HalState::Running;
                    let n = (c.n as usize).min(self.mapped.len());
                    self.robot.joint_targets(&c.v[..n], &mut self.mapped[..n]);
                }
                None => {
                    self.missed += 1;
                    if self.missed >= self.cfg.command_timeout {
                        self.state = HalState::SafeHold;
                        self.mapped.copy_from_slice(stand);
                    }
                }
            },
        }
        for (n, m) in self.mapped.iter_mut().enumerate() {
            if self.faults.held & (1 << (n / 3)) != 0 {
                *m = stand[n];
            }
        }
        let s = self.cfg.slew_per_tick;
        let off = self.torque_off();
        for (n, (t, m)) in self.targets.iter_mut().zip(&self.mapped).enumerate() {
            *t = if off & (1 << n) != 0 {
                self.measured[n]
            } else {
                *t + (m - *t).clamp(-s, s)
            };
        }
        &self.targets
    }

    /// The feedback frame to publish for tick `tick` from the servos' readings: this tick's,
    /// or under a feedback-latency fault of `delay` ticks the one of that many ticks before
    /// (the oldest kept, right after a restart).
    pub fn feedback(&mut self, tick: u64, joints: &[JointState], delay: u32) -> ServoFeedback {
        let ring = self.sent.len() as u64;
        let f = &mut self.sent[(tick % ring) as usize];
        *f = ServoFeedback {
            tick,
            n: joints.len() as u32,
            hal_state: self.state as u32,
            ..Default::default()
        };
        for (i, j) in joints.iter().enumerate() {
            f.position[i] = j.position;
            f.velocity[i] = j.velocity;
            f.effort[i] = j.effort;
        }
        let delay = u64::from(delay.min(MAX_LATENCY_TICKS));
        let mut back = tick.saturating_sub(delay);
        while back < tick && self.sent[(back % ring) as usize].tick != back {
            back += 1;
        }
        let mut out = self.sent[(back % ring) as usize];
        out.hal_state = self.state as u32;
        out
    }
}

/// What the HAL makes of one command frame while it handles tick k.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandVerdict {
    /// The command for this tick: apply it.
    ThisTick,
    /// For a tick the HAL has left behind: rejected and counted.
    Late,
    /// For a tick still to come (realtime): dropped.
    Early,
    /// Wrong joint count or a non-finite value: rejected and counted, never applied.
    Invalid,
}

/// Whether the HAL waits for the aic's command: before the first command (the aic comes up)
/// and while the aic that sent the last one lives. Once that aic is found dead the HAL waits
/// for nobody (it ticks on and holds after 3 ticks) until a command shows an aic is back.
///
/// ```
/// use ipc_schema::frames::MotorCommand;
/// use services::process::hal::{CommandVerdict, CommandWait};
/// let mut wait = CommandWait::default();
/// assert!(wait.waits_for_aic(), "an aic is coming up");
/// let mut c = MotorCommand { tick: 5, n: 18, sender: 42, ..MotorCommand::default() };
/// assert_eq!(wait.take(&c, 5, 18), CommandVerdict::ThisTick);
/// wait.aic_died();
/// assert!(!wait.waits_for_aic());
/// c.tick = 9;
/// c.sender = 43; // a restarted aic, whose first command is late
/// assert_eq!(wait.take(&c, 10, 18), CommandVerdict::Late);
/// assert!(wait.waits_for_aic());
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CommandWait {
    aic_pid: Option<u32>,
    ever_commanded: bool,
}

impl CommandWait {
    /// Judges a command frame at tick `k` for a robot of `n` joints; a valid one names its
    /// sender, the aic the HAL then waits for.
    pub fn take(&mut self, c: &MotorCommand, k: u64, n: usize) -> CommandVerdict {
        let valid = c.n as usize == n && c.v[..n.min(c.v.len())].iter().all(|v| v.is_finite());
        if !valid {
            return CommandVerdict::Invalid;
        }
        self.aic_pid = (c.sender != 0).then_some(c.sender);
        self.ever_commanded = true;
        match c.tick.cmp(&k) {
            std::cmp::Ordering::Equal => CommandVerdict::ThisTick,
            std::cmp::Ordering::Less => CommandVerdict::Late,
            std::cmp::Ordering::Greater => CommandVerdict::Early,
        }
    }

    /// The pid of the aic that sent the last command, to check it is alive.
    pub fn aic_pid(&self) -> Option<u32> {
        self.aic_pid
    }

    /// That aic was found dead.
    pub fn aic_died(&mut self) {
        self.aic_pid = None;
    }

    /// Whether a tick waits for its command.
    pub fn waits_for_aic(&self) -> bool {
        !self.ever_commanded || self.aic_pid.is_some()
    }
}

/// The HAL's exchange with the servos' backend (the simulator's `joint_targets` →
/// `sim_joints`): one request at a time, answered by its sequence number.
///
/// ```
/// use ipc_schema::sim_frames::{SimJoints, TargetsKind};
/// use services::process::hal::{ServoLink, SimAnswer};
/// let mut link = ServoLink::default();
/// link.powered_up(&SimJoints { seq: 0, ..SimJoints::default() });
/// link.request(TargetsKind::Step, 3, &[0.0; 18], 0);
/// let seq = link.pending().unwrap().seq;
/// // The simulator restarted before answering: its power-up frame has seq 0. Ask again.
/// assert_eq!(link.on_joints(&SimJoints { seq: 0, ..SimJoints::default() }), SimAnswer::Resend);
/// assert_eq!(link.on_joints(&SimJoints { seq, ..SimJoints::default() }), SimAnswer::Answer);
/// assert!(link.pending().is_none());
/// ```
#[derive(Clone, Debug, Default)]
pub struct ServoLink {
    request: JointTargets,
    outstanding: bool,
}

/// What one `sim_joints` frame means to the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimAnswer {
    /// The answer to the pending request.
    Answer,
    /// A simulator (re)started while a request was pending: it may have died with its
    /// predecessor; send it again ([`ServoLink::pending`]).
    Resend,
    /// A simulator (re)started between requests: it needs the state of the tick the clock
    /// waits for (a `Start` request).
    Restarted,
    /// An answer to an older request, or a repeat: ignored.
    Stale,
}

impl ServoLink {
    /// The servos' state at power-up (or, for a restarted HAL, the last answer): requests
    /// continue after its sequence number.
    pub fn powered_up(&mut self, f: &SimJoints) {
        self.request.seq = f.seq;
        self.outstanding = false;
    }

    /// The next request (joints whose bit is set in `torque_off` limp); send the frame it
    /// returns.
    pub fn request(
        &mut self,
        kind: TargetsKind,
        tick: u64,
        targets: &[f64],
        torque_off: u32,
    ) -> &JointTargets {
        let r = &mut self.request;
        r.seq += 1;
        r.tick = tick;
        r.kind = kind as u32;
        r.torque_off = torque_off;
        r.n = targets.len() as u32;
        r.targets[..targets.len()].copy_from_slice(targets);
        self.outstanding = true;
        &self.request
    }

    /// The request awaiting its answer.
    pub fn pending(&self) -> Option<&JointTargets> {
        self.outstanding.then_some(&self.request)
    }

    /// Judges one frame from the servos.
    pub fn on_joints(&mut self, f: &SimJoints) -> SimAnswer {
        if f.seq == 0 && self.request.seq != 0 {
            return if self.outstanding {
                SimAnswer::Resend
            } else {
                SimAnswer::Restarted
            };
        }
        if self.outstanding && f.seq == self.request.seq {
            self.outstanding = false;
            return SimAnswer::Answer;
        }
        SimAnswer::Stale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> RobotFile {
        RobotFile::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../robots/phantomx.toml"
        )))
        .unwrap()
    }

    /// A HAL past a one-tick soft start, standing.
    fn running(r: &RobotFile) -> HalTask {
        let cfg = HalConfig {
            soft_start_ticks: 1,
            ..HalConfig::default()
        };
        let mut hal = HalTask::new(r, cfg, &r.standing_pose());
        hal.step(None, 0.0);
        hal
    }

    fn command(v: f64) -> MotorCommand {
        let mut c = MotorCommand {
            n: 18,
            ..Default::default()
        };
        c.v[..18].fill(v);
        c
    }

    #[test]
    fn soft_start_ramps_to_the_standing_pose_then_runs() {
        let r = robot();
        let cfg = HalConfig {
            soft_start_ticks: 10,
            ..HalConfig::default()
        };
        let mut hal = HalTask::new(&r, cfg, &[0.5; 18]);
        let stand = r.standing_pose();
        for i in 1..=10 {
            let t = hal.step(Some(&command(1.0)), 0.0).to_vec(); // commands are ignored meanwhile
            let f = i as f64 / 10.0;
            assert!((t[1] - (0.5 + (stand[1] - 0.5) * f)).abs() < 1e-12);
        }
        assert_eq!(hal.state(), HalState::Running);
        assert_eq!(hal.step(Some(&command(0.0)), 0.0), stand.as_slice());
    }

    #[test]
    fn targets_are_slew_limited() {
        let r = robot();
        let mut hal = running(&r);
        // v = 1 asks the coxa for +0.32 rad at once: it gets 0.1 per tick.
        let t1 = hal.step(Some(&command(1.0)), 0.0)[0];
        let t2 = hal.step(Some(&command(1.0)), 0.0)[0];
        let t4 = (0..2)
            .map(|_| hal.step(Some(&command(1.0)), 0.0)[0])
            .last()
            .unwrap();
        assert_eq!((t1, t2), (0.1, 0.2));
        assert!((t4 - 0.32).abs() < 1e-12);
    }

    #[test]
    fn missing_commands_hold_the_safe_posture_until_a_command_returns() {
        let r = robot();
        let stand = r.standing_pose();
        let mut hal = running(&r);
        for _ in 0..5 {
            hal.step(Some(&command(0.3)), 0.0);
        }
        hal.step(None, 0.0);
        hal.step(None, 0.0);
        assert_eq!(
            hal.state(),
            HalState::Running,
            "two missing ticks are tolerated"
        );
        hal.step(None, 0.0);
        assert_eq!(hal.state(), HalState::SafeHold, "the third one holds");
        for _ in 0..5 {
            hal.step(None, 0.0);
        }
        assert_eq!(hal.step(None, 0.0), stand.as_slice());
        hal.step(Some(&command(0.3)), 0.0);
        assert_eq!(hal.state(), HalState::Running);
    }

    #[test]
    fn estop_and_fall_hold_until_resumed_through_the_soft_start() {
        let r = robot();
        let stand = r.standing_pose();
        let mut hal = running(&r);
        hal.estop();
        for _ in 0..10 {
            hal.step(Some(&command(1.0)), 0.0);
        }
        assert_eq!(
            (hal.state(), hal.step(Some(&command(1.0)), 0.0)),
            (HalState::EStop, stand.as_slice())
        );
        hal.resume(&stand);
        assert_eq!(hal.state(), HalState::SoftStart);
        hal.step(None, 0.0);
        assert_eq!(hal.state(), HalState::Running);
        hal.step(Some(&command(0.0)), 1.2);
        assert_eq!(hal.state(), HalState::Fall, "tilted beyond 0.8 rad");
        assert_eq!(
            hal.step(Some(&command(1.0)), 0.0),
            stand.as_slice(),
            "a fall holds"
        );
    }

    #[test]
    fn estop_takes_over_a_tick_whose_command_is_awaited() {
        let r = robot();
        let mut hal = running(&r);
        let grace = hal.config().estop_grace_ms;
        assert!(!hal.proceeds_without_command(grace * 10), "running: wait");
        hal.estop();
        assert!(!hal.proceeds_without_command(grace - 1));
        assert!(hal.proceeds_without_command(grace));
        assert_eq!(hal.step(None, 0.0), r.standing_pose().as_slice());
    }

    #[test]
    fn a_dead_aic_is_not_waited_for_until_a_command_returns() {
        let mut wait = CommandWait::default();
        let mut c = command(0.1);
        (c.tick, c.sender) = (1, 7);
        assert_eq!(wait.take(&c, 1, 18), CommandVerdict::ThisTick);
        assert_eq!((wait.aic_pid(), wait.waits_for_aic()), (Some(7), true));
        wait.aic_died();
        assert!(!wait.waits_for_aic(), "ticks go on and the HAL holds");
        c.v[3] = f64::NAN;
        assert_eq!(wait.take(&c, 2, 18), CommandVerdict::Invalid);
        assert!(!wait.waits_for_aic(), "an invalid frame shows nothing");
        c.v[3] = 0.0;
        c.tick = 3;
        assert_eq!(wait.take(&c, 2, 18), CommandVerdict::Early);
        assert!(wait.waits_for_aic(), "an aic is back");
        let short = MotorCommand { n: 17, ..c };
        assert_eq!(wait.take(&short, 3, 18), CommandVerdict::Invalid);
        let huge = MotorCommand { n: u32::MAX, ..c };
        assert_eq!(wait.take(&huge, 3, 18), CommandVerdict::Invalid);
    }

    #[test]
    fn a_restarted_simulator_is_asked_again_or_started() {
        let mut link = ServoLink::default();
        let hello = SimJoints::default();
        link.powered_up(&SimJoints { seq: 4, ..hello });
        link.request(TargetsKind::Step, 10, &[0.0; 18], 0);
        assert_eq!(link.pending().map(|r| (r.seq, r.tick)), Some((5, 10)));
        let answer = SimJoints { seq: 4, ..hello };
        assert_eq!(link.on_joints(&answer), SimAnswer::Stale, "an older answer");
        assert_eq!(link.on_joints(&hello), SimAnswer::Resend);
        assert_eq!(
            link.on_joints(&SimJoints { seq: 5, ..hello }),
            SimAnswer::Answer
        );
        assert_eq!(
            link.on_joints(&SimJoints { seq: 5, ..hello }),
            SimAnswer::Stale
        );
        assert_eq!(
            link.on_joints(&hello),
            SimAnswer::Restarted,
            "between ticks"
        );
    }
}
