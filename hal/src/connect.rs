//! Opens the backends a robot file names: its servo bus and its pose source. The simulator
//! is neither (it runs as the stack's `sim` process, or in the harness).

use crate::dynamixel::{DynamixelBus, port};
use crate::hebi::HebiBus;
use crate::pose::realsense::T265Source;
use crate::pose::udp::UdpPoseSource;
use crate::pose::{PoseSource, PoseSourceError};
use crate::robot::RobotFile;
use crate::robot::backends::{PoseSourceConfig, ServoBusConfig};
use crate::servo::{ServoBus, ServoBusError};

/// How a bus is opened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Open {
    /// To drive it: settings written, torque on.
    Drive,
    /// To look at it: nothing written.
    Probe,
}

/// An opened bus and the warnings found on the way.
pub type OpenedBus = (Box<dyn ServoBus>, Vec<String>);

/// The robot file's servo bus, opened; with the warnings found on the way (a slow adapter,
/// EEPROM settings rewritten). `None`: the simulator.
pub fn servo_bus(robot: &RobotFile, how: Open) -> Result<Option<OpenedBus>, ServoBusError> {
    match &robot.servo_bus {
        ServoBusConfig::Sim => Ok(None),
        ServoBusConfig::Dynamixel(d) => {
            let settings = robot.dynamixel_settings().expect("validated: AX servos");
            let mut warnings: Vec<String> = port::latency_timer_ms(&d.port)
                .and_then(|ms| port::latency_warning(&d.port, ms))
                .into_iter()
                .collect();
            let p = port::open(&d.port, d.baud).map_err(|e| ServoBusError::Backend {
                port: d.port.display().to_string(),
                message: e.to_string(),
            })?;
            let mut bus = match how {
                Open::Drive => DynamixelBus::start(p, settings)?,
                Open::Probe => DynamixelBus::attach(p, settings),
            };
            warnings.extend(bus.warnings());
            Ok(Some((Box::new(bus), warnings)))
        }
        ServoBusConfig::Hebi(h) => {
            let maps = (0..robot.joint_count())
                .map(|j| (robot.joint_map(j).sign, robot.joint_map(j).offset))
                .collect();
            let mut bus = HebiBus::open(h, maps)?;
            let warnings = bus.warnings();
            Ok(Some((Box::new(bus), warnings)))
        }
    }
}

/// The robot file's pose source, opened. `None`: the simulator.
pub fn pose_source(robot: &RobotFile) -> Result<Option<Box<dyn PoseSource>>, PoseSourceError> {
    Ok(match &robot.pose_source {
        PoseSourceConfig::Sim => None,
        PoseSourceConfig::T265(t) => Some(Box::new(T265Source::open(t)?)),
        PoseSourceConfig::Udp(u) => Some(Box::new(UdpPoseSource::bind(u)?)),
    })
}

/// Whether the robot file drives hardware (its servo bus is not the simulator's).
pub fn is_hardware(robot: &RobotFile) -> bool {
    robot.servo_bus != ServoBusConfig::Sim
}

/// The servo bus a robot file names, held by one process at a time (a stack's HAL, a
/// `gaitctl hw` command): an advisory lock the kernel drops when its holder dies.
pub struct BusLock {
    _file: std::fs::File,
}

/// Why the bus cannot be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Someone holds it.
    #[error(
        "{bus} is driven by another process (pid {holder}: a stack's hal, or `gaitctl hw`): stop it first (`gaitctl down`)"
    )]
    Held {
        /// The port or family.
        bus: String,
        /// Its pid, as it wrote it.
        holder: String,
    },
    /// The lock file cannot be made.
    #[error("cannot make the bus lock {path}: {source}")]
    Io {
        /// The lock file.
        path: std::path::PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
}

/// The bus's name and its lock file (under /tmp, shared by every user of the machine).
fn lock_path(robot: &RobotFile) -> Option<(String, std::path::PathBuf)> {
    let bus = match &robot.servo_bus {
        ServoBusConfig::Sim => return None,
        ServoBusConfig::Dynamixel(d) => std::fs::canonicalize(&d.port)
            .unwrap_or(d.port.clone())
            .display()
            .to_string(),
        ServoBusConfig::Hebi(h) => format!("HEBI family {}", h.family),
    };
    let key: String = bus
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    Some((
        bus,
        std::path::PathBuf::from(format!("/tmp/aicgait-bus-{key}.lock")),
    ))
}

/// Takes the robot's bus for this process (`None`: the simulator has no bus to share).
pub fn lock_bus(robot: &RobotFile) -> Result<Option<BusLock>, LockError> {
    use std::io::{Read, Seek, Write};
    use std::os::fd::AsRawFd;
    let Some((bus, path)) = lock_path(robot) else {
        return Ok(None);
    };
    let io = |source| LockError::Io {
        path: path.clone(),
        source,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io)?;
    // SAFETY: flock on a file this process owns.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut holder = String::new();
        let _ = file.read_to_string(&mut holder);
        return Err(LockError::Held {
            bus,
            holder: holder.trim().to_string(),
        });
    }
    file.set_len(0).map_err(io)?;
    file.rewind().map_err(io)?;
    write!(file, "{}", std::process::id()).map_err(io)?;
    Ok(Some(BusLock { _file: file }))
}
