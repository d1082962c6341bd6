//! Reading and writing the world model and the checkpoint (docs/DESIGN.md §6).
//!
//! Checksums are CRC-32 (IEEE, as Python's `zlib.crc32`), written `"crc32:xxxxxxxx"`:
//! - world model: over the little-endian bytes of every model number in file order
//!   (per model: base_gait rows, bias rows, weights rows);
//! - checkpoint: over the JSON text of `state` as this project writes it, then the world
//!   model's numbers as above.
//!
//! A file whose checksum does not match is refused. Writes are atomic ([`crate::atomic`]).

use crate::atomic;
use gait::world_model::{CHECKPOINT_FORMAT, Checkpoint, FORMAT_VERSION, WorldModel};
use gait::{Controller, ForwardModel};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a world model or checkpoint cannot be read.
#[derive(Debug, Error)]
pub enum ReadError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not JSON of this format.
    #[error("{path} is not valid JSON for this format: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// JSON of this format whose content is wrong (sizes, format, version).
    #[error("{path}: {message}")]
    Content {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    #[error(
        "{path}: checksum {found} does not match the contents ({computed}); the file is damaged"
    )]
    /// The numbers do not match the stored checksum.
    Checksum {
        /// The file.
        path: PathBuf,
        /// The stored checksum.
        found: String,
        /// The checksum of the contents.
        computed: String,
    },
}

/// Why a file cannot be written.
#[derive(Debug, Error)]
pub enum WriteError {
    /// The OS refused.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
}

fn crc_label(h: crc32fast::Hasher) -> String {
    format!("crc32:{:08x}", h.finalize())
}

fn hash_numbers(h: &mut crc32fast::Hasher, wm: &WorldModel) {
    for x in wm.numbers() {
        h.update(&x.to_le_bytes());
    }
}

/// `crc32:xxxxxxxx` of some bytes (e.g. a robot file, for provenance).
pub fn crc32_label(bytes: &[u8]) -> String {
    let mut h = crc32fast::Hasher::new();
    h.update(bytes);
    crc_label(h)
}

/// `crc32:xxxxxxxx` of a world model's numbers.
pub fn world_model_checksum(wm: &WorldModel) -> String {
    let mut h = crc32fast::Hasher::new();
    hash_numbers(&mut h, wm);
    crc_label(h)
}

/// `crc32:xxxxxxxx` of a checkpoint (its state's JSON, then its world model's numbers).
pub fn checkpoint_checksum(cp: &Checkpoint) -> String {
    let mut h = crc32fast::Hasher::new();
    h.update(&serde_json::to_vec(&cp.state).expect("state serialises"));
    hash_numbers(&mut h, &cp.world_model);
    crc_label(h)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.into(),
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| ReadError::Json {
        path: path.into(),
        message: gait::num::humane(&e.to_string()),
    })
}

/// Reads, checks (header, shapes, numbers, checksum if present) and converts a world model.
pub fn read_world_model(path: &Path) -> Result<(WorldModel, Vec<ForwardModel>), ReadError> {
    let wm: WorldModel = read_json(path)?;
    let models = check_world_model(path, &wm)?;
    Ok((wm, models))
}

fn check_world_model(path: &Path, wm: &WorldModel) -> Result<Vec<ForwardModel>, ReadError> {
    let models = wm.to_models().map_err(|message| ReadError::Content {
        path: path.into(),
        message,
    })?;
    if let Some(found) = &wm.checksum {
        let computed = world_model_checksum(wm);
        if *found != computed {
            return Err(ReadError::Checksum {
                path: path.into(),
                found: found.clone(),
                computed,
            });
        }
    }
    Ok(models)
}

/// Moves a file that was refused (damaged) to `<name>.refused` beside it, where it is kept,
/// never deleted; returns that path. Best effort: a file that cannot be moved stays.
pub fn set_aside(path: &Path) -> PathBuf {
    let mut kept = path.as_os_str().to_owned();
    kept.push(".refused");
    let kept = PathBuf::from(kept);
    let _ = std::fs::rename(path, &kept);
    kept
}

/// The world model's file form, with its checksum (as a file or a recording's attachment).
pub fn world_model_bytes(wm: &WorldModel) -> Vec<u8> {
    let mut wm = wm.clone();
    wm.checksum = Some(world_model_checksum(&wm));
    serde_json::to_vec(&wm).expect("world model serialises")
}

/// Writes the world model with its checksum, atomically.
pub fn write_world_model(path: &Path, wm: &WorldModel) -> Result<(), WriteError> {
    atomic::write(path, &world_model_bytes(wm)).map_err(|source| WriteError::Io {
        path: path.into(),
        source,
    })
}

