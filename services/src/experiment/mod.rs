//! The experiments of docs/DESIGN.md §5 on the simulated robot: `walk` (bootstrapping from the
//! zero gait, paper Fig. 2) and `navigate` (deploying a checkpoint, Table I's runs).

use crate::harness::{Harness, HarnessError};
use crate::process::aic::AicTask;
use gait::reference::{Pose2, Strategy};
use gait::{Ablation, Controller, Preset, Stage, Start};
use hal::robot::RobotFile;
use serde::Serialize;
use sim::{Engine, Sim, Terrain};
use std::time::Instant;

mod diagnosis;
pub use diagnosis::{Course, CourseLog, CourseVerdict, GaitShape, LiftPush, MinuteOfCourse};
use diagnosis::{distance, heading_error};

/// What `experiment walk` runs.
#[derive(Clone, Debug)]
pub struct WalkConfig {
    /// With the bootstrap schedule (increments, stage lengths) as it should run.
    pub preset: Preset,
    /// The robot.
    pub robot: RobotFile,
    /// The ground.
    pub terrain: Terrain,
    /// The physics engine.
    pub engine: Engine,
    /// In the robot's frame (x forward, y left), re-anchored at each tracking stage's start.
    pub goal: (f64, f64),
    /// Seeds the babbling, the camera's noise and rough ground.
    pub seed: u64,
    /// Record the run into this MCAP file.
    pub record: Option<std::path::PathBuf>,
    /// Continue this deployed checkpoint with more increments instead of bootstrapping from
    /// the zero gait (`walk --resume`): the preset's B counts its models and the new ones.
    pub resume: Option<crate::resume::Resume>,
}

impl WalkConfig {
    /// The experiments' bootstrap from the zero gait (Table I's, and `experiment seeds`'): flat
    /// ground, each tracking stage toward a goal 20 m ahead, no recording.
    pub fn bootstrap(preset: Preset, robot: RobotFile, engine: Engine, seed: u64) -> Self {
        WalkConfig {
            preset,
            robot,
            terrain: Terrain::Flat,
            engine,
            goal: (20.0, 0.0),
            seed,
            record: None,
            resume: None,
        }
    }
}

/// One increment of a bootstrap.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct IncrementReport {
    /// The increment, from 1.
    pub index: u32,
    /// Its babbling periods.
    pub babble_periods: u32,
    /// Its tracking periods.
    pub track_periods: u32,
    /// Reduction of the distance to the goal during the tracking stage (ground truth).
    pub distance_toward_goal_m: f64,
    /// How long its fit took, ms.
    pub fit_ms: f64,
    /// Heading velocity, period mean, 5-fold cross-validated over babbling periods.
    pub heading_r2: f64,
    /// Heading velocity, period mean, R² in-sample.
    pub heading_r2_in_sample: f64,
    /// Every modality's period mean, 5-fold cross-validated, by name: the pose's five (head,
    /// side, roll, pitch, yaw) and the 18 efforts.
    pub r2_by_modality: std::collections::BTreeMap<String, f64>,
    /// The gait at the end of its tracking stage, and the coupling its models found.
    pub gait: GaitShape,
}

/// What `experiment walk` reports.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct WalkReport {
    /// Every increment.
    pub increments: Vec<IncrementReport>,
    /// The last increment's distance toward the goal.
    pub final_distance_toward_goal_m: f64,
    /// Simulated time, s.
    pub sim_seconds: f64,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// Where the run is, for a progress display.
pub struct Progress {
    /// The stage.
    pub stage: Stage,
    /// The tick.
    pub tick: u64,
    /// Gait periods so far.
    pub period: u64,
    /// This tracking stage's progress toward its goal, m.
    pub distance_toward_goal_m: f64,
}

/// The goal `rel` (robot frame) seen from `pose`, in the pose's frame.
fn anchor(pose: Pose2, rel: (f64, f64)) -> (f64, f64) {
    let (c, s) = (pose.heading.cos(), pose.heading.sin());
    (
        pose.x + c * rel.0 - s * rel.1,
        pose.y + s * rel.0 + c * rel.1,
    )
}

