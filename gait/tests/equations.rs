//! Each equation against numbers worked out by hand for small sizes (N = 2, M = 2, C = 4 where
//! the function is size-agnostic). The arithmetic is in the comments.

use gait::ForwardModel;
use gait::aic::{self, AicParams, ModelState, Scratch};
use gait::cpg::Cpg;
use gait::embedding::{de_embed, embed};
use gait::preset::Variant;
use nalgebra::DMatrix;

fn close(found: f64, expected: f64) {
    assert!(
        (found - expected).abs() <= 1e-12 * expected.abs().max(1.0),
        "found {found}, expected {expected}"
    );
}

#[test]
fn activations_by_hand() {
    let cpg = Cpg::new(8, 4);
    // k = 0: p = 1, φ = 2π/8 = μ_0 exactly. Squared distances to μ_0..μ_3: 0, 2, 4, 2.
    let ph = cpg.phase(0);
    assert_eq!((ph.p, ph.segment, ph.period), (1, 0, 0));
    let mut a = [0.0; 4];
    cpg.activations(&ph, &mut a);
    let e2 = (-2.0f64).exp();
    let z = (1.0 + e2).powi(2); // 1 + 2e⁻² + e⁻⁴
    close(a[0], 1.0 / z);
    close(a[1], e2 / z);
    close(a[2], e2 * e2 / z);
    close(a[3], e2 / z);
    // k = 7: p = 0, φ = 0, halfway between μ_3 and μ_0: distances² 2 − √2 (twice), 2 + √2 (twice).
    let ph = cpg.phase(7);
    assert_eq!((ph.p, ph.segment, ph.period), (0, 0, 1));
    cpg.activations(&ph, &mut a);
    let r = (-2.0 * 2f64.sqrt()).exp(); // e^{-(2+√2)} / e^{-(2-√2)}
    close(a[0], 1.0 / (2.0 * (1.0 + r)));
    close(a[3], 1.0 / (2.0 * (1.0 + r)));
    close(a[1], r / (2.0 * (1.0 + r)));
    close(a[2], r / (2.0 * (1.0 + r)));
}

#[test]
fn embedding_step_by_hand() {
    // M = 2, C = 4, g·Δt = 0.01, a = (0.5, 0.25, 0.25, 0), γ = (1, −2).
    let a = [0.5, 0.25, 0.25, 0.0];
    let mut y = vec![0.0; 8];
    embed(&mut y, &[1.0, -2.0], &a, 0.01);
    let first = [0.005, 0.0025, 0.0025, 0.0, -0.01, -0.005, -0.005, 0.0];
    for (f, e) in y.iter().zip(first) {
        close(*f, e);
    }
    // Second step toward γ = (0, 0): y ← y − 0.01·a·y, e.g. 0.005·(1 − 0.005) = 0.004975.
    embed(&mut y, &[0.0, 0.0], &a, 0.01);
    close(y[0], 0.004975);
    close(y[1], 0.0025 * (1.0 - 0.0025));
    close(y[3], 0.0);
    close(y[4], -0.01 * (1.0 - 0.005));
}

/// N = 2, M = 2, C = 4; u' = 0.1 everywhere, b[m,c] = m + c/10; two non-zero weights:
/// w[(m0,c1); (n1,d2)] = 0.5 and w[(m1,c3); (n0,d0)] = −2.
fn sparse_model() -> ForwardModel {
    let mut w = DMatrix::zeros(8, 8);
    w[(1, 4 + 2)] = 0.5;
    w[(4 + 3, 0)] = -2.0;
    let bias = (0..8)
        .map(|i| (i / 4) as f64 + (i % 4) as f64 / 10.0)
        .collect();
    ForwardModel::new((2, 2, 4), vec![0.1; 8], bias, w).unwrap()
}

#[test]
fn forward_model_eq1_by_hand() {
    let f = sparse_model();
    // ū = u' except ū[n1,d2] = 0.3 and ū[n0,d0] = −0.4.
    let mut ubar = vec![0.1; 8];
    ubar[4 + 2] = 0.3;
    ubar[0] = -0.4;
    let (mut dx, mut out) = (vec![0.0; 8], vec![0.0; 8]);
    f.predict(&ubar, &mut dx, &mut out);
    // f[0,1] = 0.1 + 0.5·(0.3 − 0.1) = 0.2;  f[1,3] = 1.3 + (−2)·(−0.4 − 0.1) = 2.3; others = b.
    close(out[1], 0.2);
    close(out[7], 2.3);
    for i in [0, 2, 3, 4, 5, 6] {
        close(out[i], f.bias()[i]);
    }
}

fn params(variant: Variant) -> AicParams {
    AicParams {
        sigma_y: 0.1,
        sigma_u: 100.0,
        sigma_x: 100.0,
        kappa_x: 0.02,
        kappa_u: 0.01,
        variant,
        clip_gait: false,
        trust_radius: None,
        bayes: Default::default(),
        s_ref: vec![0.03, 1.0],
    }
}

