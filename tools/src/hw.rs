//! `gaitctl hw`: bring-up of a real robot, without a stack. `probe` lists what the robot
//! file's backends find; `jog`, `stand` and `relax` move (or release) the servos; `enable`
//! turns a shut-down servo's torque back on. Each holds the bus for itself (and refuses while
//! a stack's HAL drives it).

use crate::args::RobotArg;
use crate::error::CliError;
use clap::{Args, Subcommand};
use hal::connect::{self, BusLock, Open};
use hal::robot::RobotFile;
use hal::servo::{JointReading, ServoBus, ServoCommand, StopPolicy};
use std::time::{Duration, Instant};

/// `gaitctl hw …`.
#[derive(Subcommand)]
pub enum HwCommand {
    /// What the backends find: servo ids, models, firmware, voltage, temperature and error
    /// bits (or HEBI modules), and the pose source's state. Writes nothing.
    Probe(RobotArg),
    /// Move one joint to an angle, the others holding where they are.
    Jog(JogArgs),
    /// Move every joint to the robot file's standing pose.
    Stand(SpeedArgs),
    /// Torque off: the robot sinks to the floor.
    Relax(RobotArg),
    /// Torque back on after a servo's alarm shutdown (all joints, or one).
    Enable(EnableArgs),
}

/// `gaitctl hw jog`.
#[derive(Args)]
pub struct JogArgs {
    /// The joint: `L1 coxa`, `R2.femur`, …
    #[arg(long)]
    pub joint: String,
    /// Its target angle, rad (within the robot file's limits).
    #[arg(long, allow_hyphen_values = true)]
    pub to: f64,
    #[command(flatten)]
    pub speed: SpeedArgs,
}

/// How fast a move goes.
#[derive(Args)]
pub struct SpeedArgs {
    /// rad/s.
    #[arg(long, default_value_t = 0.5)]
    pub speed: f64,
    #[command(flatten)]
    pub robot: RobotArg,
}

/// `gaitctl hw enable`.
#[derive(Args)]
pub struct EnableArgs {
    /// One joint (default: all).
    #[arg(long)]
    pub joint: Option<String>,
    #[command(flatten)]
    pub robot: RobotArg,
}

/// Runs one `hw` command.
pub fn run(c: HwCommand) -> Result<(), CliError> {
    match c {
        HwCommand::Probe(r) => probe(&r),
        HwCommand::Jog(a) => jog(&a),
        HwCommand::Stand(a) => {
            let (robot, _) = a.robot.load()?;
            let stand = robot.standing_pose();
            move_to(&robot, |_, _| (), &stand, a.speed)
        }
        HwCommand::Relax(r) => {
            let (robot, _) = r.load()?;
            let (_lock, mut bus) = drive(&robot)?;
            bus.stop(StopPolicy::TorqueOff).map_err(CliError::other)?;
            println!("torque off: every servo of {} is limp", robot.name);
            Ok(())
        }
        HwCommand::Enable(a) => {
            let (robot, _) = a.robot.load()?;
            let mask = match &a.joint {
                Some(j) => 1 << robot.joint_index(j).map_err(CliError::input)?,
                None => (1u32 << robot.joint_count()) - 1,
            };
            let (_lock, mut bus) = drive(&robot)?;
            bus.enable(mask).map_err(CliError::other)?;
            println!("torque on, torque limit 100 %");
            Ok(())
        }
    }
}

/// Refuses when another process (a stack's HAL, another `hw`) drives the robot's bus.
pub fn refuse_if_driven(robot: &RobotFile) -> Result<(), CliError> {
    connect::lock_bus(robot).map(drop).map_err(CliError::input)
}

fn no_bus(robot: &RobotFile) -> CliError {
    CliError::input(format!(
        "robot `{}` has no servo bus (a version 1 file, or [servo_bus] backend = \"sim\"): `gaitctl hw` needs a real robot's file (robots/phantomx-ax18.toml, robots/daisy.toml)",
        robot.name
    ))
}

/// The bus, held and started (torque on).
fn drive(robot: &RobotFile) -> Result<(BusLock, Box<dyn ServoBus>), CliError> {
    let lock = connect::lock_bus(robot)
        .map_err(CliError::input)?
        .ok_or_else(|| no_bus(robot))?;
    let (bus, warnings) = connect::servo_bus(robot, Open::Drive)
        .map_err(CliError::other)?
        .ok_or_else(|| no_bus(robot))?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    Ok((lock, bus))
}

