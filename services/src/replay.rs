//! Replay (`gaitctl replay`): the controller re-run over the inputs its replay log recorded.
//! `--verify` checks every logged command bit for bit, and every command the recording caught
//! on the bus against the logged one; a counterfactual re-run under another preset or ablation
//! writes a new recording of what that controller would have commanded on the same inputs.

use crate::process::aic::AicTask;
use crate::process::aic::replay_log::{self, Input, LogError, Start};
use crate::record::channels;
use crate::record::reader::{self, Item, ReadError};
use crate::record::writer::{RecordError, RunInfo, RunWriter};
use gait::{Ablation, Controller, Preset};
use ipc_schema::frames::MotorCommand;
use ipc_schema::supervision::AicStatus;
use ipc_schema::wire::Frame;
use std::collections::HashMap;
use std::path::Path;

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording cannot be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Its replay log is damaged.
    #[error("{path}: replay log: {source}")]
    Log {
        /// The recording.
        path: String,
        /// What is wrong.
        source: LogError,
    },
    /// The recording has no replay log.
    #[error("{0} has no replay log (channel {REPLAY}): it was recorded without the aic", REPLAY = channels::REPLAY)]
    NoLog(String),
    /// A controller cannot be built from a start record.
    #[error("incarnation {incarnation} of the aic: {message}")]
    Start {
        /// Which start record (from 1).
        incarnation: usize,
        /// What failed.
        message: String,
    },
    /// Inputs before the first start record, or an observation before any feedback.
    #[error("tick {tick}: {message}")]
    Order {
        /// The tick.
        tick: u64,
        /// What is out of order.
        message: String,
    },
    /// The replayed command is not the logged one.
    #[error("tick {tick}: the command differs: {what}")]
    Differs {
        /// The first tick that differs.
        tick: u64,
        /// What differs.
        what: String,
    },
    /// The new recording cannot be written.
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// What a verification checked.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Verified {
    /// Incarnations of the aic (its start and each restart).
    pub incarnations: usize,
    /// Logged commands re-computed bit for bit.
    pub commands: u64,
    /// Commands caught on the bus, checked against the logged ones.
    pub bus_commands: u64,
    /// The first and last tick commanded.
    pub ticks: Option<(u64, u64)>,
    /// Models offered by the learner.
    pub offers: u64,
    /// Ticks between the first and the last with no logged command: what a SIGKILLed aic had
    /// commanded but not yet handed to its log's writer (those commands cannot be checked).
    pub unlogged: u64,
    /// Replay records not checked: after damage, until the aic's next start.
    pub skipped_records: u64,
    /// Each file as read: its damage and where it was cut.
    pub files: Vec<reader::FileSummary>,
}

impl Verified {
    /// Whether every file was intact: what was verified is all there was (a cut file is
    /// intact over its complete records).
    pub fn is_intact(&self) -> bool {
        self.files.iter().all(|f| f.is_intact())
    }

    /// What was not checked, one sentence each: damage skipped, files cut short.
    pub fn problems(&self) -> Vec<String> {
        let mut lines: Vec<String> = self.files.iter().flat_map(|f| f.problems()).collect();
        if self.skipped_records > 0 {
            lines.push(format!(
                "{} replay records not checked: they follow damage, before the aic's next start",
                self.skipped_records
            ));
        }
        lines
    }
}

/// A controller built from a start record, with another preset or ablation if asked.
pub fn task_of(
    start: &Start,
    preset: Option<&Preset>,
    ablation: Option<Ablation>,
) -> Result<AicTask, String> {
    let cp = &start.checkpoint;
    let preset = preset.unwrap_or(&start.preset);
    let models = cp.world_model.to_models()?;
    let ctl = Controller::restore(
        preset,
        ablation.unwrap_or(cp.ablation),
        cp.seed,
        models,
        cp.state.clone(),
    )
    .map_err(|e| e.to_string())?;
    let mut task = AicTask::new(ctl, start.strategy, start.goal).with_limits(start.limits);
    task.set_aims(start.aim_changes.clone());
    Ok(task)
}

/// "joint 4 (L2 femur): logged … replayed …", or None when they agree bit for bit.
fn difference(logged: &MotorCommand, replayed: &MotorCommand) -> Option<String> {
    if logged.tick != replayed.tick || logged.n != replayed.n {
        return Some(format!(
            "logged tick {} with {} joints, replayed tick {} with {}",
            logged.tick, logged.n, replayed.tick, replayed.n
        ));
    }
    let n = (logged.n as usize).min(logged.v.len());
    (0..n)
        .find(|&j| logged.v[j].to_bits() != replayed.v[j].to_bits())
        .map(|j| {
            format!(
                "joint {j} ({}): logged {:e} ({:#018x}), replayed {:e} ({:#018x})",
                gait::sensors::joint_name(j),
                logged.v[j],
                logged.v[j].to_bits(),
                replayed.v[j],
                replayed.v[j].to_bits()
            )
        })
}

