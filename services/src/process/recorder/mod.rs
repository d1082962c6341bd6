//! The `recorder` process (`gaitctl up --record DIR`): every frame of every stream, the aic's
//! replay log and the processes' log lines into numbered MCAP files of the run. It is never
//! woken by a frame: it polls at its own pace, so the loop never waits on it, and counts per
//! channel what it could not take. Restartable on its own like the learner: a restarted
//! recorder starts the next numbered file and goes on where the last one's last complete chunk
//! ended.

pub mod shell;
pub mod task;

pub use crate::stack::state_dir::RecorderStatus;
pub use task::{Gaps, RecorderState};
