//! Fault drills (docs/DESIGN.md §2, "Faults"): what each fault is, as typed data (here); the
//! clock's book that stamps them with ticks ([`book`]); and what each process reads off the
//! table at a tick ([`views`]).
//!
//! Every fault acts at a process boundary, so the same drill works on a robot: the HAL holds
//! a leg, asks for its torque off or delays feedback; the pose reader drops, corrupts or
//! delays the camera's stream; only turn, push and torque limit go to the simulator. The
//! harness reads the same table with the same functions.
//!
//! ```
//! use services::faults::{Fault, FaultBook, LegMode, hal_faults};
//! use ipc_schema::faults::FaultSource;
//! let mut book = FaultBook::default();
//! let id = book.add(Fault::Paralyse { leg: 1, mode: LegMode::Hold }, 100, Some(50), FaultSource::Cli, 7).unwrap();
//! assert_eq!(hal_faults(book.table(), 99).held, 0);
//! assert_eq!(hal_faults(book.table(), 100).held, 0b10);
//! assert_eq!(hal_faults(book.table(), 150).held, 0);
//! book.clear(id, 120);
//! assert_eq!(book.table().entries()[0].end_tick, 120);
//! ```

use gait::num::Human;
use ipc_schema::faults::{FAULTS_MAX, FaultEntry, FaultKind};
use serde::{Deserialize, Serialize};

mod book;
mod views;
pub use book::{BookFileError, FaultBook, Stored, stored};
pub use views::{
    HalFaults, PoseFaults, SimFaults, hal_faults, pose_faults, pose_noise, sim_faults,
};

/// How a paralysed leg behaves.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LegMode {
    /// Held at its standing pose whatever the aic sends (the paper's paralysis), through the
    /// HAL's slew limit.
    Hold,
    /// Torque off: the leg hangs and is dragged.
    Limp,
}

/// The longest delay a latency fault can ask for, ticks (the HAL's and the pose reader's
/// rings hold this many frames).
pub const MAX_LATENCY_TICKS: u32 = 64;

/// One fault, as a drill or a scenario names it.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Fault {
    /// A leg (0 = L1 … 5 = R3) held or limp.
    Paralyse {
        /// The leg, in robot-file order.
        leg: usize,
        /// Held or limp.
        mode: LegMode,
    },
    /// The camera reports no tracking.
    PoseDropout,
    /// Gaussian noise on the camera's velocity and angular velocity.
    PoseNoise {
        /// Standard deviation on the velocity, m/s.
        velocity: f64,
        /// Standard deviation on the angular velocity, rad/s.
        angular: f64,
    },
    /// A constant offset on the camera's velocity and angular velocity (its own axes).
    PoseBias {
        /// m/s.
        velocity: [f64; 3],
        /// rad/s.
        angular: [f64; 3],
    },
    /// The pose stream arrives late.
    PoseLatency {
        /// Delay, ticks.
        ticks: u32,
    },
    /// Servo feedback arrives late.
    FeedbackLatency {
        /// Delay, ticks.
        ticks: u32,
    },
    /// A joint's servo gives at most this torque.
    TorqueLimit {
        /// The joint, in command order.
        joint: usize,
        /// N·m.
        nm: f64,
    },
    /// The body turned about the vertical, once (the paper's operator, Fig. 5a).
    Turn {
        /// rad, counter-clockwise.
        rad: f64,
    },
    /// The body moved on the ground, once.
    Push {
        /// m, world x.
        x: f64,
        /// m, world y.
        y: f64,
    },
}

/// A fault that cannot be applied.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// A number outside what the fault can be.
    #[error("{kind}: `{field}` is {found}, expected {expected}")]
    Invalid {
        /// The fault's kind.
        kind: &'static str,
        /// The field.
        field: &'static str,
        /// Its value.
        found: String,
        /// What it must be.
        expected: &'static str,
    },
    /// A frame's kind number is not a fault.
    #[error("unknown fault kind {0}")]
    UnknownKind(u32),
    /// The table holds [`FAULTS_MAX`] faults that are all still active.
    #[error("{FAULTS_MAX} faults are active: clear one first (`gaitctl fault clear ID`)")]
    TableFull,
    /// No fault with that id is active.
    #[error("no active fault has id {0} (see `gaitctl fault list`)")]
    NoSuchFault(u32),
}

