//! The learner's shell: period samples in, models and its status out; the journal and the
//! world model on disk.

use super::task::{LearnerTask, SampleError, follows, record_of, sample_of};
use crate::files;
use crate::journal::{Journal, Record};
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, Wait};
use crate::stack::bus::{Bus, Inbox, Outbox};
use crate::stack::config::StackConfig;
use gait::world_model::{Provenance, WorldModel};
use ipc_schema::Process;
use ipc_schema::frames::{ModelFrame, PeriodSample};
use ipc_schema::supervision::{JournalState, LearnerStatus};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Where the stack's babbling journal is.
pub fn journal_path(cfg: &StackConfig) -> PathBuf {
    match &cfg.journal_dir {
        Some(dir) => dir.join(crate::stack::state_dir::JOURNAL),
        None => cfg.state().journal(),
    }
}

/// Where the learner writes the world model.
pub fn world_model_path(state_dir: &Path) -> PathBuf {
    crate::stack::state_dir::StateDir::at(state_dir).world_model()
}

struct Learner {
    cfg_provenance: Provenance,
    sizes: (usize, usize, usize),
    task: LearnerTask,
    status: LearnerStatus,
    last: Option<((u32, u32), bool)>,
}

impl Learner {
    /// Continues a world model learned elsewhere (a checkpoint the stack learns on from, which
    /// has no journal here): its next sample is the first of the increment after it.
    fn seed(&mut self, task: LearnerTask) {
        let models = task.models().len() as u32;
        self.task = task;
        self.last = Some(((models, 0), true));
        self.status.increment = models;
        self.status.models = models;
    }

    /// Feeds one sample to the task; returns whether a model was fitted.
    fn take(&mut self, s: &PeriodSample) -> Result<bool, ProcessError> {
        let t0 = Instant::now();
        let fitted = match self.task.on_sample(s) {
            Ok(f) => f.map(|(_, report)| report),
            // A frame that is not a sample of this stack (shared memory any process of the
            // user can write): refused and said, never journaled.
            Err(e @ (SampleError::Sizes { .. } | SampleError::Implausible { .. })) => {
                eprintln!("learner: {e}: refused");
                return Ok(false);
            }
            Err(e) => return Err(e.into()),
        };
        self.last = Some(((s.increment, s.index), s.last == 1));
        self.status.last_sample_tick = s.tick;
        self.status.increment = s.increment;
        self.status.collected = if s.last == 1 { 0 } else { s.index + 1 };
        if let Some(r) = &fitted {
            self.status.last_fit_us = t0.elapsed().as_micros() as u64;
            self.status.models = self.task.models().len() as u32;
            eprintln!(
                "learner: model {} fitted from {} samples in {:.1} ms (heading R² {:.2} cross-validated)",
                r.increment, r.samples, r.fit_ms, r.heading_r2
            );
        }
        Ok(fitted.is_some())
    }

    fn world_model(&self) -> WorldModel {
        let mut p = self.cfg_provenance.clone();
        p.samples_per_model = self.task.samples_per_model();
        WorldModel::from_models(self.sizes, self.task.models(), Some(p))
    }
}

impl Learner {
    /// The journal: what this learner, or its predecessors, already took.
    fn replay(&mut self, jpath: &Path) -> Result<Journal, ProcessError> {
        let (journal, recovered) = Journal::open(jpath)?;
        if let Some(why) = &recovered.dropped_reason {
            eprintln!(
                "learner: {}: {why}; cut {} bytes off its end, kept {} records",
                jpath.display(),
                recovered.dropped_bytes,
                recovered.records.len()
            );
        }
        self.status.dropped_bytes = recovered.dropped_bytes;
        self.status.journaled = recovered.records.len() as u64;
        let mut sample = Box::<PeriodSample>::default();
        for r in &recovered.records {
            let key = (r.increment, r.index);
            if self.last.is_some_and(|(l, _)| key <= l) {
                continue;
            }
            if !sample_of(r, self.sizes, &mut sample) {
                return Err(ProcessError::JournalSizes {
                    path: jpath.to_path_buf(),
                    increment: r.increment,
                    index: r.index,
                    sizes: self.sizes,
                });
            }
            self.take(&sample)?;
        }
        Ok(journal)
    }

    /// The world model file against what the journal rebuilt: a damaged one is set aside and
    /// rewritten.
    fn check_world_model(&mut self, wm_path: &Path) {
        let rebuilt = self.world_model();
        let mut write_wm = !self.task.models().is_empty();
        if wm_path.exists() {
            match files::read_world_model(wm_path) {
                Ok((wm, _)) if wm.models.len() > rebuilt.models.len() => {
                    eprintln!(
                        "learner: {} has {} models, the journal only {}: keeping the file",
                        wm_path.display(),
                        wm.models.len(),
                        rebuilt.models.len()
                    );
                    write_wm = false;
                }
                Ok((wm, _)) => write_wm = wm.models != rebuilt.models,
                Err(e) => {
                    let kept = files::set_aside(wm_path);
                    eprintln!(
                        "learner: refused {e}; kept it as {}, rebuilt {} model(s) from the journal",
                        kept.display(),
                        rebuilt.models.len()
                    );
                    self.status.world_model_refused = 1;
                    write_wm = true;
                }
            }
        }
        if write_wm && let Err(e) = files::write_world_model(wm_path, &rebuilt) {
            eprintln!("learner: {e}");
        }
    }
}

/// The `learner` process.
pub struct LearnerShell {
    learner: Learner,
    journal: Journal,
    backlog: VecDeque<Record>,
    wm_path: PathBuf,
    samples: Inbox<PeriodSample>,
    models_out: Outbox<ModelFrame>,
    status_out: Outbox<LearnerStatus>,
    sample: Box<PeriodSample>,
    retry: Instant,
    last_status: Instant,
}

