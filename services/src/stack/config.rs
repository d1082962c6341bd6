//! What a stack runs: written once by `gaitctl up` into the state directory (`stack.json`) and
//! read by every process at its start, so a restarted process runs the same stack.

use gait::Ablation;
use gait::reference::Strategy;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How the clock ticks.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Ticks at absolute 10 ms deadlines; overruns are skipped and counted.
    Realtime,
    /// The next tick starts when the last one is done (simulator only): deterministic.
    Lockstep,
}

/// How `gaitctl up`'s supervisor schedules the loop's processes (clock, HAL, pose reader,
/// aic, simulator) in realtime; the learner and the recorder run at nice 10 in every case.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Sched {
    /// Nice −5 where permitted (root or CAP_SYS_NICE), else 0.
    #[default]
    Nice,
    /// Nice 0, as any process.
    Other,
    /// SCHED_FIFO in tick order (clock 90, aic 85, HAL 80, pose 75, simulator 70), memory
    /// locked, the loop on the last CPU and the learner on the others: what the real-time
    /// drop-ins of deploy/systemd/realtime/ ask systemd for. Realtime only.
    Fifo,
}

impl Sched {
    /// The FIFO priority of `p`, under [`Sched::Fifo`]; None for best-effort work.
    pub fn fifo_priority(self, p: ipc_schema::Process) -> Option<i32> {
        use ipc_schema::Process::*;
        (self == Sched::Fifo).then_some(())?;
        match p {
            Clock => Some(90),
            Aic => Some(85),
            Hal => Some(80),
            Pose => Some(75),
            Sim => Some(70),
            Learner | Recorder => None,
        }
    }
}

/// How a process waits for its next frames (`gaitctl up --wait`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WaitPolicy {
    /// Block on its event until a sender wakes it.
    #[default]
    Event,
    /// After each pass, look at its inboxes for this many µs before blocking on the event:
    /// a frame that comes meanwhile is taken without a wake-up (for a computer with a core per
    /// loop process: iceoryx2's zero-copy path beats a socket only when the reader polls).
    Spin(u32),
}

impl std::str::FromStr for WaitPolicy {
    type Err = String;

    /// `event` or `spin:MICROSECONDS`.
    ///
    /// ```
    /// use services::stack::config::WaitPolicy;
    /// assert_eq!("spin:50".parse(), Ok(WaitPolicy::Spin(50)));
    /// assert_eq!("event".parse(), Ok(WaitPolicy::Event));
    /// assert!("spin".parse::<WaitPolicy>().is_err());
    /// ```
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected `event` or `spin:MICROSECONDS` (1 to 10000)");
        match s.split_once(':') {
            None if s == "event" => Ok(WaitPolicy::Event),
            Some(("spin", us)) => match us.parse::<u32>() {
                Ok(n) if (1..=10_000).contains(&n) => Ok(WaitPolicy::Spin(n)),
                _ => Err(bad()),
            },
            _ => Err(bad()),
        }
    }
}

/// What a stack runs (`stack.json`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct StackConfig {
    /// Its iceoryx2 domain.
    pub domain: String,
    /// Its state directory.
    pub state_dir: PathBuf,
    /// How the clock ticks.
    pub clock: ClockMode,
    /// A shipped preset's name or a preset file.
    pub preset: String,
    /// A shipped robot's name or a robot file.
    pub robot: String,
    /// Deploy from this checkpoint instead of bootstrapping from the zero gait.
    pub checkpoint: Option<PathBuf>,
    /// Learn on from the checkpoint: this many more increments (the schedule's B then counts
    /// its models and these).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub more_increments: Option<u32>,
    /// Seeds the babbling and the camera's noise.
    pub seed: u64,
    /// In the odometry frame (the robot's frame at start).
    pub goal: (f64, f64),
    /// How the reference is made from the goal.
    pub strategy: Strategy,
    /// Table I's ablation.
    pub ablation: Ablation,
    /// The bootstrap's schedule, where not the preset's.
    #[serde(flatten)]
    pub schedule: crate::presets::Schedule,
    /// The clock stops after this many ticks and the stack shuts down.
    pub until_tick: Option<u64>,
    /// The robot file's servo bus and pose source drive a real robot: no `sim` process
    /// (`gaitctl up` without `--sim`, a robot file of version 2 with its backends).
    #[serde(default)]
    pub hardware: bool,
    /// The simulated ground.
    #[cfg(feature = "sim")]
    #[serde(default)]
    pub terrain: sim::Terrain,
    /// The simulator's physics engine.
    #[cfg(feature = "sim")]
    #[serde(default)]
    pub engine: sim::Engine,
    /// What the simulated robot senses (`--sensing`).
    #[cfg(feature = "sim")]
    #[serde(default)]
    pub sensing: sim::sensing::Sensing,
    /// Lockstep: how long a process waits for a live peer before it says so (ms).
    pub patience_ms: u64,
    /// Where the learner keeps its babbling journal (default: the state directory), e.g. a
    /// disk of its own.
    #[serde(default)]
    pub journal_dir: Option<PathBuf>,
    /// A scenario file the stack plays, its times counted from `scenario_origin`.
    #[serde(default)]
    pub scenario: Option<PathBuf>,
    /// The tick the stack started at (`gaitctl up`): a scenario's time 0.
    #[serde(default)]
    pub scenario_origin: u64,
    /// Where the recorder writes the run's MCAP files (`gaitctl up --record DIR`); no
    /// recorder without it.
    #[serde(default)]
    pub record: Option<PathBuf>,
    /// Where the recorder also serves its JSON channels to the Foxglove app
    /// (`gaitctl up --foxglove HOST:PORT`; needs `record`).
    #[serde(default)]
    pub foxglove: Option<String>,
    /// The operator's dead-man switch (`gaitctl up --deadman SECONDS`): the HAL holds when
    /// its heartbeat stops.
    #[serde(default)]
    pub deadman: Option<DeadmanConfig>,
    /// How the supervisor schedules the loop (`gaitctl up --sched`).
    #[serde(default)]
    pub sched: Sched,
    /// How the processes wait for frames (`gaitctl up --wait`).
    #[serde(default)]
    pub wait: WaitPolicy,
}

