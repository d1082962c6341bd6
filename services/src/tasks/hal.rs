//! The servo HAL task: turns the aic's normalised commands into joint targets, safely.
//!
//! - Soft start: from the pose the servos report, a ramp to the standing pose.
//! - Every target is the robot file's mapping (stand + scale·v, clamped to the limits), then
//!   slew-limited per tick.
//! - Safe hold: when commands stop for `command_timeout` of its own ticks (aic dead or
//!   stalled), it holds the standing pose until a command arrives.
//! - E-stop holds at once and is left only by `resume`, through the soft start.
//! - Fall: tilt beyond `fall_tilt` stops the gait and holds.

use hal::robot::RobotFile;
use ipc_schema::frames::{HalState, MotorCommand, ServoFeedback};
use sim::JointState;

#[derive(Clone, Debug, PartialEq)]
pub struct HalConfig {
    pub soft_start_ticks: u32,
    /// rad per tick: the AX-18A's no-load speed, ~10 rad/s.
    pub slew_per_tick: f64,
    pub command_timeout: u32,
    /// rad from upright.
    pub fall_tilt: f64,
}

impl Default for HalConfig {
    fn default() -> Self {
        HalConfig {
            soft_start_ticks: 100,
            slew_per_tick: 0.1,
            command_timeout: 3,
            fall_tilt: 0.8,
        }
    }
}

pub struct HalTask {
    robot: RobotFile,
    cfg: HalConfig,
    state: HalState,
    targets: Vec<f64>,
    ramp_from: Vec<f64>,
    ramp_tick: u32,
    missed: u32,
    mapped: Vec<f64>,
    /// The HAL's own tick counter.
    ticks: u64,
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
            ticks: 0,
        }
    }

    pub fn state(&self) -> HalState {
        self.state
    }

    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    pub fn estop(&mut self) {
        self.state = HalState::EStop;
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
        self.ticks += 1;
        if tilt > self.cfg.fall_tilt && self.state != HalState::EStop {
            self.state = HalState::Fall;
        }
        let stand = self.robot.standing_pose();
        match self.state {
            HalState::SoftStart => {
                self.ramp_tick += 1;
                let f = f64::from(self.ramp_tick) / f64::from(self.cfg.soft_start_ticks.max(1));
                for ((t, a), b) in self.targets.iter_mut().zip(&self.ramp_from).zip(&stand) {
                    *t = a + (b - a) * f.min(1.0);
                }
                if self.ramp_tick >= self.cfg.soft_start_ticks {
                    self.state = HalState::Running;
                    self.missed = 0;
                }
                return &self.targets;
            }
            HalState::EStop | HalState::Fall => {
                self.mapped.copy_from_slice(&stand);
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
                        self.mapped.copy_from_slice(&stand);
                    }
                }
            },
        }
        let s = self.cfg.slew_per_tick;
        for (t, m) in self.targets.iter_mut().zip(&self.mapped) {
            *t += (m - *t).clamp(-s, s);
        }
        &self.targets
    }

    /// The feedback frame from the servos' readings.
    pub fn feedback(&self, tick: u64, joints: &[JointState]) -> ServoFeedback {
        let mut f = ServoFeedback {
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
        f
    }
}
