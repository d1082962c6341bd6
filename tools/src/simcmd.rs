//! `gaitctl sim …`: the simulated robot on its own.

use crate::args::{EngineArg, RecordArg, RobotArg, TerrainArg};
use crate::error::CliError;
use clap::Subcommand;
use services::faults::HalFaults;
use services::process::hal::{HalConfig, HalTask};
use sim::{JointState, Sim};
use std::time::Instant;

#[derive(Subcommand)]
pub enum SimCommand {
    /// Walk the hand-tuned open-loop tripod (the baseline for every learned gait) and report
    /// distance, heading change and real-time factor.
    Tripod {
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        #[command(flatten)]
        terrain: TerrainArg,
        #[command(flatten)]
        engine: EngineArg,
        /// Seeds the rough terrain.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Hold this leg at its standing pose for the whole run (the HAL's hold, as `gaitctl
        /// fault paralyse`): L1 L2 L3 R1 R2 R3.
        #[arg(long, value_name = "LEG")]
        paralyse: Option<String>,
        /// Scale of the coxa sweep, 0..1 (1: ±0.32 rad, the baseline).
        #[arg(long, default_value_t = 1.0)]
        sweep: f64,
        /// Scale of the femur lift, 0..1 (1: 0.25 rad, the baseline).
        #[arg(long, default_value_t = 1.0)]
        lift: f64,
        #[command(flatten)]
        robot: RobotArg,
        #[command(flatten)]
        record: RecordArg,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `gaitctl sim` command.
pub fn run(cmd: SimCommand) -> Result<(), CliError> {
    let SimCommand::Tripod {
        seconds,
        terrain,
        engine,
        seed,
        paralyse,
        sweep,
        lift,
        robot,
        record,
        json,
    } = cmd;
    for (flag, value) in [("--sweep", sweep), ("--lift", lift)] {
        if !(0.0..=1.0).contains(&value) {
            return Err(CliError::input(format!(
                "{flag} {value}: expected a scale in 0..1 (the command space is |v| <= 1)"
            )));
        }
    }
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CliError::input(format!(
            "--seconds {seconds}: expected a duration > 0"
        )));
    }
    let (robot, _) = robot.load()?;
    let terrain = terrain.terrain(seed)?;
    let held = match &paralyse {
        Some(leg) => 1 << robot.leg_index(leg).map_err(CliError::input)?,
        None => 0,
    };
    let mut sim = Sim::with_engine(&robot, terrain, engine.engine()?).map_err(CliError::input)?;
    let start = sim.body_state();
    let ticks = (seconds / sim::DT).round() as u64;
    // The tripod's commands through the HAL, as on the robot: it is settled at the standing
    // pose, so the soft start is one tick.
    let hal_cfg = HalConfig {
        soft_start_ticks: 1,
        ..HalConfig::default()
    };
    let mut hal = HalTask::new(&robot, hal_cfg, &robot.standing_pose());
    hal.step(None, 0.0);
    let faults = HalFaults {
        held,
        ..HalFaults::default()
    };
    let mut joints = vec![JointState::default(); sim.joint_count()];
    let mut command = ipc_schema::frames::MotorCommand {
        n: sim.joint_count() as u32,
        ..Default::default()
    };
    let mut recording = record
        .path
        .as_deref()
        .map(|p| TripodRecording::create(p, &robot, terrain, seed, &sim))
        .transpose()?;
    // What the feet do, each whole tripod period after the first.
    let per = (sim::tripod::PERIOD / sim::DT).round() as u64;
    let mut feet = sim::feet::FootTracker::new(&sim);
    let mut period = vec![sim::feet::LegPeriod::default(); robot.legs.len()];
    let mut feet_summary = sim::feet::FeetSummary::default();
    let wall = Instant::now();
    for k in 0..ticks {
        let n = command.n as usize;
        sim::tripod::command_scaled(sim.time(), sweep, lift, &mut command.v[..n]);
        command.tick = k;
        sim.joint_states(&mut joints);
        hal.set_faults(faults, &joints);
        sim.step(hal.step(Some(&command), sim.body_state().tilt));
        feet.observe(&sim);
        if (k + 1) % per == 0 {
            feet.end_period(&mut period);
            if k + 1 > per {
                feet_summary.add(&period);
            }
        }
        if let Some(r) = &mut recording {
            r.tick(k, &command, &mut hal, &sim, &mut joints)?;
        }
    }
    if let Some(r) = recording {
        r.writer.finish()?;
    }
    let wall_seconds = wall.elapsed().as_secs_f64();
    let end = sim.body_state();
    // Forward displacement: along the starting heading.
    let (dx, dy) = (
        end.position[0] - start.position[0],
        end.position[1] - start.position[1],
    );
    let distance = dx * start.heading.cos() + dy * start.heading.sin();
    let heading_change = gait::reference::wrap_angle(end.heading - start.heading).to_degrees();
    let sim_seconds = ticks as f64 * sim::DT;
    let rtf = sim_seconds / wall_seconds;
    if json {
        println!(
            "{}",
            serde_json::json!({
                "engine": sim.engine().name(),
                "distance_m": distance,
                "heading_change_deg": heading_change,
                "sim_seconds": sim_seconds,
                "wall_seconds": wall_seconds,
                "real_time_factor": rtf,
                "feet": feet_summary,
            })
        );
    } else {
        println!(
            "tripod on {}, {}, for {sim_seconds:.1} s{}: {distance:+.3} m forward, heading {heading_change:+.1}°, {:.1} m sideways; {rtf:.0}× real time ({wall_seconds:.2} s wall)",
            sim.terrain(),
            sim.engine(),
            paralyse.map_or(String::new(), |l| format!(" with {l} paralysed")),
            -dx * start.heading.sin() + dy * start.heading.cos(),
        );
        println!(
            "feet over {} periods: clearance {:.1} cm, swinging {:.0} % of a period, stride {:.1} cm (means over the legs)",
            feet_summary.periods,
            100.0 * feet_summary.mean_clearance_m,
            100.0 * feet_summary.mean_swing_share,
            100.0 * feet_summary.mean_stride_m
        );
    }
    Ok(())
}