/// Why an experiment stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A tick failed.
    #[error(transparent)]
    Tick(#[from] HarnessError),
    /// The checkpoint's state does not fit the preset.
    #[error("cannot restore the checkpoint: {0}")]
    Restore(#[from] gait::RestoreError),
    /// The recording could not be written.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// The simulator could not be built on the engine asked for.
    #[error(transparent)]
    Engine(#[from] sim::EngineError),
}

/// Starts recording the harness into `path`, if asked: the run described as `command` under
/// `preset` on `robot`.
pub fn start_recording(
    h: &mut Harness,
    path: Option<&std::path::Path>,
    info: crate::record::RunInfo,
) -> Result<(), crate::record::RecordError> {
    let Some(path) = path else { return Ok(()) };
    let m = h.aic.controller().sizes().1;
    let writer = crate::record::RunWriter::create(path, &info, m)?;
    h.record(writer)
}

/// What a harness recording says about its run on `sim`.
pub fn run_info(command: &str, preset: &Preset, sim: &Sim, seed: u64) -> crate::record::RunInfo {
    crate::record::RunInfo::new("harness", command)
        .with("preset", &preset.name)
        .with("robot", &sim.robot().name)
        .with("terrain", format!("{:?}", sim.terrain()))
        .with("seed", seed)
        .with("engine", sim.engine().name())
        .with("clock", "harness")
}

fn truth(sim: &Sim) -> Pose2 {
    let b = sim.body_state();
    Pose2 {
        x: b.position[0],
        y: b.position[1],
        heading: b.heading,
    }
}

/// Bootstraps a world model from the zero gait, or continues a checkpoint with more
/// increments (`cfg.resume`); returns the report and the harness at the end (its controller
/// holds the world model and the state for the checkpoint).
pub fn walk(
    cfg: &WalkConfig,
    mut progress: impl FnMut(&Progress),
) -> Result<(WalkReport, Harness), ExperimentError> {
    let wall = Instant::now();
    let sim = Sim::with_engine(&cfg.robot, cfg.terrain, cfg.engine)?;
    let (ctl, first_tick) = match &cfg.resume {
        Some(r) => r.controller(&cfg.preset)?,
        None => {
            let ctl = Controller::new(&cfg.preset, Ablation::default(), cfg.seed, Start::Bootstrap);
            (ctl, 0)
        }
    };
    let mut last_stage = ctl.stage();
    let aic = AicTask::new(ctl, Strategy::Turngo, cfg.goal);
    let mut h = Harness::new(&cfg.robot, sim, aic, first_tick, cfg.seed);
    if let Some(r) = &cfg.resume {
        h.learner = r.learner(&cfg.preset);
    }
    let command = match cfg.resume {
        Some(_) => "gaitctl experiment walk --resume",
        None => "gaitctl experiment walk",
    };
    let info = run_info(command, &cfg.preset, &h.sim, cfg.seed);
    start_recording(&mut h, cfg.record.as_deref(), info)?;
    let b = &cfg.preset.bootstrap;
    let mut increments: Vec<IncrementReport> = Vec::new();
    // (goal in world coordinates, distance at the stage's start) while tracking.
    let mut tracking: Option<((f64, f64), f64)> = None;
    let mut fits = Vec::new();
    let rel = cfg.goal;
    loop {
        let mut entered_track = None;
        let out = h.tick_with(|aic, observed, sim| {
            if let Stage::Track {
                increment,
                periods: 0,
            } = observed.stage
                && observed.babble_complete
            {
                aic.set_goal(anchor(aic.pose(), rel));
                let goal = anchor(truth(sim), rel);
                entered_track = Some((increment, goal, distance(truth(sim), goal)));
            }
        })?;
        if let Some(f) = out.fit {
            fits.push(f);
        }
        let stage = out.observed.stage;
        if let (Stage::Track { increment, .. }, false) =
            (last_stage, matches!(stage, Stage::Track { .. }))
        {
            let (goal, d0) = tracking.take().expect("a tracking stage began");
            let fit = fits.iter().find(|f| f.increment == increment).cloned();
            increments.push(IncrementReport {
                index: increment,
                babble_periods: b.babble_periods,
                track_periods: b.track_periods,
                distance_toward_goal_m: d0 - distance(truth(&h.sim), goal),
                fit_ms: fit.as_ref().map_or(f64::NAN, |f| f.fit_ms),
                heading_r2: fit.as_ref().map_or(f64::NAN, |f| f.heading_r2),
                heading_r2_in_sample: fit.as_ref().map_or(f64::NAN, |f| f.heading_r2_in_sample),
                r2_by_modality: fit.as_ref().map_or_else(Default::default, |f| {
                    let names = (0..f.r2_by_modality.len()).map(gait::sensors::sensor_name);
                    names.zip(f.r2_by_modality.iter().copied()).collect()
                }),
                gait: GaitShape::of(h.aic.controller()),
            });
        }
        if let Some((_, goal, d0)) = entered_track {
            tracking = Some((goal, d0));
        }
        let toward = tracking.map_or(0.0, |(g, d0)| d0 - distance(truth(&h.sim), g));
        let period = u64::from(cfg.preset.period_ticks());
        if out.tick.k % period == 0 {
            progress(&Progress {
                stage,
                tick: out.tick.k,
                period: (out.tick.k - first_tick) / period,
                distance_toward_goal_m: toward,
            });
        }
        last_stage = stage;
        if stage == Stage::Deploy {
            break;
        }
    }
    let report = WalkReport {
        final_distance_toward_goal_m: increments.last().map_or(0.0, |i| i.distance_toward_goal_m),
        increments,
        sim_seconds: h.sim.time(),
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    h.finish_recording()?;
    Ok((report, h))
}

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
    /// In the frame of the robot's start: at the origin, facing +x.
    pub goal: (f64, f64),
    /// Duration, minutes.
    pub minutes: f64,
    /// How the reference is made.
    pub strategy: Strategy,
    /// Table I's ablation.
    pub ablation: Ablation,
    /// Faults, goal and strategy changes, e-stops, from the navigation's first tick.
    pub scenario: crate::scenario::Scenario,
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
    let sim = Sim::with_engine(&cfg.robot, cfg.terrain, cfg.engine)?;
    let aic = AicTask::new(ctl, cfg.strategy, (0.0, 0.0));
    let mut h = Harness::new(&cfg.robot, sim, aic, first_tick, cfg.seed);
    // The goal, given in the start frame, into the odometry frame the aic navigates in.
    let (w0, o) = (truth(&h.sim), h.aic.pose());
    let turn = o.heading - w0.heading;
    let (dx, dy) = (cfg.goal.0 - w0.x, cfg.goal.1 - w0.y);
    h.aic.set_goal((
        o.x + turn.cos() * dx - turn.sin() * dy,
        o.y + turn.sin() * dx + turn.cos() * dy,
    ));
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
    let mut turns: Vec<TurnRecovery> = cfg
        .scenario
        .events
        .iter()
        .filter(|e| {
            matches!(
                e.action,
                crate::scenario::Action::Fault {
                    fault: crate::faults::Fault::Turn { .. },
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
        .collect();
    let last_minute = ticks.saturating_sub((60.0 / sim::DT).round() as u64);
    let mut whole = None;
    let mut lift_push = LiftPush::default();
    let mut course = CourseLog::new(w0, cfg.goal, period, (60.0 / sim::DT).round() as u64);
    for i in 1..=ticks {
        let k = first_tick + i - 1;
        if i == last_minute + 1 {
            whole = Some(h.feet().clone());
            h.restart_feet();
        }
        let out = h.tick()?;
        if out.observed.segment_changed && !out.observed.stage.is_babbling() {
            lift_push.add(h.aic.controller(), h.aic.reference());
            course.update(h.aic.controller().free_energy());
        }
        last = truth(&h.sim);
        course.tick(i, last);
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
    })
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
