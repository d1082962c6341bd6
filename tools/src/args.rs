//! The flags that several commands share, declared once and flattened into each (`--domain`,
//! `--robot`, the bootstrap's stage lengths, the navigation strategy, the terrain, the
//! engine), each with the one function that applies it.

use crate::error::CliError;
use clap::{Args, ValueEnum};
use gait::Preset;
use gait::reference::{Drive, Strategy};
use hal::robot::RobotFile;
use services::control::client::Stack;
use services::presets::Schedule;
use services::stack::domain::Domain;
use std::path::PathBuf;

/// The domain a stack runs in when none is named.
pub const DEFAULT_DOMAIN: &str = "default";

/// `--domain`: which stack.
#[derive(Args, Clone, Debug)]
pub struct DomainArg {
    /// The stack's iceoryx2 domain (several stacks run side by side, one per domain).
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    pub domain: String,
}

impl DomainArg {
    /// The domain, its name checked.
    pub fn domain(&self) -> Result<Domain, CliError> {
        Ok(Domain::new(&self.domain)?)
    }

    /// The stack running in it.
    pub fn stack(&self) -> Result<Stack, CliError> {
        Ok(Stack::find(&self.domain()?)?)
    }
}

/// `--robot`: a shipped robot or a robot file.
#[derive(Args, Clone, Debug)]
pub struct RobotArg {
    /// Robot: a shipped name (phantomx) or a robot file.
    #[arg(long, default_value = hal::robot::DEFAULT)]
    pub robot: String,
}

impl RobotArg {
    /// The robot and the text it was read from.
    pub fn load(&self) -> Result<(RobotFile, String), CliError> {
        Ok(RobotFile::open(&self.robot)?)
    }
}

/// The bootstrap's schedule, if not the preset's.
#[derive(Args, Clone, Debug, Default)]
pub struct BootstrapArgs {
    /// Increments (B): babble, fit, track, each time.
    #[arg(long)]
    pub increments: Option<u32>,
    /// Gait periods of motor babbling per increment.
    #[arg(long)]
    pub babble_periods: Option<u32>,
    /// Gait periods of tracking per increment.
    #[arg(long)]
    pub track_periods: Option<u32>,
    /// The babbling noise's standard deviation σ_ε (the preset's `bootstrap.babble_sigma`).
    #[arg(long)]
    pub babble_sigma: Option<f64>,
    /// Continue a deployed checkpoint with K more increments (with `walk --resume`, or `up
    /// --checkpoint`): babbling around its gait, the new models joining its ensemble.
    #[arg(long, value_name = "K", conflicts_with = "increments")]
    pub more_increments: Option<u32>,
}

impl BootstrapArgs {
    /// The schedule these flags give.
    pub fn schedule(&self) -> Schedule {
        Schedule {
            increments: self.increments,
            babble_periods: self.babble_periods,
            track_periods: self.track_periods,
            babble_sigma: self.babble_sigma,
            lifelong: false,
        }
    }

    /// The preset with this schedule, checked.
    pub fn apply(&self, preset: Preset) -> Result<Preset, CliError> {
        self.schedule().apply(preset).map_err(|e| {
            CliError::input(format!(
                "--increments/--babble-periods/--track-periods/--babble-sigma: {e}"
            ))
        })
    }
}

/// `--strategy`: how the reference is made from the goal (docs/DESIGN.md §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum StrategyArg {
    /// Turn toward the goal, then go (the paper's).
    Turngo,
    /// Go toward the goal in any direction.
    Anygo,
    /// Stand until `gaitctl drive` gives a reference.
    Manual,
}

impl StrategyArg {
    /// The strategy it names.
    pub fn strategy(self) -> Strategy {
        match self {
            StrategyArg::Turngo => Strategy::Turngo,
            StrategyArg::Anygo => Strategy::Anygo,
            StrategyArg::Manual => Strategy::Manual(Drive::default()),
        }
    }
}

