//! Fault drills: each fault as typed data, the clock's book that stamps them with ticks, and
//! what each process reads off the table at a tick (docs/DESIGN.md §2, "Faults").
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

use ipc_schema::faults::{
    FAULTS_MAX, FaultEntry, FaultKind, FaultOp, FaultRequest, FaultSource, FaultTable, OPEN_END,
};
use ipc_schema::limits::N_MAX;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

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
                .ok_or_else(|| bad(field, v.to_string(), "a standard deviation in [0, 10]"))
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
                        format!("{velocity:?} {angular:?}"),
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
                Err(bad("nm", nm.to_string(), "a torque >= 0 N·m"))
            }
            Fault::Turn { rad } if !(rad.is_finite() && rad.abs() <= std::f64::consts::PI) => {
                Err(bad("rad", rad.to_string(), "an angle within ±180°"))
            }
            Fault::Push { x, y } if !(x.is_finite() && y.is_finite() && x.hypot(y) <= 2.0) => {
                Err(bad("x/y", format!("{x}, {y}"), "a move of at most 2 m"))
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

/// One fault of the book in its stored form (`faults.json`, `fault list --json`).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Stored {
    /// Its id.
    pub id: u32,
    /// The fault.
    pub fault: Fault,
    /// The first tick it acts at.
    pub start_tick: u64,
    /// The first tick it no longer acts at (None: until cleared).
    pub end_tick: Option<u64>,
    /// "cli" or "scenario".
    pub source: String,
}

/// The clock's book of faults: the table it publishes, changed only by stamping requests
/// with ticks. Pure: the clock's shell and the harness both use it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultBook {
    table: FaultTable,
}

impl FaultBook {
    /// The table, as published.
    pub fn table(&self) -> &FaultTable {
        &self.table
    }

    /// Adds `fault` for [start, start + duration) (None: until cleared); its id. Makes room
    /// by dropping the oldest fault that has ended by `start`.
    pub fn add(
        &mut self,
        fault: Fault,
        start: u64,
        duration: Option<u64>,
        source: FaultSource,
        nonce: u64,
    ) -> Result<u32, FaultError> {
        let count = self.table.count as usize;
        if count >= FAULTS_MAX {
            let ended = self
                .table
                .entries()
                .iter()
                .position(|e| e.end_tick <= start);
            let i = ended.ok_or(FaultError::TableFull)?;
            self.table.entries.copy_within(i + 1.., i);
            self.table.count -= 1;
        }
        let mut e = fault.to_entry();
        e.id = self.table.next_id;
        e.start_tick = start;
        e.end_tick = duration.map_or(OPEN_END, |d| start.saturating_add(d.max(1)));
        e.source = source as u32;
        e.nonce = nonce;
        self.table.entries[self.table.count as usize] = e;
        self.table.count += 1;
        self.table.next_id += 1;
        self.table.revision += 1;
        Ok(e.id)
    }

    /// Ends fault `id` at tick `at` (no later than it was to end).
    pub fn clear(&mut self, id: u32, at: u64) -> Result<(), FaultError> {
        let n = self.table.count as usize;
        let e = self.table.entries[..n]
            .iter_mut()
            .find(|e| e.id == id && e.end_tick > at)
            .ok_or(FaultError::NoSuchFault(id))?;
        e.end_tick = at.max(e.start_tick);
        self.table.revision += 1;
        Ok(())
    }

    /// Ends every fault at tick `at`; how many were active.
    pub fn clear_all(&mut self, at: u64) -> usize {
        let n = self.table.count as usize;
        let mut cleared = 0;
        for e in self.table.entries[..n]
            .iter_mut()
            .filter(|e| e.end_tick > at)
        {
            e.end_tick = at.max(e.start_tick);
            cleared += 1;
        }
        if cleared > 0 {
            self.table.revision += 1;
        }
        cleared
    }

