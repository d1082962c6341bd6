//! A robot file's backends (version 2): which servo bus and which pose source drive the
//! robot, with their settings. Absent, both are the simulator.

use super::RobotFile;
use crate::dynamixel::DynamixelSettings;
use crate::dynamixel::schedule::BusModel;
use crate::servo::StopPolicy;
use serde::Deserialize;
use std::path::PathBuf;
use std::time::Duration;

/// The servo bus (`[servo_bus]`, keyed by `backend`).
#[derive(Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(tag = "backend", rename_all = "lowercase", deny_unknown_fields)]
pub enum ServoBusConfig {
    /// The simulated hexapod (`gaitctl up --sim`).
    #[default]
    Sim,
    /// Dynamixel protocol 1.0 (AX-12A / AX-18A) through a U2D2 or USB2AX.
    Dynamixel(DynamixelConfig),
    /// HEBI X-series modules through HEBI's C library.
    Hebi(HebiConfig),
}

/// What the gait does when a servo shuts itself down (an AX alarm: torque off).
#[derive(Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum AlarmPolicy {
    /// The servo's leg goes limp and the gait goes on with five legs.
    #[default]
    Limp,
    /// The robot holds its standing pose (as in e-stop) until `gaitctl resume`.
    Hold,
}

/// A Dynamixel bus.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DynamixelConfig {
    /// The adapter's port, e.g. `/dev/ttyUSB0` (a udev rule can name it `/dev/phantomx`).
    pub port: PathBuf,
    /// Bits per second (the AX's factory setting is 1 000 000).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Servo id per joint, in joint order (L1 coxa, femur, tibia, L2 …).
    pub ids: Vec<u8>,
    /// The adapter's latency per transaction, ms (the FTDI latency timer once set to 1; a
    /// USB2AX about 0.1): the bus model plans each tick with it.
    #[serde(default = "default_usb_latency_ms")]
    pub usb_latency_ms: f64,
    /// Bus time per 10 ms tick, ms.
    #[serde(default = "default_budget_ms")]
    pub budget_ms: f64,
    /// Servos read per tick at most (18: every servo, when the budget holds it).
    #[serde(default = "default_max_reads")]
    pub max_reads_per_tick: usize,
    /// How long a read waits for its answer, ms.
    #[serde(default = "default_reply_timeout_ms")]
    pub reply_timeout_ms: f64,
    /// Warn at this temperature, °C (the AX shuts down at 70 °C by default).
    #[serde(default = "default_warn_temperature")]
    pub warn_temperature_c: f64,
    /// Warn outside this supply voltage, V (the AX runs on 9–12 V).
    #[serde(default = "default_warn_voltage")]
    pub warn_voltage: [f64; 2],
    /// An alarm shutdown's recovery.
    #[serde(default)]
    pub on_alarm: AlarmPolicy,
    /// On stop and e-stop.
    #[serde(default = "default_stop")]
    pub on_stop: StopPolicy,
}

/// HEBI modules.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HebiConfig {
    /// The modules' family (the Daisy's is `hexapod`).
    pub family: String,
    /// Module name per joint, in joint order.
    pub names: Vec<String>,
    /// HEBI's C library: a path, or a name the loader searches for.
    #[serde(default = "default_hebi_library")]
    pub library: String,
    /// Modules stop on their own when no command came for this long, ms.
    #[serde(default = "default_lifetime")]
    pub command_lifetime_ms: i32,
    /// How long the lookup may take to find every module, ms.
    #[serde(default = "default_lookup_ms")]
    pub lookup_timeout_ms: i32,
    /// Feedback older than this is not used, ms.
    #[serde(default = "default_feedback_timeout_ms")]
    pub feedback_timeout_ms: i32,
    /// On stop and e-stop.
    #[serde(default = "default_stop")]
    pub on_stop: StopPolicy,
}

