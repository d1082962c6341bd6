//! `experiment walk`: bootstrapping a world model from the zero gait (paper Fig. 2,
//! docs/DESIGN.md §5), or learning on from a deployed checkpoint.

use crate::diagnosis::{GaitShape, distance};
use crate::error::ExperimentError;
use crate::harness::Harness;
use crate::recording::{run_info, start_recording, truth};
use gait::reference::Pose2;
use gait::reference::Strategy;
use gait::{Ablation, Controller, Preset, Stage, Start};
use hal::robot::RobotFile;
use serde::Serialize;
use services::process::aic::AicTask;
use services::process::learner::FitReport;
use sim::sensing::Sensing;
use sim::{Engine, Sim, Terrain};
use std::time::Instant;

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
    /// What the robot senses (`--sensing`).
    pub sensing: Sensing,
    /// In the robot's frame (x forward, y left), re-anchored at each tracking stage's start.
    pub goal: (f64, f64),
    /// Seeds the babbling, the camera's noise and rough ground.
    pub seed: u64,
    /// Record the run into this MCAP file.
    pub record: Option<std::path::PathBuf>,
    /// Continue this deployed checkpoint with more increments instead of bootstrapping from
    /// the zero gait (`walk --resume`): the preset's B counts its models and the new ones.
    pub resume: Option<services::resume::Resume>,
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
            sensing: Sensing::Ideal,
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

/// Bootstraps a world model from the zero gait, or continues a checkpoint with more
/// increments (`cfg.resume`); returns the report and the harness at the end (its controller
/// holds the world model and the state for the checkpoint).
pub fn walk(
    cfg: &WalkConfig,
    mut progress: impl FnMut(&Progress),
) -> Result<(WalkReport, Harness), ExperimentError> {
    let wall = Instant::now();
    let (mut h, first_tick) = start(cfg)?;
    let mut last_stage = h.aic.controller().stage();
    let mut increments: Vec<IncrementReport> = Vec::new();
    // (goal in world coordinates, distance at the stage's start) while tracking.
    let mut tracking: Option<((f64, f64), f64)> = None;
    let mut fits = Vec::new();
    let rel = cfg.goal;
    let period = u64::from(cfg.preset.period_ticks());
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
        fits.extend(out.fit);
        let stage = out.observed.stage;
        if let (Stage::Track { increment, .. }, false) =
            (last_stage, matches!(stage, Stage::Track { .. }))
        {
            let (goal, d0) = tracking.take().expect("a tracking stage began");
            let fit = fits.iter().find(|f| f.increment == increment);
            let toward = d0 - distance(truth(&h.sim), goal);
            increments.push(increment_report(cfg, increment, toward, fit, &h));
        }
        if let Some((_, goal, d0)) = entered_track {
            tracking = Some((goal, d0));
        }
        if out.tick.k % period == 0 {
            progress(&Progress {
                stage,
                tick: out.tick.k,
                period: (out.tick.k - first_tick) / period,
                distance_toward_goal_m: tracking
                    .map_or(0.0, |(g, d0)| d0 - distance(truth(&h.sim), g)),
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

/// The harness a walk starts from (the zero gait, or the checkpoint it resumes), recording if
/// asked, and its first tick.
fn start(cfg: &WalkConfig) -> Result<(Harness, u64), ExperimentError> {
    let mut sim = Sim::with_engine(&cfg.robot, cfg.terrain, cfg.engine)?;
    sim.set_sensing(cfg.sensing, cfg.seed);
    let (ctl, first_tick) = match &cfg.resume {
        Some(r) => r.controller(&cfg.preset)?,
        None => {
            let ctl = Controller::new(&cfg.preset, Ablation::default(), cfg.seed, Start::Bootstrap);
            (ctl, 0)
        }
    };
    let aic = AicTask::new(ctl, Strategy::Turngo, cfg.goal);
    let mut h = Harness::new(&cfg.robot, sim, aic, first_tick, cfg.seed);
    if let Some(r) = &cfg.resume {
        h.learner = services::process::learner::LearnerTask::resuming(r, &cfg.preset);
    }
    let command = match cfg.resume {
        Some(_) => "gaitctl experiment walk --resume",
        None => "gaitctl experiment walk",
    };
    let info = run_info(command, &cfg.preset, &h.sim, cfg.seed);
    start_recording(&mut h, cfg.record.as_deref(), info)?;
    Ok((h, first_tick))
}

/// The report of `increment`, whose tracking stage just ended `toward` metres nearer its goal.
fn increment_report(
    cfg: &WalkConfig,
    increment: u32,
    toward: f64,
    fit: Option<&FitReport>,
    h: &Harness,
) -> IncrementReport {
    let b = &cfg.preset.bootstrap;
    IncrementReport {
        index: increment,
        babble_periods: b.babble_periods,
        track_periods: b.track_periods,
        distance_toward_goal_m: toward,
        fit_ms: fit.map_or(f64::NAN, |f| f.fit_ms),
        heading_r2: fit.map_or(f64::NAN, |f| f.heading_r2),
        heading_r2_in_sample: fit.map_or(f64::NAN, |f| f.heading_r2_in_sample),
        r2_by_modality: fit.map_or_else(Default::default, |f| {
            let names = (0..f.r2_by_modality.len()).map(gait::sensors::sensor_name);
            names.zip(f.r2_by_modality.iter().copied()).collect()
        }),
        gait: GaitShape::of(h.aic.controller()),
    }
}