/// `--terrain`: the simulated ground.
#[derive(Args, Clone, Debug)]
pub struct TerrainArg {
    /// The simulated ground: flat, rough[:H] (±H at 5 cm cells, default 1.5cm), tiles[:H]
    /// (20 cm tiles within ±H, default 1cm), pavement[:H] (smooth for 2 m, then rough to ±H
    /// over 6 m), slope:DEG, or steps (2 cm every 1 m); heights are shaped by --seed.
    #[arg(long, default_value = "flat", value_name = "SPEC")]
    pub terrain: String,
}

#[cfg(feature = "sim")]
impl TerrainArg {
    /// The terrain it names, shaped by `seed`.
    pub fn terrain(&self, seed: u64) -> Result<sim::Terrain, CliError> {
        sim::Terrain::named(&self.terrain, seed).map_err(CliError::input)
    }
}

/// `--engine`: the physics engine that simulates the robot.
#[derive(Args, Clone, Debug)]
pub struct EngineArg {
    /// The simulator's physics engine: rapier, or mujoco in a build with `--features mujoco`
    /// (README.md, "A second engine: MuJoCo").
    #[arg(long, default_value = "rapier", value_parser = ["rapier", "mujoco"])]
    pub engine: String,
    /// What the robot senses: ideal (the simulator's truth) or robot (a PhantomX's AX-18As on
    /// a round-robin bus and a T265: docs/DESIGN.md §4)
    #[cfg(feature = "sim")]
    #[arg(long, default_value = "ideal")]
    pub sensing: sim::sensing::Sensing,
}

#[cfg(feature = "sim")]
impl EngineArg {
    /// The engine it names, if this build has it.
    pub fn engine(&self) -> Result<sim::Engine, CliError> {
        let engine: sim::Engine = self.engine.parse().map_err(CliError::input)?;
        if !engine.is_built() {
            return Err(CliError::input(format!(
                "--engine {engine}: {}",
                sim::EngineError::NotBuilt(engine)
            )));
        }
        Ok(engine)
    }
}

/// "X,Y" in metres, both finite.
pub fn parse_xy(s: &str) -> Result<(f64, f64), String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("`{s}`: expected X,Y in metres"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|f| f.is_finite())
            .ok_or_else(|| format!("`{s}`: expected X,Y in metres"))
    };
    Ok((p(x)?, p(y)?))
}

/// "3m", "180s" or "180": seconds.
#[cfg(feature = "sim")]
pub fn parse_duration(s: &str) -> Result<f64, String> {
    let (num, unit) = s.split_at(s.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(s.len()));
    let v: f64 = num
        .parse()
        .map_err(|_| format!("`{s}`: expected a duration like 3m or 180s"))?;
    match unit {
        "m" | "min" => Ok(v * 60.0),
        "s" | "" => Ok(v),
        _ => Err(format!("`{s}`: expected a duration like 3m or 180s")),
    }
}

/// The flags of every run on the simulated robot (`experiment walk`, `experiment navigate`,
/// `sim tripod`): the robot, the ground, the engine, the seed and the recording.
#[derive(Args, Clone, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    #[command(flatten)]
    pub terrain: TerrainArg,
    #[command(flatten)]
    pub engine: EngineArg,
    /// Seeds the babbling, the camera's noise and rough ground.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub record: RecordArg,
}

/// `--json`: the result as one JSON object on stdout instead of text.
#[derive(Args, Clone, Copy, Debug)]
pub struct JsonArg {
    /// One JSON object on stdout instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `--record FILE.mcap`: the run into one MCAP file (simulated time: the same bytes every run).
#[derive(Args, Clone, Debug)]
pub struct RecordArg {
    /// Record every frame of the run into this MCAP file (Foxglove opens it; `gaitctl replay`
    /// and `gaitctl report` read it).
    #[arg(long = "record", value_name = "FILE.mcap")]
    pub path: Option<PathBuf>,
}
