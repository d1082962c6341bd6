//! Faults over time: a run is described by (robot file, terrain, seed, fault schedule,
//! commands). Each fault acts inside a window [from, to) of simulated seconds.

use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LegFault {
    /// Held at the standing pose, whatever is commanded (the paper's paralysis).
    Hold,
    /// No stiffness, a little damping: the leg hangs and is dragged.
    Limp,
}

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "fault", rename_all = "kebab-case")]
pub enum Fault {
    /// Leg index in robot-file order (0 = L1 … 5 = R3).
    Paralyse { leg: usize, mode: LegFault },
    /// A joint's servo gives at most this torque (N·m).
    TorqueLimit { joint: usize, max_torque: f64 },
    /// The pose stream delivers nothing (tracker confidence 0).
    PoseDropout,
    /// Gaussian noise on the pose stream's velocity (m/s) and angular velocity (rad/s).
    PoseNoise {
        velocity: f64,
        angular_velocity: f64,
    },
    /// A constant offset on the pose stream's velocity and angular velocity (camera axes).
    PoseBias {
        velocity: [f64; 3],
        angular_velocity: [f64; 3],
    },
    /// The pose stream arrives this many ticks late.
    PoseLatency { ticks: usize },
}

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Scheduled {
    pub from: f64,
    pub to: f64,
    pub fault: Fault,
}

/// The schedule. Plain data; the simulator and the T265 emulator read it each tick.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Faults {
    pub schedule: Vec<Scheduled>,
}

/// Leg names in robot-file order, for the CLI.
pub const LEG_NAMES: [&str; 6] = ["L1", "L2", "L3", "R1", "R2", "R3"];

pub fn leg_index(name: &str) -> Result<usize, String> {
    LEG_NAMES
        .iter()
        .position(|l| l.eq_ignore_ascii_case(name))
        .ok_or_else(|| {
            format!(
                "unknown leg `{name}`: expected one of {}",
                LEG_NAMES.join(", ")
            )
        })
}

impl Faults {
    pub fn add(&mut self, from: f64, to: f64, fault: Fault) -> &mut Self {
        self.schedule.push(Scheduled { from, to, fault });
        self
    }

    pub fn active(&self, time: f64) -> impl Iterator<Item = &Fault> {
        self.schedule
            .iter()
            .filter(move |s| s.from <= time && time < s.to)
            .map(|s| &s.fault)
    }

    pub fn leg_fault(&self, leg: usize, time: f64) -> Option<LegFault> {
        self.active(time).find_map(|f| match f {
            Fault::Paralyse { leg: l, mode } if *l == leg => Some(*mode),
            _ => None,
        })
    }

    pub fn torque_limit(&self, joint: usize, time: f64) -> Option<f64> {
        self.active(time)
            .filter_map(|f| match f {
                Fault::TorqueLimit {
                    joint: j,
                    max_torque,
                } if *j == joint => Some(*max_torque),
                _ => None,
            })
            .reduce(f64::min)
    }
}