fn probe(r: &RobotArg) -> Result<(), CliError> {
    let (robot, _) = r.load()?;
    let _lock = connect::lock_bus(&robot)
        .map_err(CliError::input)?
        .ok_or_else(|| no_bus(&robot))?;
    let (mut bus, warnings) = connect::servo_bus(&robot, Open::Probe)
        .map_err(CliError::other)?
        .ok_or_else(|| no_bus(&robot))?;
    let names = robot.joint_names();
    println!(
        "{:<10} {:>18} {:>10} {:>8} {:>6} {:>6}  errors",
        "joint", "id", "model", "firmware", "V", "°C"
    );
    let found = bus.probe().map_err(CliError::other)?;
    let answered = found
        .iter()
        .filter(|s| s.model != "no answer" && s.model != "no feedback")
        .count();
    for (j, s) in found.iter().enumerate() {
        let fmt = |v: f64, d: usize| {
            if v.is_finite() {
                format!("{v:.d$}")
            } else {
                "-".into()
            }
        };
        println!(
            "{:<10} {:>18} {:>10} {:>8} {:>6} {:>6}  {}",
            names.get(j).map_or("", String::as_str),
            s.id,
            s.model,
            s.firmware,
            fmt(s.voltage, 1),
            fmt(s.temperature, 0),
            s.errors
        );
    }
    println!("{answered} of {} servos answer", found.len());
    for w in warnings {
        println!("warning: {w}");
    }
    match connect::pose_source(&robot) {
        Ok(Some(mut source)) => {
            let t0 = Instant::now();
            let (mut readings, mut last) = (0, None);
            while t0.elapsed() < Duration::from_millis(500) {
                let now = services::stack::bus::unix_ns();
                if let Some(r) = source.poll(now).map_err(CliError::other)? {
                    (readings, last) = (readings + 1, Some(r));
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            // The age tells whether the clocks agree (docs/FORMATS.md, "Clock alignment").
            let age = match last.map(|r| r.age_ns) {
                Some(Some(ns)) => format!(", the last {:.1} ms old", ns as f64 / 1e6),
                Some(None) => ", of unknown age (the source's own clock)".into(),
                None => String::new(),
            };
            println!(
                "pose: {} ({readings} readings in 0.5 s{age})",
                source.describe()
            );
        }
        Ok(None) => println!("pose: the simulator's"),
        Err(e) => println!("pose: {e}"),
    }
    if answered < found.len() {
        return Err(CliError::other(format!(
            "{} servos do not answer",
            found.len() - answered
        )));
    }
    Ok(())
}

fn jog(a: &JogArgs) -> Result<(), CliError> {
    let (robot, _) = a.speed.robot.load()?;
    let j = robot.joint_index(&a.joint).map_err(CliError::input)?;
    let [lo, hi] = robot.joint(j).limits;
    if !(lo..=hi).contains(&a.to) {
        return Err(CliError::input(format!(
            "--to {}: {} moves within [{lo}, {hi}] rad (the robot file's limits)",
            a.to,
            robot.joint_names()[j]
        )));
    }
    let to = a.to;
    move_to(
        &robot,
        move |targets, _| targets[j] = to,
        &[],
        a.speed.speed,
    )
}

/// Ramps the servos from where they are to `goal` (or where `set` puts them) at `speed`, one
/// step per 10 ms.
fn move_to(
    robot: &RobotFile,
    set: impl Fn(&mut [f64], &[f64]),
    goal: &[f64],
    speed: f64,
) -> Result<(), CliError> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 5.0) {
        return Err(CliError::input(format!(
            "--speed {speed}: rad/s, > 0 and at most 5"
        )));
    }
    let (_lock, mut bus) = drive(robot)?;
    let n = robot.joint_count();
    let mut readings = vec![JointReading::default(); n];
    bus.read_all(&mut readings).map_err(CliError::other)?;
    let from: Vec<f64> = readings.iter().map(|r| r.state.position).collect();
    let mut target = if goal.is_empty() {
        from.clone()
    } else {
        goal.to_vec()
    };
    set(&mut target, &from);
    let step = speed * 0.01;
    let mut now = from.clone();
    let limits = vec![f64::INFINITY; n];
    loop {
        let mut done = true;
        for ((q, t), j) in now.iter_mut().zip(&target).zip(0..) {
            let [lo, hi] = robot.joint(j).limits;
            *q = (*q + (t - *q).clamp(-step, step)).clamp(lo, hi);
            done &= (*q - t.clamp(lo, hi)).abs() < 1e-12;
        }
        let command = ServoCommand {
            targets: &now,
            torque_off: 0,
            torque_limit: &limits,
        };
        bus.exchange(&command, &mut readings)
            .map_err(CliError::other)?;
        std::thread::sleep(Duration::from_millis(10));
        if done {
            break;
        }
    }
    let names = robot.joint_names();
    for (j, (t, r)) in target.iter().zip(&readings).enumerate() {
        if (t - from[j]).abs() > 1e-9 {
            println!(
                "{}: {:.3} → {:.3} rad (reads {:.3})",
                names[j], from[j], t, r.state.position
            );
        }
    }
    Ok(())
}
