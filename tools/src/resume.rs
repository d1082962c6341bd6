//! The checkpoint a command continues: its preset (`--preset`, or the shipped one it names) and,
//! learning on with `--more-increments`, the checked resume (`walk --resume`, `up --checkpoint`).

use crate::args::{BootstrapArgs, RobotArg};
use crate::error::CliError;

/// The preset a checkpoint was made with: `--preset` if given (it must be that one, by name),
/// or the shipped preset it names.
pub fn checkpoint_preset(
    path: &std::path::Path,
    cp: &gait::world_model::Checkpoint,
    preset: Option<&str>,
) -> Result<gait::Preset, CliError> {
    let preset = match preset {
        Some(p) => services::presets::load(p)?,
        None => services::presets::load(&cp.preset).map_err(|e| {
            CliError::input(format!(
                "{}: {e} (a checkpoint bootstrapped with a preset file needs --preset FILE)",
                path.display()
            ))
        })?,
    };
    if preset.name != cp.preset {
        return Err(CliError::input(format!(
            "{}: bootstrapped with preset `{}`, but --preset is `{}`",
            path.display(),
            cp.preset,
            preset.name
        )));
    }
    Ok(preset)
}

/// `walk --resume PATH --more-increments K`: the checkpoint, checked against the preset and
/// the robot, and the preset whose B counts its models and the K new increments.
pub fn resumed(
    path: &std::path::Path,
    preset: Option<&str>,
    bootstrap: &BootstrapArgs,
    robot: &RobotArg,
    robot_text: &str,
) -> Result<(services::resume::Resume, gait::Preset), CliError> {
    let (cp, _) = services::files::read_checkpoint(path)?;
    let preset = bootstrap.apply(checkpoint_preset(path, &cp, preset)?)?;
    let more = bootstrap.more_increments.unwrap_or(0);
    services::resume::Resume::open(path, preset, &robot.robot, robot_text, more)
        .map_err(|e| CliError::input(e.to_string()))
}
