//! A soak (`gaitctl soak`): a realtime stack on the simulator, recording, bootstrapping and then
//! navigating, while a seeded schedule kills every process in turn, freezes the learner and the
//! recorder and sets every fault kind; then what must hold after any amount of chaos is checked
//! from what the stack left: its journal, its recording, its shared memory, its processes.
//!
//! The schedule is a rule of its own ([`schedule`]: the same seed and length give the same
//! events at the same ticks); [`run`] plays it on a live stack and [`judge`] reads the verdict
//! off the files, so each can be read and tested alone.

use super::client::{ClientError, Stack};
use super::drill::TickWatch;
use crate::faults::{Fault, LegMode};
use crate::journal::Journal;
use crate::process::health::is_alive;
use crate::record::{channels, reader};
use crate::stack::config::{ClockMode, StackConfig};
use crate::stack::domain::Domain;
use ipc_schema::Process;
use ipc_schema::frames::{HalState, MotorCommand, PeriodSample, ServoFeedback, Tick};
use ipc_schema::wire::Frame;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, Uniform};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What the schedule does to the stack.
#[derive(Clone, Debug, PartialEq)]
pub enum Chaos {
    /// SIGKILL (the supervisor restarts it).
    Kill(Process),
    /// SIGSTOP for so many seconds of wall time, then SIGCONT (the supervisor's freeze).
    Freeze(Process, f64),
    /// A fault for so many ticks.
    Fault(Fault, u64),
}

/// One event of the schedule, at its tick.
#[derive(Clone, Debug, PartialEq)]
pub struct ChaosEvent {
    /// The clock's tick it acts at (or soon after: a tool reads the tick stream).
    pub tick: u64,
    /// What it does.
    pub chaos: Chaos,
}

/// Ticks at the start and the end without chaos: the stack comes up, and it ends with every
/// process alive to write its last state.
pub const QUIET_TICKS: u64 = 1000;

/// Every process, in the order the schedule kills them.
const KILLED: [Process; 7] = [
    Process::Clock,
    Process::Hal,
    Process::Pose,
    Process::Aic,
    Process::Learner,
    Process::Recorder,
    Process::Sim,
];

/// The seeded schedule over `ticks` ticks of a robot with `legs` legs and `joints` joints: an
/// event every 4 to 10 s, in turn a kill (each process in turn), a fault (each kind in turn,
/// 2 to 6 s) and a freeze (the learner and the recorder in turn, 0.5 to 3 s).
///
/// ```
/// use services::control::soak::{Chaos, schedule};
/// let a = schedule(7, 180 * 100, 6, 18);
/// assert_eq!(a, schedule(7, 180 * 100, 6, 18), "the same seed, the same events");
/// assert!(a.iter().any(|e| matches!(e.chaos, Chaos::Kill(ipc_schema::Process::Recorder))));
/// assert!(a.iter().all(|e| e.tick >= 1000 && e.tick < 180 * 100 - 1000));
/// ```
pub fn schedule(seed: u64, ticks: u64, legs: usize, joints: usize) -> Vec<ChaosEvent> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x50a4_c4a0_5000_0000);
    let mut between = |lo: f64, hi: f64| Uniform::new(lo, hi).expect("lo < hi").sample(&mut rng);
    let mut events = Vec::new();
    let mut tick = QUIET_TICKS;
    for i in 0usize.. {
        tick += (between(4.0, 10.0) * 100.0) as u64;
        if tick + QUIET_TICKS >= ticks {
            break;
        }
        let chaos = match i % 3 {
            0 => Chaos::Kill(KILLED[(i / 3) % KILLED.len()]),
            1 => {
                let duration = (between(2.0, 6.0) * 100.0) as u64;
                let pick = between(0.0, 1.0);
                Chaos::Fault(fault_kind(i / 3, pick, legs, joints), duration)
            }
            _ => {
                let who = [Process::Learner, Process::Recorder][(i / 3) % 2];
                Chaos::Freeze(who, (between(0.5, 3.0) * 10.0).round() / 10.0)
            }
        };
        events.push(ChaosEvent { tick, chaos });
    }
    events
}

