//! The stack's processes (docs/DESIGN.md §2), one folder each: `task.rs` holds its rules as pure
//! methods over frames and events (the in-process harness runs the same tasks), `shell.rs` wires
//! the task to the bus as a [`Lifecycle`] whose [`Lifecycle::on`] is one flat `match` over
//! [`Event`]s. One [`runner`] owns every loop: the stop flag, operators' controls, the wait
//! (iceoryx2's WaitSet, attached once), housekeeping, patience and the heartbeat.
//!
//! Tick order (lockstep; realtime keeps the same causality): `clock` publishes tick k → `aic`
//! reads γ_k and publishes v_k → `hal` applies it and sends joint targets → `sim` steps Δt and
//! answers with joints and camera sample → `hal` publishes servo feedback and `pose` odometry,
//! each then `tick_done` → tick k + 1.

pub mod aic;
pub mod clock;
pub mod error;
pub mod hal;
pub mod health;
pub mod learner;
pub mod lifecycle;
pub mod notify;
pub mod pose;
pub mod recorder;
pub mod runner;
pub mod sched;
#[cfg(feature = "sim")]
pub mod sim;

pub use error::ProcessError;
pub use lifecycle::{Event, Flow, Identity, Lifecycle, StopReason, Wait};

use crate::stack::config::StackConfig;
use ipc_schema::Process;

/// Runs one process of the stack until SIGINT/SIGTERM, its supervisor's death, or (for the
/// clock) `until_tick`.
pub fn run(process: Process, cfg: &StackConfig) -> Result<(), ProcessError> {
    runner::install_stop_handler();
    quiet_iceoryx2();
    match process {
        Process::Clock => runner::run(cfg, clock::shell::ClockShell::new),
        Process::Hal => runner::run(cfg, hal::shell::HalShell::new),
        Process::Pose => runner::run(cfg, pose::shell::PoseShell::new),
        Process::Aic => runner::run(cfg, aic::shell::AicShell::new),
        Process::Learner => runner::run(cfg, learner::shell::LearnerShell::new),
        #[cfg(feature = "sim")]
        Process::Sim => runner::run(cfg, sim::shell::SimShell::new),
        #[cfg(not(feature = "sim"))]
        Process::Sim => Err(ProcessError::NoSimulator),
        Process::Recorder => runner::run(cfg, recorder::shell::RecorderShell::new),
    }
}

/// iceoryx2 warns on stderr about what this stack does on purpose (cleaning up after a killed
/// process, no config file: each domain's config is built in code). Errors still show.
pub fn quiet_iceoryx2() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}
