//! Foot contact with the ground: where and how hard, from the contact solver's last impulses.

use crate::world::{DT, Sim};
use rapier3d::prelude::*;

/// The ground's force on one foot (N, world frame) and where it acts (m, world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootContact {
    /// Where the force acts, m, world frame.
    pub point: [f64; 3],
    /// The force, N, world frame.
    pub force: [f64; 3],
}

impl Sim {
    /// The force the ground applied to foot `leg` during the last step, or None in the air.
    /// Normal impulses act along the manifold normal (which points from the pair's first
    /// collider to its second); friction is the solver's world-space tangent impulse; both are
    /// impulses on the first collider, so they flip when the ground is first.
    pub fn foot_contact(&self, leg: usize) -> Option<FootContact> {
        let foot = self.foot_handle(leg);
        let pair = self
            .narrow_phase()
            .contact_pair(foot, self.ground_handle())?;
        let foot_first = pair.collider1 == foot;
        let foot_pose = *self.colliders()[foot].position();
        let mut force = Vector::ZERO;
        let mut moment_point = Vector::ZERO;
        let mut total_normal = 0.0;
        for m in pair.manifolds() {
            for c in &m.points {
                let on_first = -m.data.normal * c.data.impulse + c.data.warmstart_tangent_world;
                let f = if foot_first { on_first } else { -on_first };
                let local = if foot_first { c.local_p1 } else { c.local_p2 };
                moment_point += foot_pose.transform_point(local) * c.data.impulse;
                total_normal += c.data.impulse;
                force += f;
            }
        }
        if total_normal <= 0.0 {
            return None;
        }
        let point = moment_point / total_normal;
        let force = force / DT as Real;
        Some(FootContact {
            point: [point.x as f64, point.y as f64, point.z as f64],
            force: [force.x as f64, force.y as f64, force.z as f64],
        })
    }
}
