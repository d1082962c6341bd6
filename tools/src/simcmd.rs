//! `gaitctl sim …`: the simulated robot on its own.

use crate::args::{JsonArg, RunArgs};
use crate::error::CliError;
use crate::output;
use clap::Subcommand;
use experiment::tripod::{TripodConfig, TripodReport, tripod};

#[derive(Subcommand)]
pub enum SimCommand {
    /// Walk the hand-tuned open-loop tripod (the baseline for every learned gait) and report
    /// distance, heading change and real-time factor.
    Tripod {
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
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
        run: RunArgs,
        #[command(flatten)]
        json: JsonArg,
    },
}

/// Runs a `gaitctl sim` command.
pub fn run(cmd: SimCommand) -> Result<(), CliError> {
    let SimCommand::Tripod {
        seconds,
        paralyse,
        sweep,
        lift,
        run,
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
    let (robot, _) = run.robot.load()?;
    let held = match &paralyse {
        Some(leg) => Some(robot.leg_index(leg).map_err(CliError::input)?),
        None => None,
    };
    let cfg = TripodConfig {
        terrain: run.terrain.terrain(run.seed)?,
        engine: run.engine.engine()?,
        seed: run.seed,
        robot,
        seconds,
        held,
        sweep,
        lift,
        record: run.record.path,
    };
    let report = tripod(&cfg)?;
    output::print(json, &report, |r| text(r, &cfg, paralyse.as_deref()));
    Ok(())
}

fn text(r: &TripodReport, cfg: &TripodConfig, paralysed: Option<&str>) -> String {
    let f = &r.feet;
    format!(
        "tripod on {}, {}, for {:.1} s{}: {:+.3} m forward, heading {:+.1}°, {:.1} m sideways; {:.0}× real time ({:.2} s wall)\n\
         feet over {} periods: clearance {:.1} cm, swinging {:.0} % of a period, stride {:.1} cm (means over the legs)\n",
        cfg.terrain,
        cfg.engine,
        r.sim_seconds,
        paralysed.map_or(String::new(), |l| format!(" with {l} paralysed")),
        r.distance_m,
        r.heading_change_deg,
        r.sideways_m,
        r.real_time_factor,
        r.wall_seconds,
        f.periods,
        100.0 * f.mean_clearance_m,
        100.0 * f.mean_swing_share,
        100.0 * f.mean_stride_m
    )
}
