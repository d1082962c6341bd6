//! The frames processes exchange (docs/DESIGN.md §2): `#[repr(C)]`, `Copy`, fixed size, live
//! sizes inside. The in-process harness passes every value through these same types, so the
//! multi-process stack (which sends them through shared memory) computes the same thing.

use crate::limits::{C_MAX, M_MAX, N_MAX};
use iceoryx2::prelude::ZeroCopySend;

/// The clock's tick: index k, its due time, and the CPG counter p_k.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_Tick_v5")]
pub struct Tick {
    /// The tick's index, from 0 at the stack's first tick.
    pub k: u64,
    /// Its due time, k·Δt, ns.
    pub t_ns: u64,
    /// The CPG counter p_k = (k + 1) mod T: 0 starts a gait period.
    pub p: u32,
    /// Ticks the clock skipped before this one (realtime overruns).
    pub skipped: u32,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

/// What the servos report: per joint position (rad), velocity (rad/s) and effort (N·m).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("aicgait_ServoFeedback_v5")]
pub struct ServoFeedback {
    /// The tick this state belongs to (it becomes γ of that tick).
    pub tick: u64,
    /// Joints in use (N).
    pub n: u32,
    /// The HAL's state (see [`HalState`]).
    pub hal_state: u32,
    /// Joint angles, rad.
    pub position: [f64; N_MAX],
    /// Joint velocities, rad/s.
    pub velocity: [f64; N_MAX],
    /// Joint efforts, N·m.
    pub effort: [f64; N_MAX],

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

impl Default for ServoFeedback {
    fn default() -> Self {
        ServoFeedback {
            tick: 0,
            n: 0,
            hal_state: 0,
            position: [0.0; N_MAX],
            velocity: [0.0; N_MAX],
            effort: [0.0; N_MAX],
            publish_ns: 0,
        }
    }
}

/// The HAL's state, as carried in [`ServoFeedback::hal_state`] and the HAL's heartbeat.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HalState {
    /// Ramping from the measured pose to the standing pose.
    SoftStart = 0,
    /// Applying the aic's commands.
    Running = 1,
    /// Holding the standing pose: commands stopped for 3 ticks.
    SafeHold = 2,
    /// Emergency stop: holding the standing pose until `resume`.
    EStop = 3,
    /// Tilted beyond the fall limit: holding until `resume`.
    Fall = 4,
}

impl HalState {
    /// The state a frame's number stands for.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => HalState::SoftStart,
            1 => HalState::Running,
            2 => HalState::SafeHold,
            3 => HalState::EStop,
            4 => HalState::Fall,
            _ => return None,
        })
    }
}

