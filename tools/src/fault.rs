//! `gaitctl fault …`: drill faults on a running stack, list them, clear them.

use crate::args::{DomainArg, JsonArg};
use crate::error::CliError;
use clap::{Args, Subcommand, ValueEnum};
use ipc_schema::Process;
use ipc_schema::faults::OPEN_END;
use services::control::client::Stack;
use services::control::snapshot::{FaultView, describe};
use services::faults::{Fault, LegMode};
use services::scenario::Span;
use services::stack::config::StackConfig;

/// A fault's or a freeze's duration (`--for`): a scenario's span, longer than zero.
pub fn parse_span(s: &str) -> Result<Span, String> {
    match Span::parse(s)? {
        Span::Ticks(0) => Err(format!("`{s}`: expected a duration longer than zero")),
        Span::Seconds(v) if v <= 0.0 => Err(format!("`{s}`: expected a duration longer than zero")),
        span => Ok(span),
    }
}

/// Three numbers, X,Y,Z.
fn parse_xyz(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{s}`: expected X,Y,Z"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|x| x.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("`{s}`: expected three finite numbers X,Y,Z")),
    }
}

/// A finite number.
fn finite(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("`{s}`: expected a finite number")),
    }
}

/// The flags every fault takes.
#[derive(Args)]
pub struct FaultFlags {
    /// How long: 90s, 3m, 250ms or `500 ticks` (absent: until `gaitctl fault clear`).
    #[arg(long = "for", value_parser = parse_span, value_name = "DURATION")]
    pub duration: Option<Span>,
    #[command(flatten)]
    pub domain: DomainArg,
}

/// A paralysed leg's behaviour.
#[derive(Clone, Copy, ValueEnum)]
pub enum ModeArg {
    /// Its standing pose whatever the aic sends.
    Hold,
    /// Torque off.
    Limp,
}

/// `gaitctl fault …`.
#[derive(Subcommand)]
pub enum FaultCommand {
    /// Paralyse a leg: hold commands its standing pose (through the HAL's slew limit), limp
    /// turns its servos' torque off.
    Paralyse {
        /// L1 L2 L3 R1 R2 R3.
        #[arg(long)]
        leg: String,
        #[arg(long, value_enum, default_value = "hold")]
        mode: ModeArg,
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// The tracking camera reports no tracking: the pose reader passes nothing on.
    PoseDropout {
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// Gaussian noise on the camera's velocity (m/s) and angular velocity (rad/s).
    PoseNoise {
        #[arg(long, value_parser = finite, default_value = "0")]
        velocity: f64,
        #[arg(long, value_parser = finite, default_value = "0")]
        angular: f64,
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// A constant offset on the camera's velocity (m/s) and angular velocity (rad/s), in the
    /// camera's own axes.
    PoseBias {
        #[arg(long, value_parser = parse_xyz, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "0,0,0")]
        velocity: [f64; 3],
        #[arg(long, value_parser = parse_xyz, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "0,0,0")]
        angular: [f64; 3],
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// The pose stream arrives late (whole ticks, at most 640 ms).
    PoseLatency {
        #[arg(long, value_parser = finite)]
        ms: f64,
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// Servo feedback arrives late (whole ticks, at most 640 ms).
    FeedbackLatency {
        #[arg(long, value_parser = finite)]
        ms: f64,
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// A joint's servo gives at most this torque (simulator: its servo model).
    TorqueLimit {
        /// E.g. "L2 femur" or L2.femur.
        #[arg(long)]
        joint: String,
        #[arg(long, value_parser = finite)]
        nm: f64,
        #[command(flatten)]
        flags: FaultFlags,
    },
    /// Turn the robot about the vertical by hand, once (simulator only).
    Turn {
        #[arg(long, value_parser = finite, allow_hyphen_values = true)]
        deg: f64,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// Move the robot on the ground by hand, once (simulator only; m, world axes).
    Push {
        #[arg(long, value_parser = finite, allow_hyphen_values = true, default_value = "0")]
        x: f64,
        #[arg(long, value_parser = finite, allow_hyphen_values = true, default_value = "0")]
        y: f64,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// Stop a process (SIGSTOP) for a while, then continue it; the supervisor does both.
    /// Refused in lockstep for clock, hal, pose, aic and sim.
    Freeze {
        /// clock, hal, pose, aic, learner or sim.
        process: String,
        /// Wall time: 3s, 250ms.
        #[arg(long = "for", value_parser = parse_span, value_name = "DURATION")]
        duration: Span,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// Every active fault and the recently ended ones.
    List {
        #[command(flatten)]
        json: JsonArg,
        #[command(flatten)]
        domain: DomainArg,
    },
    /// End a fault at the next tick (or all of them).
    Clear {
        /// The fault's id (`gaitctl fault list`).
        #[arg(required_unless_present = "all", conflicts_with = "all")]
        id: Option<u32>,
        #[arg(long)]
        all: bool,
        #[command(flatten)]
        domain: DomainArg,
    },
}

/// Runs a `gaitctl fault` command.
pub fn run(cmd: FaultCommand) -> Result<(), CliError> {
    let once = Some(Span::Ticks(1));
    match cmd {
        FaultCommand::List { json, domain } => list(&domain.stack()?, json),
        FaultCommand::Clear { id, domain, .. } => {
            domain.stack()?.fault_clear(id)?;
            match id {
                Some(id) => println!("fault {id} ends at the next tick"),
                None => println!("every fault ends at the next tick"),
            }
            Ok(())
        }
        FaultCommand::Freeze {
            process,
            duration,
            domain,
        } => freeze(&domain.stack()?, &process, duration),
        FaultCommand::Paralyse { leg, mode, flags } => {
            let mode = match mode {
                ModeArg::Hold => LegMode::Hold,
                ModeArg::Limp => LegMode::Limp,
            };
            add(Named::Paralyse(leg, mode), flags.duration, &flags.domain)
        }
        FaultCommand::PoseDropout { flags } => add(
            Named::Fault(Fault::PoseDropout),
            flags.duration,
            &flags.domain,
        ),
        FaultCommand::PoseNoise {
            velocity,
            angular,
            flags,
        } => add(
            Named::Fault(Fault::PoseNoise { velocity, angular }),
            flags.duration,
            &flags.domain,
        ),
        FaultCommand::PoseBias {
            velocity,
            angular,
            flags,
        } => add(
            Named::Fault(Fault::PoseBias { velocity, angular }),
            flags.duration,
            &flags.domain,
        ),
        FaultCommand::PoseLatency { ms, flags } => add(
            Named::Fault(Fault::PoseLatency {
                ticks: ticks_of(ms)?,
            }),
            flags.duration,
            &flags.domain,
        ),
        FaultCommand::FeedbackLatency { ms, flags } => add(
            Named::Fault(Fault::FeedbackLatency {
                ticks: ticks_of(ms)?,
            }),
            flags.duration,
            &flags.domain,
        ),
        FaultCommand::TorqueLimit { joint, nm, flags } => {
            add(Named::TorqueLimit(joint, nm), flags.duration, &flags.domain)
        }
        FaultCommand::Turn { deg, domain } => add(
            Named::Fault(Fault::Turn {
                rad: deg.to_radians(),
            }),
            once,
            &domain,
        ),
        FaultCommand::Push { x, y, domain } => {
            add(Named::Fault(Fault::Push { x, y }), once, &domain)
        }
    }
}

/// A latency in whole 10 ms ticks.
fn ticks_of(ms: f64) -> Result<u32, CliError> {
    if !(0.0..=640.0).contains(&ms) {
        return Err(CliError::input(format!(
            "--ms {ms}: expected 0..640 ms (whole 10 ms ticks)"
        )));
    }
    Ok((ms / 10.0).round() as u32)
}

/// Asks the stack's clock for `named` from its next tick, for `duration` (None: until cleared).
fn add(named: Named, duration: Option<Span>, domain: &DomainArg) -> Result<(), CliError> {
    let stack = domain.stack()?;
    let cfg = StackConfig::load(stack.state_dir())?;
    let (robot, _) = hal::robot::RobotFile::open(&cfg.robot)?;
    let fault = resolve(named, &robot)?;
    let simulated = stack
        .supervisor_state()
        .processes
        .iter()
        .any(|p| p.name == Process::Sim.name());
    if fault.needs_simulator() && !simulated {
        return Err(CliError::input(format!(
            "{} acts on a simulated robot only: turn or move a real robot by hand",
            fault.kind_name()
        )));
    }
    fault
        .validate(robot.legs.len(), robot.joint_count())
        .map_err(CliError::input)?;
    let dt = cfg.preset()?.hyper.dt;
    let ticks = duration.map(|d| d.ticks(dt).max(1));
    match stack.fault_add(fault, ticks)? {
        Ok(e) => {
            let end = match e.end_tick {
                OPEN_END => "until cleared".to_string(),
                end => format!("to tick {end}"),
            };
            println!(
                "fault {}: {} from tick {} {end}",
                e.id,
                describe(&fault, &robot),
                e.start_tick
            );
            Ok(())
        }
        Err(why) => Err(CliError::other(why)),
    }
}

/// A fault named on the command line, its leg or joint still by name.
enum Named {
    Fault(Fault),
    Paralyse(String, LegMode),
    TorqueLimit(String, f64),
}

/// Legs and joints by the robot file's names; a simulator-only fault on a real robot refused.
fn resolve(named: Named, robot: &hal::robot::RobotFile) -> Result<Fault, CliError> {
    Ok(match named {
        Named::Fault(f) => f,
        Named::Paralyse(leg, mode) => Fault::Paralyse {
            leg: robot.leg_index(&leg).map_err(CliError::input)?,
            mode,
        },
        Named::TorqueLimit(joint, nm) => Fault::TorqueLimit {
            joint: robot.joint_index(&joint).map_err(CliError::input)?,
            nm,
        },
    })
}

fn freeze(stack: &Stack, process: &str, duration: Span) -> Result<(), CliError> {
    let p = Process::from_name(process).ok_or_else(|| {
        CliError::input(format!(
            "unknown process `{process}`: expected one of clock, hal, pose, aic, learner, sim"
        ))
    })?;
    let seconds = duration.seconds(0.01);
    let f = stack.freeze(p, seconds)?;
    println!(
        "{} (pid {}) frozen for {seconds:.2} s by the supervisor",
        f.process, f.pid
    );
    Ok(())
}

/// One line per fault for `fault list` and `status`.
pub fn view_line(f: &FaultView) -> String {
    let what = f
        .description
        .clone()
        .unwrap_or_else(|| "unknown fault".into());
    let window = match (f.end_tick, f.at_tick) {
        (None, _) => format!("from tick {}, until cleared", f.start_tick),
        (Some(end), Some(k)) if f.active => {
            format!("from tick {}, {} ticks left", f.start_tick, end - k)
        }
        (Some(end), Some(k)) if k < f.start_tick => {
            format!("ticks {}..{end}, not started", f.start_tick)
        }
        (Some(end), _) => format!("ticks {}..{end}, ended", f.start_tick),
    };
    format!("{:>4}  {what:<34} {window} (set by {})", f.id, f.set_by)
}

fn list(stack: &Stack, json: JsonArg) -> Result<(), CliError> {
    let listed = stack.faults_view(stack.current_tick()?)?;
    crate::output::print(json, &listed, |l| {
        let mut s = String::new();
        if l.faults.is_empty() && l.frozen.is_empty() {
            s += "no faults\n";
        }
        for f in &l.faults {
            s += &format!("{}\n", view_line(f));
        }
        let now_ms = services::stack::bus::unix_ms();
        for f in &l.frozen {
            let left = f.until_unix_ms.saturating_sub(now_ms) as f64 / 1e3;
            s += &format!(
                "      freeze {} (pid {}) by the supervisor, {left:.1} s left\n",
                f.process, f.pid
            );
        }
        s
    });
    Ok(())
}
