//! `experiment navigate`: a checkpoint's controller deployed in a fresh world (Table I's runs,
//! docs/DESIGN.md §5).

use crate::diagnosis::{Course, CourseLog, GaitShape, LiftPush, distance, heading_error};
use crate::error::{ExperimentError, InputError};
use crate::harness::Harness;
use crate::recording::{run_info, start_recording, truth};
use gait::reference::{Pose2, Strategy};
use gait::{Ablation, Controller, Preset};
use hal::robot::RobotFile;
use serde::Serialize;
use services::process::aic::AicTask;
use services::scenario::Scenario;
use sim::{Engine, Sim, Terrain};
use std::time::Instant;

/// What `experiment navigate` runs.
#[derive(Clone, Debug)]
pub struct NavigateConfig {
    /// The preset (the checkpoint's).
    pub preset: Preset,
    /// The robot.
    pub robot: RobotFile,
    /// The ground.
    pub terrain: Terrain,
    /// The physics engine.
    pub engine: Engine,
    /// What the robot senses (`--sensing`).
    pub sensing: sim::sensing::Sensing,
    /// In the frame of the robot's start: at the origin, facing +x.
    pub goal: (f64, f64),
    /// Duration, minutes.
    pub minutes: f64,
    /// How the reference is made.
    pub strategy: Strategy,
    /// Table I's ablation.
    pub ablation: Ablation,
    /// Faults, goal and strategy changes, e-stops, from the navigation's first tick.
    pub scenario: Scenario,
    /// Seeds the camera's noise and rough ground.
    pub seed: u64,
    /// Record the run into this MCAP file.
    pub record: Option<std::path::PathBuf>,
}

/// What `experiment navigate` reports.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct NavigateReport {
    /// Initial minus final distance to the goal (Table I's metric).
    pub distance_toward_goal_m: f64,
    /// Distance to the goal at the end, m.
    pub final_distance_m: f64,
    /// Ground-truth path, sampled once per gait period.
    pub path_length_m: f64,
    /// Duration, minutes.
    pub minutes: f64,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// Each turn by hand the scenario made, and how the controller came back from it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub turns: Vec<TurnRecovery>,
    /// What the feet did per gait period (ground truth): clearance, swing share, stride.
    pub feet: sim::feet::FeetSummary,
    /// The same over the last minute: the gait the run ended with.
    pub feet_last_minute: sim::feet::FeetSummary,
    /// The gait the controller started with, and the one it ended with.
    pub gait_start: GaitShape,
    /// See `gait_start`.
    pub gait_end: GaitShape,
    /// Which way eq. 7 moved the lift, by modality group.
    pub lift_push: LiftPush,
    /// The course the robot took: stalled, circling, sideways or backward, and minute by
    /// minute the distance made and the free energy.
    pub course: Course,
    /// Each change the controller noticed (`--lifelong`): the increment it learned, or the
    /// situation it recalled.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub noticed: Vec<Noticed>,
    /// Line 15's weight of each situation at the end: the bootstrap's models, then each
    /// on-site model (empty without one).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub situation_weights: Vec<f64>,
}

/// A change the controller noticed, by itself, and what it did.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Noticed {
    /// The increment it started (its model's number), if it learned.
    pub increment: Option<u32>,
    /// The situation it recalled for a trial (0: the bootstrap's models), if it did.
    pub recalled: Option<u32>,
    /// The tick it started at, and the minute of the run.
    pub tick: u64,
    /// See `tick`.
    pub minute: f64,
    /// Why: the surprise's median over the window (× what the models expect) ...
    pub surprise: f64,
    /// ... the modality the best model mispredicted most, and by how much.
    pub worst_modality: String,
    /// See `worst_modality`.
    pub worst_surprise: f64,
    /// The tick its model joined (None: not within the run).
    pub joined_tick: Option<u64>,
    /// The new model's cross-validated R² of the heading velocity.
    pub heading_r2: Option<f64>,
}

impl std::fmt::Display for Noticed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "minute {:.1}: the world changed (surprise {:.1}×, worst: {}, {:.1}×): ",
            self.minute, self.surprise, self.worst_modality, self.worst_surprise
        )?;
        if let Some(j) = self.recalled {
            return write!(f, "recalled situation {j} for a trial");
        }
        write!(
            f,
            "increment {} learned on site",
            self.increment.unwrap_or(0)
        )?;
        match (self.joined_tick, self.heading_r2) {
            (Some(k), Some(r2)) => write!(
                f,
                "; its model joined at minute {:.1} (heading R² {r2:+.2})",
                k as f64 * sim::DT / 60.0
            ),
            _ => f.write_str("; no model within the run"),
        }
    }
}

