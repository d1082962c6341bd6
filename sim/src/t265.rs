//! The T265 pose stream, emulated from the simulator's ground truth in the camera's own axis
//! convention (hal::t265), at the simulator's rate, with the pose faults applied. The pose
//! reader turns it back into body odometry with the same code it runs on the robot.

use crate::faults::Fault;
use crate::world::Sim;
use hal::t265::{CONFIDENCE_FAILED, CONFIDENCE_HIGH, PoseSample};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;

/// The emulated T265: the body's ground truth as the camera would report it, with its noise and the pose faults.
pub struct T265Emulator {
    /// The odometry frame: the camera's position and heading when the emulator started.
    origin: Vector3<f64>,
    heading: Rotation3<f64>,
    rng: ChaCha8Rng,
    delayed: VecDeque<PoseSample>,
}

impl T265Emulator {
    /// Starts the pose stream now: the camera's current pose is the stream's origin.
    pub fn new(sim: &Sim, seed: u64) -> Self {
        let (p, r) = camera_pose(sim);
        let fwd = r * Vector3::x();
        let heading = Rotation3::from_axis_angle(&Vector3::z_axis(), fwd.y.atan2(fwd.x));
        T265Emulator {
            origin: p,
            heading,
            rng: ChaCha8Rng::seed_from_u64(seed),
            delayed: VecDeque::new(),
        }
    }

    /// The sample of this tick, as the camera reports it.
    pub fn sample(&mut self, sim: &Sim) -> PoseSample {
        let (p, r) = camera_pose(sim);
        let rb = &sim.bodies()[sim.body_handle()];
        let cam = rapier3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32);
        let v = rb.velocity_at_point(cam);
        let w = rb.angvel();
        let inv = self.heading.inverse();
        let mut velocity = inv * Vector3::new(v.x as f64, v.y as f64, v.z as f64);
        let mut omega = inv * Vector3::new(w.x as f64, w.y as f64, w.z as f64);
        let time = sim.time();
        let mut confidence = CONFIDENCE_HIGH;
        let mut latency = 0;
        let a = hal::t265::body_to_camera();
        for fault in sim.faults().active(time) {
            match *fault {
                Fault::PoseNoise {
                    velocity: sv,
                    angular_velocity: sw,
                } => {
                    let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
                    velocity += Vector3::new(n(), n(), n()) * sv;
                    omega += Vector3::new(n(), n(), n()) * sw;
                }
                Fault::PoseBias {
                    velocity: bv,
                    angular_velocity: bw,
                } => {
                    // Given in camera axes, as the camera would err.
                    velocity += a.transpose() * Vector3::from(bv);
                    omega += a.transpose() * Vector3::from(bw);
                }
                Fault::PoseDropout => confidence = CONFIDENCE_FAILED,
                Fault::PoseLatency { ticks } => latency = latency.max(ticks),
                _ => {}
            }
        }
        let sample = hal::t265::sample_from_odometry_frame(
            &(inv * r),
            inv * (p - self.origin),
            velocity,
            omega,
            confidence,
        );
        self.delayed.push_back(sample);
        while self.delayed.len() > latency + 1 {
            self.delayed.pop_front();
        }
        let mut out = *self.delayed.front().expect("just pushed");
        if confidence == CONFIDENCE_FAILED {
            out.tracker_confidence = CONFIDENCE_FAILED;
        }
        out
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
