//! The servo bus: one interface over every backend (the simulator, a Dynamixel bus, HEBI
//! modules). Each tick the HAL writes its targets and takes the readings the bus has; every
//! reading carries its age and the servo's error state, so a joint read three ticks ago is
//! used as what it is (docs/DESIGN.md §2, "Servo feedback age"), never as a made-up value.

use std::fmt;

/// What a joint reports, as a servo does: angle (rad), rate (rad/s), effort (N·m).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointState {
    /// Angle, rad.
    pub position: f64,
    /// Rate, rad/s.
    pub velocity: f64,
    /// Effort, N·m.
    pub effort: f64,
}

/// A servo's error bits, as Dynamixel protocol 1.0 reports them in every status packet (the
/// other backends map theirs onto the same bits).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ServoErrors(pub u8);

impl ServoErrors {
    /// Input voltage outside the servo's limits.
    pub const VOLTAGE: u8 = 1 << 0;
    /// Goal position outside the angle limits.
    pub const ANGLE_LIMIT: u8 = 1 << 1;
    /// Temperature above the limit.
    pub const OVERHEATING: u8 = 1 << 2;
    /// A command out of range.
    pub const RANGE: u8 = 1 << 3;
    /// The servo received a packet with a bad checksum.
    pub const CHECKSUM: u8 = 1 << 4;
    /// The load exceeds the maximum torque.
    pub const OVERLOAD: u8 = 1 << 5;
    /// An unknown instruction.
    pub const INSTRUCTION: u8 = 1 << 6;

    const NAMES: [(u8, &'static str); 7] = [
        (Self::VOLTAGE, "voltage"),
        (Self::ANGLE_LIMIT, "angle limit"),
        (Self::OVERHEATING, "overheating"),
        (Self::RANGE, "range"),
        (Self::CHECKSUM, "checksum"),
        (Self::OVERLOAD, "overload"),
        (Self::INSTRUCTION, "instruction"),
    ];

    /// No error.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether `bit` is set.
    pub fn has(self, bit: u8) -> bool {
        self.0 & bit != 0
    }
}

impl fmt::Display for ServoErrors {
    /// `overload, overheating`, or `none`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = Self::NAMES
            .iter()
            .filter(|(bit, _)| self.has(*bit))
            .map(|(_, name)| *name)
            .collect();
        if names.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&names.join(", "))
        }
    }
}

/// One joint's newest reading.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointReading {
    /// What the servo said.
    pub state: JointState,
    /// Ticks since it said it (0: read this tick). A joint never read yet has `u32::MAX`.
    pub age_ticks: u32,
    /// The error bits of its last status.
    pub errors: ServoErrors,
    /// Its torque is off by itself (an alarm shutdown): the leg is limp until re-enabled.
    pub shut_down: bool,
}

/// What the HAL asks of the servos in one tick.
#[derive(Clone, Copy, Debug)]
pub struct ServoCommand<'a> {
    /// Joint targets, rad, in joint order.
    pub targets: &'a [f64],
    /// Bit n: joint n's torque off (a limp leg).
    pub torque_off: u32,
    /// Joint n's torque at most this, N·m (infinity: the servo's own limit).
    pub torque_limit: &'a [f64],
}

/// What happened on the bus in one tick, for the status and the log (counted, never fatal).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TickReport {
    /// Servos read this tick.
    pub read: u32,
    /// Reads that got no answer in time.
    pub timeouts: u32,
    /// Answers rejected (bad checksum, wrong id, wrong length).
    pub corrupted: u32,
    /// Bit n: joint n answered with an error bit it had not reported before.
    pub new_errors: u32,
    /// Bit n: joint n shut down this tick.
    pub new_shutdowns: u32,
}

/// Why the servo bus failed as a whole (one servo's silence is not an error: it is reported
/// in [`TickReport`] and its reading ages).
#[derive(Debug, thiserror::Error)]
pub enum ServoBusError {
    /// The port or library went away.
    #[error("servo bus {port}: {source}")]
    Io {
        /// The port or library.
        port: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A backend-specific failure, said in full.
    #[error("servo bus {port}: {message}")]
    Backend {
        /// The port, family or library.
        port: String,
        /// What went wrong.
        message: String,
    },
}

/// One servo as found on the bus (`gaitctl hw probe`).
#[derive(Clone, Debug, PartialEq)]
pub struct ProbedServo {
    /// The joint it drives (`L1 coxa`), or empty when the robot file has no joint for it.
    pub joint: String,
    /// Its bus id or module name.
    pub id: String,
    /// Model, as the servo names it.
    pub model: String,
    /// Firmware version.
    pub firmware: String,
    /// Supply voltage, V (NaN: not reported).
    pub voltage: f64,
    /// Temperature, °C (NaN: not reported).
    pub temperature: f64,
    /// Its error bits.
    pub errors: ServoErrors,
}

/// How the servos behave when the stack stops (the robot file's `on_stop`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopPolicy {
    /// Keep the torque on, holding the last targets.
    Hold,
    /// Torque off: the robot sinks to the floor.
    TorqueOff,
}

/// The servo bus of one robot.
pub trait ServoBus: Send {
    /// One tick: the targets (and torque settings) out, then the readings this tick's bus
    /// budget allows in. `readings` keeps every joint's newest reading; joints not read this
    /// tick age by one tick. Never blocks longer than the tick's budget.
    fn exchange(
        &mut self,
        command: &ServoCommand<'_>,
        readings: &mut [JointReading],
    ) -> Result<TickReport, ServoBusError>;

    /// Every joint's reading, however many ticks that takes (power-up and bring-up only: it
    /// writes nothing).
    fn read_all(&mut self, readings: &mut [JointReading]) -> Result<(), ServoBusError>;

    /// Torque back on for the joints whose bit is set, after an alarm shutdown or a relax
    /// (`gaitctl hw` and the HAL's recovery).
    fn enable(&mut self, joints: u32) -> Result<(), ServoBusError>;

    /// The stack stops: hold or torque off.
    fn stop(&mut self, policy: StopPolicy) -> Result<(), ServoBusError>;

    /// What is on the bus, servo by servo (slow: for bring-up, never on the tick's path).
    fn probe(&mut self) -> Result<Vec<ProbedServo>, ServoBusError>;

    /// What is wrong with joint `j`'s servo now (errors, a shutdown, too hot, silent), if
    /// anything.
    fn joint_warning(&self, _j: usize) -> Option<String> {
        None
    }

    /// Warnings found at start (a slow adapter, a servo's settings rewritten), said once.
    fn warnings(&mut self) -> Vec<String> {
        Vec::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_bits_read_as_words() {
        let e = ServoErrors(ServoErrors::OVERLOAD | ServoErrors::OVERHEATING);
        assert_eq!(e.to_string(), "overheating, overload");
        assert_eq!(ServoErrors::default().to_string(), "none");
    }
}