/// The `n`th fault kind in turn, its leg, joint or size from `pick` in [0, 1).
fn fault_kind(n: usize, pick: f64, legs: usize, joints: usize) -> Fault {
    let leg = ((pick * legs as f64) as usize).min(legs - 1);
    match n % 9 {
        0 => Fault::Paralyse {
            leg,
            mode: if pick < 0.5 {
                LegMode::Hold
            } else {
                LegMode::Limp
            },
        },
        1 => Fault::PoseDropout,
        2 => Fault::PoseNoise {
            velocity: 0.02 + 0.08 * pick,
            angular: 0.05 + 0.1 * pick,
        },
        3 => Fault::PoseBias {
            velocity: [0.05 * pick, 0.0, 0.0],
            angular: [0.0, 0.0, 0.1 * pick],
        },
        4 => Fault::PoseLatency {
            ticks: 1 + (pick * 10.0) as u32,
        },
        5 => Fault::FeedbackLatency {
            ticks: 1 + (pick * 5.0) as u32,
        },
        6 => Fault::TorqueLimit {
            joint: ((pick * joints as f64) as usize).min(joints - 1),
            nm: 0.3,
        },
        7 => Fault::Turn {
            rad: (pick - 0.5) * std::f64::consts::FRAC_PI_2,
        },
        _ => Fault::Push {
            x: 0.1 * (pick - 0.5),
            y: 0.1 * (0.5 - pick),
        },
    }
}

/// A bootstrap that ends at about 40 % of a soak of `ticks` ticks, leaving the rest to
/// navigate: 2 increments, four fifths of each babbling.
///
/// ```
/// let preset = services::presets::load(services::presets::WALKING).unwrap();
/// let s = services::control::soak::bootstrap(&preset, 60 * 60 * 100);
/// let periods = s.babble_periods.unwrap() + s.track_periods.unwrap();
/// let ticks = 2 * periods * preset.period_ticks();
/// assert!((0.35..=0.4).contains(&(f64::from(ticks) / 360_000.0)), "{ticks}");
/// ```
pub fn bootstrap(preset: &gait::Preset, ticks: u64) -> crate::presets::Schedule {
    let periods = (0.4 * ticks as f64 / 2.0 / f64::from(preset.period_ticks())) as u32;
    crate::presets::Schedule {
        increments: Some(2),
        babble_periods: Some((periods * 4 / 5).max(4)),
        track_periods: Some((periods / 5).max(1)),
        ..Default::default()
    }
}

/// Why a soak cannot be run, or did not finish.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    /// A soak is realtime: the freezes and the host's stalls are what it is about.
    #[error(
        "a soak runs a realtime stack (freezes cannot be played in lockstep): drop --clock lockstep"
    )]
    Lockstep,
    /// A soak records: the recording is half of what it checks.
    #[error(
        "a soak records its run: give it --record DIR (or let it pick one in the state directory)"
    )]
    NotRecording,
    /// The state directory holds an earlier run's journal.
    #[error(
        "--state-dir {0}: holds a journal of an earlier run, and a soak counts its own samples: give a new directory"
    )]
    UsedStateDir(PathBuf),
    /// The state directory cannot be made.
    #[error("cannot create the state directory {path}: {source}")]
    StateDir {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A soak needs an end.
    #[error("a soak needs an end tick (--minutes)")]
    Endless,
    /// The stack did not come up.
    #[error("the stack did not come up in domain `{domain}` within {seconds} s: {reason}")]
    NotUp {
        /// The domain.
        domain: String,
        /// How long it waited.
        seconds: u64,
        /// What the last attempt said.
        reason: String,
    },
    /// The stack's supervisor failed.
    #[error("the stack's supervisor failed: {0}")]
    Supervisor(#[from] super::supervisor::UpError),
    /// The recording cannot be read at all.
    #[error("the soak's recording {path}: {source}")]
    Recording {
        /// The recording.
        path: PathBuf,
        /// What the reader said.
        source: reader::ReadError,
    },
}

/// What one event did: its tick, what it was, and whether the stack took it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Played {
    /// The tick it was due at.
    pub due: u64,
    /// The clock's tick when it was played.
    pub played: u64,
    /// What it was, as a person says it.
    pub what: String,
    /// Why the stack refused it, if it did.
    pub refused: Option<String>,
}

impl std::fmt::Display for Played {
    /// `tick   1938: kill clock`, and why it was refused if it was.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tick {:>6}: {}", self.played, self.what)?;
        match &self.refused {
            Some(why) => write!(f, ": refused: {why}"),
            None => Ok(()),
        }
    }
}

