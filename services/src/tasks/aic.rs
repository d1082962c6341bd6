//! The aic task: assembles γ from odometry and servo feedback, computes the reference from the
//! goal and the pose, and runs the controller (which owns the stage machine).

use gait::reference::{Bounds, Pose2, Strategy, reference};
use gait::sensors::{HEAD, PITCH, POSE_MODALITIES, ROLL, SIDE, YAW};
use gait::{Controller, ForwardModel, Observed};
use ipc_schema::frames::{ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, Tick};

pub struct AicTask {
    ctl: Controller,
    strategy: Strategy,
    /// Goal in the odometry frame.
    goal: (f64, f64),
    bounds: Bounds,
    gamma: Vec<f64>,
    y_ref: Vec<f64>,
    pose: Pose2,
    sample: Box<PeriodSample>,
    command: MotorCommand,
}

impl AicTask {
    pub fn new(ctl: Controller, strategy: Strategy, goal: (f64, f64)) -> Self {
        let h = &ctl.preset().hyper;
        let bounds = Bounds {
            planar: h.y_bound_planar,
            turn: h.y_bound_turn,
            goal_tolerance: h.goal_tolerance,
        };
        let m = ctl.sizes().1;
        AicTask {
            ctl,
            strategy,
            goal,
            bounds,
            gamma: vec![0.0; m],
            y_ref: vec![0.0; m],
            pose: Pose2::default(),
            sample: Box::default(),
            command: MotorCommand::default(),
        }
    }

    pub fn controller(&self) -> &Controller {
        &self.ctl
    }

    pub fn set_goal(&mut self, goal: (f64, f64)) {
        self.goal = goal;
    }

    pub fn goal(&self) -> (f64, f64) {
        self.goal
    }

    /// turngo, anygo, or the operator's own reference (`gaitctl drive`).
    pub fn set_strategy(&mut self, strategy: Strategy) {
        self.strategy = strategy;
    }

    /// The robot's pose as the aic last saw it (odometry frame).
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// First half of the tick: γ_k from the sensors, then the CPG, embedding and stage machine.
    pub fn observe(&mut self, tick: &Tick, odo: &Odometry, fb: &ServoFeedback) -> Observed {
        let g = &mut self.gamma;
        g[HEAD] = odo.head;
        g[SIDE] = odo.side;
        g[ROLL] = odo.roll_rate;
        g[PITCH] = odo.pitch_rate;
        g[YAW] = odo.yaw_rate;
        let n = fb.n as usize;
        g[POSE_MODALITIES..POSE_MODALITIES + n].copy_from_slice(&fb.effort[..n]);
        self.pose = Pose2 {
            x: odo.x,
            y: odo.y,
            heading: odo.heading,
        };
        let observed = self
            .ctl
            .observe(tick.k, &self.gamma)
            .expect("sensor frames are checked before the aic");
        if observed.sample {
            let (n, m, c) = self.ctl.sizes();
            let (ubar, y) = self.ctl.last_sample();
            let s = &mut self.sample;
            s.tick = tick.k;
            if let gait::Stage::Babble { increment, samples }
            | gait::Stage::Track {
                increment,
                periods: samples,
            } = observed.stage
            {
                s.increment = increment;
                // In Track, the babbling stage just ended with this, its last sample.
                s.index = if observed.babble_complete {
                    self.ctl.preset().bootstrap.babble_periods - 1
                } else {
                    samples - 1
                };
            }
            s.last = u32::from(observed.babble_complete);
            (s.n, s.m, s.c) = (n as u32, m as u32, c as u32);
            s.ubar[..n * c].copy_from_slice(ubar);
            s.y[..m * c].copy_from_slice(y);
            s.base_gait[..n * c].copy_from_slice(self.ctl.base_gait());
        }
        observed
    }

    /// The sample recorded at this tick, if [`Observed::sample`].
    pub fn period_sample(&self) -> &PeriodSample {
        &self.sample
    }

    /// A model from the learner: it joins at the next period boundary (this tick's if it ends
    /// the babbling stage).
    pub fn offer(&mut self, frame: &ModelFrame) -> Result<(), String> {
        let model = model_from_frame(frame)?;
        self.ctl.offer_model(model).map_err(|e| e.to_string())
    }

    /// Second half of the tick: reference, AIC updates, the command.
    pub fn act(&mut self, tick: &Tick) -> &MotorCommand {
        // Within the goal tolerance every reference is 0: the robot stands.
        reference(
            self.strategy,
            self.pose,
            self.goal,
            self.bounds,
            &mut self.y_ref,
        );
        let v = self.ctl.act(&self.y_ref).expect("finite reference");
        self.command.tick = tick.k;
        self.command.n = v.len() as u32;
        self.command.v[..v.len()].copy_from_slice(v);
        &self.command
    }
}

/// The frame form of a fitted model.
pub fn model_to_frame(model: &ForwardModel, increment: u32, samples: u32, frame: &mut ModelFrame) {
    let (n, m, c) = model.sizes();
    frame.increment = increment;
    frame.samples = samples;
    (frame.n, frame.m, frame.c) = (n as u32, m as u32, c as u32);
    frame.base_gait[..n * c].copy_from_slice(model.base_gait());
    frame.bias[..m * c].copy_from_slice(model.bias());
    let w = model.weights();
    for r in 0..m * c {
        for k in 0..n * c {
            frame.weights[r * n * c + k] = w[(r, k)];
        }
    }
}

pub fn model_from_frame(frame: &ModelFrame) -> Result<ForwardModel, String> {
    let (n, m, c) = (frame.n as usize, frame.m as usize, frame.c as usize);
    if n * c > frame.base_gait.len() || m * c > frame.bias.len() {
        return Err(format!(
            "model frame sizes N = {n}, M = {m}, C = {c} exceed the frame"
        ));
    }
    let w = nalgebra::DMatrix::from_row_slice(m * c, n * c, &frame.weights[..m * c * n * c]);
    ForwardModel::new(
        (n, m, c),
        frame.base_gait[..n * c].to_vec(),
        frame.bias[..m * c].to_vec(),
        w,
    )
    .map_err(|e| e.to_string())
}
