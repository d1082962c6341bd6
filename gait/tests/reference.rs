//! Navigation references (eqs. 8–14) by hand: H_sim bounds b_planar = 0.03 m/s, b_turn = 0.12 rad/s.

use gait::reference::{Bounds, Drive, Pose2, Strategy, reference, wrap_angle};
use gait::sensors::{HEAD, SIDE, YAW};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

const B: Bounds = Bounds {
    planar: 0.03,
    turn: 0.12,
    goal_tolerance: 0.3,
};

fn refs(strategy: Strategy, pose: Pose2, goal: (f64, f64)) -> (Vec<f64>, bool) {
    let mut y = vec![9.0; 23];
    let arrived = reference(strategy, pose, goal, B, &mut y);
    (y, arrived)
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() < 1e-12, "{a} vs {b}");
}

#[test]
fn turngo_goes_forward_and_turns_the_short_way() {
    // Goal 20 m straight ahead: full speed, no turn; every other modality 0.
    let (y, arrived) = refs(Strategy::Turngo, Pose2::default(), (20.0, 0.0));
    assert!(!arrived);
    close(y[HEAD], 0.03);
    close(y[YAW], 0.0);
    assert!(y.iter().enumerate().all(|(m, &v)| m == HEAD || v == 0.0));
    // Goal 0.2 m ahead at 0.1 m to the left, from 0.25 m: within tolerance → all zero.
    let (y, arrived) = refs(Strategy::Turngo, Pose2::default(), (0.2, 0.1));
    assert!(arrived && y.iter().all(|&v| v == 0.0));
    // Goal 1 m away at 45° left: head = ‖Δ‖cos(π/4) = 0.707 → clamped 0.03; yaw = π/4 → 0.12.
    let (y, _) = refs(
        Strategy::Turngo,
        Pose2::default(),
        (FRAC_PI_4.cos(), FRAC_PI_4.sin()),
    );
    close(y[HEAD], 0.03);
    close(y[YAW], 0.12);
    // Goal 0.4 m to the right at the robot's side (α_Δ = −π/2): head = 0.4·cos(−π/2) ≈ 0, yaw = −0.12.
    let (y, _) = refs(Strategy::Turngo, Pose2::default(), (0.0, -0.4));
    assert!(y[HEAD].abs() < 1e-12);
    close(y[YAW], -0.12);
    // Goal behind: head clamped at 0 (never backward), turn.
    let (y, _) = refs(Strategy::Turngo, Pose2::default(), (-5.0, 0.1));
    assert_eq!(y[HEAD], 0.0);
    close(y[YAW], 0.12);
    // Heading 170°, goal at bearing −170°: α_Δ wraps to +20° (the short way, left), not −340°.
    let pose = Pose2 {
        x: 0.0,
        y: 0.0,
        heading: 170f64.to_radians(),
    };
    let g = (
        -10.0 * 10f64.to_radians().cos(),
        -10.0 * 10f64.to_radians().sin(),
    );
    let (y, _) = refs(Strategy::Turngo, pose, g);
    close(y[YAW], 0.12);
    // Small turn: α_Δ = 0.05 rad (within the bound) passes through; head = 0.5·cos(0.05) → clamped 0.03.
    let pose = Pose2 {
        x: 1.0,
        y: 2.0,
        heading: 0.0,
    };
    let (y, _) = refs(
        Strategy::Turngo,
        pose,
        (1.0 + 0.5 * 0.05f64.cos(), 2.0 + 0.5 * 0.05f64.sin()),
    );
    close(y[YAW], 0.05);
    close(y[HEAD], 0.03);
}

#[test]
fn anygo_moves_diagonally_within_the_planar_bound() {
    // Goal at 30° left: (h, s) = ‖Δ‖(cos, sin) scaled to norm 0.03, no yaw.
    let a = 30f64.to_radians();
    let (y, _) = refs(
        Strategy::Anygo,
        Pose2::default(),
        (10.0 * a.cos(), 10.0 * a.sin()),
    );
    close(y[HEAD], 0.03 * a.cos());
    close(y[SIDE], 0.03 * a.sin());
    assert_eq!(y[YAW], 0.0);
    // Straight to the left, 0.31 m away: side only, at the bound.
    let (y, _) = refs(
        Strategy::Anygo,
        Pose2 {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        },
        (0.0, 0.31),
    );
    close(y[SIDE], 0.03);
    // Goal behind and to the right: heading part clamped at 0, side only.
    let (y, _) = refs(Strategy::Anygo, Pose2::default(), (-3.0, -3.0));
    assert_eq!(y[HEAD], 0.0);
    close(y[SIDE], -0.03);
}

#[test]
fn manual_passes_the_operators_drive() {
    let d = Drive {
        head: 0.02,
        side: -0.01,
        yaw: 0.3,
    };
    let (y, arrived) = refs(Strategy::Manual(d), Pose2::default(), (0.0, 0.0));
    assert!(!arrived, "manual ignores the goal");
    assert_eq!((y[HEAD], y[SIDE], y[YAW]), (0.02, -0.01, 0.3));
}

#[test]
fn angles_wrap_into_minus_pi_pi() {
    close(wrap_angle(3.0 * PI), PI);
    close(wrap_angle(-PI), PI);
    close(wrap_angle(-3.0 * FRAC_PI_2), FRAC_PI_2);
    close(wrap_angle(0.25), 0.25);
}