/// A soak's state directory: `given`, which must hold no journal of an earlier run (the soak
/// counts its own samples), or a new one under /tmp named by the domain and the time.
pub fn state_dir(given: Option<&Path>, domain: &str) -> Result<PathBuf, SoakError> {
    let dir = match given {
        Some(dir) => dir.to_path_buf(),
        None => PathBuf::from(format!(
            "/tmp/aicgait-soak-{domain}-{}",
            crate::stack::bus::unix_ms() / 1000
        )),
    };
    if dir.join(crate::stack::state_dir::JOURNAL).exists() {
        return Err(SoakError::UsedStateDir(dir));
    }
    std::fs::create_dir_all(&dir).map_err(|source| SoakError::StateDir {
        path: dir.clone(),
        source,
    })?;
    Ok(dir)
}

/// One process's resident memory over the run.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Memory {
    /// The median of the samples of the run's second quarter, kB (after warming up).
    pub early_kb: u64,
    /// The median of its last quarter, kB.
    pub late_kb: u64,
    /// Samples taken.
    pub samples: usize,
}

impl Memory {
    /// `late / early − 1`, percent.
    pub fn growth_pct(&self) -> f64 {
        (self.late_kb as f64 / self.early_kb as f64 - 1.0) * 100.0
    }
}

/// A soak's outcome: what was played and every invariant, with the JSON keys of `--json`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SoakReport {
    /// The ticks the stack ran.
    pub ticks: u64,
    /// Every event as played.
    pub events: Vec<Played>,
    /// Samples the aic sent (seen in the recording or implied by the journal's indices) that
    /// the journal does not hold.
    pub samples_lost: u64,
    /// Samples the journal holds more than once.
    pub samples_duplicated: u64,
    /// Samples the journal holds.
    pub samples_journaled: u64,
    /// Samples in the recording.
    pub samples_recorded: u64,
    /// Models in the world model at the end (the bootstrap's increments).
    pub models: u64,
    /// Distinct ticks in the recording.
    pub ticks_recorded: u64,
    /// Ticks the recorder counted as dropped (its restarts and freezes).
    pub ticks_dropped: u64,
    /// Ticks the clock sent that are neither in the recording nor counted as dropped (or, if
    /// negative, counted as dropped without having been sent).
    pub frames_unaccounted: i64,
    /// The longest run of ticks the HAL reported running without a command for them.
    pub max_ticks_without_command: u64,
    /// The HAL's bound: after this many ticks without a command it holds the standing pose.
    pub safe_hold_bound: u64,
    /// Whether `replay --verify` passes over the whole recording, across every aic start.
    pub replay_verified: bool,
    /// What the replay could not verify.
    pub replay_problems: Vec<String>,
    /// Processes of the stack still alive after it stopped, with pids.
    pub leaked_processes: Vec<String>,
    /// Shared-memory files of the domain left after it stopped.
    pub leaked_shm: Vec<PathBuf>,
    /// Per process, its resident memory early and late in the run.
    pub rss: BTreeMap<String, Memory>,
    /// Per process, [`Memory::growth_pct`] of its `rss`, percent.
    pub rss_growth_pct: BTreeMap<String, f64>,
}

/// Memory growth allowed per process over a soak, percent.
pub const MAX_RSS_GROWTH_PCT: f64 = 5.0;

impl SoakReport {
    /// What does not hold, one line each; empty when the soak passed.
    pub fn failures(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut fail = |ok: bool, what: String| {
            if !ok {
                out.push(what);
            }
        };
        fail(
            self.samples_lost == 0,
            format!("{} samples lost", self.samples_lost),
        );
        fail(
            self.samples_duplicated == 0,
            format!("{} samples journaled twice", self.samples_duplicated),
        );
        fail(
            self.frames_unaccounted == 0,
            format!(
                "{} ticks neither recorded nor counted as dropped",
                self.frames_unaccounted
            ),
        );
        fail(
            self.max_ticks_without_command <= self.safe_hold_bound,
            format!(
                "{} ticks running without a command, where the HAL holds after {}",
                self.max_ticks_without_command, self.safe_hold_bound
            ),
        );
        fail(
            self.replay_verified,
            format!("replay --verify fails: {}", self.replay_problems.join("; ")),
        );
        fail(
            self.leaked_processes.is_empty(),
            format!("still running: {}", self.leaked_processes.join(", ")),
        );
        fail(
            self.leaked_shm.is_empty(),
            format!("{} shared-memory files left", self.leaked_shm.len()),
        );
        for (p, g) in &self.rss_growth_pct {
            fail(
                *g < MAX_RSS_GROWTH_PCT,
                format!("{p}'s memory grew {g:.1} % (at most {MAX_RSS_GROWTH_PCT} %)"),
            );
        }
        for e in &self.events {
            if let Some(why) = &e.refused {
                out.push(format!("{} at tick {}: refused: {why}", e.what, e.due));
            }
        }
        out
    }
}

