//! The `aic` process: active inference and the stage machine. Each tick it assembles γ from the
//! newest valid servo feedback and odometry (frames with a NaN, the wrong size or from the
//! future are refused and counted), runs the controller and publishes the command. When
//! babbling ends it publishes the last sample and, in lockstep, withholds its command until the
//! learner's model has arrived (so the clock waits too: deterministic); in realtime it goes on
//! with the models it has and the new one joins at the first period boundary after it arrives.
//! Its checkpoint (controller state and world model) is written by a thread of its own, off the
//! 10 ms path, whenever a model joins, every gait period, and at the end.

use super::bus::Bus;
use super::config::{ClockMode, StackConfig};
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use crate::files;
use crate::tasks::aic::AicTask;
use gait::reference::{Drive, Strategy};
use gait::world_model::{Checkpoint, WorldModel};
use gait::{Controller, Stage, Start};
use ipc_schema::Process;
use ipc_schema::frames::{ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, Tick};
use ipc_schema::supervision::{AicStatus, Control, ControlKind, LearnerStatus};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// What the checkpoint writer is handed.
enum Snapshot {
    WorldModel(WorldModel),
    State(gait::ControllerState),
}

/// What the aic leaves in the state directory when it stops (`aic-final.json`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct FinalReport {
    pub last_tick: Option<u64>,
    pub commands: u64,
    /// FNV-1a over every command this process sent: see [`CommandDigest`].
    pub command_digest: String,
    pub world_model_crc: String,
    pub models: usize,
}

/// FNV-1a (64 bit) over each command's tick and its values' bits, in order: two command streams
/// with the same digest are, for any practical purpose, bit-identical.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CommandDigest(pub u64);

impl Default for CommandDigest {
    fn default() -> Self {
        CommandDigest(0xcbf2_9ce4_8422_2325)
    }
}

