//! The `learner` process: turns an increment's babbling samples into its model (it only fits;
//! the stage machine is the aic's). Nothing it receives is lost to a crash:
//!
//! - every sample goes into the babbling journal (`journal.jsonl`, fsynced) before it is used;
//! - the period-sample service keeps the increment's samples in its history, so a learner that
//!   restarts recovers what arrived while it was down; samples are deduplicated by
//!   (increment, index), the journal's last record being the newest it has. A sample lost for
//!   good (the whole stack restarted after a torn journal write) is reported, and the fit does
//!   without it;
//! - after every fit it writes the world model (`world_model.json`, atomically, checksummed).
//!
//! At start it replays the journal (fitting every complete increment again, which reproduces
//! the models exactly), checks the world-model file against that (a damaged one is refused,
//! kept as `world_model.json.refused`, and rewritten), and republishes the last model: the aic
//! takes it only if it is the one it waits for. When the disk is full, samples wait in memory,
//! the fits go on, and the backlog is journaled once space returns.

pub mod shell;
pub mod task;

pub use shell::{journal_path, world_model_path};
pub use task::{FitReport, LearnerTask, SampleError};
