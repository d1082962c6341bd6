//! The `aic` process: active inference and the stage machine. Each tick it assembles γ from the
//! newest valid servo feedback and odometry (frames with a NaN, the wrong size or from the
//! future are refused and counted), runs the controller and publishes the command. When
//! babbling ends it publishes the last sample and, in lockstep, withholds its command until the
//! learner's model has arrived (so the clock waits too: deterministic); in realtime it goes on
//! with the models it has and the new one joins at the first period boundary after it arrives.
//! Its checkpoint is written by a thread of its own, off the 10 ms path, whenever a model
//! joins, every gait period, and at the end.

pub mod checkpoint;
pub mod replay_log;
pub mod shell;
pub mod task;

pub use checkpoint::{CommandDigest, FinalReport};
pub use task::{
    AicTask, FrameError, OfferError, SampleLag, SensorLimits, StreamCounts, model_from_frame,
    model_to_frame, validate_feedback, validate_odometry,
};
