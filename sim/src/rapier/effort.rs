//! Joint efforts: the torque each servo actually applied during the last step.
//!
//! rapier writes back no multibody motor impulses, and its force-based motor is a soft
//! velocity constraint: for 30–40 g links it behaves nearly as a velocity servo, so the servo
//! law kp(q* − q) − kd q̇ overstates the torque of a swinging leg about twentyfold
//! (docs/DESIGN.md §4). The torque is reconstructed instead by Newton–Euler on the links the
//! joint moves: what changed their angular momentum about the joint, less what gravity and the
//! foot's contact force contributed. The Daisy's servos measure this quantity with a torque
//! sensor.

use super::RapierWorld;
use crate::engine::DT;
use rapier3d::prelude::*;

/// Linear and angular velocity of one link before a step.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LinkVelocity {
    pub linvel: Vector,
    pub angvel: Vector,
}

impl RapierWorld {
    /// Torque about joint n's axis that the servo applied to the links beyond it, N·m.
    pub(super) fn applied_torque(
        &self,
        n: usize,
        before: &[LinkVelocity],
        contact: Option<crate::contacts::FootContact>,
    ) -> f64 {
        let (p, axis) = self.joint_axis_world(n);
        let gravity = Vector::new(0.0, 0.0, -9.81);
        let leg_end = 3 * (n / 3) + 3;
        let mut required = Vector::ZERO;
        for (k, pre) in before.iter().enumerate().take(leg_end).skip(n) {
            let rb = &self.bodies[self.joints[k].child];
            let mprops = rb.mass_properties();
            let m = rb.mass();
            let com = rb.center_of_mass();
            let (v, w) = (rb.linvel(), rb.angvel());
            let acc = (v - pre.linvel) / DT as Real;
            let alpha = (w - pre.angvel) / DT as Real;
            // World inertia: R diag(I) Rᵀ, R the principal axes in the world.
            let frame = *rb.rotation() * mprops.local_mprops.principal_inertia_local_frame;
            let i_principal = mprops.local_mprops.principal_inertia();
            let inertia_times = |x: Vector| frame * (i_principal * (frame.inverse() * x));
            let d_momentum =
                inertia_times(alpha) + w.cross(inertia_times(w)) + (com - p).cross(acc * m);
            required += d_momentum - (com - p).cross(gravity * m);
        }
        if let Some(c) = contact {
            let point = Vector::new(c.point[0] as Real, c.point[1] as Real, c.point[2] as Real);
            let force = Vector::new(c.force[0] as Real, c.force[1] as Real, c.force[2] as Real);
            required -= (point - p).cross(force);
        }
        required.dot(axis) as f64
    }
}
