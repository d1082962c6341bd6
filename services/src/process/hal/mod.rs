//! The `hal` process: the servo HAL. Each tick of the clock it applies that tick's command, or
//! counts it missing: after 3 of its own ticks without one (aic dead or stalled) it holds the
//! standing pose until commands return. E-stop holds at once, survives any restart (`gaitctl
//! estop` keeps it in the state directory) and is left only by `resume`, through the soft
//! start. Every target is clamped to the robot file's limits and slew-limited.

pub mod deadman;
pub mod shell;
pub mod task;

/// A robot's servos as the HAL last saw them (`servos.json` in the state directory, rewritten
/// each second; `gaitctl status` shows it).
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug, Default, PartialEq)]
pub struct ServoStatus {
    /// Reads answered and used, since the HAL started.
    pub reads: u64,
    /// Reads not answered in time.
    pub timeouts: u64,
    /// Answers rejected (checksum, id, length).
    pub corrupted: u64,
    /// Per joint.
    pub joints: Vec<JointStatus>,
}

/// One joint's servo.
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug, Default, PartialEq)]
pub struct JointStatus {
    /// `L1 coxa` …
    pub joint: String,
    /// Ticks since its reading was taken.
    pub age_ticks: u32,
    /// Its error bits, in words (`none`).
    pub errors: String,
    /// Its torque is off by itself (an alarm shutdown).
    pub shut_down: bool,
    /// What the backend says is wrong, if anything.
    pub warning: Option<String>,
}

/// The file in the state directory.
pub const SERVO_STATUS_FILE: &str = "servos.json";

pub use task::{CommandVerdict, CommandWait, HalConfig, HalTask, ServoLink, SimAnswer};
