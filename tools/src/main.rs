//! gaitctl: the command line of aicgait. Every subcommand explains itself with `--help`.

mod bench;
mod benchstack;
mod experiment;
mod inspect;
mod numfmt;
mod offline;
mod simcmd;
mod stackcmd;
mod table1;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "gaitctl",
    version,
    about = "Run, inspect and benchmark the aicgait gait controller"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run Algorithm 1 (track stage) over a recorded trace: sensors and references in, commands out.
    ///
    /// IN.csv: header gamma_0..gamma_{M-1},yref_0..yref_{M-1}, one row per 10 ms tick.
    /// OUT.csv: header k,phase,segment,v_0..v_{N-1}; phase is φ in radians, segment c* (0-based).
    /// The controller starts from y = ū = 0, v̄ = 0, every model as it joins (x* = b, u = u');
    /// the efferent copy is its own previous output. Bad input: an error naming file and line,
    /// exit status 2, and no output file.
    #[command(verbatim_doc_comment)]
    Offline {
        /// World model JSON (docs/FORMATS.md).
        #[arg(long, value_name = "WM.json")]
        world_model: PathBuf,
        /// Recorded trace: gamma_0..gamma_{M-1},yref_0..yref_{M-1}, one row per tick.
        #[arg(long, value_name = "IN.csv")]
        trace: PathBuf,
        /// Commands, one row per tick; written whole or not at all.
        #[arg(long, value_name = "OUT.csv")]
        out: PathBuf,
        /// Preset: phantomx-sim, daisy, or a path to a preset TOML file.
        #[arg(
            long,
            default_value = "phantomx-sim",
            value_name = "phantomx-sim|daisy|FILE.toml"
        )]
        preset: String,
        /// Table I ablation: closed-multi, closed-single, open-multi, open-single, open-loop-literal-multi.
        #[arg(long, default_value = "closed-multi")]
        ablation: gait::Ablation,
    },
    /// Look at a world model.
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Learning to walk on the simulated robot: walk (bootstrap), navigate (deploy).
    Experiment {
        #[command(subcommand)]
        command: experiment::ExperimentCommand,
    },
    /// The simulated hexapod on its own.
    Sim {
        #[command(subcommand)]
        command: simcmd::SimCommand,
    },
    /// Benchmarks (figures for docs/RESULTS.md).
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
    /// Start and supervise the multi-process stack in its own iceoryx2 domain (Ctrl-C stops it).
    Up(Box<stackcmd::UpArgs>),
    /// Stop the stack of a domain and remove its shared memory.
    Down {
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// Per process: pid, alive, restarts, last tick, misses, latency, rejected frames; the HAL's
    /// state; the stage, models and goal.
    Status {
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
        #[arg(long)]
        json: bool,
    },
    /// Set the goal (m, in the robot's frame at start).
    Goal {
        #[arg(value_parser = experiment::parse_xy, value_name = "X,Y", allow_hyphen_values = true)]
        goal: (f64, f64),
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// Drive by hand: the reference the AIC tracks (m/s, m/s, rad/s).
    Drive {
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        head: f64,
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        side: f64,
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        yaw: f64,
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// Emergency stop: the HAL holds the standing pose at once, across restarts, until `resume`.
    Estop {
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// Leave e-stop through the soft start.
    Resume {
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// SIGKILL one process (a drill: the supervisor restarts it).
    Kill {
        #[arg(value_name = "SERVICE")]
        service: String,
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// Stop one process cleanly (SIGTERM); the supervisor starts it again.
    Restart {
        #[arg(value_name = "SERVICE")]
        service: String,
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
    },
    /// The bootstrap learner of a running stack.
    Learner {
        #[command(subcommand)]
        command: LearnerCommand,
    },
    /// Run one process of the stack (what `up` starts; not for direct use).
    #[command(hide = true)]
    Service {
        name: String,
        #[arg(long)]
        state_dir: PathBuf,
    },
}

#[derive(Subcommand)]
enum LearnerCommand {
    /// Increment, stage, samples collected and journaled, last fit time, the world model's models.
    Status {
        #[arg(long, default_value = stackcmd::DEFAULT_DOMAIN)]
        domain: String,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum ModelCommand {
    /// Sizes, provenance and, per model, the strongest couplings in words.
    Inspect {
        #[arg(value_name = "WM.json")]
        world_model: PathBuf,
        /// Couplings listed per pose modality (and for the joint efforts together).
        #[arg(long, default_value_t = 3)]
        top: usize,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// A failure to report: the message, and the exit status (2: bad input, 1: anything else).
pub struct CliError {
    pub status: u8,
    pub message: String,
}

impl CliError {
    /// Bad input (a flag, a file named on the command line): exit status 2.
    pub fn input(message: impl std::fmt::Display) -> Self {
        CliError {
            status: 2,
            message: message.to_string(),
        }
    }
    /// Anything else: exit status 1.
    pub fn other(message: impl std::fmt::Display) -> Self {
        CliError {
            status: 1,
            message: message.to_string(),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    services::process::quiet_iceoryx2();
    let result = match cli.command {
        Command::Offline {
            world_model,
            trace,
            out,
            preset,
            ablation,
        } => offline::run(&world_model, &trace, &out, &preset, ablation),
        Command::Model {
            command:
                ModelCommand::Inspect {
                    world_model,
                    top,
                    json,
                },
        } => inspect::run(&world_model, top, json),
        Command::Experiment { command } => experiment::run(command),
        Command::Sim { command } => simcmd::run(command),
        Command::Bench { command } => bench::run(command),
        Command::Up(a) => stackcmd::up(*a),
        Command::Down { domain } => stackcmd::down(&domain),
        Command::Status { domain, json } => stackcmd::status(&domain, json),
        Command::Goal { goal, domain } => stackcmd::goal(&domain, goal),
        Command::Drive {
            head,
            side,
            yaw,
            domain,
        } => stackcmd::drive(&domain, gait::reference::Drive { head, side, yaw }),
        Command::Estop { domain } => stackcmd::estop(&domain),
        Command::Resume { domain } => stackcmd::resume(&domain),
        Command::Kill { service, domain } => stackcmd::kill(&domain, &service, libc::SIGKILL),
        Command::Restart { service, domain } => stackcmd::kill(&domain, &service, libc::SIGTERM),
        Command::Learner {
            command: LearnerCommand::Status { domain, json },
        } => stackcmd::learner_status(&domain, json),
        Command::Service { name, state_dir } => stackcmd::service(&name, &state_dir),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gaitctl: {}", e.message);
            ExitCode::from(e.status)
        }
    }
}