impl LearnerShell {
    /// Replays the journal, checks the world-model file against it and republishes the last
    /// model. Best-effort work: `gaitctl up` starts it at nice 10 (see the supervisor).
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let preset = cfg.preset()?;
        let sizes = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
        let mut learner = Learner {
            cfg_provenance: Provenance {
                preset: Some(preset.name.clone()),
                ridge: preset.bayes.ridge(preset.bootstrap.ridge),
                seed: Some(cfg.seed),
                engine: (!cfg.hardware).then(|| cfg.engine_label()),
                note: Some("bootstrapped by the aicgait learner".into()),
                ..Provenance::default()
            },
            sizes,
            task: LearnerTask::new(sizes, preset.bayes.method(preset.bootstrap.ridge)),
            status: LearnerStatus::default(),
            last: None,
        };
        if let Some(r) = cfg.resume()? {
            learner.seed(LearnerTask::resuming(&r, &preset));
        }
        let jpath = journal_path(cfg);
        let journal = learner.replay(&jpath)?;
        let wm_path = world_model_path(&cfg.state_dir);
        learner.check_world_model(&wm_path);
        let shell = LearnerShell {
            learner,
            journal,
            backlog: VecDeque::new(),
            wm_path,
            samples: bus.inbox()?,
            models_out: bus.outbox(&[Process::Aic])?,
            status_out: bus.outbox(&[Process::Aic])?,
            sample: Box::default(),
            retry: Instant::now(),
            last_status: Instant::now() - Duration::from_secs(1),
        };
        // The last model again: the aic takes it only if it still waits for it.
        if let Some(frame) = shell.learner.task.last_frame() {
            shell.models_out.send(frame)?;
        }
        Ok(shell)
    }

    /// Journals the backlog; false if the disk still refuses.
    fn flush(&mut self) -> bool {
        let status = &mut self.learner.status;
        while let Some(r) = self.backlog.front() {
            match self.journal.append(r) {
                Ok(()) => {
                    self.backlog.pop_front();
                    status.journaled += 1;
                }
                Err(e) => {
                    let state = if e.is_no_space() {
                        JournalState::NoSpace
                    } else {
                        JournalState::Failing
                    };
                    if status.journal_state != state as u32 {
                        eprintln!("learner: {e}; keeping samples in memory until it can write");
                    }
                    status.journal_state = state as u32;
                    status.backlog = self.backlog.len() as u32;
                    return false;
                }
            }
        }
        if status.journal_state != JournalState::Ok as u32 {
            eprintln!("learner: journaling again, backlog written");
        }
        status.journal_state = JournalState::Ok as u32;
        status.backlog = 0;
        true
    }

    /// Every sample that arrived: journaled, then taken (a fit at an increment's last).
    fn take_samples(&mut self, cx: &mut Context) -> Result<(), ProcessError> {
        while self.samples.recv_into(&mut self.sample)? {
            let s = &*self.sample;
            let key = (s.increment, s.index);
            if self.learner.last.is_some_and(|(l, _)| key <= l) {
                continue; // already taken (the history replays what the journal has)
            }
            if (s.n as usize, s.m as usize, s.c as usize) != self.learner.sizes {
                cx.health.rejected();
                continue;
            }
            if !follows(key, self.learner.last) {
                // Lost for good (neither journaled nor in the history any more): the fit does
                // without them, one period fewer each.
                eprintln!(
                    "learner: sample {} of increment {} follows {:?}: the samples between were lost",
                    s.index, s.increment, self.learner.last
                );
                cx.health.rejected();
            }
            let t0 = monotonic_ns();
            self.backlog.push_back(record_of(s));
            self.flush();
            let sample = *self.sample;
            if self.learner.take(&sample)? {
                if let Some(frame) = self.learner.task.last_frame() {
                    self.models_out.send(frame)?;
                }
                if let Err(e) = files::write_world_model(&self.wm_path, &self.learner.world_model())
                {
                    eprintln!("learner: {e}");
                }
            }
            self.status_out.send(&self.learner.status)?;
            self.last_status = Instant::now();
            cx.handled(sample.tick, monotonic_ns() - t0);
        }
        Ok(())
    }
}

impl Lifecycle for LearnerShell {
    const IDENTITY: crate::process::Identity = crate::process::Identity::Stack(Process::Learner);

    fn start(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        // Its journal replayed and its ports open, it serves: a sample may be a while coming.
        cx.serving();
        Ok(Flow::Continue)
    }

    fn describe(&self) -> String {
        let s = &self.learner.status;
        format!(
            "{} models, increment {} with {} samples, {} journaled",
            s.models, s.increment, s.collected, s.journaled
        )
    }

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match event {
            Event::Wake => self.take_samples(cx)?,
            Event::Interval => {
                if !self.backlog.is_empty() && self.retry.elapsed() > Duration::from_millis(500) {
                    self.flush();
                    self.retry = Instant::now();
                }
                if self.last_status.elapsed() > Duration::from_millis(500) {
                    self.status_out.send(&self.learner.status)?;
                    self.last_status = Instant::now();
                }
            }
            Event::Control(_) | Event::Due | Event::Overdue(_) => {}
        }
        Ok(Flow::Continue)
    }

    fn wait(&self) -> Wait {
        Wait::Frames
    }

    fn refresh(&self) {
        self.models_out.refresh();
        self.status_out.refresh();
    }

    fn stop(
        &mut self,
        _cx: &mut Context,
        _why: crate::process::StopReason,
    ) -> Result<(), ProcessError> {
        let _ = self.status_out.send(&self.learner.status);
        Ok(())
    }
}
