//! The in-process harness: the five tasks and the simulator in lockstep, in the tick order of
//! docs/DESIGN.md §2, every value passing through the frame types:
//!
//! clock publishes tick k → aic observes γ_k (the state after the step that applied v_{k−1}) →
//! [learner fits, if babbling just ended; the model joins at this tick] → aic publishes v_k →
//! HAL maps and limits it → simulator steps Δt → HAL and pose reader publish the state that
//! becomes γ_{k+1}.

use crate::tasks::aic::AicTask;
use crate::tasks::clock::Clock;
use crate::tasks::hal::{HalConfig, HalTask};
use crate::tasks::learner::{FitReport, LearnerTask};
use crate::tasks::pose::PoseTask;
use gait::Observed;
use hal::robot::RobotFile;
use ipc_schema::frames::{MotorCommand, Odometry, ServoFeedback, Tick};
use sim::t265::T265Emulator;
use sim::{JointState, Sim};

pub struct Harness {
    pub sim: Sim,
    camera: T265Emulator,
    clock: Clock,
    pub hal: HalTask,
    pose: PoseTask,
    pub aic: AicTask,
    pub learner: LearnerTask,
    feedback: ServoFeedback,
    odometry: Odometry,
    joints: Vec<JointState>,
    last_command: MotorCommand,
}

/// What happened in one tick.
pub struct TickOutcome {
    pub tick: Tick,
    pub observed: Observed,
    pub fit: Option<FitReport>,
}

impl Harness {
    /// Powers the robot up: the HAL's soft start runs to completion on the simulator, then the
    /// clock starts at `first_tick` with the camera's stream.
    pub fn new(
        robot: &RobotFile,
        mut sim: Sim,
        aic: AicTask,
        first_tick: u64,
        camera_seed: u64,
    ) -> Self {
        let n = sim.joint_count();
        let mut joints = vec![JointState::default(); n];
        sim.joint_states(&mut joints);
        let measured: Vec<f64> = joints.iter().map(|j| j.position).collect();
        let mut hal = HalTask::new(robot, HalConfig::default(), &measured);
        while hal.state() == ipc_schema::frames::HalState::SoftStart {
            let targets = hal.step(None, sim.body_state().tilt).to_vec();
            sim.step(&targets);
        }
        let camera = T265Emulator::new(&sim, camera_seed);
        let (sizes, ridge, period) = {
            let c = aic.controller();
            (
                c.sizes(),
                c.preset().bootstrap.ridge,
                c.preset().period_ticks(),
            )
        };
        let mut h = Harness {
            sim,
            camera,
            clock: Clock::new(first_tick, period),
            hal,
            pose: PoseTask::new(robot.t265.mount),
            aic,
            learner: LearnerTask::new(sizes, ridge),
            feedback: ServoFeedback::default(),
            odometry: Odometry::default(),
            joints,
            last_command: MotorCommand::default(),
        };
        h.read_sensors(first_tick);
        h
    }

    fn read_sensors(&mut self, tick: u64) {
        self.sim.joint_states(&mut self.joints);
        self.feedback = self.hal.feedback(tick, &self.joints);
        let sample = self.camera.sample(&self.sim);
        // A rejected pose sample leaves the last good odometry in place.
        if let Some(o) = self.pose.step(tick, &sample) {
            self.odometry = o;
        }
    }

    pub fn tick(&mut self) -> Result<TickOutcome, String> {
        self.tick_with(|_, _, _| {})
    }

    /// A tick with a hook between the aic's two halves (after the stage machine, before the
    /// reference is computed): where an experiment re-anchors its goal.
    pub fn tick_with(
        &mut self,
        before_act: impl FnOnce(&mut AicTask, &Observed, &Sim),
    ) -> Result<TickOutcome, String> {
        let tick = self.clock.tick();
        let observed = self.aic.observe(&tick, &self.odometry, &self.feedback);
        let mut fit = None;
        if observed.sample {
            let sample = *self.aic.period_sample();
            if let Some((frame, report)) = self.learner.on_sample(&sample)? {
                self.aic.offer(frame)?;
                fit = Some(report);
            }
        }
        before_act(&mut self.aic, &observed, &self.sim);
        self.last_command = *self.aic.act(&tick);
        let targets = self
            .hal
            .step(Some(&self.last_command), self.sim.body_state().tilt)
            .to_vec();
        self.sim.step(&targets);
        self.read_sensors(tick.k + 1);
        Ok(TickOutcome {
            tick,
            observed,
            fit,
        })
    }

    pub fn last_command(&self) -> &MotorCommand {
        &self.last_command
    }
}