/// The pose source (`[pose_source]`, keyed by `backend`).
#[derive(Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(tag = "backend", rename_all = "lowercase", deny_unknown_fields)]
pub enum PoseSourceConfig {
    /// The simulator's emulated T265.
    #[default]
    Sim,
    /// A RealSense T265 through librealsense 2.53.1.
    T265(T265Config),
    /// UDP datagrams from motion capture or another tracker (docs/FORMATS.md).
    Udp(UdpPoseConfig),
}

/// A RealSense T265.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct T265Config {
    /// librealsense's C library: a path, or a name the loader searches for.
    #[serde(default = "default_realsense_library")]
    pub library: String,
    /// The camera's serial number (empty: the first T265 found).
    #[serde(default)]
    pub serial: String,
}

/// The external pose source.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct UdpPoseConfig {
    /// The address to listen on, e.g. `0.0.0.0:9870`.
    pub bind: String,
    /// Datagrams older than this on arrival (source time against ours) are stale, ms.
    #[serde(default = "default_pose_age_ms")]
    pub max_age_ms: f64,
    /// Confidence below this is rejected (0 failed … 3 high).
    #[serde(default = "default_min_confidence")]
    pub min_confidence: u8,
    /// Where the tracked point sits on the body, m (body frame).
    #[serde(default)]
    pub marker: [f64; 3],
}

fn default_baud() -> u32 {
    1_000_000
}
fn default_usb_latency_ms() -> f64 {
    1.0
}
fn default_budget_ms() -> f64 {
    7.0
}
fn default_max_reads() -> usize {
    18
}
fn default_reply_timeout_ms() -> f64 {
    3.0
}
fn default_warn_temperature() -> f64 {
    60.0
}
fn default_warn_voltage() -> [f64; 2] {
    [9.5, 12.6]
}
fn default_stop() -> StopPolicy {
    StopPolicy::Hold
}
fn default_hebi_library() -> String {
    "libhebi.so.2".into()
}
fn default_lifetime() -> i32 {
    100
}
fn default_lookup_ms() -> i32 {
    2000
}
fn default_feedback_timeout_ms() -> i32 {
    5
}
fn default_realsense_library() -> String {
    "librealsense2.so.2.53".into()
}
fn default_pose_age_ms() -> f64 {
    50.0
}
fn default_min_confidence() -> u8 {
    1
}

/// A check of one field: its dotted name, its value, what it must be.
pub(super) type Invalid = (String, String, &'static str);

impl ServoBusConfig {
    /// Checks the settings against a robot of `joints` joints.
    pub(super) fn validate(&self, joints: usize) -> Result<(), Invalid> {
        match self {
            ServoBusConfig::Sim => Ok(()),
            ServoBusConfig::Dynamixel(d) => d.validate(joints),
            ServoBusConfig::Hebi(h) => h.validate(joints),
        }
    }
}

impl DynamixelConfig {
    fn validate(&self, joints: usize) -> Result<(), Invalid> {
        if self.port.as_os_str().is_empty() {
            return Err((
                "servo_bus.port".into(),
                "\"\"".into(),
                "the adapter's port, e.g. /dev/ttyUSB0",
            ));
        }
        if !(9600..=3_000_000).contains(&self.baud) {
            return Err((
                "servo_bus.baud".into(),
                self.baud.to_string(),
                "a baud between 9600 and 3000000",
            ));
        }
        ids_per_joint("servo_bus.ids", &self.ids, joints)?;
        for (i, &id) in self.ids.iter().enumerate() {
            if id > 252 {
                return Err((
                    format!("servo_bus.ids[{i}]"),
                    id.to_string(),
                    "a servo id 0..=252 (253 and up are reserved, 254 broadcasts)",
                ));
            }
            if self.ids[..i].contains(&id) {
                return Err((
                    format!("servo_bus.ids[{i}]"),
                    id.to_string(),
                    "an id no other joint has",
                ));
            }
        }
        for (field, v) in [
            ("servo_bus.usb_latency_ms", self.usb_latency_ms),
            ("servo_bus.budget_ms", self.budget_ms),
            ("servo_bus.reply_timeout_ms", self.reply_timeout_ms),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 10.0) {
                return Err((field.into(), v.to_string(), "ms, > 0 and < 10 (the tick)"));
            }
        }
        let [lo, hi] = self.warn_voltage;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err((
                "servo_bus.warn_voltage".into(),
                format!("[{lo}, {hi}]"),
                "[lower, upper] with lower < upper",
            ));
        }
        if self.max_reads_per_tick == 0 {
            return Err((
                "servo_bus.max_reads_per_tick".into(),
                "0".into(),
                "at least 1",
            ));
        }
        Ok(())
    }
}

