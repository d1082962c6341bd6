//! The operator's commands to a running stack: `goal`, `drive`, `estop`, `resume`, `kill` and
//! `restart`.

use crate::args::{DomainArg, parse_xy};
use crate::error::CliError;
use clap::Args;
use gait::reference::Drive;

/// `gaitctl goal X,Y`.
#[derive(Args)]
pub struct GoalArgs {
    /// m, in the robot's frame at start.
    #[arg(value_parser = parse_xy, value_name = "X,Y", allow_hyphen_values = true)]
    pub goal: (f64, f64),
    #[command(flatten)]
    pub domain: DomainArg,
}

/// `gaitctl drive`.
#[derive(Args)]
pub struct DriveArgs {
    /// Heading velocity, m/s.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub head: f64,
    /// Sideways velocity, m/s.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub side: f64,
    /// Turning rate, rad/s.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub yaw: f64,
    #[command(flatten)]
    pub domain: DomainArg,
}

/// `gaitctl kill|restart PROCESS`.
#[derive(Args)]
pub struct ProcessArg {
    /// clock, hal, pose, aic, learner or sim.
    #[arg(value_name = "PROCESS")]
    pub process: String,
    #[command(flatten)]
    pub domain: DomainArg,
}

/// `gaitctl goal`.
pub fn goal(a: GoalArgs) -> Result<(), CliError> {
    Ok(a.domain.stack()?.set_goal(a.goal)?)
}

/// `gaitctl drive`.
pub fn drive(a: DriveArgs) -> Result<(), CliError> {
    let d = Drive {
        head: a.head,
        side: a.side,
        yaw: a.yaw,
    };
    Ok(a.domain.stack()?.drive(d)?)
}

/// `gaitctl estop`.
pub fn estop(a: DomainArg) -> Result<(), CliError> {
    Ok(a.stack()?.estop()?)
}

/// `gaitctl resume`.
pub fn resume(a: DomainArg) -> Result<(), CliError> {
    Ok(a.stack()?.resume()?)
}

/// `gaitctl kill` (SIGKILL) and `gaitctl restart` (SIGTERM).
pub fn signal(a: ProcessArg, signal: i32) -> Result<(), CliError> {
    let pid = a.domain.stack()?.signal(&a.process, signal)?;
    let name = ipc_schema::Process::from_name(&a.process).map_or(a.process.as_str(), |p| p.name());
    eprintln!("sent signal {signal} to `{name}` (pid {pid})");
    Ok(())
}
