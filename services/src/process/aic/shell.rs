//! The aic's shell: ticks, servo feedback, odometry, models and the learner's status in;
//! commands, period samples and its own status out; its checkpoint and final report on disk.

use super::checkpoint::{self, CommandDigest, FinalReport, Snapshot, Writer, world_model_crc};
use super::task::{AicTask, SampleLag};
use crate::process::clock::shell::newest_tick;
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, StopReason, Wait};
use crate::stack::bus::{Bus, Inbox, Outbox};
use crate::stack::config::{ClockMode, StackConfig};
use gait::Observed;
use gait::reference::{Drive, Strategy};
use gait::world_model::WorldModel;
use ipc_schema::Process;
use ipc_schema::frames::{ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, Tick};
use ipc_schema::supervision::{AicStatus, Control, ControlKind, LearnerStatus};
use std::path::PathBuf;

/// Where the aic is in its tick.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// γ needs the servos: the HAL's first frame comes before the first tick.
    FirstFeedback,
    /// Between ticks.
    Idle,
    /// Observed this tick; its sample waits for the learner to catch up (lockstep).
    Sample(Tick, Observed),
    /// Its command waits for the learner's model (lockstep).
    Model(Tick, Observed),
}

/// The `aic` process.
pub struct AicShell {
    task: AicTask,
    lockstep: bool,
    phase: Phase,
    lag: SampleLag,
    pid: u32,
    ticks: Inbox<Tick>,
    feedback_in: Inbox<ServoFeedback>,
    odometry_in: Inbox<Odometry>,
    models_in: Inbox<ModelFrame>,
    learner_in: Inbox<LearnerStatus>,
    commands_out: Outbox<MotorCommand>,
    samples_out: Outbox<PeriodSample>,
    status_out: Outbox<AicStatus>,
    model: Box<ModelFrame>,
    writer: Writer,
    digest: CommandDigest,
    commands: u64,
    models: usize,
    crc: u32,
    last: Option<u64>,
    status: AicStatus,
    /// Work for the post-processing step: a checkpoint, a model's join, the status.
    checkpoint_due: bool,
    joined_at: Option<u64>,
    /// An on-site increment started at this tick, and why: said after the command is out.
    noticed: Option<(u64, gait::lifelong::Notice)>,
    status_due: bool,
    final_report: PathBuf,
    /// What the log last said about missing readings and resets.
    said: (u64, u32),
    /// The replay log's writer, when the stack records.
    replay: Option<ReplayLogWriter>,
}