impl Noticed {
    /// What the controller said at tick `k`, in stage `stage` after it.
    pub fn at(stage: gait::Stage, k: u64, first_tick: u64, n: &gait::lifelong::Notice) -> Self {
        Noticed {
            increment: match stage {
                gait::Stage::Babble { increment, .. } if n.recall.is_none() => Some(increment),
                _ => None,
            },
            recalled: n.recall,
            tick: k,
            minute: (k - first_tick) as f64 * sim::DT / 60.0,
            surprise: n.surprise,
            worst_modality: gait::sensors::sensor_name(n.modality as usize),
            worst_surprise: n.modality_surprise,
            joined_tick: None,
            heading_r2: None,
        }
    }
}

/// How the robot came back from a turn by hand (the paper's Fig. 5a).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TurnRecovery {
    /// The tick of the turn.
    pub tick: u64,
    /// The heading error toward the goal just after it (ground truth), degrees.
    pub heading_error_deg: f64,
    /// Gait periods until the heading error is below 20° again (None: not within the run).
    pub periods_to_recover: Option<f64>,
    /// Distance to the goal at the turn, m.
    pub distance_at_turn_m: f64,
    /// Distance to the goal 60 periods after it (or at the end), m.
    pub distance_60_periods_later_m: f64,
}

impl NavigateConfig {
    /// The configuration checked: a strategy the harness can run, a duration; with
    /// `lifelong`, the preset's `[lifelong]` on.
    pub fn checked(mut self, lifelong: bool) -> Result<Self, InputError> {
        if matches!(self.strategy, Strategy::Manual(_)) {
            return Err(InputError::Flag {
                flag: "--strategy",
                value: "manual".into(),
                expected: "turngo or anygo (manual drives a running stack: `gaitctl drive`)".into(),
            });
        }
        if !self.minutes.is_finite() || self.minutes <= 0.0 {
            return Err(InputError::Flag {
                flag: "--minutes",
                value: self.minutes.to_string(),
                expected: "a duration > 0".into(),
            });
        }
        if lifelong {
            self.preset.lifelong.enabled = true;
            self.preset.validate().map_err(|e| InputError::Flag {
                flag: "--lifelong",
                value: self.preset.name.clone(),
                expected: e.to_string(),
            })?;
        }
        Ok(self)
    }
}

/// Deploys a checkpoint's controller (state and world model) in a fresh world.
pub fn navigate(
    cfg: &NavigateConfig,
    checkpoint: &gait::world_model::Checkpoint,
    models: Vec<gait::ForwardModel>,
    mut on_tick: impl FnMut(&Harness),
) -> Result<NavigateReport, ExperimentError> {
    let wall = Instant::now();
    let first_tick = checkpoint.state.last_tick.map_or(0, |k| k + 1);
    let ctl = Controller::restore(
        &cfg.preset,
        cfg.ablation,
        checkpoint.seed,
        models,
        checkpoint.state.clone(),
    )?;
    let mut sim = Sim::with_engine(&cfg.robot, cfg.terrain, cfg.engine)?;
    sim.set_sensing(cfg.sensing, cfg.seed);
    let aic = AicTask::new(ctl, cfg.strategy, (0.0, 0.0));
    let mut h = Harness::new(&cfg.robot, sim, aic, first_tick, cfg.seed);
    let w0 = truth(&h.sim);
    set_goal_in_odometry(&mut h, w0, cfg.goal);
    h.play(&cfg.scenario)?;
    let gait_start = GaitShape::of(h.aic.controller());
    let info = run_info("gaitctl experiment navigate", &cfg.preset, &h.sim, cfg.seed)
        .with("ablation", format!("{:?}", cfg.ablation));
    start_recording(&mut h, cfg.record.as_deref(), info)?;
    let d0 = distance(w0, cfg.goal);
    // The path is sampled once per gait period, so it measures travel, not the body's sway
    // within a stride.
    let period = u64::from(cfg.preset.period_ticks());
    let mut path = 0.0;
    let (mut last, mut sampled) = (w0, w0);
    let ticks = (cfg.minutes * 60.0 / sim::DT).round() as u64;
    let mut turns = turns_of(&cfg.scenario, first_tick);
    let last_minute = ticks.saturating_sub((60.0 / sim::DT).round() as u64);
    let (mut whole, mut noticed) = (None, Vec::new());
    let mut lift_push = LiftPush::default();
    let mut course = CourseLog::new(w0, cfg.goal, period, (60.0 / sim::DT).round() as u64);
    for i in 1..=ticks {
        let k = first_tick + i - 1;
        if i == last_minute + 1 {
            whole = Some(h.feet().clone());
            h.restart_feet();
        }
        let out = h.tick()?;
        note_lifelong(&mut noticed, &out, k, first_tick);
        if out.observed.segment_changed && !out.observed.stage.is_babbling() {
            lift_push.add(h.aic.controller(), h.aic.reference());
            course.update(h.aic.controller().free_energy());
        }
        last = truth(&h.sim);
        course.tick(i, last, h.aic.controller().watch().median_surprise());
        for t in &mut turns {
            follow_turn(t, k, last, cfg.goal, period);
        }
        if i % period == 0 || i == ticks {
            path += (last.x - sampled.x).hypot(last.y - sampled.y);
            sampled = last;
        }
        on_tick(&h);
    }
    let d1 = distance(last, cfg.goal);
    h.finish_recording()?;
    Ok(NavigateReport {
        distance_toward_goal_m: d0 - d1,
        final_distance_m: d1,
        path_length_m: path,
        minutes: cfg.minutes,
        wall_seconds: wall.elapsed().as_secs_f64(),
        turns,
        feet: whole.map_or_else(|| h.feet().clone(), |w| w.merged(h.feet())),
        feet_last_minute: h.feet().clone(),
        gait_start,
        gait_end: GaitShape::of(h.aic.controller()),
        lift_push,
        course: course.finish(d0 - d1),
        noticed,
        situation_weights: h.aic.controller().situation_weights().to_vec(),
    })
}