/// A tripod run into an MCAP file: the ticks, the commands, the servos' feedback and the pose
/// reader's odometry, in simulated time.
struct TripodRecording {
    writer: services::record::RunWriter,
    camera: sim::t265::T265Emulator,
    pose: services::process::pose::PoseTask,
}

impl TripodRecording {
    fn create(
        path: &std::path::Path,
        robot: &hal::robot::RobotFile,
        terrain: sim::Terrain,
        seed: u64,
        sim: &Sim,
    ) -> Result<Self, CliError> {
        let info = services::record::RunInfo::new("harness", "gaitctl sim tripod")
            .with("robot", &robot.name)
            .with("terrain", format!("{terrain:?}"))
            .with("seed", seed)
            .with("engine", sim.engine().name());
        let m = gait::sensors::POSE_MODALITIES + robot.joint_count();
        Ok(TripodRecording {
            writer: services::record::RunWriter::create(path, &info, m)?,
            camera: sim::t265::T265Emulator::new(sim),
            pose: services::process::pose::PoseTask::new(robot.t265.mount, seed),
        })
    }

    fn tick(
        &mut self,
        k: u64,
        command: &ipc_schema::frames::MotorCommand,
        hal: &mut HalTask,
        sim: &Sim,
        joints: &mut [JointState],
    ) -> Result<(), CliError> {
        let ns = k * services::process::clock::DT_NS;
        // The tripod has no CPG: the tick says only when.
        let tick = ipc_schema::frames::Tick {
            k,
            t_ns: ns,
            ..Default::default()
        };
        self.writer.frame_at(&tick, ns)?;
        self.writer.frame_at(command, ns)?;
        sim.joint_states(joints);
        self.writer.frame_at(&hal.feedback(k + 1, joints, 0), ns)?;
        let sample = self.camera.sample(sim);
        if let Some(o) = self.pose.step(k + 1, &sample) {
            self.writer.frame_at(&o, ns)?;
        }
        Ok(())
    }
}
