//! The T265 pose stream, emulated from the simulator's ground truth in the camera's own axis
//! convention (hal::t265), at the simulator's rate. The pose reader turns it back into body
//! odometry with the same code it runs on the robot, and applies the pose faults there, as it
//! would to a real camera's stream.

use crate::world::Sim;
use hal::t265::{CONFIDENCE_HIGH, PoseSample};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// The emulated T265: the body's ground truth as the camera would report it.
pub struct T265Emulator {
    /// The odometry frame: the camera's position and heading when the emulator started.
    origin: Vector3<f64>,
    heading: Rotation3<f64>,
}

impl T265Emulator {
    /// Starts the pose stream now: the camera's current pose is the stream's origin.
    pub fn new(sim: &Sim) -> Self {
        let (p, r) = camera_pose(sim);
        let fwd = r * Vector3::x();
        let heading = Rotation3::from_axis_angle(&Vector3::z_axis(), fwd.y.atan2(fwd.x));
        T265Emulator { origin: p, heading }
    }

    /// The sample of this tick, as the camera reports it.
    pub fn sample(&mut self, sim: &Sim) -> PoseSample {
        let (p, r) = camera_pose(sim);
        let rb = &sim.bodies()[sim.body_handle()];
        let cam = rapier3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32);
        let v = rb.velocity_at_point(cam);
        let w = rb.angvel();
        let inv = self.heading.inverse();
        let velocity = inv * Vector3::new(v.x as f64, v.y as f64, v.z as f64);
        let omega = inv * Vector3::new(w.x as f64, w.y as f64, w.z as f64);
        hal::t265::sample_from_odometry_frame(
            &(inv * r),
            inv * (p - self.origin),
            velocity,
            omega,
            CONFIDENCE_HIGH,
        )
    }
}

/// World position and orientation (body to world) of the camera.
fn camera_pose(sim: &Sim) -> (Vector3<f64>, Rotation3<f64>) {
    let s = sim.body_state();
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        s.rotation[3],
        s.rotation[0],
        s.rotation[1],
        s.rotation[2],
    ));
    let r = q.to_rotation_matrix();
    let p = Vector3::from(s.position) + r * Vector3::from(sim.robot().t265.mount);
    (p, r)
}
