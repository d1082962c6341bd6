//! The `learner` process: turns an increment's babbling samples into its model (it only fits;
//! the stage machine is the aic's). Nothing it receives is lost to a crash:
//!
//! - every sample goes into the babbling journal (`journal.jsonl`, fsynced) before it is used;
//! - the period-sample service keeps the increment's samples in its history, so a learner that
//!   restarts recovers what arrived while it was down; samples are deduplicated by
//!   (increment, index), the journal's last record being the newest it has. A sample lost for
//!   good (the whole stack restarted after a torn journal write) is reported, and the fit does
//!   without it;
//! - after every fit it writes the world model (`world_model.json`, atomically, checksummed).
//!
//! At start it replays the journal (fitting every complete increment again, which reproduces
//! the models exactly), checks the world-model file against that (a damaged one is refused,
//! kept as `world_model.json.refused`, and rewritten), and republishes the last model: the aic
//! takes it only if it is the one it waits for. When the disk is full, samples wait in memory,
//! the fits go on, and the backlog is journaled once space returns.

use super::bus::Bus;
use super::config::StackConfig;
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use crate::files;
use crate::journal::{Journal, Record};
use crate::tasks::learner::LearnerTask;
use gait::world_model::{Provenance, WorldModel};
use ipc_schema::Process;
use ipc_schema::frames::{ModelFrame, PeriodSample};
use ipc_schema::supervision::{JournalState, LearnerStatus};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub fn journal_path(cfg: &StackConfig) -> PathBuf {
    cfg.journal_dir
        .as_deref()
        .unwrap_or(&cfg.state_dir)
        .join("journal.jsonl")
}

pub fn world_model_path(state_dir: &Path) -> PathBuf {
    state_dir.join("world_model.json")
}

fn record_of(s: &PeriodSample) -> Record {
    let (n, m, c) = (s.n as usize, s.m as usize, s.c as usize);
    Record {
        increment: s.increment,
        index: s.index,
        last: s.last == 1,
        tick: s.tick,
        base_gait: s.base_gait[..n * c].to_vec(),
        ubar: s.ubar[..n * c].to_vec(),
        y: s.y[..m * c].to_vec(),
    }
}

fn sample_of(r: &Record, (n, m, c): (usize, usize, usize), out: &mut PeriodSample) -> bool {
    if r.ubar.len() != n * c || r.base_gait.len() != n * c || r.y.len() != m * c {
        return false;
    }
    out.tick = r.tick;
    out.increment = r.increment;
    out.index = r.index;
    out.last = u32::from(r.last);
    (out.n, out.m, out.c) = (n as u32, m as u32, c as u32);
    out.ubar[..n * c].copy_from_slice(&r.ubar);
    out.base_gait[..n * c].copy_from_slice(&r.base_gait);
    out.y[..m * c].copy_from_slice(&r.y);
    true
}

/// The sample after `key` in a bootstrap: the next index, or index 0 of the next increment.
fn follows(key: (u32, u32), last: Option<((u32, u32), bool)>) -> bool {
    match last {
        None => key.1 == 0,
        Some(((inc, idx), was_last)) => {
            if was_last {
                key == (inc + 1, 0)
            } else {
                key == (inc, idx + 1)
            }
        }
    }
}

struct Learner {
    cfg_provenance: Provenance,
    sizes: (usize, usize, usize),
    task: LearnerTask,
    status: LearnerStatus,
    last: Option<((u32, u32), bool)>,
}

