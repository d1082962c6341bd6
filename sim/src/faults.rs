//! Faults over time: a run is described by (robot file, terrain, seed, fault schedule,
//! commands). Each fault acts inside a window [from, to) of simulated seconds.

use serde::{Deserialize, Serialize};

/// How a paralysed leg behaves.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LegFault {
    /// Held at the standing pose, whatever is commanded (the paper's paralysis).
    Hold,
    /// No stiffness, a little damping: the leg hangs and is dragged.
    Limp,
}

/// One fault, as the simulator and the T265 emulator apply it.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "fault", rename_all = "kebab-case")]
pub enum Fault {
    /// Leg index in robot-file order (0 = L1 … 5 = R3).
    /// A leg held or limp.
    Paralyse {
        /// The leg.
        leg: usize,
        /// Held or limp.
        mode: LegFault,
    },
    /// A joint's servo gives at most this torque (N·m).
    /// A joint's torque limited.
    TorqueLimit {
        /// The joint, in command order.
        joint: usize,
        /// The limit, N·m.
        max_torque: f64,
    },
    /// The pose stream delivers nothing (tracker confidence 0).
    PoseDropout,
    /// Gaussian noise on the pose stream's velocity (m/s) and angular velocity (rad/s).
    PoseNoise {
        /// Standard deviation on the velocity, m/s.
        velocity: f64,
        /// Standard deviation on the angular velocity, rad/s.
        angular_velocity: f64,
    },
    /// A constant offset on the pose stream's velocity and angular velocity (camera axes).
    PoseBias {
        /// Offset on the velocity, m/s.
        velocity: [f64; 3],
        /// Offset on the angular velocity, rad/s.
        angular_velocity: [f64; 3],
    },
    /// The pose stream arrives this many ticks late.
    /// The pose stream delayed.
    PoseLatency {
        /// The delay, ticks.
        ticks: usize,
    },
}

/// A fault and its window.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Scheduled {
    /// Start, simulated seconds.
    pub from: f64,
    /// End (exclusive), simulated seconds.
    pub to: f64,
    /// The fault.
    pub fault: Fault,
}

/// The schedule. Plain data; the simulator and the T265 emulator read it each tick.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Faults {
    /// Every fault with its window, in the order added.
    pub schedule: Vec<Scheduled>,
}

/// Leg names in robot-file order, for the CLI.
pub const LEG_NAMES: [&str; 6] = ["L1", "L2", "L3", "R1", "R2", "R3"];

/// A leg name that is not one of [`LEG_NAMES`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownLeg(pub String);

impl std::fmt::Display for UnknownLeg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unknown leg `{}`: expected one of {}",
            self.0,
            LEG_NAMES.join(", ")
        )
    }
}

impl std::error::Error for UnknownLeg {}

/// A leg's index from its name (L1 … R3, any case).
pub fn leg_index(name: &str) -> Result<usize, UnknownLeg> {
    LEG_NAMES
        .iter()
        .position(|l| l.eq_ignore_ascii_case(name))
        .ok_or_else(|| UnknownLeg(name.to_string()))
}

impl Faults {
    /// Schedules `fault` for [from, to).
    pub fn add(&mut self, from: f64, to: f64, fault: Fault) -> &mut Self {
        self.schedule.push(Scheduled { from, to, fault });
        self
    }

    /// The faults active at `time`.
    pub fn active(&self, time: f64) -> impl Iterator<Item = &Fault> {
        self.schedule
            .iter()
            .filter(move |s| s.from <= time && time < s.to)
            .map(|s| &s.fault)
    }

    /// How leg `leg` is paralysed at `time`, if it is.
    pub fn leg_fault(&self, leg: usize, time: f64) -> Option<LegFault> {
        self.active(time).find_map(|f| match f {
            Fault::Paralyse { leg: l, mode } if *l == leg => Some(*mode),
            _ => None,
        })
    }

    /// Joint `joint`'s torque limit at `time`, if one is in force.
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