    /// A tool's request, taking effect at tick `at`, validated against the robot. A refused
    /// one is named in the table ([`FaultTable::refused_nonce`]).
    pub fn request(
        &mut self,
        r: &FaultRequest,
        at: u64,
        legs: usize,
        joints: usize,
    ) -> Result<(), FaultError> {
        let outcome = match FaultOp::from_u32(r.op) {
            Some(FaultOp::Add) => Fault::from_entry(&r.fault).and_then(|f| {
                f.validate(legs, joints)?;
                let duration = (r.duration_ticks != OPEN_END).then_some(r.duration_ticks);
                self.add(f, at, duration, FaultSource::Cli, r.nonce)
                    .map(|_| ())
            }),
            Some(FaultOp::Clear) => self.clear(r.id, at),
            Some(FaultOp::ClearAll) => {
                self.clear_all(at);
                Ok(())
            }
            None => Err(FaultError::UnknownKind(r.op)),
        };
        if outcome.is_err() {
            self.table.refused_nonce = r.nonce;
        }
        // Every request is answered with a new revision, even one that changed nothing.
        self.table.revision += 1;
        outcome
    }

    /// The stored form of every fault.
    pub fn stored(&self) -> Vec<Stored> {
        stored(&self.table)
    }

    /// The book from its stored form (`faults.json`), each fault checked against the robot.
    pub fn from_stored(faults: &[Stored], legs: usize, joints: usize) -> Result<Self, FaultError> {
        let mut book = FaultBook::default();
        for s in faults.iter().rev().take(FAULTS_MAX).rev() {
            s.fault.validate(legs, joints)?;
            let source = if s.source == "scenario" {
                FaultSource::Scenario
            } else {
                FaultSource::Cli
            };
            let n = book.table.count as usize;
            let mut e = s.fault.to_entry();
            (e.id, e.start_tick, e.source) = (s.id, s.start_tick, source as u32);
            e.end_tick = s.end_tick.unwrap_or(OPEN_END);
            book.table.entries[n] = e;
            book.table.count += 1;
            book.table.next_id = book.table.next_id.max(s.id + 1);
        }
        book.table.revision = 1;
        Ok(book)
    }
}

/// Why the book's file was not taken.
#[derive(Debug, thiserror::Error)]
pub enum BookFileError {
    /// Not JSON of the book's form.
    #[error("{path}: {source}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        source: serde_json::Error,
    },
    /// A fault that does not fit the robot.
    #[error("{path}: {source}")]
    Fault {
        /// The file.
        path: std::path::PathBuf,
        /// Which fault, and why.
        source: FaultError,
    },
}

impl FaultBook {
    /// The book in its file `path` (the state directory's `faults.json`; empty if there is
    /// none). The clock writes it on every change, and a restarted clock starts from it, so
    /// active faults survive the restart of any process.
    pub fn load(path: &std::path::Path, legs: usize, joints: usize) -> Result<Self, BookFileError> {
        let path = path.to_path_buf();
        let Ok(text) = std::fs::read(&path) else {
            return Ok(FaultBook::default());
        };
        let stored: Vec<Stored> =
            serde_json::from_slice(&text).map_err(|source| BookFileError::Parse {
                path: path.clone(),
                source,
            })?;
        Self::from_stored(&stored, legs, joints)
            .map_err(|source| BookFileError::Fault { path, source })
    }

    /// Writes the book into its file `path` (atomically).
    pub fn save(&self, path: &std::path::Path) -> std::io::Result<()> {
        let json = serde_json::to_vec_pretty(&self.stored()).expect("serialises");
        crate::atomic::write(path, &json)
    }
}

/// The stored form of a table's faults (entries that do not parse are left out).
pub fn stored(table: &FaultTable) -> Vec<Stored> {
    table
        .entries()
        .iter()
        .filter_map(|e| {
            Some(Stored {
                id: e.id,
                fault: Fault::from_entry(e).ok()?,
                start_tick: e.start_tick,
                end_tick: (e.end_tick != OPEN_END).then_some(e.end_tick),
                source: if e.source == FaultSource::Scenario as u32 {
                    "scenario".into()
                } else {
                    "cli".into()
                },
            })
        })
        .collect()
}

/// The active faults of a table at tick `k`, typed; entries that do not parse or do not fit
/// the robot are skipped.
fn active(
    table: &FaultTable,
    k: u64,
    legs: usize,
    joints: usize,
) -> impl Iterator<Item = Fault> + '_ {
    table
        .active(k)
        .filter_map(|e| Fault::from_entry(e).ok())
        .filter(move |f| f.validate(legs, joints).is_ok())
}

