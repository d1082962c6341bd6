//! The experiments of aicgait as functions (docs/DESIGN.md §5): the in-process [`harness`]
//! that runs the stack's tasks in one thread, [`walk`] (bootstrapping from the zero gait),
//! [`navigate`] (deploying a checkpoint), the paper's Table I ([`table1`], in one call or as a
//! plan for a batch scheduler), what each seed learns ([`seeds`]), the per-seed [`diagnosis`],
//! the world model's [`provenance`], the [`offline`] runner over recorded traces, the [`bench`]es
//! and their [`stats`]. `gaitctl experiment …` parses flags, calls these and prints what they
//! return; each returns a typed error.
//!
//! ```no_run
//! use experiment::walk::{WalkConfig, walk};
//! let preset = services::presets::load("phantomx-sim-meanref-clip-window2").unwrap();
//! let (robot, _) = hal::robot::RobotFile::open("phantomx").unwrap();
//! let cfg = WalkConfig::bootstrap(preset, robot, sim::Engine::Rapier, 1);
//! let (report, _harness) = walk(&cfg, |_| {}).unwrap();
//! println!("{:+.2} m toward the goal", report.final_distance_toward_goal_m);
//! ```

#![warn(missing_docs)]

pub mod error;
pub mod figures;
pub mod inspect;
mod numfmt;
pub mod offline;
pub mod stats;

#[cfg(feature = "sim")]
pub mod bench;
#[cfg(feature = "sim")]
pub mod diagnosis;
#[cfg(feature = "sim")]
pub mod harness;
#[cfg(feature = "sim")]
pub mod navigate;
#[cfg(feature = "sim")]
pub mod provenance;
#[cfg(feature = "sim")]
pub mod recording;
#[cfg(feature = "sim")]
pub mod seeds;
#[cfg(feature = "sim")]
pub mod table1;
#[cfg(feature = "sim")]
pub mod tripod;
#[cfg(feature = "sim")]
pub mod walk;

#[cfg(feature = "sim")]
pub use error::{ExperimentError, StudyError};
pub use error::{InputError, OutputError};
