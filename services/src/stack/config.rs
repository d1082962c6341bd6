//! What a stack runs: written once by `gaitctl up` into the state directory (`stack.json`) and
//! read by every process at its start, so a restarted process runs the same stack.

use gait::Ablation;
use gait::reference::Strategy;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Ticks at absolute 10 ms deadlines; overruns are skipped and counted.
    Realtime,
    /// The next tick starts when the last one is done (simulator only): deterministic.
    Lockstep,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct StackConfig {
    pub domain: String,
    pub state_dir: PathBuf,
    pub clock: ClockMode,
    /// A shipped preset's name or a preset file.
    pub preset: String,
    /// A shipped robot's name or a robot file.
    pub robot: String,
    /// Deploy from this checkpoint instead of bootstrapping from the zero gait.
    pub checkpoint: Option<PathBuf>,
    pub seed: u64,
    /// In the odometry frame (the robot's frame at start).
    pub goal: (f64, f64),
    pub strategy: Strategy,
    pub ablation: Ablation,
    pub increments: Option<u32>,
    pub babble_periods: Option<u32>,
    pub track_periods: Option<u32>,
    /// The clock stops after this many ticks and the stack shuts down.
    pub until_tick: Option<u64>,
    /// The simulated ground.
    pub terrain: sim::Terrain,
    /// Lockstep: how long a process waits for a live peer before it says so (ms).
    pub patience_ms: u64,
    /// Where the learner keeps its babbling journal (default: the state directory), e.g. a
    /// disk of its own.
    #[serde(default)]
    pub journal_dir: Option<PathBuf>,
}

pub const FILE: &str = "stack.json";

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("cannot load the preset `{preset}`: {message}")]
    Preset { preset: String, message: String },
}

impl StackConfig {
    pub fn path(state_dir: &Path) -> PathBuf {
        state_dir.join(FILE)
    }

    pub fn load(state_dir: &Path) -> Result<StackConfig, ConfigError> {
        let path = Self::path(state_dir);
        let text = std::fs::read(&path).map_err(|source| ConfigError::Read {
            path: path.clone(),
            source,
        })?;
        serde_json::from_slice(&text).map_err(|e| ConfigError::Parse {
            path,
            message: e.to_string(),
        })
    }

    pub fn save(&self) -> std::io::Result<()> {
        let text = serde_json::to_vec_pretty(self).expect("config serialises");
        crate::atomic::write(&Self::path(&self.state_dir), &text)
    }

    /// The preset with this stack's bootstrap schedule applied.
    pub fn preset(&self) -> Result<gait::Preset, ConfigError> {
        let fail = |message: String| ConfigError::Preset {
            preset: self.preset.clone(),
            message,
        };
        let mut p = crate::presets::load(&self.preset).map_err(|e| fail(e.to_string()))?;
        let b = &mut p.bootstrap;
        if let Some(v) = self.increments {
            b.increments = v;
        }
        if let Some(v) = self.babble_periods {
            b.babble_periods = v;
        }
        if let Some(v) = self.track_periods {
            b.track_periods = v;
        }
        p.validate().map_err(|e| fail(e.to_string()))?;
        Ok(p)
    }

    /// The stack's iceoryx2 domain.
    pub fn domain(&self) -> Result<super::domain::Domain, ConfigError> {
        super::domain::Domain::new(&self.domain).map_err(|e| ConfigError::Parse {
            path: Self::path(&self.state_dir),
            message: e.to_string(),
        })
    }

    pub fn checkpoint_path(&self) -> PathBuf {
        self.state_dir.join("checkpoint.json")
    }

    pub fn log_dir(&self) -> PathBuf {
        self.state_dir.join("logs")
    }
}
