//! The hand-tuned open-loop tripod: the baseline every learned gait is compared with. It uses
//! the controller's own command space (normalised, clamped to [−1, 1]), so it shows what that
//! space can do; it is never used as a fallback for the controller.

use std::f64::consts::{PI, TAU};

/// Period of the gait (s), the paper's T.
pub const PERIOD: f64 = 1.25;

/// The command v (18 entries) at time t: legs L1, R2, L3 swing while R1, L2, R3 push, then the
/// other way round. Each coxa sweeps ±1 (×0.32 rad), each femur lifts the swinging leg up to 1
/// (×0.25 rad); coxa signs are mirrored left to right so every stance foot pushes backward.
pub fn command(t: f64, v: &mut [f64]) {
    command_scaled(t, 1.0, 1.0, v);
}

/// The tripod with its coxa sweep and femur lift scaled (1, 1: [`command`]). Shows how much
/// step a terrain needs: on the default rough ground half the lift no longer walks.
pub fn command_scaled(t: f64, sweep: f64, lift: f64, v: &mut [f64]) {
    for leg in 0..6 {
        let group = if matches!(leg, 0 | 2 | 4) { 0.0 } else { PI };
        let phi = TAU * t / PERIOD + group;
        let side = if leg < 3 { 1.0 } else { -1.0 };
        v[3 * leg] = sweep * side * phi.cos();
        v[3 * leg + 1] = lift * phi.sin().max(0.0);
        v[3 * leg + 2] = 0.0;
    }
}