impl Fault {
    /// Its kind's name, as the CLI and scenario files spell it.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Fault::Paralyse { .. } => "paralyse",
            Fault::PoseDropout => "pose-dropout",
            Fault::PoseNoise { .. } => "pose-noise",
            Fault::PoseBias { .. } => "pose-bias",
            Fault::PoseLatency { .. } => "pose-latency",
            Fault::FeedbackLatency { .. } => "feedback-latency",
            Fault::TorqueLimit { .. } => "torque-limit",
            Fault::Turn { .. } => "turn",
            Fault::Push { .. } => "push",
        }
    }

    /// Whether only a simulated robot can have it (a real one is turned by hand).
    pub fn needs_simulator(&self) -> bool {
        matches!(self, Fault::Turn { .. } | Fault::Push { .. })
    }

    /// Checks it against a robot of `legs` legs and `joints` joints.
    pub fn validate(&self, legs: usize, joints: usize) -> Result<(), FaultError> {
        let kind = self.kind_name();
        let bad = |field, found: String, expected| FaultError::Invalid {
            kind,
            field,
            found,
            expected,
        };
        let sd = |field, v: f64| {
            (v.is_finite() && (0.0..=10.0).contains(&v))
                .then_some(())
                .ok_or_else(|| {
                    bad(
                        field,
                        Human(v).to_string(),
                        "a standard deviation in [0, 10]",
                    )
                })
        };
        let ticks = |field, t: u32| {
            (t <= MAX_LATENCY_TICKS)
                .then_some(())
                .ok_or_else(|| bad(field, t.to_string(), "at most 64 ticks (640 ms)"))
        };
        match *self {
            Fault::Paralyse { leg, .. } if leg >= legs => {
                Err(bad("leg", leg.to_string(), "a leg of the robot (L1 … R3)"))
            }
            Fault::PoseNoise { velocity, angular } => {
                sd("velocity", velocity)?;
                sd("angular", angular)
            }
            Fault::PoseBias { velocity, angular } => velocity
                .iter()
                .chain(&angular)
                .all(|v| v.is_finite() && v.abs() <= 10.0)
                .then_some(())
                .ok_or_else(|| {
                    bad(
                        "velocity/angular",
                        format!("{:?} {:?}", velocity.map(Human), angular.map(Human)),
                        "offsets within ±10",
                    )
                }),
            Fault::PoseLatency { ticks: t } | Fault::FeedbackLatency { ticks: t } => {
                ticks("ticks", t)
            }
            Fault::TorqueLimit { joint, .. } if joint >= joints => {
                Err(bad("joint", joint.to_string(), "a joint of the robot"))
            }
            Fault::TorqueLimit { nm, .. } if !(nm.is_finite() && nm >= 0.0) => {
                Err(bad("nm", Human(nm).to_string(), "a torque >= 0 N·m"))
            }
            Fault::Turn { rad } if !(rad.is_finite() && rad.abs() <= std::f64::consts::PI) => {
                Err(bad("rad", Human(rad).to_string(), "an angle within ±180°"))
            }
            Fault::Push { x, y } if !(x.is_finite() && y.is_finite() && x.hypot(y) <= 2.0) => {
                Err(bad(
                    "x/y",
                    format!("{}, {}", Human(x), Human(y)),
                    "a move of at most 2 m",
                ))
            }
            _ => Ok(()),
        }
    }

    /// Its frame form (id and ticks left for the clock to set).
    pub fn to_entry(&self) -> FaultEntry {
        let mut e = FaultEntry::default();
        let (kind, target, mode, args): (FaultKind, usize, u32, [f64; 6]) = match *self {
            Fault::Paralyse { leg, mode } => (
                FaultKind::Paralyse,
                leg,
                u32::from(mode == LegMode::Limp),
                [0.0; 6],
            ),
            Fault::PoseDropout => (FaultKind::PoseDropout, 0, 0, [0.0; 6]),
            Fault::PoseNoise { velocity, angular } => (
                FaultKind::PoseNoise,
                0,
                0,
                [velocity, angular, 0.0, 0.0, 0.0, 0.0],
            ),
            Fault::PoseBias {
                velocity: v,
                angular: w,
            } => (
                FaultKind::PoseBias,
                0,
                0,
                [v[0], v[1], v[2], w[0], w[1], w[2]],
            ),
            Fault::PoseLatency { ticks } => (FaultKind::PoseLatency, ticks as usize, 0, [0.0; 6]),
            Fault::FeedbackLatency { ticks } => {
                (FaultKind::FeedbackLatency, ticks as usize, 0, [0.0; 6])
            }
            Fault::TorqueLimit { joint, nm } => (
                FaultKind::TorqueLimit,
                joint,
                0,
                [nm, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Fault::Turn { rad } => (FaultKind::Turn, 0, 0, [rad, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Fault::Push { x, y } => (FaultKind::Push, 0, 0, [x, y, 0.0, 0.0, 0.0, 0.0]),
        };
        e.kind = kind as u32;
        e.target = target.min(u32::MAX as usize) as u32;
        e.mode = mode;
        e.args = args;
        e
    }

    /// The fault a frame carries (any process of the stack's user can write shared memory:
    /// check it with [`Fault::validate`] before acting on it).
    pub fn from_entry(e: &FaultEntry) -> Result<Fault, FaultError> {
        let kind = FaultKind::from_u32(e.kind).ok_or(FaultError::UnknownKind(e.kind))?;
        let a = e.args;
        Ok(match kind {
            FaultKind::Paralyse => Fault::Paralyse {
                leg: e.target as usize,
                mode: if e.mode == 1 {
                    LegMode::Limp
                } else {
                    LegMode::Hold
                },
            },
            FaultKind::PoseDropout => Fault::PoseDropout,
            FaultKind::PoseNoise => Fault::PoseNoise {
                velocity: a[0],
                angular: a[1],
            },
            FaultKind::PoseBias => Fault::PoseBias {
                velocity: [a[0], a[1], a[2]],
                angular: [a[3], a[4], a[5]],
            },
            FaultKind::PoseLatency => Fault::PoseLatency { ticks: e.target },
            FaultKind::FeedbackLatency => Fault::FeedbackLatency { ticks: e.target },
            FaultKind::TorqueLimit => Fault::TorqueLimit {
                joint: e.target as usize,
                nm: a[0],
            },
            FaultKind::Turn => Fault::Turn { rad: a[0] },
            FaultKind::Push => Fault::Push { x: a[0], y: a[1] },
        })
    }

    /// One line for `fault list` and logs.
    pub fn describe(&self, leg_names: &[String], joint_names: &[String]) -> String {
        let name = |names: &[String], i: usize| names.get(i).cloned().unwrap_or(i.to_string());
        match *self {
            Fault::Paralyse { leg, mode } => {
                let mode = if mode == LegMode::Hold {
                    "hold"
                } else {
                    "limp"
                };
                format!("paralyse {} ({mode})", name(leg_names, leg))
            }
            Fault::PoseDropout => "pose-dropout".into(),
            Fault::PoseNoise { velocity, angular } => {
                format!("pose-noise {velocity} m/s, {angular} rad/s")
            }
            Fault::PoseBias {
                velocity: v,
                angular: w,
            } => format!(
                "pose-bias ({}, {}, {}) m/s, ({}, {}, {}) rad/s",
                v[0], v[1], v[2], w[0], w[1], w[2]
            ),
            Fault::PoseLatency { ticks } => format!("pose-latency {} ms", ticks * 10),
            Fault::FeedbackLatency { ticks } => format!("feedback-latency {} ms", ticks * 10),
            Fault::TorqueLimit { joint, nm } => {
                format!("torque-limit {} {nm} N·m", name(joint_names, joint))
            }
            Fault::Turn { rad } => format!("turn {:.1}°", rad.to_degrees()),
            Fault::Push { x, y } => format!("push {x} m, {y} m"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_schema::faults::{FaultOp, FaultRequest, FaultSource, OPEN_END};

    #[test]
    fn every_fault_round_trips_through_its_frame() {
        let faults = [
            Fault::Paralyse {
                leg: 4,
                mode: LegMode::Limp,
            },
            Fault::PoseDropout,
            Fault::PoseNoise {
                velocity: 0.1,
                angular: 0.2,
            },
            Fault::PoseBias {
                velocity: [1.0, 2.0, 3.0],
                angular: [4.0, 5.0, 6.0],
            },
            Fault::PoseLatency { ticks: 7 },
            Fault::FeedbackLatency { ticks: 3 },
            Fault::TorqueLimit { joint: 17, nm: 0.5 },
            Fault::Turn { rad: 0.78 },
            Fault::Push { x: 0.1, y: -0.2 },
        ];
        for f in faults {
            assert_eq!(Fault::from_entry(&f.to_entry()), Ok(f));
            assert_eq!(f.validate(6, 18), Ok(()));
        }
    }

    #[test]
    fn a_full_table_makes_room_only_from_ended_faults() {
        let mut book = FaultBook::default();
        for i in 0..FAULTS_MAX as u64 {
            book.add(Fault::PoseDropout, i, Some(1), FaultSource::Cli, i)
                .unwrap();
        }
        assert_eq!(book.table().count as usize, FAULTS_MAX);
        // At tick 5 the faults started at 0..=4 have ended: the oldest goes.
        let id = book
            .add(Fault::PoseDropout, 5, None, FaultSource::Cli, 99)
            .unwrap();
        assert_eq!(book.table().entries()[0].start_tick, 1);
        assert_eq!(book.table().entries()[FAULTS_MAX - 1].id, id);
        let mut full = FaultBook::default();
        for i in 0..FAULTS_MAX as u64 {
            full.add(Fault::PoseDropout, 0, None, FaultSource::Cli, i)
                .unwrap();
        }
        assert_eq!(
            full.add(Fault::PoseDropout, 9, None, FaultSource::Cli, 1),
            Err(FaultError::TableFull)
        );
    }

    #[test]
    fn a_refused_request_is_named_in_the_table() {
        let mut book = FaultBook::default();
        let mut r = FaultRequest {
            op: FaultOp::Add as u32,
            nonce: 42,
            duration_ticks: OPEN_END,
            fault: Fault::Paralyse {
                leg: 9,
                mode: LegMode::Hold,
            }
            .to_entry(),
            ..FaultRequest::default()
        };
        assert!(book.request(&r, 10, 6, 18).is_err());
        assert_eq!((book.table().refused_nonce, book.table().count), (42, 0));
        r.fault = Fault::Paralyse {
            leg: 2,
            mode: LegMode::Hold,
        }
        .to_entry();
        r.nonce = 43;
        book.request(&r, 10, 6, 18).unwrap();
        assert_eq!(book.table().entries()[0].nonce, 43);
        assert_eq!(book.table().entries()[0].end_tick, OPEN_END);
    }

    #[test]
    fn pose_noise_is_pinned_to_seed_and_tick() {
        assert_eq!(pose_noise(1, 100), pose_noise(1, 100));
        assert_ne!(pose_noise(1, 100), pose_noise(1, 101));
        assert_ne!(pose_noise(1, 100), pose_noise(2, 100));
    }

    #[test]
    fn a_turn_acts_once_and_torque_limits_while_active() {
        let mut book = FaultBook::default();
        book.add(Fault::Turn { rad: 0.5 }, 10, Some(1), FaultSource::Cli, 1)
            .unwrap();
        book.add(
            Fault::TorqueLimit { joint: 2, nm: 0.3 },
            10,
            Some(5),
            FaultSource::Cli,
            2,
        )
        .unwrap();
        let at = |k| sim_faults(book.table(), k);
        assert_eq!((at(10).turn, at(11).turn), (0.5, 0.0));
        assert_eq!(
            (at(14).torque_limit[2], at(15).torque_limit[2]),
            (0.3, f64::INFINITY)
        );
    }

    #[test]
    fn the_stored_form_round_trips() {
        let mut book = FaultBook::default();
        book.add(
            Fault::PoseNoise {
                velocity: 0.1,
                angular: 0.0,
            },
            3,
            Some(9),
            FaultSource::Scenario,
            5,
        )
        .unwrap();
        book.add(
            Fault::Paralyse {
                leg: 0,
                mode: LegMode::Hold,
            },
            4,
            None,
            FaultSource::Cli,
            6,
        )
        .unwrap();
        let json = serde_json::to_string(&book.stored()).unwrap();
        let back: Vec<Stored> = serde_json::from_str(&json).unwrap();
        let again = FaultBook::from_stored(&back, 6, 18).unwrap();
        assert_eq!(again.stored(), book.stored());
        assert_eq!(again.table().next_id, 3);
    }
}
