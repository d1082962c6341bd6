//! The experiments' errors, by who is at fault: [`InputError`] (what the caller named is wrong:
//! `gaitctl` exits 2), [`ExperimentError`] (a run failed), [`OutputError`] (its results could
//! not be written). Each operation's error wraps these.

use std::path::PathBuf;

/// Why a run on the simulator stopped.
#[cfg(feature = "sim")]
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A tick failed.
    #[error(transparent)]
    Tick(#[from] crate::harness::HarnessError),
    /// The checkpoint's state does not fit the preset.
    #[error("cannot restore the checkpoint: {0}")]
    Restore(#[from] gait::RestoreError),
    /// The recording could not be written.
    #[error(transparent)]
    Record(#[from] services::record::RecordError),
    /// The simulator could not be built on the engine asked for.
    #[error(transparent)]
    Engine(#[from] sim::EngineError),
}

/// What the caller named is wrong: a flag's value, a file it named, a leg, a terrain.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// `--flag value`: what was expected.
    #[error("{flag} {value}: {expected}")]
    Flag {
        /// The flag, e.g. `--minutes`.
        flag: &'static str,
        /// Its value as given.
        value: String,
        /// What it should have been.
        expected: String,
    },
    /// A preset that does not load.
    #[error(transparent)]
    Preset(#[from] services::presets::PresetError),
    /// A robot file that does not load, or a leg or joint it does not have.
    #[error(transparent)]
    Robot(#[from] hal::robot::RobotError),
    /// A leg or joint the robot does not have.
    #[error(transparent)]
    Name(#[from] hal::robot::UnknownName),
    /// A scenario file that does not parse.
    #[error(transparent)]
    Scenario(#[from] services::scenario::ScenarioError),
    /// A file read as input that is not what was expected (a plan, a run's report, a trace).
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with it, and where.
        message: String,
    },
    /// A line of a file read as input that is not what was expected (a trace's row).
    #[error("{}, line {line}: {message}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: u64,
        /// What is wrong with it.
        message: String,
    },
    /// A checkpoint or world model that does not read.
    #[error(transparent)]
    Read(#[from] services::files::ReadError),
}

impl InputError {
    /// `--flag value`: expected `expected`.
    pub fn flag(flag: &'static str, value: impl ToString, expected: impl ToString) -> Self {
        InputError::Flag {
            flag,
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }

    /// `path`: `message`.
    pub fn file(path: impl Into<PathBuf>, message: impl ToString) -> Self {
        InputError::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

/// A result that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A directory or file that could not be created or written.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A world model or checkpoint that could not be written.
    #[error(transparent)]
    File(#[from] services::files::WriteError),
    /// A figure that could not be drawn.
    #[error("cannot draw {}: {message}", path.display())]
    Draw {
        /// The figure's file.
        path: PathBuf,
        /// What the plotting library said.
        message: String,
    },
}

/// `std::fs::create_dir_all(dir)`, its error naming the directory.
pub fn create_dir(dir: &std::path::Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.into(),
        source,
    })
}

/// `std::fs::write(path, bytes)`, its error naming the file.
pub fn write(path: &std::path::Path, bytes: &[u8]) -> Result<(), OutputError> {
    std::fs::write(path, bytes).map_err(|source| OutputError::Io {
        path: path.into(),
        source,
    })
}

/// Why a study of several runs (Table I, the seeds) stopped.
#[cfg(feature = "sim")]
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// What it was asked to run is wrong; nothing was run.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A run failed.
    #[error(transparent)]
    Run(#[from] ExperimentError),
    /// Its results could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}
