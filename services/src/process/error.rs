//! Why a process of the stack could not start or had to stop: one variant per cause, each
//! wrapping its source.

use crate::files::{ReadError, WriteError};
use crate::journal::JournalError;
use crate::stack::bus::BusError;
use crate::stack::config::ConfigError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};
use std::path::PathBuf;

/// The error a process of the stack ends with (exit status 1 from `gaitctl service`).
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// `gaitctl process sim` in a build without the simulator.
    #[error(
        "this gaitctl was built without the simulator (the `sim` feature): it drives real robots only"
    )]
    NoSimulator,
    /// The simulator could not be built on the stack's engine.
    #[cfg(feature = "sim")]
    #[error(transparent)]
    Engine(#[from] sim::EngineError),
    /// The servo bus failed as a whole (a port gone, a library's error).
    #[error(transparent)]
    ServoBus(#[from] hal::servo::ServoBusError),
    /// Another process drives the servo bus.
    #[error(transparent)]
    BusLock(#[from] hal::connect::LockError),
    /// The pose source failed as a whole.
    #[error(transparent)]
    PoseSource(#[from] hal::pose::PoseSourceError),
    /// Shared memory: a node, a service, a port, a send or a receive.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The stack's configuration (`stack.json`, its preset).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The robot file named in the configuration.
    #[error(transparent)]
    Robot(#[from] hal::robot::RobotError),
    /// A checkpoint or world model that must be read to start.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A file the process must leave behind.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The learner's babbling journal.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// A small state file (the clock's origin, the aic's report).
    #[error("cannot write {path}: {source}")]
    StateFile {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The simulator and the robot file disagree on the robot.
    #[error("the simulator reports {found} joints, the robot file `{robot}` has {expected}")]
    JointCount {
        /// The robot file.
        robot: String,
        /// Joints in the robot file.
        expected: usize,
        /// Joints the simulator reports.
        found: usize,
    },
    /// A journal record that does not fit the preset's sizes.
    #[error("{path}: record ({increment}, {index}) does not have the preset's sizes {sizes:?}")]
    JournalSizes {
        /// The journal.
        path: PathBuf,
        /// The record's increment.
        increment: u32,
        /// The record's index in it.
        index: u32,
        /// (N, M, C) of the preset.
        sizes: (usize, usize, usize),
    },
    /// The learner could not fit an increment's model.
    #[error("learner: {0}")]
    Fit(#[from] crate::process::learner::task::SampleError),
    /// The recorder's file cannot be written.
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    /// The dead-man switch's socket cannot be opened.
    #[error("dead-man switch: cannot listen at {bind}: {source}")]
    Deadman {
        /// The address.
        bind: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The recorder's live view cannot serve.
    #[error("live view: {0}")]
    Live(String),
    /// The WaitSet could not be created.
    #[error("cannot create the WaitSet: {0}")]
    WaitSet(WaitSetCreateError),
    /// The wake-up listener could not be attached to the WaitSet.
    #[error("cannot attach the wake-up listener: {0}")]
    Attach(WaitSetAttachmentError),
    /// Waiting failed.
    #[error("cannot wait for events: {0}")]
    Wait(WaitSetRunError),
}