impl Learner {
    /// Feeds one sample to the task; returns whether a model was fitted.
    fn take(&mut self, s: &PeriodSample) -> Result<bool, ServiceError> {
        let t0 = Instant::now();
        let fitted = self
            .task
            .on_sample(s)
            .map_err(|e| ServiceError::Run(format!("learner: {e}")))?
            .map(|(_, report)| report);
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
        p.samples_per_model = self.task.history().iter().map(|(_, d)| d.len()).collect();
        WorldModel::from_models(self.sizes, self.task.models(), Some(p))
    }
}

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    // Best-effort work: `gaitctl up` starts it at nice 10 (see the supervisor).
    let preset = cfg.preset()?;
    let sizes = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    let bus = Bus::open(&cfg.domain()?, Process::Learner)?;
    let samples = bus.inbox::<PeriodSample>()?;
    let models_out = bus.outbox::<ModelFrame>(&[Process::Aic])?;
    let status_out = bus.outbox::<LearnerStatus>(&[Process::Aic])?;
    let wake = bus.wake(Process::Learner.name())?;
    let mut health = Health::new(&bus, Process::Learner)?;
    let mut learner = Learner {
        cfg_provenance: Provenance {
            preset: Some(preset.name.clone()),
            ridge: Some(preset.bootstrap.ridge),
            seed: Some(cfg.seed),
            note: Some("bootstrapped by the aicgait learner".into()),
            ..Provenance::default()
        },
        sizes,
        task: LearnerTask::new(sizes, preset.bootstrap.ridge),
        status: LearnerStatus::default(),
        last: None,
    };

    // 1. The journal: what this learner, or its predecessors, already took.
    let jpath = journal_path(cfg);
    let (mut journal, recovered) =
        Journal::open(&jpath).map_err(|e| ServiceError::Setup(e.to_string()))?;
    if let Some(why) = &recovered.dropped_reason {
        eprintln!(
            "learner: {}: {why}; cut {} bytes off its end, kept {} records",
            jpath.display(),
            recovered.dropped_bytes,
            recovered.records.len()
        );
    }
    learner.status.dropped_bytes = recovered.dropped_bytes;
    learner.status.journaled = recovered.records.len() as u64;
    let mut sample = Box::<PeriodSample>::default();
    for r in &recovered.records {
        let key = (r.increment, r.index);
        if learner.last.is_some_and(|(l, _)| key <= l) {
            continue;
        }
        if !sample_of(r, sizes, &mut sample) {
            return Err(ServiceError::Setup(format!(
                "{}: record ({}, {}) does not have the preset's sizes {sizes:?}",
                jpath.display(),
                r.increment,
                r.index
            )));
        }
        learner.take(&sample)?;
    }

    // 2. The world model file against what the journal rebuilt.
    let wm_path = world_model_path(&cfg.state_dir);
    let rebuilt = learner.world_model();
    let mut write_wm = !learner.task.models().is_empty();
    if wm_path.exists() {
        match files::read_world_model(&wm_path) {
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
                let kept = files::set_aside(&wm_path);
                eprintln!(
                    "learner: refused {e}; kept it as {}, rebuilt {} model(s) from the journal",
                    kept.display(),
                    rebuilt.models.len()
                );
                learner.status.world_model_refused = 1;
                write_wm = true;
            }
        }
    }
    if write_wm && let Err(e) = files::write_world_model(&wm_path, &rebuilt) {
        eprintln!("learner: {e}");
    }
    // 3. The last model again: the aic takes it only if it still waits for it.
    if let Some(frame) = learner.task.last_frame() {
        models_out.send(frame)?;
    }

    let mut backlog: VecDeque<Record> = VecDeque::new();
    let flush = |journal: &mut Journal,
                 backlog: &mut VecDeque<Record>,
                 status: &mut LearnerStatus|
     -> bool {
        while let Some(r) = backlog.front() {
            match journal.append(r) {
                Ok(()) => {
                    backlog.pop_front();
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
                    status.backlog = backlog.len() as u32;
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
    };
    let mut retry = Instant::now();
    let mut last_status = Instant::now() - Duration::from_secs(1);
    while !stopping() {
        if !samples.recv_into(&mut sample)? {
            if !backlog.is_empty() && retry.elapsed() > Duration::from_millis(500) {
                flush(&mut journal, &mut backlog, &mut learner.status);
                retry = Instant::now();
            }
            models_out.refresh();
            if last_status.elapsed() > Duration::from_millis(500) {
                status_out.send(&learner.status)?;
                last_status = Instant::now();
            }
            health.publish_due();
            wake.wait(Duration::from_millis(50));
            continue;
        }
        let key = (sample.increment, sample.index);
        if learner.last.is_some_and(|(l, _)| key <= l) {
            continue; // already taken (the history replays what the journal has)
        }
        if !follows(key, learner.last) {
            // Lost for good (neither journaled nor in the history any more): the fit does
            // without them, one period fewer each.
            eprintln!(
                "learner: sample {} of increment {} follows {:?}: the samples between were lost",
                sample.index, sample.increment, learner.last
            );
            health.rejected();
        }
        let t0 = monotonic_ns();
        backlog.push_back(record_of(&sample));
        flush(&mut journal, &mut backlog, &mut learner.status);
        if learner.take(&sample)? {
            if let Some(frame) = learner.task.last_frame() {
                models_out.send(frame)?;
            }
            if let Err(e) = files::write_world_model(&wm_path, &learner.world_model()) {
                eprintln!("learner: {e}");
            }
        }
        status_out.send(&learner.status)?;
        health.handled(sample.tick, monotonic_ns() - t0);
        health.publish_due();
    }
    let _ = status_out.send(&learner.status);
    Ok(())
}
