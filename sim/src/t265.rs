//! The T265 pose stream, emulated from the simulator's ground truth in the camera's own axis
//! convention (hal::t265), at the simulator's rate, the same for every engine. The pose reader turns it back into body
//! odometry with the same code it runs on the robot, and applies the pose faults there, as it
//! would to a real camera's stream.

use crate::sensing::{CameraModel, Sensing};
use crate::world::Sim;
use glam::{DMat3, DQuat, DVec3};
use hal::t265::{CONFIDENCE_HIGH, PoseSample};

/// The emulated T265: the body's ground truth as the camera would report it.
pub struct T265Emulator {
    /// The odometry frame: the camera's position and heading when the emulator started.
    origin: DVec3,
    /// Body to odometry frame at start: a rotation about z.
    heading: DMat3,
    /// With `robot` sensing: the camera's latency, noise and drift.
    model: Option<CameraModel>,
}

impl T265Emulator {
    /// Starts the pose stream now: the camera's current pose is the stream's origin.
    pub fn new(sim: &Sim) -> Self {
        let (p, r) = camera_pose(sim);
        let fwd = r * DVec3::X;
        let heading = DMat3::from_rotation_z(fwd.y.atan2(fwd.x));
        let model = match sim.sensing() {
            (Sensing::Robot, seed) => Some(CameraModel::new(seed)),
            (Sensing::Ideal, _) => None,
        };
        T265Emulator {
            origin: p,
            heading,
            model,
        }
    }

    /// The sample of this tick, as the camera reports it.
    pub fn sample(&mut self, sim: &Sim) -> PoseSample {
        let (p, r) = camera_pose(sim);
        let v = DVec3::from_array(sim.point_velocity(p.to_array()));
        let w = DVec3::from_array(sim.body_state().angvel);
        let inv = self.heading.transpose();
        let velocity = inv * v;
        let omega = inv * w;
        let truth = hal::t265::sample_from_odometry_frame(
            inv * r,
            inv * (p - self.origin),
            velocity,
            omega,
            CONFIDENCE_HIGH,
        );
        match &mut self.model {
            Some(m) => m.sample(truth, crate::DT),
            None => truth,
        }
    }
}

/// World position and orientation (body to world) of the camera.
fn camera_pose(sim: &Sim) -> (DVec3, DMat3) {
    let s = sim.body_state();
    let [x, y, z, w] = s.rotation;
    let r = DMat3::from_quat(DQuat::from_xyzw(x, y, z, w).normalize());
    let p = DVec3::from_array(s.position) + r * DVec3::from_array(sim.robot().t265.mount);
    (p, r)
}
