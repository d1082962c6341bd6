//! The operator's commands to a running stack: `goal`, `drive`, `estop`, `resume`, `kill` and
//! `restart`.

use crate::args::{DomainArg, parse_xy};
use crate::error::CliError;
use clap::Args;
use gait::reference::Drive;
use services::stack::config::StackConfig;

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

/// `gaitctl drive`: a NaN or an infinity is refused; a value beyond the running preset's
/// reference bounds (b_planar, b_turn) is clamped to them, and said so.
pub fn drive(a: DriveArgs) -> Result<(), CliError> {
    for (flag, v) in [("--head", a.head), ("--side", a.side), ("--yaw", a.yaw)] {
        if !v.is_finite() {
            return Err(CliError::input(format!(
                "{flag} {v}: expected a finite number"
            )));
        }
    }
    let stack = a.domain.stack()?;
    let h = StackConfig::load(stack.state_dir())?.preset()?.hyper;
    let clamp = |flag: &str, v: f64, bound: f64, name: &str| {
        let c = v.clamp(-bound, bound);
        if c != v {
            eprintln!("drive: {flag} {v:?} clamped to {c:?} (the preset's {name})");
        }
        c
    };
    let d = Drive {
        head: clamp("--head", a.head, h.y_bound_planar, "y_bound_planar"),
        side: clamp("--side", a.side, h.y_bound_planar, "y_bound_planar"),
        yaw: clamp("--yaw", a.yaw, h.y_bound_turn, "y_bound_turn"),
    };
    Ok(stack.drive(d)?)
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

/// `gaitctl deadman`.
#[derive(Args)]
pub struct DeadmanArgs {
    /// Where the HAL listens (`gaitctl up --deadman-bind`): the robot's address from a second
    /// machine.
    #[arg(long, value_name = "HOST:PORT", default_value = crate::up::DEADMAN_BIND)]
    pub to: String,
    /// Seconds between heartbeats (well under the stack's `--deadman`).
    #[arg(long, default_value_t = 0.1)]
    pub every: f64,
}

/// `gaitctl deadman`: the operator's heartbeat, until Ctrl-C (or this terminal goes away): the
/// robot holds when it stops.
pub fn deadman(a: DeadmanArgs) -> Result<(), CliError> {
    if !(a.every.is_finite() && a.every > 0.0) {
        return Err(CliError::input(format!(
            "--every {}: expected seconds, more than 0",
            a.every
        )));
    }
    let socket = std::net::UdpSocket::bind("0.0.0.0:0")
        .map_err(|e| CliError::other(format!("cannot open a UDP socket: {e}")))?;
    services::process::runner::install_stop_handler();
    eprintln!(
        "deadman: a heartbeat to {} every {} s; Ctrl-C and the robot holds",
        a.to, a.every
    );
    let mut sequence = 0;
    while !services::process::runner::stopping() {
        let h = services::process::hal::deadman::Heartbeat { sequence };
        socket
            .send_to(&h.encode(), &a.to)
            .map_err(|e| CliError::other(format!("cannot send to {}: {e}", a.to)))?;
        sequence += 1;
        std::thread::sleep(std::time::Duration::from_secs_f64(a.every));
    }
    Ok(())
}