impl std::fmt::Display for SoakReport {
    /// The report as a person reads it, a line per invariant.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let refused = self.events.iter().filter(|e| e.refused.is_some()).count();
        let (r, events) = (self, self.events.len());
        writeln!(
            f,
            "soak: {} ticks, {events} events played ({refused} refused)",
            r.ticks
        )?;
        writeln!(
            f,
            "samples: {} journaled ({} recorded), {} lost, {} duplicated; {} models learned",
            r.samples_journaled, r.samples_recorded, r.samples_lost, r.samples_duplicated, r.models
        )?;
        writeln!(
            f,
            "ticks: {} recorded, {} counted as dropped, {} unaccounted",
            r.ticks_recorded, r.ticks_dropped, r.frames_unaccounted
        )?;
        writeln!(
            f,
            "longest run without a command: {} ticks (the HAL holds after {})",
            r.max_ticks_without_command, r.safe_hold_bound
        )?;
        let replay = match r.replay_verified {
            true => "passes".to_string(),
            false => r.replay_problems.join("; "),
        };
        writeln!(f, "replay --verify: {replay}")?;
        writeln!(
            f,
            "left after down: {} processes, {} shared-memory files",
            r.leaked_processes.len(),
            r.leaked_shm.len()
        )?;
        for (p, m) in &r.rss {
            writeln!(
                f,
                "memory: {p:<8} {:>7} kB → {:>7} kB ({:+.1} %)",
                m.early_kb,
                m.late_kb,
                m.growth_pct()
            )?;
        }
        Ok(())
    }
}

/// Where a soak's recording is.
fn recording_of(cfg: &StackConfig) -> Result<PathBuf, SoakError> {
    cfg.record.clone().ok_or(SoakError::NotRecording)
}

