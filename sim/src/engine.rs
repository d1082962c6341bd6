//! The physics engines behind [`crate::Sim`]: one interface, [`Physics`], that each engine
//! implements for the same robot file and terrain. Everything an engine does not own (the servo
//! law and the faults that change it, the AX quantization, the tick count, the T265 emulation)
//! lives once in [`crate::Sim`] and [`crate::t265`].

use crate::contacts::FootContact;
use crate::terrain::Terrain;
use hal::robot::RobotFile;
use hal::servo::JointState;
use serde::{Deserialize, Serialize};

/// The controller's tick, s.
pub const DT: f64 = 0.01;

/// Ground truth of the body in the world frame (z up): position of the body's centre,
/// rotation (quaternion x, y, z, w), velocities, and velocities in the body frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyState {
    /// Position of the body's centre, m, world frame.
    pub position: [f64; 3],
    /// Rotation, quaternion (x, y, z, w).
    pub rotation: [f64; 4],
    /// Velocity, m/s, world frame.
    pub linvel: [f64; 3],
    /// Angular velocity, rad/s, world frame.
    pub angvel: [f64; 3],
    /// Velocity in the body frame: forward, left, up (m/s).
    pub body_linvel: [f64; 3],
    /// Angular velocity in the body frame: roll, pitch, yaw rates (rad/s).
    pub body_angvel: [f64; 3],
    /// Heading (rad, counter-clockwise from world x) and tilt from upright (rad).
    pub heading: f64,
    /// Tilt from upright, rad.
    pub tilt: f64,
}

/// Height of the body's centre in the build pose: the feet 2 mm above the highest ground
/// within the robot's reach, coxa and femur straight out, tibia straight down.
pub(crate) fn build_height(robot: &RobotFile, terrain: &Terrain) -> f64 {
    let l = &robot.links;
    let [bx, by, _] = robot.body.size;
    let reach = 0.5 * bx.hypot(by) + l.coxa_length + l.femur_length + l.foot_radius;
    terrain.highest_within(reach) + l.tibia_length + l.foot_radius + 0.002
}

/// Which physics engine steps the simulated robot.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
#[serde(rename_all = "kebab-case")]
pub enum Engine {
    /// rapier3d 0.36: multibody legs, force-based motors (the default; always built).
    #[default]
    Rapier,
    /// MuJoCo 3.17 through `mujoco-rs`: position actuators, soft contacts (cargo feature
    /// `mujoco`, README.md "A second engine: MuJoCo").
    Mujoco,
}

impl Engine {
    /// Every engine, built or not.
    pub const ALL: [Engine; 2] = [Engine::Rapier, Engine::Mujoco];

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Rapier => "rapier",
            Engine::Mujoco => "mujoco",
        }
    }

    /// Whether this build has it.
    pub fn is_built(self) -> bool {
        match self {
            Engine::Rapier => true,
            Engine::Mujoco => cfg!(feature = "mujoco"),
        }
    }

    /// The engines this build has.
    pub fn built() -> impl Iterator<Item = Engine> {
        Self::ALL.into_iter().filter(|e| e.is_built())
    }
}

impl std::fmt::Display for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Engine {
    type Err = EngineError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Engine::ALL
            .into_iter()
            .find(|e| e.name() == s)
            .ok_or_else(|| EngineError::Unknown(s.to_string()))
    }
}

/// Why a simulator could not be built on an engine.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EngineError {
    /// A name that is no engine's.
    #[error("unknown engine `{0}`: expected rapier or mujoco")]
    Unknown(String),
    /// The engine exists but this binary was built without it.
    #[error(
        "this build has no {0} engine: build with `--features mujoco` after \
         `scripts/fetch-mujoco.sh` (README.md, \"A second engine: MuJoCo\")"
    )]
    NotBuilt(Engine),
    /// MuJoCo refused the model generated from the robot file.
    #[error("MuJoCo rejected the model generated from the robot file: {0}")]
    Model(String),
}

/// The servo law in force on one joint for one step, after faults: a PD position servo with
/// a torque limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoLaw {
    /// Target angle, rad.
    pub target: f64,
    /// Stiffness, N·m/rad.
    pub kp: f64,
    /// Damping, N·m·s/rad.
    pub kd: f64,
    /// Torque limit, N·m.
    pub max_torque: f64,
}

/// What an engine does for [`crate::Sim`]: step the robot Δt under the servo laws, and say
/// where it is. Angles, frames and signs are the robot file's (docs/DESIGN.md §4): z up, x
/// forward, joint angles about each joint's axis by the right-hand rule, zero in the build
/// pose (coxa and femur straight out, tibia straight down).
pub(crate) trait Physics: Send {
    /// One step of Δt with joint n held by `laws[n]`; then keeps the terrain under the robot.
    fn step(&mut self, laws: &[ServoLaw]);
    /// Ground truth of the body.
    fn body_state(&self) -> BodyState;
    /// Joint n's angle, rate and the torque its servo applied during the last step.
    fn joint_state(&self, n: usize) -> JointState;
    /// World velocity of a point fixed to the body (m/s), given its world position (m).
    fn point_velocity(&self, point: [f64; 3]) -> [f64; 3];
    /// The ground's force on foot `leg` during the last step, or None in the air.
    fn foot_contact(&self, leg: usize) -> Option<FootContact>;
    /// The centre of foot `leg`'s sphere, world frame (m).
    fn foot_position(&self, leg: usize) -> [f64; 3];
    /// Turns the robot by `turn` rad about the vertical through its body and moves it by
    /// `shift` (m, world x, y); joints and velocities (turned with it) stay.
    fn displace(&mut self, turn: f64, shift: (f64, f64));
    /// A hash of the engine's whole dynamic state: equal hashes, equal states.
    fn state_hash(&self) -> u64;
    /// Joint n's position and axis in the world frame.
    fn joint_axis(&self, n: usize) -> ([f64; 3], [f64; 3]);
    /// Mass (kg) and world centre of mass (m) of the link joint n moves.
    fn link_mass(&self, n: usize) -> (f64, [f64; 3]);
    /// Centre of the terrain patch under the robot (m); None on flat ground.
    fn ground_patch_centre(&self) -> Option<(f64, f64)>;
}

/// FNV-1a over bytes, the engines' state hashes.
pub(crate) struct StateHasher(u64);

impl StateHasher {
    pub(crate) fn new() -> Self {
        StateHasher(0xcbf2_9ce4_8422_2325)
    }

    pub(crate) fn eat(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    pub(crate) fn finish(&self) -> u64 {
        self.0
    }
}
