//! Small presets for doc examples and tests (not part of the API).

use crate::preset::{Bootstrap, Hyper, Preset, Sizes, Variant};

/// N = 2, M = 6 (5 pose modalities + 1 effort), C = 4, P = 8 ticks: small enough to check
/// by hand.
pub fn small_preset() -> Preset {
    Preset {
        name: "small".into(),
        description: "test preset".into(),
        variant: Variant::Paper,
        clip_gait: false,
        control_modalities: Default::default(),
        ensemble_window: None,
        sizes: Sizes { n: 2, m: 6 },
        hyper: Hyper {
            c: 4,
            t: 0.08,
            dt: 0.01,
            sigma_y: 0.1,
            sigma_u: 100.0,
            sigma_x: 100.0,
            kappa_x: 0.02,
            kappa_u: 0.01,
            s_ref_head: 0.03,
            s_ref_side: 0.03,
            s_ref_yaw: 0.03,
            s_ref_other: 1.0,
            y_bound_planar: 0.03,
            y_bound_turn: 0.12,
            embedding_gain: 1.0,
            goal_tolerance: 0.3,
        },
        bootstrap: Bootstrap {
            increments: 2,
            babble_periods: 3,
            track_periods: 2,
            babble_sigma: 0.2,
            ridge: 1e-3,
        },
    }
}
