//! Properties that must hold for any sizes and values.

use gait::aic::{self, AicParams, ModelState, Scratch};
use gait::cpg::Cpg;
use gait::preset::Variant;
use gait::regression::{Dataset, fit};
use gait::testing::small_preset;
use gait::{Ablation, Controller, ForwardModel, Start};
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

fn normals(rng: &mut ChaCha8Rng, count: usize, scale: f64) -> Vec<f64> {
    (0..count)
        .map(|_| scale * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng))
        .collect()
}

fn random_model(
    rng: &mut ChaCha8Rng,
    (n, m, c): (usize, usize, usize),
    scale: f64,
) -> ForwardModel {
    let w = normals(rng, m * c * n * c, scale);
    ForwardModel::new(
        (n, m, c),
        normals(rng, n * c, 0.1),
        normals(rng, m * c, 0.1),
        DMatrix::from_vec(m * c, n * c, w),
    )
    .unwrap()
}

/// J(Δu) = Σ_{m,d} (y_ref[m] − x*[m,d] − Σ_{n,c} w[m,d;n,c] Δu[n,c])² / (2 s_ref[m]) (`paper`), or
/// with the period mean over d (`meanref`): Σ_m C·(y_ref[m] − mean_d(x* + wΔu)[m,d])² / (2 s_ref[m]).
fn cost(
    f: &ForwardModel,
    x: &[f64],
    y_ref: &[f64],
    s_ref: &[f64],
    du: &[f64],
    variant: Variant,
) -> f64 {
    let (n, m, c) = f.sizes();
    let pred = |mm: usize, d: usize| {
        x[mm * c + d]
            + (0..n * c)
                .map(|j| f.weights()[(mm * c + d, j)] * du[j])
                .sum::<f64>()
    };
    (0..m)
        .map(|mm| match variant {
            Variant::Paper => {
                (0..c)
                    .map(|d| (y_ref[mm] - pred(mm, d)).powi(2))
                    .sum::<f64>()
                    / (2.0 * s_ref[mm])
            }
            Variant::Meanref => {
                let mean = (0..c).map(|d| pred(mm, d)).sum::<f64>() / c as f64;
                c as f64 * (y_ref[mm] - mean).powi(2) / (2.0 * s_ref[mm])
            }
        })
        .sum()
}

proptest! {
    #[test]
    fn activations_are_positive_and_sum_to_one(c in 2usize..9, extra in 0u32..300, k in 0u64..100_000) {
        let cpg = Cpg::new(c as u32 + extra, c);
        let mut a = vec![0.0; c];
        let phase = cpg.phase(k);
        cpg.activations(&phase, &mut a);
        prop_assert!(a.iter().all(|&x| x > 0.0));
        prop_assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // The argmax is the segment that holds φ (ties at a boundary go to the later segment).
        let best = a.iter().cloned().fold(f64::MIN, f64::max);
        prop_assert!(a[phase.segment] >= best - 1e-12);
    }

    #[test]
    fn eq7_is_minus_kappa_times_the_gradient_of_j(seed in 0u64..1000, meanref in any::<bool>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sizes = (2, 3, 4);
        let f = random_model(&mut rng, sizes, 0.5);
        let x = normals(&mut rng, 12, 0.1);
        let y_ref = normals(&mut rng, 3, 0.05);
        let variant = if meanref { Variant::Meanref } else { Variant::Paper };
        let p = AicParams {
            sigma_y: 0.1, sigma_u: 100.0, sigma_x: 100.0, kappa_x: 0.02, kappa_u: 0.01,
            variant, clip_gait: false, trust_radius: None, bayes: Default::default(), s_ref: vec![0.03, 0.5, 1.0],
        };
        let mut st = ModelState { x_star: x.clone(), u: vec![0.0; 8] };
        aic::control(&p, &f, &mut st, &y_ref, &mut Scratch::new(8, 12));
        let h = 1e-6;
        for j in 0..8 {
            let mut plus = vec![0.0; 8];
            let mut minus = vec![0.0; 8];
            plus[j] = h;
            minus[j] = -h;
            let grad = (cost(&f, &x, &y_ref, &p.s_ref, &plus, variant) - cost(&f, &x, &y_ref, &p.s_ref, &minus, variant)) / (2.0 * h);
            let expected = -p.kappa_u * grad;
            prop_assert!((st.u[j] - expected).abs() <= 1e-6 * expected.abs().max(1e-3), "Δu[{j}] = {}, −κ∇J = {expected}", st.u[j]);
        }
    }

    #[test]
    fn regression_recovers_known_weights_without_ridge(seed in 0u64..200) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sizes = (3, 2, 4);
        let truth = random_model(&mut rng, sizes, 1.0);
        let mut data = Dataset::new(12, 8);
        let (mut dx, mut y) = (vec![0.0; 12], vec![0.0; 8]);
        for _ in 0..40 {
            let ubar: Vec<f64> = truth.base_gait().iter().zip(normals(&mut rng, 12, 0.05)).map(|(b, e)| b + e).collect();
            truth.predict(&ubar, &mut dx, &mut y);
            data.push(&ubar, &y);
        }
        let fitted = fit(sizes, truth.base_gait(), &data, 0.0).unwrap();
        for (a, b) in fitted.weights().iter().zip(truth.weights().iter()) {
            prop_assert!((a - b).abs() < 1e-6, "weight {a} vs {b}");
        }
        for (a, b) in fitted.bias().iter().zip(truth.bias()) {
            prop_assert!((a - b).abs() < 1e-6);
        }
        // Noiseless data, the true model recovered: the period-mean R² is 1 for every modality.
        for m in 0..2 {
            prop_assert!((gait::regression::r_squared(&fitted, &data, m) - 1.0).abs() < 1e-9);
        }
        // Cross-validated, every modality in one pass: still 1, since each fold's fit recovers
        // the true model. Replace modality 1 with noise, and held-out periods expose it.
        let cv = gait::regression::cross_validated_r2(sizes, truth.base_gait(), &data, gait::regression::Method::Ridge(0.0), 5).unwrap();
        prop_assert_eq!(cv.len(), 2);
        prop_assert!(cv.iter().all(|r| (r - 1.0).abs() < 1e-6), "{cv:?}");
        let mut noisy = Dataset::new(12, 8);
        for j in 0..data.len() {
            let (u, y) = data.sample(j);
            let mut y = y.to_vec();
            y[4..].copy_from_slice(&normals(&mut rng, 4, 1.0));
            noisy.push(u, &y);
        }
        let cv = gait::regression::cross_validated_r2(sizes, truth.base_gait(), &noisy, gait::regression::Method::Ridge(1e-3), 5).unwrap();
        prop_assert!((cv[0] - 1.0).abs() < 1e-2 && cv[1] < 0.5, "{cv:?}");
        // A model that predicts only the bias explains none of the variance (R² ≤ 0).
        let flat = ForwardModel::new(sizes, truth.base_gait().to_vec(), truth.bias().to_vec(), DMatrix::zeros(8, 12)).unwrap();
        prop_assert!(gait::regression::r_squared(&flat, &data, 0) <= 0.0);
    }

    #[test]
    fn default_ridge_stays_finite_on_rank_deficient_data(seed in 0u64..200, samples in 1usize..10) {
        // Fewer samples than the 24 inputs, and two inputs identical in every sample.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut data = Dataset::new(24, 8);
        for _ in 0..samples {
            let mut u = normals(&mut rng, 24, 0.05);
            u[5] = u[4];
            data.push(&u, &normals(&mut rng, 8, 1.0));
        }
        let f = fit((6, 2, 4), &[0.0; 24], &data, 1e-3).unwrap();
        prop_assert!(f.weights().iter().chain(f.bias()).all(|x| x.is_finite()));
        // Without the ridge the same data cannot be fitted: a clear error, not garbage.
        if samples < 24 {
            prop_assert!(fit((6, 2, 4), &[0.0; 24], &data, 0.0).is_err());
        }
    }
}

