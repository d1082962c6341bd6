//! The in-process harness: the five tasks and the simulator in lockstep, in the tick order of
//! docs/DESIGN.md §2, every value passing through the frame types:
//!
//! clock publishes tick k → aic observes γ_k (the state after the step that applied v_{k−1}) →
//! [learner fits, if babbling just ended; the model joins at this tick] → aic publishes v_k →
//! HAL maps and limits it → simulator steps Δt → HAL and pose reader publish the state that
//! becomes γ_{k+1}.
//!
//! Frames pass the same checks as in the stack: the aic's task validates every feedback and
//! odometry frame ([`Harness::deliver_feedback`]), the pose reader every camera sample.

use crate::process::aic::{AicTask, OfferError};
use crate::process::clock::Clock;
use crate::process::hal::{HalConfig, HalTask};
use crate::process::learner::{FitReport, LearnerTask, SampleError};
use crate::process::pose::PoseTask;
use gait::Observed;
use hal::robot::RobotFile;
use ipc_schema::frames::{MotorCommand, ServoFeedback, Tick};
use sim::t265::T265Emulator;
use sim::{JointState, Sim};

/// The tasks of the stack and the simulator, in one process.
pub struct Harness {
    /// The simulated robot.
    pub sim: Sim,
    camera: T265Emulator,
    clock: Clock,
    /// The servo HAL's task.
    pub hal: HalTask,
    pose: PoseTask,
    /// The aic's task.
    pub aic: AicTask,
    /// The learner's task.
    pub learner: LearnerTask,
    joints: Vec<JointState>,
    last_command: MotorCommand,
}

/// What happened in one tick.
pub struct TickOutcome {
    /// The clock's tick.
    pub tick: Tick,
    /// What the controller's first half saw.
    pub observed: Observed,
    /// The learner's fit, if babbling ended at this tick.
    pub fit: Option<FitReport>,
}

/// Why a tick of the harness failed.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// The learner could not take the period sample.
    #[error("learner: {0}")]
    Learner(#[from] SampleError),
    /// The aic refused the learner's model.
    #[error("aic: {0}")]
    Offer(#[from] OfferError),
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
            joints,
            last_command: MotorCommand::default(),
        };
        h.read_sensors(first_tick);
        h
    }

    fn read_sensors(&mut self, tick: u64) {
        self.sim.joint_states(&mut self.joints);
        let feedback = self.hal.feedback(tick, &self.joints);
        self.deliver_feedback(&feedback, tick);
        let sample = self.camera.sample(&self.sim);
        // A rejected pose sample leaves the last good odometry in place.
        if let Some(o) = self.pose.step(tick, &sample) {
            self.aic.take_odometry(&o, tick);
        }
    }

    /// Hands the aic a feedback frame for tick `k`, as the stack's bus would: an invalid one
    /// is rejected and counted ([`AicTask::rejected`]), and the last good one stays.
    pub fn deliver_feedback(&mut self, f: &ServoFeedback, k: u64) -> bool {
        self.aic.take_feedback(f, k)
    }

    /// One tick of the whole loop.
    pub fn tick(&mut self) -> Result<TickOutcome, HarnessError> {
        self.tick_with(|_, _, _| {})
    }

    /// A tick with a hook between the aic's two halves (after the stage machine, before the
    /// reference is computed): where an experiment re-anchors its goal.
    pub fn tick_with(
        &mut self,
        before_act: impl FnOnce(&mut AicTask, &Observed, &Sim),
    ) -> Result<TickOutcome, HarnessError> {
        let tick = self.clock.tick();
        let observed = self.aic.observe(&tick);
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
        let tilt = self.sim.body_state().tilt;
        let targets = self.hal.step(Some(&self.last_command), tilt);
        self.sim.step(targets);
        self.read_sensors(tick.k + 1);
        Ok(TickOutcome {
            tick,
            observed,
            fit,
        })
    }

    /// The aic's command of the last tick.
    pub fn last_command(&self) -> &MotorCommand {
        &self.last_command
    }
}
