//! Learning on from a deployed checkpoint (`experiment walk --resume CHECKPOINT
//! --more-increments K`, `gaitctl up --checkpoint FILE --more-increments K`): the checkpoint,
//! checked against the preset and the robot, its controller babbling again around its gait and a
//! learner that continues its world model. The harness and the stack start from the same two.

use gait::{Controller, Preset};

/// A deployed controller that learns on (`experiment walk --resume CHECKPOINT`).
#[derive(Clone, Debug)]
pub struct Resume {
    /// The checkpoint, as read.
    pub checkpoint: gait::world_model::Checkpoint,
    /// Its models.
    pub models: Vec<gait::ForwardModel>,
}

/// Why a checkpoint cannot be continued with more increments.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// The checkpoint cannot be read.
    #[error(transparent)]
    Read(#[from] crate::files::ReadError),
    /// It was made with another preset.
    #[error("{path}: made with preset `{found}`, not `{expected}`")]
    Preset {
        /// The checkpoint.
        path: std::path::PathBuf,
        /// The preset it names.
        found: String,
        /// The preset given.
        expected: String,
    },
    /// It was made with another robot (by its file's CRC).
    #[error("{path}: made with robot `{found}` ({found_hash}), not `{expected}` ({expected_hash})")]
    Robot {
        /// The checkpoint.
        path: std::path::PathBuf,
        /// The robot its provenance names.
        found: String,
        /// That robot file's CRC.
        found_hash: String,
        /// The robot given.
        expected: String,
        /// Its file's CRC.
        expected_hash: String,
    },
    /// No increment asked for.
    #[error("--more-increments 0: expected at least 1")]
    NoMore,
    /// More models than a world model holds.
    #[error(
        "{path}: {more} more increments after its {models} models make {total}; a world model holds at most {max}"
    )]
    TooMany {
        /// The checkpoint.
        path: std::path::PathBuf,
        /// Its models.
        models: usize,
        /// Increments asked for.
        more: u32,
        /// Models after them.
        total: usize,
        /// `ipc_schema::limits::B_MAX`.
        max: usize,
    },
    /// Its controller cannot continue (still bootstrapping, or a state that does not fit).
    #[error("{path}: {source}")]
    Restore {
        /// The checkpoint.
        path: std::path::PathBuf,
        /// Why.
        source: gait::RestoreError,
    },
}

impl Resume {
    /// Reads the checkpoint at `path` to continue with `more` increments under `preset` (the
    /// one it was made with, by name) on the robot `robot_name` whose file is `robot_text`; returns it with
    /// the preset whose B counts its models and the new increments.
    pub fn open(
        path: &std::path::Path,
        mut preset: Preset,
        robot_name: &str,
        robot_text: &str,
        more: u32,
    ) -> Result<(Resume, Preset), ResumeError> {
        let (checkpoint, models) = crate::files::read_checkpoint(path)?;
        let path = path.to_path_buf();
        if checkpoint.preset != preset.name {
            return Err(ResumeError::Preset {
                path,
                found: checkpoint.preset,
                expected: preset.name,
            });
        }
        let expected_hash = crate::files::crc32_label(robot_text.as_bytes());
        if let Some(p) = &checkpoint.world_model.provenance
            && let Some(found_hash) = &p.robot_hash
            && *found_hash != expected_hash
        {
            return Err(ResumeError::Robot {
                path,
                found: p.robot.clone().unwrap_or_else(|| "unnamed".into()),
                found_hash: found_hash.clone(),
                expected: robot_name.into(),
                expected_hash,
            });
        }
        if more == 0 {
            return Err(ResumeError::NoMore);
        }
        let total = models.len() + more as usize;
        let max = ipc_schema::limits::B_MAX;
        if total > max {
            return Err(ResumeError::TooMany {
                path,
                models: models.len(),
                more,
                total,
                max,
            });
        }
        preset.bootstrap.increments = total as u32;
        let resume = Resume { checkpoint, models };
        if let Err(source) = resume.controller(&preset) {
            return Err(ResumeError::Restore { path, source });
        }
        Ok((resume, preset))
    }

    /// The controller that continues the checkpoint under `preset` (whose B is the checkpoint's
    /// models and the new increments), and the tick it continues at.
    pub fn controller(&self, preset: &Preset) -> Result<(Controller, u64), gait::RestoreError> {
        let cp = &self.checkpoint;
        let ctl = Controller::resume(
            preset,
            cp.ablation,
            cp.seed,
            self.models.clone(),
            cp.state.clone(),
        )?;
        Ok((ctl, cp.state.last_tick.map_or(0, |k| k + 1)))
    }
}
