//! The aic task: validates servo feedback and odometry, assembles γ from them, computes the
//! reference from the goal and the pose, and runs the controller (which owns the stage
//! machine); and the rules of its exchanges with the learner.

use super::replay_log::{Aim, InputLog, Kind, Start};
use gait::controller::JoinError;
use gait::model::ShapeError;
use gait::num::Human;
use gait::reference::{Bounds, Pose2, Strategy, reference};
use gait::sensors::{HEAD, PITCH, POSE_MODALITIES, ROLL, SIDE, YAW};
use gait::{Controller, ForwardModel, Observed};
use ipc_schema::frames::{ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, Tick};
use ipc_schema::supervision::AicStatus;
use ipc_schema::wire::Frame;
use std::collections::VecDeque;

/// Why a sensor frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The joint count is not the controller's.
    #[error("{found} joints, expected {expected}")]
    Count {
        /// The controller's N.
        expected: usize,
        /// What the frame says.
        found: u32,
    },
    /// A NaN or an infinity.
    #[error("a non-finite value")]
    NotFinite,
    /// Stamped with a tick after the one being handled.
    #[error("tick {tick} is from the future (handling {now})")]
    FromTheFuture {
        /// The frame's tick.
        tick: u64,
        /// The tick being handled.
        now: u64,
    },
    /// A finite value no sensor of the robot can read (the robot file's `[sensors]`).
    #[error("{field}[{index}] = {} is outside ±{}", Human(*value), Human(*bound))]
    Implausible {
        /// The frame's field.
        field: &'static str,
        /// Its index (0 for a scalar).
        index: usize,
        /// The value.
        value: f64,
        /// The bound it exceeds.
        bound: f64,
    },
}

/// The plausible range of each reading and the maximum age of each stream, in the aic's terms
/// (from the robot file's `[sensors]`, ages in ticks).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorLimits {
    /// The ranges.
    pub ranges: hal::robot::Sensors,
    /// Joint angle bounds: the widest joint limits plus the margin.
    pub position: f64,
    /// Feedback older than this many ticks is stale.
    pub feedback_max_age: u64,
    /// Odometry older than this many ticks is stale.
    pub odometry_max_age: u64,
}

impl SensorLimits {
    /// From a robot file, ticks of `dt` seconds.
    pub fn of(robot: &hal::robot::RobotFile, dt: f64) -> Self {
        let s = robot.sensors;
        let widest = (0..robot.joint_count())
            .flat_map(|n| robot.joint(n).limits)
            .fold(0.0f64, |m, l| m.max(l.abs()));
        let ticks = |ms: f64| (ms / 1000.0 / dt).floor() as u64;
        SensorLimits {
            position: widest + s.position_margin,
            feedback_max_age: ticks(s.feedback_max_age_ms),
            odometry_max_age: ticks(s.odometry_max_age_ms),
            ranges: s,
        }
    }
}

impl SensorLimits {
    /// The largest magnitude modality `m` of γ can have: a velocity, a rate or an effort.
    pub fn gamma_bound(&self, m: usize) -> f64 {
        let r = &self.ranges;
        match m {
            HEAD | SIDE => r.max_speed,
            ROLL | PITCH | YAW => r.max_angular_rate,
            _ => r.max_effort,
        }
    }
}

impl Default for SensorLimits {
    fn default() -> Self {
        let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).expect("shipped");
        Self::of(&robot, 0.01)
    }
}

/// Values within ±`bound`, else the first one that is not, named.
fn within(field: &'static str, values: &[f64], bound: f64) -> Result<(), FrameError> {
    match values
        .iter()
        .position(|v| !v.is_finite() || v.abs() > bound)
    {
        None => Ok(()),
        Some(index) if !values[index].is_finite() => Err(FrameError::NotFinite),
        Some(index) => Err(FrameError::Implausible {
            field,
            index,
            value: values[index],
            bound,
        }),
    }
}