impl CommandDigest {
    pub fn add(&mut self, c: &MotorCommand) {
        let mut eat = |bytes: [u8; 8]| {
            for b in bytes {
                self.0 ^= u64::from(b);
                self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(c.tick.to_le_bytes());
        for v in &c.v[..c.n as usize] {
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
pub fn first_tick(cfg: &StackConfig) -> Result<u64, ServiceError> {
    if let Some((cp, _, _)) = own_checkpoint(cfg, false) {
        return Ok(cp.state.last_tick.map_or(0, |k| k + 1));
    }
    match &cfg.checkpoint {
        None => Ok(0),
        Some(p) => {
            let (cp, _) =
                files::read_checkpoint(p).map_err(|e| ServiceError::Setup(e.to_string()))?;
            Ok(cp.state.last_tick.map_or(0, |k| k + 1))
        }
    }
}

fn controller(cfg: &StackConfig, preset: &gait::Preset) -> Result<Controller, ServiceError> {
    let restore = |path: &Path, cp, models, ablation| {
        files::controller_of(path, cp, models, preset, ablation)
            .map_err(|e| ServiceError::Setup(e.to_string()))
    };
    if let Some((cp, models, path)) = own_checkpoint(cfg, true) {
        eprintln!("aic: continuing from {}", path.display());
        return restore(&path, cp, models, None);
    }
    if let Some(p) = &cfg.checkpoint {
        let (cp, models) =
            files::read_checkpoint(p).map_err(|e| ServiceError::Setup(e.to_string()))?;
        return restore(p, cp, models, Some(cfg.ablation));
    }
    Ok(Controller::new(
        preset,
        cfg.ablation,
        cfg.seed,
        Start::Bootstrap,
    ))
}

/// The CRC-32 of a world model's numbers (0 with no model), as `AicStatus` carries it.
fn world_model_crc(wm: &WorldModel) -> u32 {
    if wm.models.is_empty() {
        return 0;
    }
    let label = files::world_model_checksum(wm);
    u32::from_str_radix(label.trim_start_matches("crc32:"), 16).unwrap_or(0)
}

fn valid_feedback(f: &ServoFeedback, n: usize, k: u64) -> bool {
    f.n as usize == n
        && f.tick <= k
        && f.effort[..n].iter().all(|x| x.is_finite())
        && f.position[..n].iter().all(|x| x.is_finite())
}

fn valid_odometry(o: &Odometry, k: u64) -> bool {
    o.tick <= k
        && [
            o.head,
            o.side,
            o.roll_rate,
            o.pitch_rate,
            o.yaw_rate,
            o.x,
            o.y,
            o.heading,
        ]
        .iter()
        .all(|x| x.is_finite())
}

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    let preset = cfg.preset()?;
    let ctl = controller(cfg, &preset)?;
    let (n, _, _) = ctl.sizes();
    let mut task = AicTask::new(ctl, cfg.strategy, cfg.goal);
    let bus = Bus::open(&cfg.domain()?, Process::Aic)?;
    let ticks = bus.inbox::<Tick>()?;
    let feedback_in = bus.inbox::<ServoFeedback>()?;
    let odometry_in = bus.inbox::<Odometry>()?;
    let models_in = bus.inbox::<ModelFrame>()?;
    let control = bus.inbox::<Control>()?;
    let commands_out = bus.outbox::<MotorCommand>(&[Process::Hal])?;
    let samples_out = bus.outbox::<PeriodSample>(&[Process::Learner])?;
    let status_out = bus.outbox::<AicStatus>(&[])?;
    let wake = bus.wake(Process::Aic.name())?;
    let mut health = Health::new(&bus, Process::Aic)?;
    let patience = Duration::from_millis(cfg.patience_ms);

    // The operators' last goal and drive survive a restart: `gaitctl` keeps them on disk.
    let apply_control = |task: &mut AicTask, c: &Control| match ControlKind::from_u32(c.kind) {
        Some(ControlKind::Goal) => task.set_goal((c.args[0], c.args[1])),
        Some(ControlKind::Drive) => task.set_strategy(Strategy::Manual(Drive {
            head: c.args[0],
            side: c.args[1],
            yaw: c.args[2],
        })),
        _ => {}
    };
    let operator = super::client::Operator::load(&cfg.state_dir);
    if let Some(g) = operator.goal {
        task.set_goal(g);
    }
    if let Some(d) = operator.drive {
        task.set_strategy(Strategy::Manual(d));
    }

    // The checkpoint writer: off the 10 ms path. The tick hands it the controller's state every
    // period, and the world model only when a model joins (the conversion of the models is the
    // costly part).
    let (cp_tx, cp_rx) = mpsc::channel::<Snapshot>();
    let cp_path = cfg.checkpoint_path();
    let mut cp = files::checkpoint_of(task.controller(), None);
    let mut crc = world_model_crc(&cp.world_model);
    let writer = std::thread::spawn(move || {
        while let Ok(first) = cp_rx.recv() {
            // Only the newest state matters: skip any the disk was too slow for.
            let mut state = None;
            for s in std::iter::once(first).chain(cp_rx.try_iter()) {
                match s {
                    Snapshot::WorldModel(wm) => cp.world_model = wm,
                    Snapshot::State(st) => state = Some(st),
                }
            }
            let Some(st) = state else { continue };
            cp.state = st;
            // The current one becomes the previous one: a damaged file always has a good
            // predecessor beside it.
            if cp_path.exists() {
                let _ = std::fs::rename(&cp_path, previous(&cp_path));
            }
            if let Err(e) = files::write_checkpoint(&cp_path, &cp) {
                eprintln!("aic: {e}");
            }
        }
    });
    let checkpoint = |task: &AicTask| {
        let _ = cp_tx.send(Snapshot::State(task.controller().state()));
    };

    let mut model = ModelFrame::boxed_zero();
    let mut odometry = Odometry::default();
    let mut digest = CommandDigest::default();
    let mut commands: u64 = 0;
    let mut models = task.controller().models().len();
    let mut last = task.controller().state().last_tick;
    let mut status = AicStatus::default();
    let mut last_status = Instant::now() - Duration::from_secs(1);
    let mut waiting_since = Instant::now();
    // Lockstep flow control toward the learner (see where samples are sent).
    const LAG: usize = 256;
    let learner_in = bus.inbox::<LearnerStatus>()?;
    let mut learner_tick: Option<u64> = None;
    let mut sent_ticks: VecDeque<u64> = VecDeque::with_capacity(LAG);

    // γ needs the servos: the HAL's first frame comes before the first tick.
    let started = Instant::now();
    let mut feedback = loop {
        if stopping() {
            return Ok(());
        }
        match feedback_in.latest()? {
            Some(f) if valid_feedback(&f, n, u64::MAX) => break f,
            Some(_) => health.rejected(),
            None => {}
        }
        if started.elapsed() > patience {
            health.waiting_for(Some(Process::Hal));
        }
        health.publish_due();
        wake.wait(Duration::from_millis(20));
    };
    health.waiting_for(None);

    while !stopping() {
        while let Some(c) = control.try_recv()? {
            apply_control(&mut task, &c);
        }
        // Realtime: a model that arrives while tracking joins at the next period boundary.
        if task.controller().awaiting_model() {
            while models_in.recv_into(&mut model)? {
                offer(&mut task, &model, &mut health);
            }
        }
        // The newest tick after the last one (realtime may have skipped some).
        let mut tick = None;
        while let Some(t) = ticks.try_recv()? {
            if last.is_none_or(|l| t.k > l) {
                tick = Some(t);
            }
        }
        let Some(tick) = tick else {
            commands_out.refresh();
            samples_out.refresh();
            status_out.refresh();
            if waiting_since.elapsed() > patience {
                health.waiting_for(Some(Process::Cpg));
            }
            health.publish_due();
            wake.wait(Duration::from_millis(20));
            continue;
        };
        health.waiting_for(None);
        let t0 = monotonic_ns();
        let k = tick.k;
        while let Some(f) = feedback_in.try_recv()? {
            if valid_feedback(&f, n, k) {
                feedback = f;
            } else {
                health.rejected();
            }
        }
        while let Some(o) = odometry_in.try_recv()? {
            if valid_odometry(&o, k) {
                odometry = o;
            } else {
                health.rejected();
            }
        }
        let observed = task.observe(&tick, &odometry, &feedback);
        if observed.sample {
            if cfg.clock == ClockMode::Lockstep {
                // Flow control: however starved the learner is, it stays within LAG samples,
                // so none falls out of its buffer (lockstep waits, as for the model).
                let asked = Instant::now();
                while sent_ticks.len() >= LAG
                    && learner_tick.is_none_or(|t| t < sent_ticks[0])
                    && !stopping()
                {
                    if let Some(l) = learner_in.latest()? {
                        learner_tick = Some(l.last_sample_tick);
                    }
                    if learner_tick.is_some_and(|t| t >= sent_ticks[0]) {
                        break;
                    }
                    if asked.elapsed() > patience {
                        health.waiting_for(Some(Process::Learner));
                    }
                    samples_out.refresh();
                    health.publish_due();
                    wake.wait(Duration::from_millis(5));
                }
                if sent_ticks.len() >= LAG {
                    sent_ticks.pop_front();
                }
                sent_ticks.push_back(k);
            }
            samples_out.send(task.period_sample())?;
        }
        if observed.babble_complete && cfg.clock == ClockMode::Lockstep {
            // Withhold the command until the learner's model arrives.
            let asked = Instant::now();
            while task.controller().awaiting_model() && !stopping() {
                while models_in.recv_into(&mut model)? {
                    offer(&mut task, &model, &mut health);
                }
                if asked.elapsed() > patience {
                    health.waiting_for(Some(Process::Learner));
                }
                // A learner that restarts now needs the increment's samples from the history.
                samples_out.refresh();
                publish_status(&status_out, &mut status, &task, k, crc, digest, true)?;
                health.publish_due();
                wake.wait(Duration::from_millis(20));
            }
            if stopping() {
                break;
            }
            health.waiting_for(None);
        }
        let mut command = *task.act(&tick);
        command.sender = std::process::id();
        commands_out.send(&command)?;
        digest.add(&command);
        commands += 1;
        last = Some(k);
        waiting_since = Instant::now();
        health.handled(k, monotonic_ns() - t0);
        if task.controller().models().len() != models {
            models = task.controller().models().len();
            let c = task.controller();
            let wm = WorldModel::from_models(c.sizes(), c.models(), None);
            crc = world_model_crc(&wm);
            let _ = cp_tx.send(Snapshot::WorldModel(wm));
            eprintln!("aic: model {models} joined at tick {k}");
            checkpoint(&task);
        } else if observed.period_boundary {
            // Every gait period (1.25 s): a restarted aic repeats at most one period.
            checkpoint(&task);
        }
        if last_status.elapsed() >= Duration::from_millis(100) || observed.period_boundary {
            publish_status(&status_out, &mut status, &task, k, crc, digest, false)?;
            samples_out.refresh();
            last_status = Instant::now();
        }
        health.publish_due();
    }
    checkpoint(&task);
    drop(cp_tx);
    let _ = writer.join();
    let report = FinalReport {
        last_tick: last,
        commands,
        command_digest: format!("{:016x}", digest.0),
        world_model_crc: format!("{crc:08x}"),
        models,
    };
    let path = cfg.state_dir.join("aic-final.json");
    crate::atomic::write(
        &path,
        &serde_json::to_vec_pretty(&report).expect("serialises"),
    )
    .map_err(|e| ServiceError::Run(format!("cannot write {}: {e}", path.display())))?;
    health.publish();
    Ok(())
}

fn offer(task: &mut AicTask, frame: &ModelFrame, health: &mut Health) {
    let expected = task.controller().models().len() as u32 + 1;
    if frame.increment != expected {
        return; // an older increment's model, replayed after a learner restart
    }
    if let Err(e) = task.offer(frame) {
        eprintln!("aic: model of increment {} refused: {e}", frame.increment);
        health.rejected();
    }
}

fn publish_status(
    out: &super::bus::Outbox<AicStatus>,
    s: &mut AicStatus,
    task: &AicTask,
    k: u64,
    crc: u32,
    digest: CommandDigest,
    awaiting: bool,
) -> Result<(), ServiceError> {
    let ctl = task.controller();
    s.tick = k;
    (s.stage, s.increment, s.stage_count) = match ctl.stage() {
        Stage::Babble { increment, samples } => (0, increment, samples),
        Stage::Track { increment, periods } => (1, increment, periods),
        Stage::Deploy => (2, ctl.models().len() as u32, 0),
    };
    s.models = ctl.models().len() as u32;
    s.goal = [task.goal().0, task.goal().1];
    let p = task.pose();
    s.pose = [p.x, p.y, p.heading];
    s.awaiting_model = u32::from(awaiting);
    s.world_model_crc = crc;
    s.command_digest = digest.0;
    out.send(s)?;
    Ok(())
}