#[test]
fn estimate_eq6_by_hand() {
    let f = sparse_model();
    let mut st = ModelState {
        x_star: vec![0.0; 8],
        u: vec![0.1; 8],
    };
    // y = 1 everywhere, ū = u' (so f(ū) = b).
    let y = vec![1.0; 8];
    aic::estimate(
        &params(Variant::Paper),
        &f,
        &mut st,
        &y,
        &[0.1; 8],
        0,
        &mut Scratch::new(8, 8),
    );
    // Δx*[m,c] = 0.02·[(1 − 0)/0.1 + (b − 0)/100 − (0 − b)/100] = 0.02·(10 + 0.02·b).
    for (i, x) in st.x_star.iter().enumerate() {
        close(*x, 0.02 * (10.0 + 0.02 * f.bias()[i]));
    }
    // From x* = 0.5 at (m0,c1) where b = 0.1, y = 1: 0.5 + 0.02·(5 + (0.1 − 0.5)/100 − 0.4/100).
    st.x_star = vec![0.5; 8];
    aic::estimate(
        &params(Variant::Paper),
        &f,
        &mut st,
        &y,
        &[0.1; 8],
        0,
        &mut Scratch::new(8, 8),
    );
    close(st.x_star[1], 0.5 + 0.02 * (5.0 - 0.004 - 0.004));
    // Modality 0 absent (its reading stale): no sensory term, the prior and prediction only.
    st.x_star = vec![0.5; 8];
    aic::estimate(
        &params(Variant::Paper),
        &f,
        &mut st,
        &y,
        &[0.1; 8],
        0b01,
        &mut Scratch::new(8, 8),
    );
    close(st.x_star[1], 0.5 + 0.02 * (-0.004 - 0.004));
    close(
        st.x_star[5],
        0.5 + 0.02 * (5.0 + (f.bias()[5] - 0.5) / 100.0 - (0.5 - f.bias()[5]) / 100.0),
    );
}

#[test]
fn control_eq7_by_hand() {
    let f = sparse_model();
    // y_ref = (0.03, 0); x*[m0,·] = (0, 0.01, 0.02, 0.03), x*[m1,·] = (0, 0, 0, 0.5); s_ref = (0.03, 1).
    let x_star = vec![0.0, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0, 0.5];
    let y_ref = [0.03, 0.0];
    let mut st = ModelState {
        x_star: x_star.clone(),
        u: vec![0.0; 8],
    };
    aic::control(
        &params(Variant::Paper),
        &f,
        &mut st,
        &y_ref,
        &mut Scratch::new(8, 8),
    );
    // paper: e[0,1] = (0.03 − 0.01)/0.03 = 2/3; e[1,3] = (0 − 0.5)/1 = −0.5.
    // Δu[n1,d2] = 0.01·(2/3)·0.5 = 1/300; Δu[n0,d0] = 0.01·(−0.5)·(−2) = 0.01; others 0.
    close(st.u[6], 1.0 / 300.0);
    close(st.u[0], 0.01);
    for i in [1, 2, 3, 4, 5, 7] {
        close(st.u[i], 0.0);
    }
    // meanref: e_0 = (0.03 − 0.015)/0.03 = 0.5, e_1 = (0 − 0.125)/1 = −0.125.
    // Δu[n1,d2] = 0.01·0.5·0.5 = 0.0025; Δu[n0,d0] = 0.01·(−0.125)·(−2) = 0.0025.
    let mut st = ModelState {
        x_star,
        u: vec![0.0; 8],
    };
    aic::control(
        &params(Variant::Meanref),
        &f,
        &mut st,
        &y_ref,
        &mut Scratch::new(8, 8),
    );
    close(st.u[6], 0.0025);
    close(st.u[0], 0.0025);
    // clip_gait clamps each updated entry into [−1, 1].
    let mut p = params(Variant::Paper);
    p.clip_gait = true;
    p.kappa_u = 1000.0;
    let mut st = ModelState {
        x_star: vec![0.0, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0, 0.5],
        u: vec![0.0; 8],
    };
    aic::control(&p, &f, &mut st, &y_ref, &mut Scratch::new(8, 8));
    assert_eq!((st.u[6], st.u[0]), (1.0, 1.0));
    // trust_radius holds each entry within r of the model's base gait, then the clip.
    p.trust_radius = Some(0.25);
    let mut st = ModelState {
        x_star: vec![0.0, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0, 0.5],
        u: vec![0.0; 8],
    };
    aic::control(&p, &f, &mut st, &y_ref, &mut Scratch::new(8, 8));
    let base = f.base_gait();
    assert_eq!((st.u[6], st.u[0]), (base[6] + 0.25, base[0] + 0.25));
}

#[test]
fn de_embedding_with_clamping_by_hand() {
    let a = [0.5, 0.25, 0.25, 0.0];
    // u[n0,·] = 2 everywhere → Σ a·2 = 2 → clamped to 1; u[n1,·] = (0.4, −0.4, 0, 9) → 0.2 − 0.1 = 0.1;
    // u[n2,·] = −3 → −1.
    let u = [
        2.0, 2.0, 2.0, 2.0, 0.4, -0.4, 0.0, 9.0, -3.0, -3.0, -3.0, -3.0,
    ];
    let mut v = [0.0; 3];
    de_embed(&u, &a, &mut v);
    assert_eq!(v[0], 1.0);
    close(v[1], 0.1);
    assert_eq!(v[2], -1.0);
}

#[test]
fn segment_sequence_over_a_period() {
    // P = 8, C = 4: p = 1..7, 0 gives segments 0,1,1,2,2,3,3,0.
    let cpg = Cpg::new(8, 4);
    let segs: Vec<usize> = (0..8).map(|k| cpg.phase(k).segment).collect();
    assert_eq!(segs, [0, 1, 1, 2, 2, 3, 3, 0]);
    // The paper's sizes, P = 125, C = 4 and C = 6: exactly C changes per period, in order.
    for c in [4usize, 6] {
        let cpg = Cpg::new(125, c);
        let mut changes = Vec::new();
        let mut last = cpg.phase(124).segment; // k = 124: p = 0, a period starts
        for k in 125..125 + 10 * 125 {
            let s = cpg.phase(k).segment;
            if s != last {
                assert_eq!(s, (last + 1) % c, "segments advance in order");
                changes.push(s);
            }
            last = s;
        }
        assert_eq!(changes.len(), 10 * c, "C changes per period");
    }
}
