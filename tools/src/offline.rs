//! `gaitctl offline`: Algorithm 1 over a recorded trace, streaming row by row.

use crate::error::CliError;
use clap::Args;
use std::path::PathBuf;

/// `gaitctl offline`.
#[derive(Args)]
pub struct OfflineArgs {
    /// World model JSON (docs/FORMATS.md).
    #[arg(long, value_name = "WM.json")]
    pub world_model: PathBuf,
    /// Recorded trace: gamma_0..gamma_{M-1},yref_0..yref_{M-1}, one row per tick.
    #[arg(long, value_name = "IN.csv")]
    pub trace: PathBuf,
    /// Commands, one row per tick; written whole or not at all.
    #[arg(long, value_name = "OUT.csv")]
    pub out: PathBuf,
    /// Preset: phantomx-sim, daisy, or a path to a preset TOML file.
    #[arg(
        long,
        default_value = "phantomx-sim",
        value_name = "phantomx-sim|daisy|FILE.toml"
    )]
    pub preset: String,
    /// Table I ablation: closed-multi, closed-single, open-multi, open-single, open-loop-literal-multi.
    #[arg(long, default_value = "closed-multi")]
    pub ablation: gait::Ablation,
    /// The robot whose `[sensors]` ranges the trace's readings must lie in.
    #[command(flatten)]
    pub robot: crate::args::RobotArg,
}

/// Runs `gaitctl offline`.
pub fn run(a: OfflineArgs) -> Result<(), CliError> {
    let preset = services::presets::load(&a.preset)?;
    let (robot, _) = a.robot.load()?;
    let ticks = experiment::offline::run(&experiment::offline::OfflineConfig {
        world_model: &a.world_model,
        trace: &a.trace,
        out: &a.out,
        preset: &preset,
        ablation: a.ablation,
        robot: &robot,
    })?;
    eprintln!("gaitctl offline: {ticks} ticks -> {}", a.out.display());
    Ok(())
}
