//! The `sim` process (simulator only): the physics world and the emulated T265. It answers each
//! of the HAL's joint-target requests with what the servos and the camera would report after
//! the step.

pub mod shell;
pub mod task;

pub use task::{SimReply, SimTask, apply_faults};