/// The replay log's writer: a thread of its own, as the checkpoint's, so no write waits on
/// the 10 ms path. Buffers go back and forth: the loop never allocates for them.
pub struct ReplayLogWriter {
    full: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
    empty: std::sync::mpsc::Receiver<Vec<u8>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ReplayLogWriter {
    /// Writes to `aic-<unix ms>-<pid>.log` in `dir` (the recorder reads them in name order).
    pub fn spawn(dir: &std::path::Path) -> Result<Self, ProcessError> {
        use std::io::Write;
        let path = dir.join(format!(
            "aic-{:013}-{}.log",
            crate::stack::bus::unix_ns() / 1_000_000,
            std::process::id()
        ));
        let fail = |source| ProcessError::StateFile {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(fail)?;
        let mut file = std::fs::File::create(&path).map_err(fail)?;
        let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(64);
        let (empty_tx, empty_rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(64);
        for _ in 0..4 {
            let _ = empty_tx.send(Vec::with_capacity(1 << 16));
        }
        let thread = std::thread::spawn(move || {
            while let Ok(mut bytes) = full_rx.recv() {
                if let Err(e) = file.write_all(&bytes) {
                    eprintln!("aic: replay log {}: {e}", path.display());
                }
                bytes.clear();
                let _ = empty_tx.try_send(bytes);
            }
        });
        Ok(ReplayLogWriter {
            full: Some(full_tx),
            empty: empty_rx,
            thread: Some(thread),
        })
    }

    /// Hands the task's records to the thread once they fill half its buffer (some 40 ticks:
    /// the thread wakes every 0.4 s, not every tick), or all of them when `all`.
    pub fn take(&mut self, log: &mut super::replay_log::InputLog, all: bool) {
        if log.is_empty() || (!all && log.len() < super::replay_log::HAND_OVER) {
            return;
        }
        let mut spare = self.empty.try_recv().unwrap_or_default();
        log.swap(&mut spare);
        let Some(tx) = &self.full else { return };
        match tx.try_send(spare) {
            Ok(()) => {}
            // A disk that slow: the records stay in the task's buffer for the next pass.
            Err(std::sync::mpsc::TrySendError::Full(mut bytes)) => log.swap_back(&mut bytes),
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
                eprintln!("aic: the replay log's writer is gone")
            }
        }
    }

    /// Waits until everything handed over is written.
    pub fn finish(&mut self) {
        self.full = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl AicShell {
    /// The controller (from a checkpoint or the zero gait), the operator's goal and drive
    /// (which survive a restart: `gaitctl` keeps them on disk), and the ports.
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let preset = cfg.preset()?;
        let ctl = checkpoint::controller(cfg, &preset)?;
        let (robot, _) = hal::robot::RobotFile::open(&cfg.robot)?;
        let limits = super::SensorLimits::of(&robot, preset.hyper.dt);
        let mut task = AicTask::new(ctl, cfg.strategy, cfg.goal).with_limits(limits);
        if let Some(s) = cfg.scenario()? {
            // A restarted aic applies the changes it missed, in order, at its first tick.
            task.set_aim_changes(s.aim_changes(cfg.scenario_origin));
        }
        let operator = cfg.state().read_operator();
        if let Some(g) = operator.goal {
            task.set_goal(g);
        }
        if let Some(d) = operator.drive {
            task.set_strategy(Strategy::Manual(d));
        }
        let writer = Writer::spawn(cfg.checkpoint_path(), task.controller());
        // With a recorder, every input goes into the replay log the recorder carries.
        let replay = cfg
            .record
            .is_some()
            .then(|| {
                task.log_inputs(std::process::id());
                ReplayLogWriter::spawn(&crate::process::recorder::shell::replay_dir(cfg))
            })
            .transpose()?;
        let wm = {
            let c = task.controller();
            WorldModel::from_models(c.sizes(), c.models(), None)
        };
        Ok(AicShell {
            lockstep: cfg.clock == ClockMode::Lockstep,
            phase: Phase::FirstFeedback,
            lag: SampleLag::default(),
            pid: std::process::id(),
            ticks: bus.inbox()?,
            feedback_in: bus.inbox()?,
            odometry_in: bus.inbox()?,
            models_in: bus.inbox()?,
            learner_in: bus.inbox()?,
            commands_out: bus.outbox(&[Process::Hal])?,
            samples_out: bus.outbox(&[Process::Learner])?,
            status_out: bus.outbox(&[])?,
            model: ModelFrame::boxed_zero(),
            writer,
            digest: CommandDigest::default(),
            commands: 0,
            models: task.controller().models().len(),
            crc: world_model_crc(&wm),
            last: task.controller().state().last_tick,
            status: AicStatus::default(),
            checkpoint_due: false,
            joined_at: None,
            noticed: None,
            status_due: false,
            final_report: cfg.state().aic_final(),
            replay,
            said: (0, 0),
            task,
        })
    }

    fn control(&mut self, c: &Control) {
        match ControlKind::from_u32(c.kind) {
            Some(ControlKind::Goal) => self.task.set_goal((c.args[0], c.args[1])),
            Some(ControlKind::Drive) => self.task.set_strategy(Strategy::Manual(Drive {
                head: c.args[0],
                side: c.args[1],
                yaw: c.args[2],
            })),
            _ => {}
        }
    }

    /// Models from the learner, while one is awaited (realtime: it joins at the next period
    /// boundary). An older increment's model, replayed after a learner restart, is skipped.
    fn take_models(&mut self, cx: &mut Context) -> Result<(), ProcessError> {
        while self.task.controller().awaiting_model()
            && self.models_in.recv_into(&mut self.model)?
        {
            let expected = self.task.controller().models().len() as u32 + 1;
            if self.model.increment != expected {
                continue;
            }
            if let Err(e) = self.task.offer(&self.model) {
                eprintln!(
                    "aic: model of increment {} refused: {e}",
                    self.model.increment
                );
                cx.health.rejected();
            }
        }
        Ok(())
    }

    /// The sensor frames up to tick `k`, validated by the task.
    fn take_sensors(&mut self, k: u64, cx: &mut Context) -> Result<(), ProcessError> {
        while let Some(f) = self.feedback_in.try_recv()? {
            if !self.task.take_feedback(&f, k) {
                cx.health.rejected();
            }
        }
        while let Some(o) = self.odometry_in.try_recv()? {
            if !self.task.take_odometry(&o, k) {
                cx.health.rejected();
            }
        }
        Ok(())
    }

    /// One step of work if it can; false when it must wait.
    fn advance(&mut self, cx: &mut Context) -> Result<bool, ProcessError> {
        match self.phase {
            Phase::FirstFeedback => {
                self.take_sensors(u64::MAX, cx)?;
                if self.task.has_feedback() {
                    self.phase = Phase::Idle;
                    cx.answered();
                }
                Ok(self.task.has_feedback())
            }
            Phase::Idle => {
                self.take_models(cx)?;
                let Some(tick) = newest_tick(&self.ticks, self.last)? else {
                    return Ok(false);
                };
                self.take_sensors(tick.k, cx)?;
                let observed = self.task.observe(&tick);
                self.phase = if observed.sample {
                    Phase::Sample(tick, observed)
                } else {
                    Phase::Model(tick, observed)
                };
                Ok(true)
            }
            Phase::Sample(tick, observed) => {
                if self.lockstep {
                    if let Some(l) = self.learner_in.latest()? {
                        self.lag.learner_reached(l.last_sample_tick);
                    }
                    if !self.lag.may_send() {
                        return Ok(false);
                    }
                    self.lag.sent(tick.k);
                }
                self.samples_out.send(self.task.period_sample())?;
                self.phase = Phase::Model(tick, observed);
                Ok(true)
            }
            Phase::Model(tick, observed) => {
                self.take_models(cx)?;
                if self.task.holds_command(&observed, self.lockstep) {
                    return Ok(false);
                }
                self.act(&tick, &observed, cx)?;
                self.phase = Phase::Idle;
                Ok(true)
            }
        }
    }

    /// The second half of the tick: the command goes out.
    fn act(
        &mut self,
        tick: &Tick,
        observed: &Observed,
        cx: &mut Context,
    ) -> Result<(), ProcessError> {
        let t0 = monotonic_ns();
        let mut command = *self.task.act(tick);
        command.sender = self.pid;
        self.commands_out.send(&command)?;
        self.digest.add(&command);
        self.commands += 1;
        self.last = Some(tick.k);
        cx.handled(tick.k, monotonic_ns() - t0);
        if self.task.controller().models().len() != self.models {
            self.joined_at.get_or_insert(tick.k);
        }
        if let Some(n) = observed.notice {
            self.noticed = Some((tick.k, n));
        }
        // Every gait period (1.25 s): a restarted aic repeats at most one period.
        self.checkpoint_due |= observed.period_boundary || self.joined_at.is_some();
        self.status_due |= observed.period_boundary
            || self.joined_at.is_some()
            // Every 100 ms of the robot's time, as the harness records it: a recording's
            // signals have the same points in lockstep, realtime and the harness.
            || tick.k.is_multiple_of(10);
        Ok(())
    }

    fn publish_status(&mut self, awaiting: bool) -> Result<(), ProcessError> {
        let s = &mut self.status;
        self.task.status(s);
        s.tick = self.last.unwrap_or(0);
        s.awaiting_model = u32::from(awaiting);
        s.world_model_crc = self.crc;
        s.command_digest = self.digest.0;
        self.status_out.send(s)?;
        Ok(())
    }

    /// One log line when readings go missing or return, and when an estimate was reset.
    fn say_what_changed(&mut self) {
        let what = |bits: u64| {
            let pose = bits & ((1 << gait::sensors::POSE_MODALITIES) - 1) != 0;
            let efforts = bits >> gait::sensors::POSE_MODALITIES != 0;
            match (pose, efforts) {
                (true, true) => "odometry and feedback",
                (true, false) => "odometry",
                (false, true) => "feedback",
                (false, false) => "nothing",
            }
        };
        let mut before = self.said.0;
        for (k, absent) in self.task.take_absent_changes() {
            if absent == 0 {
                eprintln!(
                    "aic: tick {k}: fresh readings again; {} back in the estimate",
                    what(before)
                );
            } else {
                eprintln!(
                    "aic: tick {k}: no fresh {}: leaning on the prediction (precision 0 in eq. 6)",
                    what(absent)
                );
            }
            before = absent;
        }
        let resets = self.task.controller().resets();
        if resets != self.said.1 {
            let k = self.last.unwrap_or(0);
            eprintln!(
                "aic: by tick {k}: an estimate became non-finite and was reset to the prior ({resets} so far)"
            );
        }
        self.said = (before, resets);
    }

    fn run(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        while self.advance(cx)? {}
        Ok(Flow::Continue)
    }
}

impl Lifecycle for AicShell {
    const IDENTITY: crate::process::Identity = crate::process::Identity::Stack(Process::Aic);
    const CONTROLS: bool = true;

    fn describe(&self) -> String {
        let s = &self.status;
        match s.stage {
            // Increments count from 1: 0 is a status not yet computed.
            0 if s.increment == 0 => "starting".into(),
            0 => format!("babbling, increment {}", s.increment),
            1 => format!("tracking, increment {}", s.increment),
            _ if s.on_site_models > 0 => format!(
                "walking with {} models ({} learned on site)",
                s.models, s.on_site_models
            ),
            _ => format!("walking with {} models", s.models),
        }
    }

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match event {
            Event::Control(c) => {
                self.control(&c);
                Ok(Flow::Continue)
            }
            Event::Wake => self.run(cx),
            Event::Interval => {
                if let Phase::Model(..) = self.phase {
                    // While the command waits for the model, say so in the status.
                    self.publish_status(true)?;
                }
                self.run(cx)
            }
            Event::Due | Event::Overdue(_) => Ok(Flow::Continue),
        }
    }

    fn wait(&self) -> Wait {
        match self.phase {
            Phase::FirstFeedback => Wait::For(Process::Hal),
            Phase::Idle => Wait::For(Process::Clock),
            Phase::Sample(..) | Phase::Model(..) => Wait::For(Process::Learner),
        }
    }

    /// A model's join, the checkpoint and the status, after the command has gone out.
    fn postprocess(&mut self, _cx: &mut Context) -> Result<(), ProcessError> {
        if let Some((k, n)) = self.noticed.take() {
            let next = self.task.controller().models().len() + 1;
            eprintln!("aic: tick {k}: the world changed: {n}; increment {next} learns on site");
        }
        if let Some(k) = self.joined_at.take() {
            let c = self.task.controller();
            self.models = c.models().len();
            let wm = WorldModel::from_models(c.sizes(), c.models(), None);
            self.crc = world_model_crc(&wm);
            self.writer.send(Snapshot::WorldModel(wm));
            eprintln!("aic: model {} joined at tick {k}", self.models);
        }
        if std::mem::take(&mut self.checkpoint_due) {
            self.writer
                .send(Snapshot::State(self.task.controller().state()));
        }
        if std::mem::take(&mut self.status_due) {
            self.publish_status(false)?;
        }
        self.say_what_changed();
        if let Some(r) = &mut self.replay {
            r.take(self.task.input_log(), false);
        }
        Ok(())
    }

    fn refresh(&self) {
        self.commands_out.refresh();
        // A learner that restarts needs the increment's samples from the history.
        self.samples_out.refresh();
        self.status_out.refresh();
    }

    fn stop(&mut self, cx: &mut Context, _why: StopReason) -> Result<(), ProcessError> {
        self.postprocess(cx)?;
        self.writer
            .send(Snapshot::State(self.task.controller().state()));
        self.writer.finish();
        if let Some(r) = &mut self.replay {
            r.take(self.task.input_log(), true);
            r.finish();
        }
        let report = FinalReport {
            last_tick: self.last,
            commands: self.commands,
            command_digest: format!("{:016x}", self.digest.0),
            world_model_crc: format!("{:08x}", self.crc),
            models: self.models,
        };
        let path = self.final_report.clone();
        let text = serde_json::to_vec_pretty(&report).expect("serialises");
        crate::atomic::write(&path, &text)
            .map_err(|source| ProcessError::StateFile { path, source })
    }
}