/// The checkpoint of a running controller (its models in `wm`, which supplies provenance).
pub fn checkpoint_of(
    ctl: &Controller,
    provenance: Option<gait::world_model::Provenance>,
) -> Checkpoint {
    Checkpoint {
        format: CHECKPOINT_FORMAT.into(),
        version: FORMAT_VERSION,
        preset: ctl.preset().name.clone(),
        ablation: ctl.ablation(),
        seed: ctl.seed(),
        world_model: WorldModel::from_models(ctl.sizes(), ctl.models(), provenance),
        state: ctl.state(),
        checksum: None,
    }
}

/// A note for a world model deployed on another engine than it was learned on (`deployed_on`:
/// an engine's name, or what drives a real robot); None when they match or the file does not
/// say. The models still run: they were fitted to the other engine's contacts and efforts,
/// which is what the note says.
///
/// ```
/// let mut wm = gait::world_model::WorldModel::from_models((18, 23, 4), &[], None);
/// assert_eq!(services::files::engine_note(&wm, "mujoco"), None);
/// wm.provenance = Some(gait::world_model::Provenance {
///     engine: Some("rapier".into()),
///     ..Default::default()
/// });
/// assert_eq!(services::files::engine_note(&wm, "rapier"), None);
/// assert!(services::files::engine_note(&wm, "mujoco").unwrap().contains("learned on rapier"));
/// ```
pub fn engine_note(wm: &WorldModel, deployed_on: &str) -> Option<String> {
    let learned_on = wm.provenance.as_ref()?.engine.as_deref()?;
    (learned_on != deployed_on).then(|| {
        format!(
            "this world model was learned on {learned_on} and is deployed on {deployed_on}: its \
             forward models were fitted to {learned_on}'s contacts and efforts"
        )
    })
}

/// Writes a checkpoint atomically, with its checksum.
pub fn write_checkpoint(path: &Path, cp: &Checkpoint) -> Result<(), WriteError> {
    let mut cp = cp.clone();
    cp.world_model.checksum = Some(world_model_checksum(&cp.world_model));
    cp.checksum = Some(checkpoint_checksum(&cp));
    let text = serde_json::to_vec(&cp).expect("checkpoint serialises");
    atomic::write(path, &text).map_err(|source| WriteError::Io {
        path: path.into(),
        source,
    })
}

/// Reads and checks a checkpoint; returns it with its runtime models.
pub fn read_checkpoint(path: &Path) -> Result<(Checkpoint, Vec<ForwardModel>), ReadError> {
    let cp: Checkpoint = read_json(path)?;
    if cp.format != CHECKPOINT_FORMAT || cp.version != FORMAT_VERSION {
        return Err(ReadError::Content {
            path: path.into(),
            message: format!(
                "`format`/`version` are \"{}\"/{}, expected \"{CHECKPOINT_FORMAT}\"/{FORMAT_VERSION}",
                cp.format, cp.version
            ),
        });
    }
    if let Some(found) = &cp.checksum {
        let computed = checkpoint_checksum(&cp);
        if *found != computed {
            return Err(ReadError::Checksum {
                path: path.into(),
                found: found.clone(),
                computed,
            });
        }
    }
    let models = check_world_model(path, &cp.world_model)?;
    Ok((cp, models))
}

/// Rebuilds the controller a checkpoint describes, under `preset` (which must be the one it
/// was written with, by name) and its own ablation and seed.
pub fn restore(path: &Path, preset: &gait::Preset) -> Result<Controller, ReadError> {
    let (cp, models) = read_checkpoint(path)?;
    controller_of(path, cp, models, preset, None)
}

/// The controller of a checkpoint read from `path` (named in errors), under `preset` (which
/// must be the one it was written with, by name), with `ablation` instead of its own if given.
pub fn controller_of(
    path: &Path,
    cp: Checkpoint,
    models: Vec<ForwardModel>,
    preset: &gait::Preset,
    ablation: Option<gait::Ablation>,
) -> Result<Controller, ReadError> {
    let content = |message| ReadError::Content {
        path: path.into(),
        message,
    };
    if cp.preset != preset.name {
        return Err(content(format!(
            "written with preset `{}`, not `{}`",
            cp.preset, preset.name
        )));
    }
    let ablation = ablation.unwrap_or(cp.ablation);
    Controller::restore(preset, ablation, cp.seed, models, cp.state)
        .map_err(|e| content(gait::num::humane(&e.to_string())))
}
