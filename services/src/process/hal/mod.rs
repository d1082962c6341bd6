//! The `hal` process: the servo HAL. Each tick of the clock it applies that tick's command, or
//! counts it missing: after 3 of its own ticks without one (aic dead or stalled) it holds the
//! standing pose until commands return. E-stop holds at once, survives any restart (`gaitctl
//! estop` keeps it in the state directory) and is left only by `resume`, through the soft
//! start. Every target is clamped to the robot file's limits and slew-limited.

pub mod deadman;
pub mod shell;
pub mod task;

pub use crate::stack::state_dir::{JointStatus, ServoStatus};

pub use task::{CommandVerdict, CommandWait, HalConfig, HalTask, ServoLink, SimAnswer};
