//! The aic's files: its checkpoint (controller state and world model, written by a thread of
//! its own, off the 10 ms path), where a stack starts, and the report it leaves when it stops.

use crate::files;
use crate::process::ProcessError;
use crate::stack::config::StackConfig;
use gait::world_model::{Checkpoint, WorldModel};
use gait::{Controller, Start};
use ipc_schema::frames::MotorCommand;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

/// What the aic leaves in the state directory when it stops (`aic-final.json`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct FinalReport {
    /// The last tick it commanded.
    pub last_tick: Option<u64>,
    /// Commands sent by this instance.
    pub commands: u64,
    /// FNV-1a over every command this process sent: see [`CommandDigest`].
    pub command_digest: String,
    /// CRC-32 of the world model's numbers (`files::world_model_checksum`).
    pub world_model_crc: String,
    /// Models in the world model.
    pub models: usize,
}

/// FNV-1a (64 bit) over each command's tick and its values' bits, in order: two command streams
/// with the same digest are, for any practical purpose, bit-identical.
///
/// ```
/// use ipc_schema::frames::MotorCommand;
/// use services::process::aic::CommandDigest;
/// let (mut a, mut b) = (CommandDigest::default(), CommandDigest::default());
/// let c = MotorCommand { tick: 1, n: 18, ..MotorCommand::default() };
/// a.add(&c);
/// b.add(&MotorCommand { tick: 2, ..c });
/// assert_ne!(a, b);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CommandDigest(pub u64);

impl Default for CommandDigest {
    fn default() -> Self {
        CommandDigest(0xcbf2_9ce4_8422_2325)
    }
}

impl CommandDigest {
    /// Adds one command.
    pub fn add(&mut self, c: &MotorCommand) {
        let mut eat = |bytes: [u8; 8]| {
            for b in bytes {
                self.0 ^= u64::from(b);
                self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(c.tick.to_le_bytes());
        for v in &c.v[..(c.n as usize).min(c.v.len())] {
            eat(v.to_bits().to_le_bytes());
        }
    }
}

/// The aic's own checkpoint: `checkpoint.json`, or the previous one (`checkpoint.prev.json`)
/// when it is damaged or missing. With `refuse`, a damaged file is renamed
/// `checkpoint.json.refused` (kept, never deleted) and said so.
fn own_checkpoint(
    cfg: &StackConfig,
    refuse: bool,
) -> Option<(Checkpoint, Vec<gait::ForwardModel>, PathBuf)> {
    let own = cfg.checkpoint_path();
    let prev = previous(&own);
    for path in [own.clone(), prev] {
        if !path.exists() {
            continue;
        }
        match files::read_checkpoint(&path) {
            Ok((cp, models)) => return Some((cp, models, path)),
            Err(e) if refuse => {
                let kept = files::set_aside(&path);
                eprintln!("aic: refused {e}; kept it as {}", kept.display());
            }
            Err(_) => {}
        }
    }
    None
}

/// Where the checkpoint before the current one is kept.
pub fn previous(path: &Path) -> PathBuf {
    path.with_extension("prev.json")
}

/// The tick a stack starts at: after the aic's own checkpoint (a restart), after the deployed
/// checkpoint's last tick, or 0.
pub fn first_tick(cfg: &StackConfig) -> Result<u64, ProcessError> {
    if let Some((cp, _, _)) = own_checkpoint(cfg, false) {
        return Ok(cp.state.last_tick.map_or(0, |k| k + 1));
    }
    match &cfg.checkpoint {
        None => Ok(0),
        Some(p) => {
            let (cp, _) = files::read_checkpoint(p)?;
            Ok(cp.state.last_tick.map_or(0, |k| k + 1))
        }
    }
}

/// The controller a (re)started aic runs: from its own checkpoint, the deployed one (learning
/// on from it with more increments, if asked), or the zero gait.
pub fn controller(cfg: &StackConfig, preset: &gait::Preset) -> Result<Controller, ProcessError> {
    if let Some((cp, models, path)) = own_checkpoint(cfg, true) {
        eprintln!("aic: continuing from {}", path.display());
        return Ok(files::controller_of(&path, cp, models, preset, None)?);
    }
    if let Some(r) = cfg.resume()? {
        let path = cfg
            .checkpoint
            .as_deref()
            .expect("a resume has a checkpoint");
        let (ctl, _) = r
            .controller(preset)
            .map_err(|e| files::ReadError::Content {
                path: path.into(),
                message: e.to_string(),
            })?;
        eprintln!(
            "aic: learning on from {}: increments {}–{}",
            path.display(),
            r.models.len() + 1,
            preset.bootstrap.increments
        );
        return Ok(ctl);
    }
    if let Some(p) = &cfg.checkpoint {
        let (cp, models) = files::read_checkpoint(p)?;
        return Ok(files::controller_of(
            p,
            cp,
            models,
            preset,
            Some(cfg.ablation),
        )?);
    }
    Ok(Controller::new(
        preset,
        cfg.ablation,
        cfg.seed,
        Start::Bootstrap,
    ))
}

/// The CRC-32 of a world model's numbers (0 with no model), as `AicStatus` carries it.
pub fn world_model_crc(wm: &WorldModel) -> u32 {
    if wm.models.is_empty() {
        return 0;
    }
    let label = files::world_model_checksum(wm);
    u32::from_str_radix(label.trim_start_matches("crc32:"), 16).unwrap_or(0)
}

/// What the checkpoint writer is handed.
pub enum Snapshot {
    /// A model joined: the whole world model.
    WorldModel(WorldModel),
    /// The controller's state (every period).
    State(gait::ControllerState),
}

/// The checkpoint writer: a thread of its own, so no write waits on the 10 ms path. Only the
/// newest state matters: states the disk was too slow for are skipped.
pub struct Writer {
    tx: Option<mpsc::Sender<Snapshot>>,
    thread: Option<JoinHandle<()>>,
}

impl Writer {
    /// Writes to `path`, starting from the checkpoint of `ctl`.
    pub fn spawn(path: PathBuf, ctl: &Controller) -> Self {
        let (tx, rx) = mpsc::channel::<Snapshot>();
        let mut cp = files::checkpoint_of(ctl, None);
        let thread = std::thread::spawn(move || {
            while let Ok(first) = rx.recv() {
                let mut state = None;
                for s in std::iter::once(first).chain(rx.try_iter()) {
                    match s {
                        Snapshot::WorldModel(wm) => cp.world_model = wm,
                        Snapshot::State(st) => state = Some(st),
                    }
                }
                let Some(st) = state else { continue };
                cp.state = st;
                // The current one becomes the previous one: a damaged file always has a good
                // predecessor beside it.
                if path.exists() {
                    let _ = std::fs::rename(&path, previous(&path));
                }
                if let Err(e) = files::write_checkpoint(&path, &cp) {
                    eprintln!("aic: {e}");
                }
            }
        });
        Writer {
            tx: Some(tx),
            thread: Some(thread),
        }
    }

    /// Hands the writer a snapshot.
    pub fn send(&self, s: Snapshot) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(s);
        }
    }

    /// Waits until everything handed over is written.
    pub fn finish(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
