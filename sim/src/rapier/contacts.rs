//! Foot contact on rapier: where and how hard, from the contact solver's last impulses.

use crate::contacts::FootContact;
use crate::engine::DT;
use rapier3d::prelude::*;

/// The force the ground applied to `foot` during the last step, or None in the air. Normal
/// impulses act along the manifold normal (which points from the pair's first collider to its
/// second); friction is the solver's world-space tangent impulse; both are impulses on the
/// first collider, so they flip when the ground is first. On a heightfield the solver works on
/// clusters of the per-triangle manifolds and writes its impulses back to those only, so they are
/// what is read (on a flat box they are the manifolds themselves).
pub(super) fn foot_contact(
    narrow_phase: &NarrowPhase,
    colliders: &ColliderSet,
    foot: ColliderHandle,
    ground: ColliderHandle,
) -> Option<FootContact> {
    let pair = narrow_phase.contact_pair(foot, ground)?;
    let foot_first = pair.collider1 == foot;
    let foot_pose = *colliders[foot].position();
    let mut force = Vector::ZERO;
    let mut moment_point = Vector::ZERO;
    let mut total_normal = 0.0;
    for m in pair.solver_manifolds() {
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