#[test]
fn regression_refuses_bad_data() {
    let mut data = Dataset::new(2, 2);
    assert_eq!(
        fit((1, 1, 2), &[0.0; 2], &data, 1e-3)
            .unwrap_err()
            .to_string(),
        "no samples to fit"
    );
    data.push(&[0.1, f64::NAN], &[0.0, 0.0]);
    assert!(
        fit((1, 1, 2), &[0.0; 2], &data, 1e-3)
            .unwrap_err()
            .to_string()
            .contains("sample 0")
    );
}

/// x* after 20 periods of a constant observation `level` on every modality, and the observed
/// embedding y then.
fn estimate_after(ablation: &str, level: f64) -> (Vec<f64>, Vec<f64>) {
    let preset = small_preset();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let model = random_model(&mut rng, (2, 6, 4), 0.2);
    let mut ctl = Controller::new(
        &preset,
        ablation.parse::<Ablation>().unwrap(),
        0,
        Start::Deploy(vec![model]),
    );
    for k in 0..20 * 8 {
        ctl.step(k, &[level; 6], &[0.0; 6]).unwrap();
    }
    (
        ctl.model_states()[0].x_star.clone(),
        ctl.sensor_embedding().to_vec(),
    )
}

fn mean_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64
}

/// How much x* moved because of a 0.5 sensor step (against the same run without it), and how far
/// x* then is from the observed embedding.
fn estimate_response(ablation: &str) -> (f64, f64) {
    let (x_step, y_step) = estimate_after(ablation, 0.5);
    let (x_none, _) = estimate_after(ablation, 0.0);
    (
        mean_abs_diff(&x_step, &x_none),
        mean_abs_diff(&x_step, &y_step),
    )
}

#[test]
fn open_loop_estimate_barely_responds_closed_loop_follows() {
    let (closed_moved, closed_gap) = estimate_response("closed-multi");
    let (open_moved, _) = estimate_response("open-multi");
    let (literal_moved, _) = estimate_response("open-loop-literal-multi");
    // Closed loop: x* tracks the observed embedding closely.
    assert!(
        closed_gap < 0.1 * closed_moved,
        "closed loop follows y: gap {closed_gap}, moved {closed_moved}"
    );
    // Open loop (σ_y = 1000): the observation barely moves x*.
    assert!(
        open_moved < 0.01 * closed_moved,
        "open loop barely responds: {open_moved} vs {closed_moved}"
    );
    // The literal reading (σ_y = 1) still follows the observation: it is closed loop, slower.
    assert!(
        literal_moved > 0.1 * closed_moved && literal_moved > 10.0 * open_moved,
        "literal {literal_moved}"
    );
}