/// The pose reader's output: body-frame velocities and rates, and the planar pose in the
/// odometry frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_Odometry_v5")]
pub struct Odometry {
    /// The tick of the camera sample this comes from.
    pub tick: u64,
    /// Velocity along body x (forward), m/s.
    pub head: f64,
    /// Velocity along body y (left), m/s.
    pub side: f64,
    /// Angular velocity about body x, rad/s.
    pub roll_rate: f64,
    /// Angular velocity about body y, rad/s.
    pub pitch_rate: f64,
    /// Angular velocity about body z, rad/s.
    pub yaw_rate: f64,
    /// Position in the odometry frame (x along the heading at start), m.
    pub x: f64,
    /// Position in the odometry frame (y to the left at start), m.
    pub y: f64,
    /// Heading in the odometry frame, rad.
    pub heading: f64,
    /// Tracker confidence, 0 (failed) to 3 (high).
    pub confidence: u32,
    /// Padding (no implicit padding anywhere).
    pub _pad: u32,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

/// The aic's command: the normalised v per joint, before the HAL maps and limits it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("aicgait_MotorCommand_v5")]
pub struct MotorCommand {
    /// The tick this command is for.
    pub tick: u64,
    /// Joints in use (N).
    pub n: u32,
    /// The pid of the aic that sent it (0 in one process): the HAL notices its death by it.
    pub sender: u32,
    /// The normalised command per joint, |v| ≤ 1.
    pub v: [f64; N_MAX],

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

impl Default for MotorCommand {
    fn default() -> Self {
        MotorCommand {
            tick: 0,
            n: 0,
            sender: 0,
            v: [0.0; N_MAX],
            publish_ns: 0,
        }
    }
}

/// One babbling sample (ū, y) of an increment, with the base gait it was babbled around.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("aicgait_PeriodSample_v5")]
pub struct PeriodSample {
    /// The tick at which the sample was recorded (a period boundary).
    pub tick: u64,
    /// The increment it belongs to, from 1.
    pub increment: u32,
    /// 0-based index of this sample within the increment.
    pub index: u32,
    /// 1 if this sample ends the babbling stage (the learner fits now).
    pub last: u32,
    /// Motors (N).
    pub n: u32,
    /// Sensors (M).
    pub m: u32,
    /// Phase segments (C).
    pub c: u32,
    /// The period's motor embedding ū (N·C, motor-major).
    pub ubar: [f64; N_MAX * C_MAX],
    /// The period's sensor embedding y (M·C, sensor-major).
    pub y: [f64; M_MAX * C_MAX],
    /// The base gait babbled around (N·C).
    pub base_gait: [f64; N_MAX * C_MAX],

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

impl Default for PeriodSample {
    fn default() -> Self {
        PeriodSample {
            tick: 0,
            increment: 0,
            index: 0,
            last: 0,
            n: 0,
            m: 0,
            c: 0,
            ubar: [0.0; N_MAX * C_MAX],
            y: [0.0; M_MAX * C_MAX],
            base_gait: [0.0; N_MAX * C_MAX],
            publish_ns: 0,
        }
    }
}

/// One fitted model, as the learner hands it to the aic, with its posterior when it has one
/// (690 KB: box it).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("aicgait_ModelFrame_v5")]
pub struct ModelFrame {
    /// The increment this model ends, from 1.
    pub increment: u32,
    /// Motors (N).
    pub n: u32,
    /// Sensors (M).
    pub m: u32,
    /// Phase segments (C).
    pub c: u32,
    /// Babbling periods it was fitted on.
    pub samples: u32,
    /// Padding.
    pub _pad: u32,
    /// The base gait u' the model was babbled around (N·C).
    pub base_gait: [f64; N_MAX * C_MAX],
    /// The bias b (M·C).
    pub bias: [f64; M_MAX * C_MAX],
    /// Row-major, M·C rows of N·C (row m·C + c, column n·C + d), packed at the live sizes.
    pub weights: [f64; M_MAX * C_MAX * N_MAX * C_MAX],
    /// 1: the model carries its posterior below (fitted by the evidence); 0: a ridge fit.
    pub has_posterior: u32,
    /// The samples the posterior was fitted on.
    pub posterior_samples: u32,
    /// x̄ (N·C).
    pub x_mean: [f64; N_MAX * C_MAX],
    /// λ (N·C).
    pub eigvals: [f64; N_MAX * C_MAX],
    /// α per modality (M).
    pub alpha: [f64; M_MAX],
    /// β per modality (M).
    pub beta: [f64; M_MAX],
    /// Q row-major, N·C rows of N·C (row k, column i: entry k of eigenvector i), packed.
    pub eigvecs: [f64; N_MAX * C_MAX * N_MAX * C_MAX],

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

impl ModelFrame {
    /// An empty frame on the heap (it is too large for a thread's stack).
    pub fn boxed_zero() -> Box<Self> {
        Box::new(ModelFrame {
            increment: 0,
            n: 0,
            m: 0,
            c: 0,
            samples: 0,
            _pad: 0,
            base_gait: [0.0; N_MAX * C_MAX],
            bias: [0.0; M_MAX * C_MAX],
            weights: [0.0; M_MAX * C_MAX * N_MAX * C_MAX],
            has_posterior: 0,
            posterior_samples: 0,
            x_mean: [0.0; N_MAX * C_MAX],
            eigvals: [0.0; N_MAX * C_MAX],
            alpha: [0.0; M_MAX],
            beta: [0.0; M_MAX],
            eigvecs: [0.0; N_MAX * C_MAX * N_MAX * C_MAX],
            publish_ns: 0,
        })
    }
}

// Layouts fixed at compile time: no implicit padding anywhere.
const _: () = assert!(std::mem::size_of::<Tick>() == 32);
const _: () = assert!(std::mem::size_of::<ServoFeedback>() == 24 + 3 * 8 * N_MAX);
const _: () = assert!(std::mem::size_of::<Odometry>() == 8 + 8 * 8 + 8 + 8);
const _: () = assert!(std::mem::size_of::<MotorCommand>() == 24 + 8 * N_MAX);
const _: () = assert!(
    std::mem::size_of::<PeriodSample>() == 8 + 6 * 4 + 8 * (2 * N_MAX * C_MAX + M_MAX * C_MAX) + 8
);
const _: () = assert!(
    std::mem::size_of::<ModelFrame>()
        == 24
            + 8 * (N_MAX * C_MAX + M_MAX * C_MAX + M_MAX * C_MAX * N_MAX * C_MAX)
            + 8
            + 8 * (2 * N_MAX * C_MAX + 2 * M_MAX + N_MAX * C_MAX * N_MAX * C_MAX)
            + 8
);

/// Sent by the HAL and the pose reader when the state that becomes γ_{k+1} is published: in
/// lockstep the clock starts tick k + 1 only when both have reported.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_TickDone_v5")]
pub struct TickDone {
    /// The tick the sender is ready for.
    pub k: u64,
    /// [`crate::Process`] index of the sender.
    pub source: u32,
    /// Padding.
    pub _pad: u32,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

const _: () = assert!(std::mem::size_of::<TickDone>() == 24);
