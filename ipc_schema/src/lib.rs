//! What every aicgait process agrees on before any byte crosses shared memory: the schema
//! version, the size limits that fix every frame's layout, and the service names.
//!
//! No logic lives here. Every frame is `#[repr(C)]`, `Copy`, `ZeroCopySend`, with a type name
//! that ends in `_v{SCHEMA_VERSION}` (iceoryx2 refuses to connect ports whose type names differ)
//! and a compile-time size assertion that rules out implicit padding. The limits bound the live
//! sizes: a preset or world model that exceeds them could never be carried by a frame, and is
//! refused when it is loaded.
//!
//! ```
//! use ipc_schema::{limits, SCHEMA_VERSION};
//! // The Daisy's sizes (N = 18 motors, M = 23 sensors, C = 6 segments) fit every frame.
//! assert!(18 <= limits::N_MAX && 23 <= limits::M_MAX && 6 <= limits::C_MAX);
//! assert!(SCHEMA_VERSION >= 1);
//! ```

// The ZeroCopySend derive emits `unsafe impl`; this crate writes no unsafe of its own.
#![warn(missing_docs)]
#![deny(unsafe_code)]

pub mod faults;
pub mod frames;
pub mod sim_frames;
pub mod supervision;
pub mod wire;

/// The stack's processes, in the order their indices appear in frames.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Process {
    /// The tick source (realtime deadlines or lockstep); not the CPG-RBF network, which lives
    /// in the aic's controller.
    Clock = 0,
    /// The servo HAL.
    Hal = 1,
    /// The T265 pose reader.
    Pose = 2,
    /// Active inference and the stage machine.
    Aic = 3,
    /// The bootstrap learner (regression, off the 10 ms path).
    Learner = 4,
    /// The simulated robot (physics and the emulated T265).
    Sim = 5,
    /// The recorder: every frame of the run into MCAP files (`gaitctl up --record`).
    Recorder = 6,
}

impl Process {
    /// Every process, in index order.
    pub const ALL: [Process; 7] = [
        Process::Clock,
        Process::Hal,
        Process::Pose,
        Process::Aic,
        Process::Learner,
        Process::Sim,
        Process::Recorder,
    ];

    /// The name in the CLI, logs, node names and status.
    pub fn name(self) -> &'static str {
        match self {
            Process::Clock => "clock",
            Process::Hal => "hal",
            Process::Pose => "pose",
            Process::Aic => "aic",
            Process::Learner => "learner",
            Process::Sim => "sim",
            Process::Recorder => "recorder",
        }
    }

    /// A process by its name; `cpg`, the clock's name before 0.2, still names the clock.
    pub fn from_name(name: &str) -> Option<Self> {
        if name == "cpg" {
            return Some(Process::Clock);
        }
        Process::ALL.into_iter().find(|p| p.name() == name)
    }

    /// A process by the index frames carry.
    pub fn from_index(i: u32) -> Option<Self> {
        Process::ALL.get(i as usize).copied()
    }
}

/// Bumped whenever a frame's layout or meaning changes; carried in every type name, so a
/// process built against another version fails to connect instead of misreading bytes.
pub const SCHEMA_VERSION: u32 = 5;

/// Upper bounds on the live sizes a frame can carry.
pub mod limits {
    /// Motors (joints) per robot: 6 legs × 3 joints, with room for a 4-joint leg design.
    pub const N_MAX: usize = 24;
    /// Sensor modalities: 5 pose rates + one effort per joint, with room to spare.
    pub const M_MAX: usize = 32;
    /// Phase segments per gait period (the paper uses 4 and 6).
    pub const C_MAX: usize = 8;
    /// Forward models in one world model (the paper bootstraps 3).
    pub const B_MAX: usize = 8;
}

/// Service names, one per frame stream (shared/DESIGN.md §2). A domain prefix keeps parallel
/// stacks apart; these are the names inside it.
pub mod service {
    /// Ticks, clock → aic, HAL.
    pub const TICK: &str = "aicgait/tick";
    /// "Ready for tick k", HAL and pose reader → clock.
    pub const TICK_DONE: &str = "aicgait/tick_done";
    /// Joint state, HAL → aic.
    pub const SERVO_FEEDBACK: &str = "aicgait/servo_feedback";
    /// Body odometry, pose reader → aic.
    pub const ODOMETRY: &str = "aicgait/odometry";
    /// Commands, aic → HAL.
    pub const MOTOR_COMMAND: &str = "aicgait/motor_command";
    /// The aic's status.
    pub const AIC_STATE: &str = "aicgait/aic_state";
    /// The learner's status.
    pub const LEARNER_STATE: &str = "aicgait/learner_state";
    /// Babbling samples, aic → learner.
    pub const PERIOD_SAMPLE: &str = "aicgait/period_sample";
    /// Fitted models, learner → aic.
    pub const WORLD_MODEL: &str = "aicgait/world_model";
    /// Reserved: goals (operators use `CONTROL`).
    pub const GOAL: &str = "aicgait/goal";
    /// The clock's fault table, clock → HAL, pose reader, simulator, tools.
    pub const FAULTS: &str = "aicgait/faults";
    /// Fault requests, tools → clock.
    pub const FAULT_REQUEST: &str = "aicgait/fault_request";
    /// Joint targets, HAL → simulator.
    pub const JOINT_TARGETS: &str = "aicgait/sim/joint_targets";
    /// Joint state, simulator → HAL.
    pub const SIM_JOINTS: &str = "aicgait/sim/joints";
    /// Camera samples, simulator → pose reader.
    pub const CAMERA: &str = "aicgait/sim/camera";
    /// Every process's heartbeat.
    pub const HEARTBEAT: &str = "aicgait/heartbeat";
    /// Operators' commands, tools → HAL, aic.
    pub const CONTROL: &str = "aicgait/control";
    /// Event service `aicgait/wake/<process>`: everything sent to a process also wakes it.
    pub const WAKE_PREFIX: &str = "aicgait/wake/";
}

#[cfg(test)]
#[allow(unsafe_code)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

    fn name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: reading the type name has no preconditions here; the trait marks it unsafe
        // because a wrong name would let iceoryx2 connect incompatible types.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    #[test]
    fn every_frame_names_the_schema_version() {
        let suffix = format!("_v{SCHEMA_VERSION}");
        let names = [
            name::<frames::Tick>(),
            name::<frames::TickDone>(),
            name::<frames::ServoFeedback>(),
            name::<frames::Odometry>(),
            name::<frames::MotorCommand>(),
            name::<frames::PeriodSample>(),
            name::<frames::ModelFrame>(),
            name::<sim_frames::JointTargets>(),
            name::<sim_frames::SimJoints>(),
            name::<sim_frames::CameraSample>(),
            name::<supervision::Heartbeat>(),
            name::<supervision::Control>(),
            name::<supervision::AicStatus>(),
            name::<supervision::LearnerStatus>(),
            name::<faults::FaultTable>(),
            name::<faults::FaultRequest>(),
            name::<faults::FaultEntry>(),
        ];
        for n in names {
            assert!(n.starts_with("aicgait_") && n.ends_with(&suffix), "{n}");
        }
    }

    #[test]
    fn process_names_round_trip() {
        for p in Process::ALL {
            assert_eq!(Process::from_name(p.name()), Some(p));
            assert_eq!(Process::from_index(p as u32), Some(p));
        }
    }
}
