//! Navigation references (eqs. 8–14): from the pose and the goal, the velocity reference y_ref
//! the AIC tracks.

use crate::sensors::{HEAD, SIDE, YAW};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// Planar pose in the world frame: position (m) and heading α (rad, counter-clockwise from x).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose2 {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// α, rad.
    pub heading: f64,
}

/// A velocity reference set by hand (teleoperation): heading, side (m/s) and yaw (rad/s).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Drive {
    /// Heading velocity, m/s.
    pub head: f64,
    /// Side velocity, m/s.
    pub side: f64,
    /// Yaw rate, rad/s.
    pub yaw: f64,
}

/// How the reference is made from the goal and the pose.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// Turn toward the goal while going forward (eqs. 8–12).
    Turngo,
    /// Forward and sideways at once, no turning (eqs. 13–14).
    Anygo,
    /// The operator's [`Drive`], as given.
    Manual(Drive),
}

/// Bounds of the references and the goal tolerance (from the preset's H).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// b_planar, m/s.
    pub planar: f64,
    /// b_turn, rad/s.
    pub turn: f64,
    /// Distance to the goal within which the robot stands, m.
    pub goal_tolerance: f64,
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// Writes y_ref (every modality, M entries) for the strategy; returns true when the goal is
/// within tolerance, where every reference is 0. `Manual` ignores pose and goal.
pub fn reference(
    strategy: Strategy,
    pose: Pose2,
    goal: (f64, f64),
    bounds: Bounds,
    y_ref: &mut [f64],
) -> bool {
    y_ref.fill(0.0);
    if let Strategy::Manual(d) = strategy {
        y_ref[HEAD] = d.head;
        y_ref[SIDE] = d.side;
        y_ref[YAW] = d.yaw;
        return false;
    }
    let (dx, dy) = (goal.0 - pose.x, goal.1 - pose.y);
    let dist = dx.hypot(dy);
    if dist <= bounds.goal_tolerance {
        return true;
    }
    let alpha_delta = wrap_angle(dy.atan2(dx) - pose.heading);
    match strategy {
        Strategy::Turngo => {
            y_ref[HEAD] = (dist * alpha_delta.cos()).clamp(0.0, bounds.planar);
            y_ref[YAW] = alpha_delta.clamp(-bounds.turn, bounds.turn);
        }
        Strategy::Anygo => {
            let h = (dist * alpha_delta.cos()).max(0.0);
            let s = dist * alpha_delta.sin();
            let norm = h.hypot(s);
            let scale = if norm > bounds.planar {
                bounds.planar / norm
            } else {
                1.0
            };
            y_ref[HEAD] = h * scale;
            y_ref[SIDE] = s * scale;
        }
        Strategy::Manual(_) => unreachable!("handled above"),
    }
    false
}
