//! Presets by name (the ones shipped in `config/`, built into the binary) or by TOML path.

use gait::Preset;
use ipc_schema::limits;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The presets shipped under `config/`, by name.
pub const BUILTIN: [(&str, &str); 8] = [
    (
        "phantomx-sim",
        include_str!("../../config/phantomx-sim.toml"),
    ),
    (
        "phantomx-sim-meanref",
        include_str!("../../config/phantomx-sim-meanref.toml"),
    ),
    (
        "phantomx-sim-meanref-clip",
        include_str!("../../config/phantomx-sim-meanref-clip.toml"),
    ),
    (
        "phantomx-sim-meanref-clip-window2",
        include_str!("../../config/phantomx-sim-meanref-clip-window2.toml"),
    ),
    (
        "phantomx-sim-meanref-clip-pose",
        include_str!("../../config/phantomx-sim-meanref-clip-pose.toml"),
    ),
    (
        "phantomx-sim-speed",
        include_str!("../../config/phantomx-sim-speed.toml"),
    ),
    (
        "phantomx-sim-evidence",
        include_str!("../../config/phantomx-sim-evidence.toml"),
    ),
    ("daisy", include_str!("../../config/daisy.toml")),
];

/// The preset the experiments use unless told otherwise: the one that walks
/// (docs/RESULTS.md; `phantomx-sim` is the literal paper).
pub const WALKING: &str = "phantomx-sim-meanref-clip-window2";

/// Why a preset cannot be used.
#[derive(Debug, Error)]
pub enum PresetError {
    /// Neither a shipped preset nor a file.
    #[error("unknown preset `{name}`: expected one of {known} or a path to a .toml file")]
    UnknownName {
        /// The name given.
        name: String,
        /// The shipped presets.
        known: String,
    },
    /// The file cannot be read.
    #[error("cannot read preset {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not TOML of the preset format.
    #[error("preset {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A value the algorithm cannot run with.
    #[error("preset {path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The value refused.
        source: gait::preset::InvalidParam,
    },
    /// A size beyond what the frames carry.
    #[error("preset {path}: key `{key}` is {found}, but frames carry at most {max}")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// Its value.
        found: usize,
        /// The limit (`ipc_schema::limits`).
        max: usize,
    },
}

/// A shipped preset by name, or a preset file by path (anything with a `/` or ending `.toml`).
pub fn load(name_or_path: &str) -> Result<Preset, PresetError> {
    let shipped = hal::shipped::Shipped {
        dir: "config",
        files: &BUILTIN,
    };
    match shipped.find(name_or_path) {
        Some(hal::shipped::Found::File(path)) => {
            let text = std::fs::read_to_string(&path).map_err(|source| PresetError::Read {
                path: path.clone(),
                source,
            })?;
            parse(&path, &text)
        }
        Some(hal::shipped::Found::Shipped { path, text }) => parse(&path, text),
        None => Err(PresetError::UnknownName {
            name: name_or_path.into(),
            known: shipped.names(),
        }),
    }
}

/// Parses and validates preset text; `path` names it in errors.
pub fn parse(path: &Path, text: &str) -> Result<Preset, PresetError> {
    let preset: Preset = toml::from_str(text).map_err(|e| PresetError::Parse {
        path: path.into(),
        message: gait::num::humane(&e.to_string()),
    })?;
    preset.validate().map_err(|source| PresetError::Invalid {
        path: path.into(),
        source,
    })?;
    let sizes = [
        ("sizes.N", preset.sizes.n, limits::N_MAX),
        ("sizes.M", preset.sizes.m, limits::M_MAX),
        ("hyper.C", preset.hyper.c, limits::C_MAX),
        (
            "bootstrap.increments",
            preset.bootstrap.increments as usize,
            limits::B_MAX,
        ),
    ];
    for (key, found, max) in sizes {
        if found > max {
            return Err(PresetError::TooLarge {
                path: path.into(),
                key,
                found,
                max,
            });
        }
    }
    Ok(preset)
}

/// The bootstrap's schedule where it differs from the preset's (`--increments`,
/// `--babble-periods`, `--track-periods`).
///
/// ```
/// use services::presets::Schedule;
/// let p = services::presets::load("phantomx-sim").unwrap();
/// let short = Schedule { increments: Some(1), babble_periods: Some(10), ..Schedule::default() };
/// let q = short.apply(p.clone()).unwrap();
/// assert_eq!((q.bootstrap.increments, q.bootstrap.babble_periods), (1, 10));
/// assert_eq!(q.bootstrap.track_periods, p.bootstrap.track_periods);
/// assert!(Schedule { babble_periods: Some(0), ..short }.apply(p).is_err());
/// ```
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Schedule {
    /// Increments (B).
    pub increments: Option<u32>,
    /// Gait periods of babbling per increment.
    pub babble_periods: Option<u32>,
    /// Gait periods of tracking per increment.
    pub track_periods: Option<u32>,
    /// The babbling noise's standard deviation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub babble_sigma: Option<f64>,
    /// Learn on site (`--lifelong`): the preset's `[lifelong]` on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub lifelong: bool,
}

impl Schedule {
    /// The preset with this schedule, checked.
    pub fn apply(&self, mut preset: Preset) -> Result<Preset, gait::preset::InvalidParam> {
        let b = &mut preset.bootstrap;
        if let Some(v) = self.increments {
            b.increments = v;
        }
        if let Some(v) = self.babble_periods {
            b.babble_periods = v;
        }
        if let Some(v) = self.track_periods {
            b.track_periods = v;
        }
        if let Some(v) = self.babble_sigma {
            b.babble_sigma = v;
        }
        preset.lifelong.enabled |= self.lifelong;
        preset.validate()?;
        Ok(preset)
    }
}