/// The dead-man switch: how long the operator's heartbeat may be silent, and where the HAL
/// listens for it (`gaitctl deadman --to`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeadmanConfig {
    /// Seconds of silence before the HAL holds.
    pub seconds: f64,
    /// UDP address, e.g. `0.0.0.0:9871` for a second machine's heartbeat.
    pub bind: String,
}

/// Why a stack's configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// `stack.json` cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// `stack.json` is not a stack's configuration.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong in it.
        source: serde_json::Error,
    },
    /// Its domain name is not one.
    #[error("{path}: {source}")]
    Domain {
        /// The file.
        path: PathBuf,
        /// What is wrong with the name.
        source: super::domain::DomainNameError,
    },
    /// The preset it names cannot be loaded.
    #[error("cannot load the preset `{preset}`: {source}")]
    Preset {
        /// The preset's name or file.
        preset: String,
        /// Why.
        source: crate::presets::PresetError,
    },
    /// The scenario it plays.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// The robot file it names.
    #[error(transparent)]
    Robot(#[from] hal::robot::RobotError),
    /// The preset with the stack's schedule is not one the algorithm runs with.
    #[error("cannot load the preset `{preset}`: {source}")]
    Schedule {
        /// The preset's name or file.
        preset: String,
        /// The value refused.
        source: gait::preset::InvalidParam,
    },
}

impl StackConfig {
    /// The ground the robot walks on, for a recording's metadata.
    pub fn ground(&self) -> String {
        if self.hardware {
            return "real".into();
        }
        #[cfg(feature = "sim")]
        return format!("{:?}", self.terrain);
        #[cfg(not(feature = "sim"))]
        "simulated (this build has no simulator)".into()
    }

    /// The physics engine the robot is simulated on, for a recording's metadata and a
    /// world model's provenance.
    pub fn engine_label(&self) -> String {
        if self.hardware {
            return "a real robot".into();
        }
        #[cfg(feature = "sim")]
        return self.engine.name().into();
        #[cfg(not(feature = "sim"))]
        "simulated (this build has no simulator)".into()
    }

    /// Where a state directory keeps it.
    pub fn path(state_dir: &Path) -> PathBuf {
        super::state_dir::StateDir::at(state_dir).config()
    }

    /// Reads it from a state directory.
    pub fn load(state_dir: &Path) -> Result<StackConfig, ConfigError> {
        let path = Self::path(state_dir);
        let text = std::fs::read(&path).map_err(|source| ConfigError::Read {
            path: path.clone(),
            source,
        })?;
        serde_json::from_slice(&text).map_err(|source| ConfigError::Parse { path, source })
    }

    /// Writes it into its state directory, atomically.
    pub fn save(&self) -> std::io::Result<()> {
        let text = serde_json::to_vec_pretty(self).expect("config serialises");
        crate::atomic::write(&Self::path(&self.state_dir), &text)
    }

    /// The preset with this stack's bootstrap schedule applied.
    pub fn preset(&self) -> Result<gait::Preset, ConfigError> {
        let preset = self.preset.clone();
        let p = crate::presets::load(&self.preset).map_err(|source| ConfigError::Preset {
            preset: preset.clone(),
            source,
        })?;
        self.schedule
            .apply(p)
            .map_err(|source| ConfigError::Schedule { preset, source })
    }

    /// The scenario it plays, if any, checked against its robot.
    pub fn scenario(&self) -> Result<Option<crate::scenario::Scenario>, ConfigError> {
        let Some(path) = &self.scenario else {
            return Ok(None);
        };
        let (robot, _) = hal::robot::RobotFile::open(&self.robot)?;
        let dt = self.preset()?.hyper.dt;
        Ok(Some(crate::scenario::Scenario::load(path, &robot, dt)?))
    }

    /// The stack's iceoryx2 domain.
    pub fn domain(&self) -> Result<super::domain::Domain, ConfigError> {
        super::domain::Domain::new(&self.domain).map_err(|source| ConfigError::Domain {
            path: Self::path(&self.state_dir),
            source,
        })
    }

    /// The deployed checkpoint to learn on from, when the stack adds increments to it.
    pub fn resume(&self) -> Result<Option<crate::resume::Resume>, crate::files::ReadError> {
        let (Some(path), Some(_)) = (&self.checkpoint, self.more_increments) else {
            return Ok(None);
        };
        let (checkpoint, models) = crate::files::read_checkpoint(path)?;
        Ok(Some(crate::resume::Resume { checkpoint, models }))
    }

    /// Its state directory's files.
    pub fn state(&self) -> super::state_dir::StateDir {
        super::state_dir::StateDir::at(&self.state_dir)
    }

    /// The aic's checkpoint.
    pub fn checkpoint_path(&self) -> PathBuf {
        self.state().checkpoint()
    }

    /// The processes' logs.
    pub fn log_dir(&self) -> PathBuf {
        self.state().logs()
    }
}
