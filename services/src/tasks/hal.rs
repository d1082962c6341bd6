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
    /// The standing pose, computed once: the tick path does not allocate.
    stand: Vec<f64>,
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
        }
    }

    pub fn state(&self) -> HalState {
        self.state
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
}