impl HebiConfig {
    fn validate(&self, joints: usize) -> Result<(), Invalid> {
        if self.family.is_empty() {
            return Err((
                "servo_bus.family".into(),
                "\"\"".into(),
                "the modules' family",
            ));
        }
        ids_per_joint("servo_bus.names", &self.names, joints)?;
        for (i, name) in self.names.iter().enumerate() {
            if name.is_empty() || self.names[..i].contains(name) {
                return Err((
                    format!("servo_bus.names[{i}]"),
                    format!("{name:?}"),
                    "a module name no other joint has",
                ));
            }
        }
        if !(1..=1000).contains(&self.command_lifetime_ms) {
            return Err((
                "servo_bus.command_lifetime_ms".into(),
                self.command_lifetime_ms.to_string(),
                "1..=1000 ms (modules stop on their own after it)",
            ));
        }
        Ok(())
    }
}

fn ids_per_joint<T>(field: &str, ids: &[T], joints: usize) -> Result<(), Invalid> {
    if ids.len() == joints {
        Ok(())
    } else {
        Err((
            field.into(),
            format!("{} entries", ids.len()),
            "one per joint, in joint order (18)",
        ))
    }
}

impl PoseSourceConfig {
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        match self {
            PoseSourceConfig::Sim | PoseSourceConfig::T265(_) => Ok(()),
            PoseSourceConfig::Udp(u) => {
                if u.bind.parse::<std::net::SocketAddr>().is_err() {
                    return Err((
                        "pose_source.bind".into(),
                        format!("{:?}", u.bind),
                        "an address and port, e.g. 0.0.0.0:9870",
                    ));
                }
                if !(u.max_age_ms.is_finite() && u.max_age_ms > 0.0) {
                    return Err((
                        "pose_source.max_age_ms".into(),
                        u.max_age_ms.to_string(),
                        "ms, > 0",
                    ));
                }
                if u.min_confidence > 3 {
                    return Err((
                        "pose_source.min_confidence".into(),
                        u.min_confidence.to_string(),
                        "0..=3",
                    ));
                }
                Ok(())
            }
        }
    }
}

impl RobotFile {
    /// The Dynamixel bus's settings, if this robot's servo bus is one.
    pub fn dynamixel_settings(&self) -> Option<DynamixelSettings> {
        let ServoBusConfig::Dynamixel(d) = &self.servo_bus else {
            return None;
        };
        let n = self.joint_count();
        Some(DynamixelSettings {
            port: d.port.display().to_string(),
            names: self.joint_names(),
            ids: d.ids.clone(),
            maps: (0..n).map(|j| self.joint_map(j)).collect(),
            ax: self.ax_model()?,
            stall_nm: self.servo.max_torque,
            model: BusModel {
                baud: d.baud,
                usb_latency_us: d.usb_latency_ms * 1000.0,
                return_delay_us: 0.0,
            },
            budget_us: d.budget_ms * 1000.0,
            max_reads_per_tick: d.max_reads_per_tick,
            reply_timeout_us: (d.reply_timeout_ms * 1000.0) as u64,
            warn_temperature_c: d.warn_temperature_c,
            wall_budget: Some(Duration::from_micros((d.budget_ms * 1000.0) as u64)),
            warn_voltage: d.warn_voltage,
        })
    }
}