/// The controller of one incarnation, fed record by record.
struct Rerun {
    task: Option<AicTask>,
    incarnations: usize,
}

impl Rerun {
    /// Feeds one input; the replayed command when it is an `Act`, with the logged one.
    fn feed(
        &mut self,
        input: Input,
        preset: Option<&Preset>,
        ablation: Option<Ablation>,
    ) -> Result<Option<(MotorCommand, MotorCommand)>, ReplayError> {
        if let Input::Start(start) = &input {
            self.incarnations += 1;
            let mut task =
                task_of(start, preset, ablation).map_err(|message| ReplayError::Start {
                    incarnation: self.incarnations,
                    message,
                })?;
            task.log_inputs(start.pid);
            self.task = Some(task);
            return Ok(None);
        }
        let Some(task) = self.task.as_mut() else {
            return Err(ReplayError::Order {
                tick: 0,
                message: "inputs before the aic's start record".into(),
            });
        };
        match input {
            Input::Start(_) => unreachable!("handled above"),
            Input::Feedback(k, f) => {
                task.take_feedback(&f, k);
            }
            Input::Odometry(k, o) => {
                task.take_odometry(&o, k);
            }
            Input::Observe(tick) => {
                if !task.has_feedback() {
                    return Err(ReplayError::Order {
                        tick: tick.k,
                        message: "observed before any feedback".into(),
                    });
                }
                task.observe(&tick);
            }
            Input::Offer(frame) => {
                // A refusal is part of the run: the same model is refused again.
                let _ = task.offer(&frame);
            }
            Input::Act(tick, logged) => {
                let replayed = *task.act(&tick);
                return Ok(Some((logged, replayed)));
            }
            Input::Goal(g) => task.set_goal(g),
            Input::Strategy(s) => task.set_strategy(s),
        }
        Ok(None)
    }
}

/// What a walk over a run's replay log found besides its records.
#[derive(Default)]
struct LogWalk {
    /// Each file as read.
    files: Vec<reader::FileSummary>,
    /// Records not used: after damage, until the aic's next start.
    skipped: u64,
}

