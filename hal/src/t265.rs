//! The Intel RealSense T265 pose stream in its own conventions, and the pose reader's conversion
//! to body-frame odometry.
//!
//! T265 frames are right-handed with +X right, +Y up, +Z back (out of the lens). Its reference
//! ("world") frame is the camera frame at start, Y aligned with gravity; translation, velocity and
//! angular velocity are given in that frame, rotation maps camera axes to it. The body frame is x
//! forward, y left, z up; the odometry frame is z up, x along the heading at start.

use glam::{DMat3, DQuat, DVec3};

/// Tracker confidence as the T265 reports it.
pub const CONFIDENCE_FAILED: u8 = 0;
/// Tracker confidence when tracking is good.
pub const CONFIDENCE_HIGH: u8 = 3;

/// One sample of the pose stream.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSample {
    /// Position in the T265's world frame, m.
    pub translation: [f64; 3],
    /// Quaternion (x, y, z, w).
    pub rotation: [f64; 4],
    /// Velocity in the T265's world frame, m/s.
    pub velocity: [f64; 3],
    /// Angular velocity in the T265's world frame, rad/s.
    pub angular_velocity: [f64; 3],
    /// 0 failed, 1 low, 2 medium, 3 high.
    pub tracker_confidence: u8,
}

/// What the pose reader publishes: the body origin's motion in the body frame and its pose in
/// the odometry frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct BodyOdometry {
    /// Velocity along body x (forward), y (left), z (up), m/s.
    pub head: f64,
    /// Velocity along body y (left), m/s.
    pub side: f64,
    /// Velocity along body z (up), m/s.
    pub up: f64,
    /// Angular velocity about body x, y, z, rad/s.
    pub roll_rate: f64,
    /// Angular velocity about body y, rad/s.
    pub pitch_rate: f64,
    /// Angular velocity about body z, rad/s.
    pub yaw_rate: f64,
    /// Position (m) and heading (rad) in the odometry frame.
    pub x: f64,
    /// Position y in the odometry frame, m.
    pub y: f64,
    /// Height in the odometry frame, m.
    pub z: f64,
    /// Heading in the odometry frame, rad.
    pub heading: f64,
    /// Tracker confidence, 0 (failed) to 3 (high).
    pub confidence: u8,
}

/// Body axes to camera axes: camera x (right) = −body y, camera y (up) = body z, camera z (back)
/// = −body x. A proper rotation; its transpose maps back.
pub fn body_to_camera() -> DMat3 {
    // Columns: body x, y and z in camera axes.
    DMat3::from_cols(DVec3::NEG_Z, DVec3::NEG_X, DVec3::Y)
}

/// The pose reader's conversion. `mount` is the camera position in the body frame.
pub fn to_body(s: &PoseSample, mount: [f64; 3]) -> BodyOdometry {
    let a = body_to_camera();
    let [x, y, z, w] = s.rotation;
    let q = DQuat::from_xyzw(x, y, z, w).normalize();
    // Body orientation in the odometry frame: R = Aᵀ R_t A.
    let r = a.transpose() * DMat3::from_quat(q) * a;
    let rt = r.transpose();
    let omega_body = rt * (a.transpose() * DVec3::from_array(s.angular_velocity));
    let v_cam_body = rt * (a.transpose() * DVec3::from_array(s.velocity));
    let r_mount = DVec3::from_array(mount);
    // The camera moves with the body: v_cam = v_origin + ω × r_mount.
    let v_body = v_cam_body - omega_body.cross(r_mount);
    let p_cam = a.transpose() * DVec3::from_array(s.translation);
    let p = p_cam - r * r_mount;
    BodyOdometry {
        head: v_body.x,
        side: v_body.y,
        up: v_body.z,
        roll_rate: omega_body.x,
        pitch_rate: omega_body.y,
        yaw_rate: omega_body.z,
        x: p.x,
        y: p.y,
        z: p.z,
        heading: r.x_axis.y.atan2(r.x_axis.x),
        confidence: s.tracker_confidence,
    }
}

/// The camera's motion as the T265 reports it, from the camera's pose and velocities in the
/// odometry frame (the emulator's side): rotation R (body to odometry), camera position p,
/// camera velocity v and angular velocity ω, all odometry-frame.
pub fn sample_from_odometry_frame(
    rotation: DMat3,
    camera_position: DVec3,
    camera_velocity: DVec3,
    angular_velocity: DVec3,
    tracker_confidence: u8,
) -> PoseSample {
    let a = body_to_camera();
    let q = DQuat::from_mat3(&(a * rotation * a.transpose()));
    PoseSample {
        translation: (a * camera_position).to_array(),
        rotation: q.to_array(),
        velocity: (a * camera_velocity).to_array(),
        angular_velocity: (a * angular_velocity).to_array(),
        tracker_confidence,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_follow_the_t265_convention() {
        // Body forward is camera −z, body left is camera −x, body up is camera +y.
        let a = body_to_camera();
        assert_eq!(a * DVec3::X, DVec3::NEG_Z);
        assert_eq!(a * DVec3::Y, DVec3::NEG_X);
        assert_eq!(a * DVec3::Z, DVec3::Y);
        assert_eq!(a.determinant(), 1.0, "a proper rotation");
    }

    #[test]
    fn a_turning_robot_reads_back_its_own_motion() {
        // Heading 30°, moving 0.1 m/s forward and 0.02 m/s left while yawing at 0.5 rad/s; the
        // camera is 0.1 m ahead and 0.04 m above the body origin, so it moves faster sideways.
        let heading = 30f64.to_radians();
        let r = DMat3::from_rotation_z(heading);
        let mount = DVec3::new(0.1, 0.0, 0.04);
        let omega = DVec3::new(0.0, 0.0, 0.5);
        let v_origin = r * DVec3::new(0.1, 0.02, 0.0);
        let v_cam = v_origin + omega.cross(r * mount);
        let p_origin = DVec3::new(2.0, -1.0, 0.13);
        let p_cam = p_origin + r * mount;
        let s = sample_from_odometry_frame(r, p_cam, v_cam, omega, CONFIDENCE_HIGH);
        // In camera terms the yaw rate is about +y (up) and forward motion is along −z.
        assert!((s.angular_velocity[1] - 0.5).abs() < 1e-12);
        let o = to_body(&s, mount.to_array());
        for (found, expected) in [
            (o.head, 0.1),
            (o.side, 0.02),
            (o.up, 0.0),
            (o.yaw_rate, 0.5),
            (o.roll_rate, 0.0),
            (o.pitch_rate, 0.0),
            (o.x, 2.0),
            (o.y, -1.0),
            (o.z, 0.13),
            (o.heading, heading),
        ] {
            assert!((found - expected).abs() < 1e-12, "{found} vs {expected}");
        }
    }
}