/// Plays `events` on the stack `cfg` describes (its supervisor in a thread of this process,
/// `exe` the gaitctl binary its processes run from), then judges what it left. `progress` is
/// told each event as it is played and the tick every few seconds.
pub fn run(
    cfg: &StackConfig,
    exe: &Path,
    events: &[ChaosEvent],
    mut progress: impl FnMut(u64, Option<&Played>),
) -> Result<SoakReport, SoakError> {
    if cfg.clock == ClockMode::Lockstep {
        return Err(SoakError::Lockstep);
    }
    let end = cfg.until_tick.ok_or(SoakError::Endless)?;
    recording_of(cfg)?;
    let domain = Domain::new(&cfg.domain).expect("a checked domain");
    let supervisor = {
        let (cfg, exe) = (cfg.clone(), exe.to_path_buf());
        std::thread::spawn(move || super::supervisor::up(&cfg, &exe))
    };
    let stack = wait_up(&domain, &supervisor)?;
    let mut played = Vec::new();
    let mut memory = MemorySamples::default();
    {
        let mut watch = TickWatch::open(&domain).map_err(|e| SoakError::NotUp {
            domain: cfg.domain.clone(),
            seconds: 0,
            reason: e.to_string(),
        })?;
        let mut next = events.iter().peekable();
        let mut last_sample = Instant::now() - Duration::from_secs(10);
        while !supervisor.is_finished() {
            let tick = watch.newest().unwrap_or(0);
            // Leave the tick stream before the supervisor removes the domain's memory.
            if tick + 200 >= end {
                break;
            }
            while let Some(e) = next.next_if(|e| e.tick <= tick) {
                let p = play(&stack, e, tick);
                progress(tick, Some(&p));
                played.push(p);
            }
            if last_sample.elapsed() >= Duration::from_secs(5) {
                last_sample = Instant::now();
                memory.sample(&stack, tick);
                progress(tick, None);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    let seen = memory.pids.clone();
    supervisor.join().expect("the supervisor's thread")?;
    let mut report = judge(cfg, &domain, &seen)?;
    report.ticks = end;
    report.events = played;
    report.rss = memory.growth(end);
    report.rss_growth_pct = report
        .rss
        .iter()
        .map(|(p, m)| (p.clone(), m.growth_pct()))
        .collect();
    Ok(report)
}

/// The stack once its supervisor has registered it (or why not).
fn wait_up(
    domain: &Domain,
    supervisor: &std::thread::JoinHandle<Result<(), super::supervisor::UpError>>,
) -> Result<Stack, SoakError> {
    let t0 = Instant::now();
    loop {
        let reason = match Stack::find(domain) {
            Ok(s) => match s.current_tick() {
                Ok(Some(_)) => return Ok(s),
                Ok(None) => "no tick yet".to_string(),
                Err(e) => e.to_string(),
            },
            Err(e) => e.to_string(),
        };
        if supervisor.is_finished() || t0.elapsed() > Duration::from_secs(60) {
            return Err(SoakError::NotUp {
                domain: domain.name().into(),
                seconds: t0.elapsed().as_secs(),
                reason,
            });
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One event on the live stack.
fn play(stack: &Stack, e: &ChaosEvent, tick: u64) -> Played {
    let (what, outcome): (String, Result<(), ClientError>) = match &e.chaos {
        Chaos::Kill(p) => (
            format!("kill {}", p.name()),
            stack.signal(p.name(), libc::SIGKILL).map(|_| ()),
        ),
        Chaos::Freeze(p, s) => (
            format!("freeze {} for {s} s", p.name()),
            stack.freeze(*p, *s).map(|_| ()),
        ),
        Chaos::Fault(f, ticks) => (
            format!("{} for {ticks} ticks", f.kind_name()),
            match stack.fault_add(*f, Some(*ticks)) {
                Ok(Ok(_)) => Ok(()),
                Ok(Err(why)) => Err(ClientError::Refused(why)),
                Err(e) => Err(e),
            },
        ),
    };
    Played {
        due: e.tick,
        played: tick,
        what,
        refused: outcome.err().map(|e| e.to_string()),
    }
}

/// Resident memory of each process, sampled during the run.
#[derive(Default)]
struct MemorySamples {
    /// Per process, (tick, kB).
    samples: BTreeMap<String, Vec<(u64, u64)>>,
    /// Every pid seen, with its process's name.
    pids: Vec<(String, u32)>,
}

impl MemorySamples {
    fn sample(&mut self, stack: &Stack, tick: u64) {
        for p in stack.supervisor_state().processes {
            if !p.alive {
                continue;
            }
            if !self.pids.contains(&(p.name.clone(), p.pid)) {
                self.pids.push((p.name.clone(), p.pid));
            }
            if let Some(kb) = resident_kb(p.pid) {
                self.samples.entry(p.name).or_default().push((tick, kb));
            }
        }
    }

    /// Per process, the median of the second quarter of the run against the last quarter's.
    fn growth(&self, end: u64) -> BTreeMap<String, Memory> {
        let median_in = |s: &[(u64, u64)], from: u64, to: u64| {
            let mut kb: Vec<u64> = s
                .iter()
                .filter(|(t, _)| (from..to).contains(t))
                .map(|(_, kb)| *kb)
                .collect();
            kb.sort_unstable();
            kb.get(kb.len() / 2).copied()
        };
        let q = end / 4;
        self.samples
            .iter()
            .filter_map(|(name, s)| {
                let early = median_in(s, q, 2 * q)?;
                let late = median_in(s, 3 * q, end)?;
                Some((
                    name.clone(),
                    Memory {
                        early_kb: early,
                        late_kb: late,
                        samples: s.len(),
                    },
                ))
            })
            .collect()
    }
}

/// A process's resident set, kB (`VmRSS` of /proc/PID/status).
fn resident_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The invariants, from what a stopped stack left: its journal, its recording, its memory and
/// its processes (`seen`: every pid it ran).
pub fn judge(
    cfg: &StackConfig,
    domain: &Domain,
    seen: &[(String, u32)],
) -> Result<SoakReport, SoakError> {
    let recording = recording_of(cfg)?;
    let frames = RecordedFrames::read(&recording)?;
    let journal = crate::process::learner::journal_path(cfg);
    let journaled = match Journal::open(&journal) {
        Ok((_, recovered)) => recovered.records,
        Err(_) => Vec::new(),
    };
    let (samples_lost, samples_duplicated) = samples_missing(&frames.samples, &journaled);
    let dropped = cfg
        .state()
        .read_recorder()
        .and_then(|s| s.dropped.get(&channels::raw_topic::<Tick>()).copied())
        .unwrap_or(0);
    let (replay_verified, replay_problems) = match crate::replay::verify(&recording) {
        Ok(v) => (v.is_intact(), v.problems()),
        Err(e) => (false, vec![e.to_string()]),
    };
    let mut leaked_processes: Vec<String> = seen
        .iter()
        .filter(|(_, pid)| is_alive(*pid))
        .map(|(name, pid)| format!("{name} (pid {pid})"))
        .collect();
    for (p, pid) in domain.live_processes() {
        let named = format!("{} (pid {pid})", p.name());
        if !leaked_processes.contains(&named) {
            leaked_processes.push(named);
        }
    }
    let models = std::fs::read(cfg.state().aic_final())
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["models"].as_u64())
        .unwrap_or(0);
    Ok(SoakReport {
        samples_lost,
        samples_duplicated,
        samples_journaled: journaled.len() as u64,
        samples_recorded: frames.samples.len() as u64,
        models,
        ticks_recorded: frames.ticks.len() as u64,
        ticks_dropped: dropped,
        frames_unaccounted: frames.ticks_unaccounted(dropped),
        max_ticks_without_command: frames.longest_run_without_command(),
        safe_hold_bound: u64::from(crate::process::hal::HalConfig::default().command_timeout),
        replay_verified,
        replay_problems,
        leaked_processes,
        leaked_shm: domain.leftovers(),
        ..SoakReport::default()
    })
}

/// `(lost, duplicated)`: samples the aic sent (recorded, or below an increment's highest index
/// journaled) that the journal lacks, and samples it holds twice.
fn samples_missing(
    recorded: &BTreeSet<(u32, u32)>,
    journaled: &[crate::journal::Record],
) -> (u64, u64) {
    let mut held: HashMap<(u32, u32), u64> = HashMap::new();
    let mut highest: BTreeMap<u32, u32> = BTreeMap::new();
    for r in journaled {
        *held.entry((r.increment, r.index)).or_default() += 1;
        let h = highest.entry(r.increment).or_default();
        *h = (*h).max(r.index);
    }
    let duplicated = held.values().map(|n| n - 1).sum();
    let mut sent: BTreeSet<(u32, u32)> = recorded.clone();
    for (&increment, &top) in &highest {
        sent.extend((0..=top).map(|index| (increment, index)));
    }
    let lost = sent.iter().filter(|s| !held.contains_key(s)).count() as u64;
    (lost, duplicated)
}

/// What a soak reads of its recording's raw frames.
#[derive(Default)]
struct RecordedFrames {
    /// Distinct ticks recorded.
    ticks: BTreeSet<u64>,
    /// Ticks the clock said it skipped.
    skipped: u64,
    /// Ticks with a command.
    commands: BTreeSet<u64>,
    /// Per tick, the HAL's state.
    hal: BTreeMap<u64, u32>,
    /// Each sample's (increment, index).
    samples: BTreeSet<(u32, u32)>,
}

impl RecordedFrames {
    fn read(recording: &Path) -> Result<Self, SoakError> {
        let topics = [
            channels::raw_topic::<Tick>(),
            channels::raw_topic::<MotorCommand>(),
            channels::raw_topic::<ServoFeedback>(),
            channels::raw_topic::<PeriodSample>(),
        ];
        let mut f = RecordedFrames::default();
        let mut sample = Box::<PeriodSample>::default();
        reader::read(recording, |item| {
            let reader::Item::Message { topic, data, .. } = item else {
                return;
            };
            if topic == topics[0] {
                if let Some(t) = Tick::from_bytes(data)
                    && f.ticks.insert(t.k)
                {
                    f.skipped += u64::from(t.skipped);
                }
            } else if topic == topics[1] {
                if let Some(c) = MotorCommand::from_bytes(data) {
                    f.commands.insert(c.tick);
                }
            } else if topic == topics[2] {
                if let Some(s) = ServoFeedback::from_bytes(data) {
                    f.hal.insert(s.tick, s.hal_state);
                }
            } else if topic == topics[3] && PeriodSample::from_bytes_into(data, &mut sample) {
                f.samples.insert((sample.increment, sample.index));
            }
        })
        .map_err(|source| SoakError::Recording {
            path: recording.into(),
            source,
        })?;
        Ok(f)
    }

    /// Ticks from 0 to the last one recorded, less those the clock skipped, less those in the
    /// recording and those the recorder counted as dropped.
    fn ticks_unaccounted(&self, dropped: u64) -> i64 {
        let Some(&last) = self.ticks.last() else {
            return 0;
        };
        (last + 1) as i64 - self.skipped as i64 - self.ticks.len() as i64 - dropped as i64
    }

    /// The longest run of consecutive recorded ticks the HAL reported running without a
    /// recorded command for them (a gap in the HAL's frames ends a run: unknown is not
    /// counted).
    fn longest_run_without_command(&self) -> u64 {
        let (mut longest, mut run, mut prev) = (0, 0, None);
        for (&k, &state) in &self.hal {
            if prev.is_some_and(|p| p + 1 != k) {
                run = 0;
            }
            prev = Some(k);
            let running = state == HalState::Running as u32;
            run = if running && !self.commands.contains(&k) {
                run + 1
            } else {
                0
            };
            longest = longest.max(run);
        }
        longest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_kills_every_process_and_sets_every_fault_kind() {
        let events = schedule(3, 60 * 60 * 100, 6, 18);
        for p in KILLED {
            assert!(events.iter().any(|e| e.chaos == Chaos::Kill(p)), "{p:?}");
        }
        let kinds: BTreeSet<&str> = events
            .iter()
            .filter_map(|e| match &e.chaos {
                Chaos::Fault(f, _) => Some(f.kind_name()),
                _ => None,
            })
            .collect();
        assert_eq!(kinds.len(), 9, "{kinds:?}");
        for f in events.iter().filter_map(|e| match &e.chaos {
            Chaos::Fault(f, _) => Some(f),
            _ => None,
        }) {
            assert!(f.validate(6, 18).is_ok(), "{f:?}");
        }
        assert!(events.windows(2).all(|w| w[0].tick < w[1].tick));
        assert_ne!(events, schedule(4, 60 * 60 * 100, 6, 18));
    }

    fn record(increment: u32, index: u32) -> crate::journal::Record {
        crate::journal::Record {
            increment,
            index,
            last: false,
            tick: 0,
            base_gait: vec![],
            ubar: vec![],
            y: vec![],
        }
    }

    #[test]
    fn a_sample_missing_below_the_highest_or_recorded_is_lost_and_one_held_twice_duplicated() {
        let journaled = [record(1, 0), record(1, 2), record(1, 2), record(2, 0)];
        let recorded = BTreeSet::from([(1, 0), (2, 1)]);
        // (1, 1) below the highest, (2, 1) recorded: lost; (1, 2) twice.
        assert_eq!(samples_missing(&recorded, &journaled), (2, 1));
        assert_eq!(samples_missing(&BTreeSet::new(), &journaled[..2]), (1, 0));
    }

    #[test]
    fn ticks_running_without_a_command_count_until_a_gap_or_a_hold() {
        let running = HalState::Running as u32;
        let mut f = RecordedFrames::default();
        for k in 0..20 {
            f.hal.insert(k, running);
        }
        f.commands.extend((0..20).filter(|k| !(5..9).contains(k)));
        assert_eq!(f.longest_run_without_command(), 4);
        f.hal.insert(7, HalState::SafeHold as u32);
        assert_eq!(f.longest_run_without_command(), 2);
        f.hal.remove(&6);
        assert_eq!(f.longest_run_without_command(), 1);
        // Ticks 3 and 4 missing: one skipped by the clock, one dropped by the recorder.
        f.ticks.extend([0, 1, 2, 5]);
        f.skipped = 1;
        assert_eq!(f.ticks_unaccounted(1), 0);
        assert_eq!(f.ticks_unaccounted(0), 1);
        assert_eq!(f.ticks_unaccounted(2), -1);
    }
}
