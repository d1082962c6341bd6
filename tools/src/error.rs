//! The one place where an error becomes an exit status: 2 for bad input (a flag, or a file
//! named on the command line), 1 for anything else. Commands return typed errors with `?`;
//! the conversions below decide.

use services::control::client::ClientError;
use services::files::{ReadError, WriteError};
use services::presets::PresetError;
use services::stack::config::ConfigError;
use services::stack::domain::DomainNameError;

/// A failure to report: the message, and the exit status.
#[derive(Debug)]
pub struct CliError {
    /// 2: bad input; 1: anything else.
    pub status: u8,
    /// What `gaitctl: …` says.
    pub message: String,
}

impl CliError {
    /// Bad input (a flag, a file named on the command line): exit status 2.
    pub fn input(message: impl std::fmt::Display) -> Self {
        CliError {
            status: 2,
            message: message.to_string(),
        }
    }

    /// Anything else: exit status 1.
    pub fn other(message: impl std::fmt::Display) -> Self {
        CliError {
            status: 1,
            message: message.to_string(),
        }
    }
}

/// Bad input: what the user named is wrong.
macro_rules! input {
    ($($t:ty),*) => {$(
        impl From<$t> for CliError {
            fn from(e: $t) -> Self {
                CliError::input(e)
            }
        }
    )*};
}

/// Not the input's fault.
macro_rules! other {
    ($($t:ty),*) => {$(
        impl From<$t> for CliError {
            fn from(e: $t) -> Self {
                CliError::other(e)
            }
        }
    )*};
}

input!(
    DomainNameError,
    PresetError,
    hal::robot::RobotError,
    ReadError,
    ConfigError,
    services::record::reader::ReadError
);
other!(
    WriteError,
    services::control::supervisor::UpError,
    services::process::ProcessError,
    services::stack::bus::BusError,
    services::record::RecordError
);
#[cfg(feature = "sim")]
other!(
    experiment::ExperimentError,
    experiment::harness::HarnessError,
    experiment::bench::BenchError
);
input!(experiment::InputError);
other!(experiment::OutputError);

#[cfg(feature = "sim")]
impl From<experiment::StudyError> for CliError {
    fn from(e: experiment::StudyError) -> Self {
        match e {
            experiment::StudyError::Input(e) => e.into(),
            _ => CliError::other(e),
        }
    }
}

impl From<experiment::offline::OfflineError> for CliError {
    fn from(e: experiment::offline::OfflineError) -> Self {
        match e {
            experiment::offline::OfflineError::Input(e) => e.into(),
            _ => CliError::other(e),
        }
    }
}

impl From<experiment::figures::ReportError> for CliError {
    fn from(e: experiment::figures::ReportError) -> Self {
        match e {
            experiment::figures::ReportError::Read(e) => e.into(),
            _ => CliError::other(e),
        }
    }
}

impl From<services::replay::ReplayError> for CliError {
    fn from(e: services::replay::ReplayError) -> Self {
        use services::replay::ReplayError as E;
        match e {
            // The recording named on the command line cannot be replayed.
            E::Read(_) | E::NoLog(_) | E::Log { .. } => CliError::input(e),
            _ => CliError::other(e),
        }
    }
}

impl From<ClientError> for CliError {
    fn from(e: ClientError) -> Self {
        match e {
            // A process named on the command line that is not there.
            ClientError::UnknownProcess(_)
            | ClientError::NotRunning(_)
            | ClientError::Refused(_) => CliError::input(e),
            _ => CliError::other(e),
        }
    }
}