/// What lifelong learning did at tick `k`: a change noticed, an on-site model's join.
fn note_lifelong(
    noticed: &mut Vec<Noticed>,
    out: &crate::harness::TickOutcome,
    k: u64,
    first_tick: u64,
) {
    if let Some(n) = &out.observed.notice {
        noticed.push(Noticed::at(out.observed.stage, k, first_tick, n));
    }
    let learning = noticed.iter_mut().rev().find(|n| n.increment.is_some());
    if let (Some(fit), Some(inc)) = (&out.fit, learning) {
        inc.joined_tick = Some(k);
        inc.heading_r2 = Some(fit.heading_r2);
    }
}

/// One tick `k` after the turn `t` (the pose after the tick's step).
fn follow_turn(t: &mut TurnRecovery, k: u64, pose: Pose2, goal: (f64, f64), period: u64) {
    if k < t.tick {
        return;
    }
    let err = heading_error(pose, goal).abs().to_degrees();
    let after = k - t.tick;
    if after == 0 {
        t.heading_error_deg = err;
        t.distance_at_turn_m = distance(pose, goal);
    }
    if after > 0 && t.periods_to_recover.is_none() && err < 20.0 {
        t.periods_to_recover = Some(after as f64 / period as f64);
    }
    if after <= 60 * period {
        t.distance_60_periods_later_m = distance(pose, goal);
    }
}

/// The goal, given in the frame of the robot's start `w0`, into the odometry frame the aic
/// navigates in.
fn set_goal_in_odometry(h: &mut Harness, w0: Pose2, goal: (f64, f64)) {
    let o = h.aic.pose();
    let turn = o.heading - w0.heading;
    let (dx, dy) = (goal.0 - w0.x, goal.1 - w0.y);
    h.aic.set_goal((
        o.x + turn.cos() * dx - turn.sin() * dy,
        o.y + turn.sin() * dx + turn.cos() * dy,
    ));
}

/// One [`TurnRecovery`] to follow per turn by hand in `scenario`.
fn turns_of(scenario: &Scenario, first_tick: u64) -> Vec<TurnRecovery> {
    scenario
        .events
        .iter()
        .filter(|e| {
            matches!(
                e.action,
                services::scenario::Action::Fault {
                    fault: services::faults::Fault::Turn { .. },
                    ..
                }
            )
        })
        .map(|e| TurnRecovery {
            tick: first_tick + e.tick,
            heading_error_deg: f64::NAN,
            periods_to_recover: None,
            distance_at_turn_m: f64::NAN,
            distance_60_periods_later_m: f64::NAN,
        })
        .collect()
}

/// A navigation's scenario: a file (no kills: the harness runs no processes), leg `paralyse`
/// held over `span` seconds, or none.
pub fn scenario(
    file: Option<&std::path::Path>,
    paralyse: Option<String>,
    span: (f64, f64),
    robot: &RobotFile,
    dt: f64,
) -> Result<Scenario, InputError> {
    match (file, paralyse) {
        (Some(path), _) => {
            let s = Scenario::load(path, robot, dt)?;
            match s.kills(0).first() {
                Some((k, p)) => Err(InputError::File {
                    path: path.to_path_buf(),
                    message: format!(
                        "kills `{}` at tick {k}: the harness runs no processes (play it on a stack: `gaitctl up --scenario`)",
                        p.name()
                    ),
                }),
                None => Ok(s),
            }
        }
        (None, Some(l)) => Ok(Scenario::paralysis(
            robot.leg_index(&l)?,
            span.0,
            span.1,
            dt,
        )),
        (None, None) => Ok(Scenario::default()),
    }
}