/// What the HAL does at a tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HalFaults {
    /// Bit l: leg l held at its standing pose.
    pub held: u32,
    /// Bit l: leg l limp (torque off).
    pub limp: u32,
    /// Feedback delay, ticks.
    pub feedback_delay: u32,
}

/// The HAL's faults at tick `k` (six legs, 18 joints at most [`N_MAX`]).
pub fn hal_faults(table: &FaultTable, k: u64) -> HalFaults {
    let mut h = HalFaults::default();
    for f in active(table, k, N_MAX / 3, N_MAX) {
        match f {
            Fault::Paralyse {
                leg,
                mode: LegMode::Hold,
            } => h.held |= 1 << leg,
            Fault::Paralyse {
                leg,
                mode: LegMode::Limp,
            } => h.limp |= 1 << leg,
            Fault::FeedbackLatency { ticks } => h.feedback_delay = h.feedback_delay.max(ticks),
            _ => {}
        }
    }
    h
}

/// What the pose reader does to the camera's samples at a tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseFaults {
    /// No tracking.
    pub dropout: bool,
    /// Noise standard deviations (velocity m/s, angular rad/s).
    pub noise: (f64, f64),
    /// Offsets (velocity m/s, angular rad/s), camera axes.
    pub bias: ([f64; 3], [f64; 3]),
    /// Delay, ticks.
    pub latency: u32,
}

/// The pose reader's faults at tick `k`: noise and delays combine by their largest, offsets
/// add up.
pub fn pose_faults(table: &FaultTable, k: u64) -> PoseFaults {
    let mut p = PoseFaults::default();
    for f in active(table, k, N_MAX / 3, N_MAX) {
        match f {
            Fault::PoseDropout => p.dropout = true,
            Fault::PoseNoise { velocity, angular } => {
                p.noise = (p.noise.0.max(velocity), p.noise.1.max(angular));
            }
            Fault::PoseBias { velocity, angular } => {
                for i in 0..3 {
                    p.bias.0[i] += velocity[i];
                    p.bias.1[i] += angular[i];
                }
            }
            Fault::PoseLatency { ticks } => p.latency = p.latency.max(ticks),
            _ => {}
        }
    }
    p
}

/// The pose noise of tick `k`: six standard normals drawn from a generator pinned to
/// (`seed`, `k`), so a restarted pose reader draws what its predecessor would have, and the
/// harness and the stack draw the same.
pub fn pose_noise(seed: u64, k: u64) -> [f64; 6] {
    // SplitMix64's finaliser: neighbouring ticks get unrelated seeds.
    let mut z = seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    let mut rng = ChaCha8Rng::seed_from_u64(z ^ (z >> 31));
    std::array::from_fn(|_| StandardNormal.sample(&mut rng))
}

/// What the simulator does at a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimFaults {
    /// Per joint, the torque limit in force (infinity: none).
    pub torque_limit: [f64; N_MAX],
    /// The turn that starts at this tick, rad.
    pub turn: f64,
    /// The move that starts at this tick, m.
    pub push: (f64, f64),
}

/// The simulator's faults at tick `k`: the smallest torque limit per joint; turns and pushes
/// only at their first tick.
pub fn sim_faults(table: &FaultTable, k: u64) -> SimFaults {
    let mut s = SimFaults {
        torque_limit: [f64::INFINITY; N_MAX],
        turn: 0.0,
        push: (0.0, 0.0),
    };
    for e in table.active(k) {
        let starts = e.start_tick == k;
        match Fault::from_entry(e) {
            Ok(f) if f.validate(N_MAX / 3, N_MAX).is_err() => {}
            Ok(Fault::TorqueLimit { joint, nm }) => {
                s.torque_limit[joint] = s.torque_limit[joint].min(nm);
            }
            Ok(Fault::Turn { rad }) if starts => s.turn += rad,
            Ok(Fault::Push { x, y }) if starts => s.push = (s.push.0 + x, s.push.1 + y),
            _ => {}
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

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
