//! The bootstrapping stages of Section IV-B, counted in whole gait periods.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Where the stage machine is (§3).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(tag = "stage", rename_all = "kebab-case")]
pub enum Stage {
    /// Motor babbling of `increment` (1-based): models frozen, one sample per whole period.
    /// Babbling.
    Babble {
        /// The increment, from 1.
        increment: u32,
        /// Samples recorded so far.
        samples: u32,
    },
    /// Tracking the reference with the models learned so far; `periods` ended so far.
    /// Tracking.
    Track {
        /// The increment, from 1.
        increment: u32,
        /// Periods tracked so far.
        periods: u32,
    },
    /// Tracking with no end, after the last increment (or from a world model).
    Deploy,
}

impl Stage {
    /// Whether it babbles.
    pub fn is_babbling(&self) -> bool {
        matches!(self, Stage::Babble { .. })
    }

    /// "babble", "track" or "deploy".
    pub fn name(&self) -> &'static str {
        match self {
            Stage::Babble { .. } => "babble",
            Stage::Track { .. } => "track",
            Stage::Deploy => "deploy",
        }
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Stage::Babble { increment, samples } => {
                write!(f, "babble {increment} ({samples} samples)")
            }
            Stage::Track { increment, periods } => {
                write!(f, "track {increment} ({periods} periods)")
            }
            Stage::Deploy => f.write_str("deploy"),
        }
    }
}