/// Checks a servo feedback frame for a controller of `n` joints at tick `k`.
///
/// ```
/// use ipc_schema::frames::ServoFeedback;
/// use services::process::aic::{FrameError, SensorLimits, validate_feedback};
/// let limits = SensorLimits::default();
/// let mut f = ServoFeedback { tick: 3, n: 18, ..ServoFeedback::default() };
/// assert_eq!(validate_feedback(&f, 18, 3, &limits), Ok(()));
/// f.effort[2] = 1e308; // finite, and it would overflow the estimate for good
/// assert!(matches!(validate_feedback(&f, 18, 3, &limits), Err(FrameError::Implausible { field: "effort", index: 2, .. })));
/// f.effort[2] = f64::NAN;
/// assert_eq!(validate_feedback(&f, 18, 3, &limits), Err(FrameError::NotFinite));
/// ```
pub fn validate_feedback(
    f: &ServoFeedback,
    n: usize,
    k: u64,
    limits: &SensorLimits,
) -> Result<(), FrameError> {
    if f.n as usize != n || n > f.effort.len() {
        return Err(FrameError::Count {
            expected: n,
            found: f.n,
        });
    }
    if f.tick > k {
        return Err(FrameError::FromTheFuture {
            tick: f.tick,
            now: k,
        });
    }
    let r = &limits.ranges;
    within("effort", &f.effort[..n], r.max_effort)?;
    within("position", &f.position[..n], limits.position)?;
    within("velocity", &f.velocity[..n], r.max_joint_velocity)
}

/// Checks an odometry frame at tick `k`.
pub fn validate_odometry(o: &Odometry, k: u64, limits: &SensorLimits) -> Result<(), FrameError> {
    if o.tick > k {
        return Err(FrameError::FromTheFuture {
            tick: o.tick,
            now: k,
        });
    }
    let r = &limits.ranges;
    within("head/side", &[o.head, o.side], r.max_speed)?;
    within(
        "rates",
        &[o.roll_rate, o.pitch_rate, o.yaw_rate],
        r.max_angular_rate,
    )?;
    within("x/y", &[o.x, o.y], r.max_travel)?;
    within("heading", &[o.heading], 2.0 * std::f64::consts::TAU)
}

/// Why a model from the learner was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OfferError {
    /// The frame's sizes do not fit the frame.
    #[error("model frame sizes N = {n}, M = {m}, C = {c} exceed the frame")]
    Sizes {
        /// Motors.
        n: u32,
        /// Sensors.
        m: u32,
        /// Segments.
        c: u32,
    },
    /// The numbers do not make a model.
    #[error("{0}")]
    Shape(#[from] ShapeError),
    /// The controller does not take it.
    #[error("{0}")]
    Join(#[from] JoinError),
    /// The posterior it carries is not one.
    #[error("{0}")]
    Posterior(#[from] gait::bayes::PosteriorError),
}

/// The aic's sensor frames, controller and reference, as one task.
///
/// ```
/// use gait::{Ablation, Controller, Start};
/// use gait::reference::Strategy;
/// use ipc_schema::frames::{Odometry, ServoFeedback, Tick};
/// use services::process::aic::AicTask;
/// let preset = services::presets::load("phantomx-sim").unwrap();
/// let ctl = Controller::new(&preset, Ablation::default(), 1, Start::Bootstrap);
/// let mut task = AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0));
/// assert!(task.take_feedback(&ServoFeedback { n: 18, ..ServoFeedback::default() }, 0));
/// assert!(task.take_odometry(&Odometry::default(), 0));
/// let tick = Tick { k: 0, t_ns: 0, p: 1, ..Tick::default() };
/// let observed = task.observe(&tick);
/// assert!(!task.holds_command(&observed, true));
/// assert_eq!(task.act(&tick).n, 18);
/// ```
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
    feedback: Option<ServoFeedback>,
    /// The last good odometry (None before the first).
    odometry: Option<Odometry>,
    limits: SensorLimits,
    counts: StreamCounts,
    /// The last changes of the missing readings, (tick, modalities missing from it), for the
    /// log (a lockstep pass may handle several ticks).
    absent_changes: [(u64, u64); 4],
    absent_change_count: usize,
    /// A scenario's goal and strategy changes still to come, by tick (soonest last).
    aim_changes: Vec<(u64, Aim)>,
    /// The phase segment of the last tick observed.
    segment: usize,
    /// Every input taken, for a replay (off until [`AicTask::log_inputs`]).
    log: InputLog,
    /// The last change the controller noticed by itself: its tick and what it said.
    noticed: Option<(u64, gait::lifelong::Notice)>,
}

/// Per stream, the frames the aic refused and the ticks it had no fresh reading for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamCounts {
    /// Feedback frames rejected.
    pub rejected_feedback: u64,
    /// Odometry frames rejected.
    pub rejected_odometry: u64,
    /// Ticks whose feedback was stale.
    pub stale_feedback: u64,
    /// Ticks whose odometry was stale or missing.
    pub stale_odometry: u64,
}

