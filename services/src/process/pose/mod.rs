//! The `pose` process: the T265 reader. Each camera sample becomes body-frame odometry;
//! samples with no tracking or a NaN are rejected and counted, and the aic keeps the last good
//! one. Every sample, good or not, ends the reader's part of its tick (`tick_done`).

pub mod shell;
pub mod task;

pub use task::{CameraVerdict, PoseTask};