/// Every replay record of the run at `path`, with its log time, decoded in order; and the
/// commands caught on the bus, by (sender, tick). After damage the records of the same
/// incarnation of the aic are skipped (its inputs are no longer whole); its next start goes on.
fn visit_log(
    path: &Path,
    mut on_input: impl FnMut(Input, u64) -> Result<(), ReplayError>,
    mut on_bus_command: impl FnMut(MotorCommand),
) -> Result<LogWalk, ReplayError> {
    let name = path.display().to_string();
    let mut index = 0usize;
    let mut seen: std::collections::HashSet<(String, u32)> = std::collections::HashSet::new();
    let mut failure: Option<ReplayError> = None;
    let mut walk = LogWalk::default();
    let mut broken = false;
    let command_topic = channels::raw_topic::<MotorCommand>();
    walk.files = reader::read(path, |item| {
        if failure.is_some() {
            return;
        }
        let (topic, source, sequence, data, log_ns) = match item {
            Item::Message {
                topic,
                source,
                sequence,
                data,
                log_ns,
                ..
            } => (topic, source, sequence, data, log_ns),
            Item::Damaged(d) => {
                broken |= d.may_hold(channels::REPLAY);
                return;
            }
            _ => return,
        };
        if topic == channels::REPLAY {
            // A record a restarted recorder wrote again (its last chunk's, after a SIGKILL).
            if !seen.insert((source.to_string(), sequence)) {
                return;
            }
            let decoded = replay_log::decode(data, index).map_err(|source| ReplayError::Log {
                path: name.clone(),
                source,
            });
            index += 1;
            broken &= !matches!(decoded, Ok(Input::Start(_)));
            if broken {
                walk.skipped += 1;
                return;
            }
            if let Err(e) = decoded.and_then(|input| on_input(input, log_ns)) {
                failure = Some(e);
            }
        } else if topic == command_topic
            && let Some(c) = MotorCommand::from_bytes(data)
        {
            on_bus_command(c);
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    if index == 0 {
        return Err(ReplayError::NoLog(name));
    }
    Ok(walk)
}

/// Re-runs the controller over the run's logged inputs and checks every logged command bit for
/// bit, then every command the recording caught on the bus against the logged one for its
/// sender and tick. Names the first tick that differs and what differs.
pub fn verify(path: &Path) -> Result<Verified, ReplayError> {
    let mut rerun = Rerun {
        task: None,
        incarnations: 0,
    };
    let mut v = Verified::default();
    let mut logged: HashMap<(u32, u64), MotorCommand> = HashMap::new();
    let mut bus: Vec<MotorCommand> = Vec::new();
    let mut pid = 0;
    let walk = visit_log(
        path,
        |input, _| {
            if let Input::Start(s) = &input {
                pid = s.pid;
            }
            if matches!(input, Input::Offer(_)) {
                v.offers += 1;
            }
            if let Some((log, replayed)) = rerun.feed(input, None, None)? {
                if let Some(what) = difference(&log, &replayed) {
                    return Err(ReplayError::Differs {
                        tick: log.tick,
                        what,
                    });
                }
                v.commands += 1;
                v.ticks = Some(v.ticks.map_or((log.tick, log.tick), |(a, _)| (a, log.tick)));
                logged.insert((pid, log.tick), log);
            }
            Ok(())
        },
        |c| bus.push(c),
    )?;
    v.incarnations = rerun.incarnations;
    v.skipped_records = walk.skipped;
    v.files = walk.files;
    if let Some((first, last)) = v.ticks {
        let logged_ticks: std::collections::BTreeSet<u64> = logged.keys().map(|k| k.1).collect();
        v.unlogged = (last - first + 1).saturating_sub(logged_ticks.len() as u64);
    }
    bus.sort_by_key(|c| c.tick);
    for c in &bus {
        let Some(log) = logged.get(&(c.sender, c.tick)) else {
            continue;
        };
        if let Some(what) = difference(log, c) {
            return Err(ReplayError::Differs {
                tick: c.tick,
                what: format!("on the bus (sender {}): {what}", c.sender),
            });
        }
        v.bus_commands += 1;
    }
    Ok(v)
}

/// What a counterfactual re-run wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Counterfactual {
    /// The new recording.
    pub out: String,
    /// Commands re-computed.
    pub commands: u64,
    /// Ticks whose command differs from the logged one.
    pub differing: u64,
    /// The first of them.
    pub first_difference: Option<u64>,
}

/// Re-runs the controller over the run's logged inputs under `preset` (default: the logged
/// one) and `ablation`, and writes what it would have commanded to a new recording at `out`:
/// its commands, its status and signals, the sensor frames it was fed, its own replay log
/// (so the new recording verifies too) and its world models.
pub fn counterfactual(
    path: &Path,
    preset: Option<&Preset>,
    ablation: Option<Ablation>,
    out: &Path,
    info: RunInfo,
) -> Result<Counterfactual, ReplayError> {
    let mut w: Option<RunWriter> = None;
    let mut rerun = Rerun {
        task: None,
        incarnations: 0,
    };
    let mut result = Counterfactual {
        out: out.display().to_string(),
        commands: 0,
        differing: 0,
        first_difference: None,
    };
    let mut status = AicStatus::default();
    let mut drained = Vec::new();
    let mut models = 0usize;
    let mut records = 0u32;
    visit_log(
        path,
        |input, log_ns| {
            let sensed = match &input {
                Input::Feedback(_, f) => Some((Some(*f), None)),
                Input::Odometry(_, o) => Some((None, Some(*o))),
                _ => None,
            };
            let acted = rerun.feed(input, preset, ablation)?;
            let Some(task) = rerun.task.as_mut() else {
                return Ok(());
            };
            if w.is_none() {
                w = Some(RunWriter::create(out, &info, task.controller().sizes().1)?);
            }
            let w = w.as_mut().expect("created above");
            match sensed {
                Some((Some(f), _)) => w.frame(&f, log_ns)?,
                Some((_, Some(o))) => w.frame(&o, log_ns)?,
                _ => {}
            }
            drained.clear();
            task.input_log().drain_into(&mut drained);
            for r in replay_log::split(&drained).0 {
                w.replay_record("replay", records, r, log_ns)?;
                records += 1;
            }
            let Some((logged, replayed)) = acted else {
                return Ok(());
            };
            result.commands += 1;
            if difference(&logged, &replayed).is_some() {
                result.differing += 1;
                result.first_difference.get_or_insert(logged.tick);
            }
            w.frame_at(&replayed, log_ns)?;
            let c = task.controller();
            if c.models().len() != models {
                models = c.models().len();
                let wm = gait::world_model::WorldModel::from_models(c.sizes(), c.models(), None);
                w.world_model(&wm, log_ns)?;
            }
            if logged.tick % 10 == 0 {
                task.status(&mut status);
                status.tick = logged.tick;
                w.frame_at(&status, log_ns)?;
            }
            Ok(())
        },
        |_| {},
    )?;
    if let Some(w) = w {
        w.finish()?;
    }
    Ok(result)
}
