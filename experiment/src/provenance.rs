//! Where a world model came from: the preset, the robot (named and hashed), the sensors, the
//! ridge, the engine, the seed and what was run, written into every world model and checkpoint
//! a walk learns (docs/FORMATS.md).

use crate::error::{OutputError, create_dir};
use crate::harness::Harness;
use crate::walk::WalkConfig;
use gait::world_model::{Provenance, WorldModel};
use std::path::{Path, PathBuf};

/// The provenance of what `cfg`'s walk learned in `h`, on the robot named `robot` (a shipped
/// name or a file) whose text is `robot_text`.
pub fn of_walk(cfg: &WalkConfig, robot: &str, robot_text: &str, h: &Harness) -> Provenance {
    let (n, m, _) = h.aic.controller().sizes();
    Provenance {
        preset: Some(cfg.preset.name.clone()),
        robot: Some(robot.to_string()),
        robot_hash: Some(services::files::crc32_label(robot_text.as_bytes())),
        joint_names: cfg.robot.joint_names(),
        sensor_names: (0..m).map(gait::sensors::sensor_name).collect(),
        sensor_units: (0..m)
            .map(|i| gait::sensors::sensor_unit(i).to_string())
            .collect(),
        ridge: cfg.preset.bayes.ridge(cfg.preset.bootstrap.ridge),
        engine: Some(cfg.engine.name().to_string()),
        seed: Some(cfg.seed),
        samples_per_model: h.learner.samples_per_model(),
        note: Some(match &cfg.resume {
            None => format!(
                "gaitctl experiment walk on {}, {}, {n} joints, goal {:?} in the robot's frame",
                cfg.terrain, cfg.engine, cfg.goal
            ),
            Some(r) => format!(
                "gaitctl experiment walk --resume: models 1–{} from a checkpoint, the rest learned on {}, {}, goal {:?} in the robot's frame",
                r.models.len(),
                cfg.terrain,
                cfg.engine,
                cfg.goal
            ),
        }),
    }
}

/// Writes what `h`'s controller learned into `out`: `world_model.json` and `checkpoint.json`,
/// each with `provenance`; returns their paths.
pub fn save_walk(
    out: &Path,
    h: &Harness,
    provenance: Provenance,
) -> Result<(PathBuf, PathBuf), OutputError> {
    create_dir(out)?;
    let ctl = h.aic.controller();
    let wm = WorldModel::from_models(ctl.sizes(), ctl.models(), Some(provenance.clone()));
    let (wm_path, cp_path) = (out.join("world_model.json"), out.join("checkpoint.json"));
    services::files::write_world_model(&wm_path, &wm)?;
    let checkpoint = services::files::checkpoint_of(ctl, Some(provenance));
    services::files::write_checkpoint(&cp_path, &checkpoint)?;
    Ok((wm_path, cp_path))
}
