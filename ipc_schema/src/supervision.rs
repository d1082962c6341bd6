//! Frames that run the stack rather than the robot: heartbeats (what `gaitctl status` shows),
//! operator commands, and the aic's summary of where the bootstrap is.

use iceoryx2::prelude::ZeroCopySend;

/// Every process publishes one of these about once a second, and at once when its state
/// changes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_Heartbeat_v5")]
pub struct Heartbeat {
    /// [`crate::Process`] index.
    pub process: u32,
    /// Its pid.
    pub pid: u32,
    /// The last tick this process handled.
    pub last_tick: u64,
    /// Ticks handled since the process started.
    pub ticks: u64,
    /// The clock: ticks it skipped (realtime overruns). The HAL: ticks it had no command for.
    pub deadline_misses: u64,
    /// Frames refused (NaN, wrong size, stale).
    pub rejected: u64,
    /// From receiving the tick to publishing the result, over the last 1000 ticks, ns.
    pub latency_ns_p50: u64,
    /// The same, 99th percentile.
    pub latency_ns_p99: u64,
    /// Process specific: the HAL's [`crate::frames::HalState`]; 0 elsewhere.
    pub state: u32,
    /// The [`crate::Process`] index this process is waiting for, or [`NO_PEER`].
    pub waiting_for: u32,
    /// Monotonic time of publishing, ns (CLOCK_MONOTONIC).
    pub t_ns: u64,
    /// The HAL: the tick of the last command it applied.
    pub last_command_tick: u64,
    /// The HAL: the tick at which it last entered its safe hold (u64::MAX: never).
    pub hold_tick: u64,
    /// The HAL: the tick of the last command before that hold.
    pub hold_last_command_tick: u64,
    /// Ticks handled per second of wall time since the previous heartbeat.
    pub tick_rate_hz: f64,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

/// [`Heartbeat::waiting_for`] when a process waits for nobody.
pub const NO_PEER: u32 = u32::MAX;

/// An operator's command (`gaitctl goal`, `drive`, `estop`, `resume`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_Control_v5")]
pub struct Control {
    /// A [`ControlKind`].
    pub kind: u32,
    /// Padding.
    pub _pad: u32,
    /// Goal: x, y (m, odometry frame). Drive: head (m/s), side (m/s), yaw (rad/s).
    pub args: [f64; 3],

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

/// What an operator's [`Control`] asks.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlKind {
    /// A new goal (aic).
    Goal = 1,
    /// A reference by hand (aic).
    Drive = 2,
    /// Emergency stop (HAL).
    EStop = 3,
    /// Leave e-stop through the soft start (HAL).
    Resume = 4,
}

impl ControlKind {
    /// The kind a frame's number stands for.
    pub fn from_u32(k: u32) -> Option<Self> {
        Some(match k {
            1 => ControlKind::Goal,
            2 => ControlKind::Drive,
            3 => ControlKind::EStop,
            4 => ControlKind::Resume,
            _ => return None,
        })
    }
}

/// The aic's view of the run, published with its heartbeat.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("aicgait_AicStatus_v5")]
pub struct AicStatus {
    /// The last tick it commanded.
    pub tick: u64,
    /// 0 babble, 1 track, 2 deploy.
    pub stage: u32,
    /// The increment of the stage.
    pub increment: u32,
    /// Samples (babble) or periods (track) so far in the stage.
    pub stage_count: u32,
    /// Models in the ensemble.
    pub models: u32,
    /// The goal, x, y (m) in the odometry frame.
    pub goal: [f64; 2],
    /// x, y (m), heading (rad) in the odometry frame.
    pub pose: [f64; 3],
    /// 1 while the aic waits for the model that ends babbling.
    pub awaiting_model: u32,
    /// CRC-32 of the world model's file form (0 with no model).
    pub world_model_crc: u32,
    /// FNV-1a over every command sent since tick 0 (or since the checkpoint it started from).
    pub command_digest: u64,
    /// Feedback frames rejected (wrong size, NaN, implausible).
    pub rejected_feedback: u64,
    /// Odometry frames rejected.
    pub rejected_odometry: u64,
    /// Ticks whose feedback was stale (older than its stream's maximum age).
    pub stale_feedback: u64,
    /// Ticks whose odometry was stale or missing.
    pub stale_odometry: u64,
    /// Times the estimate became non-finite and was reset to the prior.
    pub resets: u32,
    /// Bit 0: the pose modalities lean on the prediction (odometry stale); bit 1: the efforts.
    pub leaning: u32,
    /// Modalities in `prediction_error` (M).
    pub m: u32,
    /// Models learned on site (the last ones of `models`).
    pub on_site_models: u32,
    /// Per modality, RMS over the segments of y − f(ū) at the last update (newest model).
    pub prediction_error: [f64; crate::limits::M_MAX],
    /// Per modality (M), the reference y_ref of the last tick.
    pub reference: [f64; crate::limits::M_MAX],
    /// Per modality, the newest model's estimate x* in the current phase segment.
    pub estimate: [f64; crate::limits::M_MAX],
    /// Per modality, the observation γ of the last tick.
    pub observation: [f64; crate::limits::M_MAX],
    /// ‖u‖, the Euclidean norm of the gait being run (N·C entries).
    pub gait_norm: f64,
    /// The newest model's free energy at the last update (eq. 4 without its constants; 0
    /// before the first model).
    pub free_energy: f64,
    /// Distance from the pose to the goal, m (odometry frame).
    pub goal_distance: f64,
    /// Lifelong learning: the median surprise over its window, × what the models expect (0
    /// before it is measured), and the calm periods' surprise it is read against.
    pub surprise: f64,
    /// See `surprise`.
    pub calm_surprise: f64,
    /// The tick of the last change the aic noticed by itself (u64::MAX: none yet).
    pub noticed_tick: u64,
    /// Its worst modality; what it did: 0 learned a model, 1 + j recalled situation j.
    pub noticed_modality: u32,
    /// See `noticed_modality`.
    pub noticed_response: u32,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

const _: () = assert!(std::mem::size_of::<Heartbeat>() == 8 + 6 * 8 + 8 + 8 + 32 + 8);
const _: () = assert!(std::mem::size_of::<Control>() == 8 + 24 + 8);
const _: () = assert!(
    std::mem::size_of::<AicStatus>()
        == 8 + 16 + 16 + 24 + 8 + 8 + 32 + 16 + 4 * 8 * crate::limits::M_MAX + 4 * 8 + 32
);

impl Default for AicStatus {
    fn default() -> Self {
        AicStatus {
            tick: 0,
            stage: 0,
            increment: 0,
            stage_count: 0,
            models: 0,
            goal: [0.0; 2],
            pose: [0.0; 3],
            awaiting_model: 0,
            world_model_crc: 0,
            command_digest: 0,
            rejected_feedback: 0,
            rejected_odometry: 0,
            stale_feedback: 0,
            stale_odometry: 0,
            resets: 0,
            leaning: 0,
            m: 0,
            on_site_models: 0,
            prediction_error: [0.0; crate::limits::M_MAX],
            reference: [0.0; crate::limits::M_MAX],
            estimate: [0.0; crate::limits::M_MAX],
            observation: [0.0; crate::limits::M_MAX],
            gait_norm: 0.0,
            free_energy: 0.0,
            goal_distance: 0.0,
            surprise: 0.0,
            calm_surprise: 0.0,
            noticed_tick: u64::MAX,
            noticed_modality: 0,
            noticed_response: 0,
            publish_ns: 0,
        }
    }
}

/// The learner's view (`gaitctl learner status`), published with its heartbeat and at once on
/// any change.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("aicgait_LearnerStatus_v5")]
pub struct LearnerStatus {
    /// The increment it collects (or last fitted).
    pub increment: u32,
    /// Samples of that increment it holds.
    pub collected: u32,
    /// Records in the journal.
    pub journaled: u64,
    /// Samples held but not journaled yet (the disk refused them).
    pub backlog: u32,
    /// Models in the world model file.
    pub models: u32,
    /// The last fit's duration, µs (0: none yet).
    pub last_fit_us: u64,
    /// Bytes cut off the journal's end when it was opened (a torn or damaged tail).
    pub dropped_bytes: u64,
    /// 1 if the world-model file was refused at start (damaged) and rebuilt from the journal.
    pub world_model_refused: u32,
    /// A [`JournalState`].
    pub journal_state: u32,
    /// The tick of the last sample it took (lockstep flow control: the aic keeps the learner
    /// within 256 samples, so no sample ever falls out of the service's buffer).
    pub last_sample_tick: u64,

    /// When it was sent: ns since the Unix epoch, stamped by the bus (the simulated time in the
    /// harness). A recording's publish time.
    pub publish_ns: u64,
}

/// How the learner's journal writes.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JournalState {
    /// Every sample is journaled.
    Ok = 0,
    /// The disk is full: samples wait in memory and are journaled when space returns.
    NoSpace = 1,
    /// Another write error (see the learner's log).
    Failing = 2,
}

impl JournalState {
    /// The state a frame's number stands for.
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => JournalState::Ok,
            1 => JournalState::NoSpace,
            2 => JournalState::Failing,
            _ => return None,
        })
    }
}

const _: () = assert!(std::mem::size_of::<LearnerStatus>() == 8 * 8);
