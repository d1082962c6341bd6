//! What each process reads off the fault table at a tick: the HAL's holds, limp legs and
//! feedback delay, the pose reader's dropouts, noise, bias and delay, the simulator's turns,
//! pushes and torque limits. The harness reads the same table with the same functions.

use super::{Fault, LegMode};
use ipc_schema::faults::FaultTable;
use ipc_schema::limits::N_MAX;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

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