impl AicTask {
    /// The task of `ctl`, heading for `goal` (odometry frame) by `strategy`.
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
            feedback: None,
            odometry: None,
            limits: SensorLimits::default(),
            counts: StreamCounts::default(),
            absent_changes: [(0, 0); 4],
            absent_change_count: 0,
            aim_changes: Vec::new(),
            segment: 0,
            log: InputLog::default(),
            noticed: None,
        }
    }

    /// Starts the replay log: a [`Start`] record with everything this task is built from
    /// (call it once the task is set up, before its first input), then every input it takes.
    pub fn log_inputs(&mut self, pid: u32) {
        let ctl = &self.ctl;
        let mut aim_changes = self.aim_changes.clone();
        aim_changes.reverse();
        let start = Start {
            format: super::replay_log::FORMAT.into(),
            version: super::replay_log::VERSION,
            preset: ctl.preset().clone(),
            checkpoint: crate::files::checkpoint_of(ctl, None),
            strategy: self.strategy,
            goal: self.goal,
            limits: self.limits,
            aim_changes,
            pid,
        };
        self.log.start(&start);
        // The frames it holds already (a harness powers up before it records), as offered.
        if let Some(f) = self.feedback {
            self.log
                .record(Kind::Feedback, &[&f.tick.to_le_bytes(), f.as_bytes()]);
        }
        if let Some(o) = self.odometry {
            self.log
                .record(Kind::Odometry, &[&o.tick.to_le_bytes(), o.as_bytes()]);
        }
    }

    /// The replay log's records not yet drained.
    pub fn input_log(&mut self) -> &mut InputLog {
        &mut self.log
    }

    /// A scenario's goal and strategy changes (absolute ticks): each acts from its tick on,
    /// before that tick's reference is made.
    pub fn set_aim_changes(&mut self, changes: Vec<(u64, crate::scenario::Action)>) {
        let mut aims: Vec<(u64, Aim)> = changes
            .into_iter()
            .filter_map(|(k, a)| match a {
                crate::scenario::Action::Goal(g) => Some((k, Aim::Goal(g))),
                crate::scenario::Action::Strategy(s) => Some((k, Aim::Strategy(s))),
                _ => None,
            })
            .collect();
        aims.sort_by_key(|c| std::cmp::Reverse(c.0));
        self.aim_changes = aims;
    }

    /// A replay's aim changes, as its [`Start`] has them (soonest first).
    pub fn set_aims(&mut self, mut aims: Vec<(u64, Aim)>) {
        aims.sort_by_key(|c| std::cmp::Reverse(c.0));
        self.aim_changes = aims;
    }

    fn apply_aim_changes(&mut self, k: u64) {
        while self.aim_changes.last().is_some_and(|c| c.0 <= k) {
            match self.aim_changes.pop().map(|c| c.1) {
                Some(Aim::Goal(g)) => self.goal = g,
                Some(Aim::Strategy(s)) => self.strategy = s,
                None => {}
            }
        }
    }

    /// The changes of the missing readings since the last call, oldest first: (tick,
    /// modalities missing from it on); at most 4 kept.
    pub fn take_absent_changes(&mut self) -> impl Iterator<Item = (u64, u64)> + '_ {
        let n = std::mem::take(&mut self.absent_change_count).min(4);
        self.absent_changes[..n].iter().copied()
    }

    /// The plausible ranges and maximum ages it judges frames by (default: the shipped
    /// robot's).
    pub fn with_limits(mut self, limits: SensorLimits) -> Self {
        self.limits = limits;
        self
    }

    /// Rejected and stale frames so far, per stream.
    pub fn counts(&self) -> StreamCounts {
        self.counts
    }

    /// A servo feedback frame at tick `k`: kept if valid, else rejected and counted (the last
    /// good one stays). Whether it was kept.
    pub fn take_feedback(&mut self, f: &ServoFeedback, k: u64) -> bool {
        self.log
            .record(Kind::Feedback, &[&k.to_le_bytes(), f.as_bytes()]);
        let n = self.ctl.sizes().0;
        let ok = validate_feedback(f, n, k, &self.limits).is_ok();
        if ok {
            self.feedback = Some(*f);
        } else {
            self.counts.rejected_feedback += 1;
        }
        ok
    }

    /// An odometry frame at tick `k`, as [`AicTask::take_feedback`].
    pub fn take_odometry(&mut self, o: &Odometry, k: u64) -> bool {
        self.log
            .record(Kind::Odometry, &[&k.to_le_bytes(), o.as_bytes()]);
        let ok = validate_odometry(o, k, &self.limits).is_ok();
        if ok {
            self.odometry = Some(*o);
        } else {
            self.counts.rejected_odometry += 1;
        }
        ok
    }

    /// Whether a valid feedback frame has arrived (γ needs the servos).
    pub fn has_feedback(&self) -> bool {
        self.feedback.is_some()
    }

    /// Sensor frames rejected so far.
    pub fn rejected(&self) -> u64 {
        self.counts.rejected_feedback + self.counts.rejected_odometry
    }

    /// Which modalities have no fresh reading at tick `k`: the pose modalities while the
    /// odometry is missing or older than its maximum age, the efforts while the feedback is.
    fn absent_at(&mut self, k: u64, n: usize) -> u64 {
        let stale = |tick: Option<u64>, max: u64| tick.is_none_or(|t| k.saturating_sub(t) > max);
        let mut absent = 0;
        if stale(self.odometry.map(|o| o.tick), self.limits.odometry_max_age) {
            self.counts.stale_odometry += 1;
            absent |= (1 << POSE_MODALITIES) - 1;
        }
        if stale(self.feedback.map(|f| f.tick), self.limits.feedback_max_age) {
            self.counts.stale_feedback += 1;
            absent |= ((1u64 << n) - 1) << POSE_MODALITIES;
        }
        absent
    }

    /// Lockstep: whether this tick's command waits for the learner's model (babbling just
    /// ended and the model has not arrived), so the clock waits too and the run stays
    /// deterministic. Realtime goes on with the models it has.
    pub fn holds_command(&self, observed: &Observed, lockstep: bool) -> bool {
        lockstep && observed.babble_complete && self.ctl.awaiting_model()
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.ctl
    }

    /// A new goal (odometry frame).
    pub fn set_goal(&mut self, goal: (f64, f64)) {
        self.log
            .record(Kind::Goal, &[&goal.0.to_le_bytes(), &goal.1.to_le_bytes()]);
        self.goal = goal;
    }

    /// The reference y_ref of the last tick (M entries).
    pub fn reference(&self) -> &[f64] {
        &self.y_ref
    }

    /// The goal.
    pub fn goal(&self) -> (f64, f64) {
        self.goal
    }

    /// turngo, anygo, or the operator's own reference (`gaitctl drive`).
    pub fn set_strategy(&mut self, strategy: Strategy) {
        if self.log.is_on() {
            let json = serde_json::to_vec(&strategy).expect("a strategy serialises");
            self.log.record(Kind::Strategy, &[&json]);
        }
        self.strategy = strategy;
    }

    /// The robot's pose as the aic last saw it (odometry frame).
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// First half of the tick: γ_k from the last valid sensor frames, then the CPG, embedding
    /// and stage machine. Needs a feedback frame ([`AicTask::has_feedback`]).
    pub fn observe(&mut self, tick: &Tick) -> Observed {
        self.log.record(Kind::Observe, &[tick.as_bytes()]);
        self.apply_aim_changes(tick.k);
        let n = self.ctl.sizes().0;
        let absent = self.absent_at(tick.k, n);
        if absent != self.ctl.absent() {
            if self.absent_change_count < self.absent_changes.len() {
                self.absent_changes[self.absent_change_count] = (tick.k, absent);
            }
            self.absent_change_count += 1;
        }
        self.ctl.set_absent(absent);
        let fb = self
            .feedback
            .as_ref()
            .expect("feedback before the first tick");
        let odo = self.odometry.unwrap_or_default();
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
        self.segment = observed.phase.segment;
        if let Some(n) = observed.notice {
            self.noticed = Some((tick.k, n));
        }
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
                    self.ctl.babble_periods() - 1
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
    pub fn offer(&mut self, frame: &ModelFrame) -> Result<(), OfferError> {
        self.log.record(Kind::Offer, &[frame.as_bytes()]);
        let model = model_from_frame(frame)?;
        Ok(self.ctl.offer_model(model)?)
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
        self.log
            .record(Kind::Act, &[tick.as_bytes(), self.command.as_bytes()]);
        &self.command
    }

    /// What the task knows of the run, into `s`: stage, models, goal and pose, the streams'
    /// counts, and the signals a recording plots (reference, estimate and observation per
    /// modality, ‖u‖, free energy, distance to the goal). The shell adds what only it knows
    /// (tick, world model CRC, command digest, whether a model is awaited).
    pub fn status(&self, s: &mut AicStatus) {
        let ctl = &self.ctl;
        (s.stage, s.increment, s.stage_count) = match ctl.stage() {
            gait::Stage::Babble { increment, samples } => (0, increment, samples),
            gait::Stage::Track { increment, periods } => (1, increment, periods),
            gait::Stage::Deploy => (2, ctl.models().len() as u32, 0),
        };
        s.models = ctl.models().len() as u32;
        s.goal = [self.goal.0, self.goal.1];
        let p = self.pose;
        s.pose = [p.x, p.y, p.heading];
        let counts = self.counts;
        s.rejected_feedback = counts.rejected_feedback;
        s.rejected_odometry = counts.rejected_odometry;
        s.stale_feedback = counts.stale_feedback;
        s.stale_odometry = counts.stale_odometry;
        s.resets = ctl.resets();
        let absent = ctl.absent();
        s.leaning = u32::from(absent & 1 != 0) | (u32::from(absent >> POSE_MODALITIES != 0) << 1);
        let e = ctl.prediction_error();
        let m = e.len();
        s.m = m as u32;
        s.prediction_error[..m].copy_from_slice(e);
        s.reference[..m].copy_from_slice(&self.y_ref);
        s.observation[..m].copy_from_slice(&self.gamma);
        let c = ctl.sizes().2;
        match ctl.model_states().last() {
            Some(state) => {
                for (i, x) in s.estimate[..m].iter_mut().enumerate() {
                    *x = state.x_star[i * c + self.segment.min(c - 1)];
                }
            }
            None => s.estimate[..m].fill(0.0),
        }
        s.gait_norm = ctl.gait().iter().map(|u| u * u).sum::<f64>().sqrt();
        s.free_energy = ctl.free_energy();
        s.goal_distance = (self.goal.0 - p.x).hypot(self.goal.1 - p.y);
        let watch = ctl.watch();
        s.surprise = watch.median_surprise().unwrap_or(0.0);
        s.calm_surprise = watch.calm_surprise();
        s.on_site_models = ctl.on_site_models() as u32;
        (s.noticed_tick, s.noticed_modality, s.noticed_response) = match self.noticed {
            Some((k, n)) => (k, n.modality, n.recall.map_or(0, |j| j + 1)),
            None => (u64::MAX, 0, 0),
        };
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
    frame.has_posterior = u32::from(model.posterior().is_some());
    if let Some(p) = model.posterior() {
        let d = n * c;
        frame.posterior_samples = p.samples() as u32;
        frame.x_mean[..d].copy_from_slice(p.x_mean());
        frame.eigvals[..d].copy_from_slice(p.eigvals());
        frame.alpha[..m].copy_from_slice(p.alpha());
        frame.beta[..m].copy_from_slice(p.beta());
        let q = p.eigvecs();
        for r in 0..d {
            for k in 0..d {
                frame.eigvecs[r * d + k] = q[(r, k)];
            }
        }
    }
}

/// The model a frame carries.
pub fn model_from_frame(frame: &ModelFrame) -> Result<ForwardModel, OfferError> {
    let (n, m, c) = (frame.n as usize, frame.m as usize, frame.c as usize);
    if n * c > frame.base_gait.len() || m * c > frame.bias.len() {
        return Err(OfferError::Sizes {
            n: frame.n,
            m: frame.m,
            c: frame.c,
        });
    }
    let w = nalgebra::DMatrix::from_row_slice(m * c, n * c, &frame.weights[..m * c * n * c]);
    let model = ForwardModel::new(
        (n, m, c),
        frame.base_gait[..n * c].to_vec(),
        frame.bias[..m * c].to_vec(),
        w,
    )?;
    if frame.has_posterior == 0 {
        return Ok(model);
    }
    let d = n * c;
    let posterior = gait::bayes::Posterior::new(
        frame.x_mean[..d].to_vec(),
        nalgebra::DMatrix::from_row_slice(d, d, &frame.eigvecs[..d * d]),
        frame.eigvals[..d].to_vec(),
        frame.alpha[..m].to_vec(),
        frame.beta[..m].to_vec(),
        frame.posterior_samples as usize,
    )?;
    Ok(model.with_posterior(posterior)?)
}

/// Lockstep flow control toward the learner: however starved the learner is, the aic stays
/// within [`SampleLag::LAG`] samples of it, so none falls out of its buffer (the aic then waits,
/// as for a model).
///
/// ```
/// use services::process::aic::SampleLag;
/// let mut lag = SampleLag::default();
/// for k in 0..SampleLag::LAG as u64 {
///     assert!(lag.may_send());
///     lag.sent(k * 125);
/// }
/// assert!(!lag.may_send(), "256 samples ahead");
/// lag.learner_reached(0);
/// assert!(lag.may_send(), "the learner took the oldest");
/// ```
#[derive(Clone, Debug)]
pub struct SampleLag {
    sent: VecDeque<u64>,
    learner_at: Option<u64>,
}

impl Default for SampleLag {
    fn default() -> Self {
        SampleLag {
            sent: VecDeque::with_capacity(Self::LAG),
            learner_at: None,
        }
    }
}

impl SampleLag {
    /// Samples the learner may be behind (its subscriber buffer holds 512).
    pub const LAG: usize = 256;

    /// The learner's status: the tick of the last sample it took.
    pub fn learner_reached(&mut self, last_sample_tick: u64) {
        self.learner_at = Some(last_sample_tick);
    }

    /// Whether the next sample may go out now.
    pub fn may_send(&self) -> bool {
        self.sent.len() < Self::LAG || self.learner_at.is_some_and(|t| t >= self.sent[0])
    }

    /// A sample of tick `k` went out.
    pub fn sent(&mut self, k: u64) {
        if self.sent.len() >= Self::LAG {
            self.sent.pop_front();
        }
        self.sent.push_back(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_frame_carries_the_posterior_bit_for_bit() {
        let mut data = gait::regression::Dataset::new(2, 2);
        for j in 0..30 {
            let x = [
                ((j * 37) % 17) as f64 / 17.0 - 0.5,
                ((j * 11) % 13) as f64 / 13.0 - 0.5,
            ];
            data.push(
                &x,
                &[0.1 + x[0] - 0.5 * x[1], 0.2 * x[1] + 0.01 * (j % 3) as f64],
            );
        }
        let f = gait::regression::fit_evidence((1, 1, 2), &[0.0, 0.0], &data).unwrap();
        let mut frame = ModelFrame::boxed_zero();
        model_to_frame(&f, 1, 30, &mut frame);
        assert_eq!(frame.has_posterior, 1);
        assert_eq!(model_from_frame(&frame).unwrap(), f);
        frame.beta[0] = f64::NAN;
        assert!(matches!(
            model_from_frame(&frame),
            Err(OfferError::Posterior(_))
        ));
        // A ridge fit's frame has none.
        let ridge = gait::regression::fit((1, 1, 2), &[0.0, 0.0], &data, 1e-3).unwrap();
        let mut frame = ModelFrame::boxed_zero();
        model_to_frame(&ridge, 1, 30, &mut frame);
        assert_eq!(
            (frame.has_posterior, model_from_frame(&frame).unwrap()),
            (0, ridge)
        );
    }
}
