//! What a harness run records, and the ground truth it is measured by.

use crate::harness::Harness;
use gait::Preset;
use gait::reference::Pose2;
use sim::Sim;

/// Starts recording the harness into `path`, if asked: the run described as `command` under
/// `preset` on `robot`.
pub fn start_recording(
    h: &mut Harness,
    path: Option<&std::path::Path>,
    info: services::record::RunInfo,
) -> Result<(), services::record::RecordError> {
    let Some(path) = path else { return Ok(()) };
    let m = h.aic.controller().sizes().1;
    let writer = services::record::RunWriter::create(path, &info, m)?;
    h.record(writer)
}

/// What a harness recording says about its run on `sim`.
pub fn run_info(command: &str, preset: &Preset, sim: &Sim, seed: u64) -> services::record::RunInfo {
    services::record::RunInfo::new("harness", command)
        .with("preset", &preset.name)
        .with("robot", &sim.robot().name)
        .with("terrain", format!("{:?}", sim.terrain()))
        .with("seed", seed)
        .with("engine", sim.engine().name())
        .with("clock", "harness")
}

/// The robot's ground-truth pose in the plane.
pub fn truth(sim: &Sim) -> Pose2 {
    let b = sim.body_state();
    Pose2 {
        x: b.position[0],
        y: b.position[1],
        heading: b.heading,
    }
}
