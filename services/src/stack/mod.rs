//! The multi-process stack (docs/DESIGN.md §2): each process is a thin shell around its task
//! (`crate::tasks`), moving frames through iceoryx2 shared memory ([`bus`]) in its own domain
//! ([`domain`]); [`supervisor`] starts, watches and restarts them, and [`client`] is how tools
//! talk to a running stack.
//!
//! Tick order (lockstep; realtime keeps the same causality): `cpg` publishes tick k → `aic`
//! reads γ_k and publishes v_k → `hal` applies it and sends joint targets → `sim` steps Δt and
//! answers with joints and camera sample → `hal` publishes servo feedback and `pose` odometry,
//! each then `tick_done` → tick k + 1.

pub mod aic;
pub mod bus;
pub mod client;
pub mod config;
pub mod cpg;
pub mod domain;
pub mod hal;
pub mod learner;
pub mod pose;
pub mod runtime;
pub mod sim;
pub mod supervisor;

use config::StackConfig;
use ipc_schema::Process;
use runtime::ServiceError;

/// Runs one process of the stack until SIGINT/SIGTERM (or, for the clock, `until_tick`).
pub fn run_service(process: Process, cfg: &StackConfig) -> Result<(), ServiceError> {
    runtime::install_stop_handler();
    quiet_iceoryx2();
    match process {
        Process::Cpg => cpg::run(cfg),
        Process::Hal => hal::run(cfg),
        Process::Pose => pose::run(cfg),
        Process::Aic => aic::run(cfg),
        Process::Learner => learner::run(cfg),
        Process::Sim => sim::run(cfg),
    }
}

/// iceoryx2 warns on stderr about what this stack does on purpose (cleaning up after a killed
/// process, no config file: each domain's config is built in code). Errors still show.
pub fn quiet_iceoryx2() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}
