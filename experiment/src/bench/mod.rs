//! The benchmarks behind docs/RESULTS.md's speed figures (`gaitctl bench …`): the controller's
//! per-tick cost ([`gait`]), one model fit ([`fit`]), and what crossing processes costs
//! ([`stack`]: iceoryx2 against a Unix domain socket, the lockstep stack against the harness, a
//! running stack's tick chain). Each returns its figures; `gaitctl` prints them.

pub mod gait;
pub mod stack;

pub use self::gait::{FitBench, GaitBench, Latency, fit, gait};
pub use stack::{
    COMMAND_BYTES, ChainBench, FEEDBACK_BYTES, IpcBench, LockstepBench, chain, ipc, ipc_echo,
    lockstep,
};

/// Why a benchmark stopped.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A preset that does not load.
    #[error(transparent)]
    Preset(#[from] services::presets::PresetError),
    /// A robot file that does not load.
    #[error(transparent)]
    Robot(#[from] hal::robot::RobotError),
    /// A fit failed.
    #[error(transparent)]
    Fit(#[from] ::gait::regression::FitError),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] services::stack::bus::BusError),
    /// The benchmark's domain name is refused.
    #[error(transparent)]
    Domain(#[from] services::stack::domain::DomainNameError),
    /// The harness failed a tick.
    #[error(transparent)]
    Tick(#[from] crate::harness::HarnessError),
    /// A socket or a child process failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// Why it failed.
        source: std::io::Error,
    },
    /// The stack under measurement did not do its part.
    #[error("{0}")]
    Stack(String),
}

impl BenchError {
    fn io(what: &'static str) -> impl FnOnce(std::io::Error) -> BenchError {
        move |source| BenchError::Io { what, source }
    }
}
