//! Issue 28's Bayesian forward models: the posterior against its closed form, the evidence
//! against a grid, and each use of the posterior doing what it says.

use gait::aic::{self, AicParams, ModelState, Scratch};
use gait::bayes::{self, Posterior};
use gait::preset::{Bayes, GaitStep, Precision, Regression, Variant, Weighting};
use gait::regression::{Dataset, fit_evidence};
use gait::{Ablation, Controller, ForwardModel, Start};
use nalgebra::{DMatrix, DVector};

/// A deterministic "noise" in [−0.5, 0.5): no generator needed for a toy problem.
fn wiggle(j: usize, k: usize) -> f64 {
    ((j * 7919 + k * 104_729) % 1000) as f64 / 1000.0 - 0.5
}

/// N = 1, M = 1, C = 2: t[c] = 0.3 + w_c·x + noise over 40 samples.
fn toy_data() -> Dataset {
    let mut d = Dataset::new(2, 2);
    for j in 0..40 {
        let x = [wiggle(j, 0), 0.5 * wiggle(j, 1)];
        let y = [
            0.3 + 1.5 * x[0] - 0.7 * x[1] + 0.2 * wiggle(j, 2),
            0.3 - 0.4 * x[0] + 2.0 * x[1] + 0.2 * wiggle(j, 3),
        ];
        d.push(&x, &y);
    }
    d
}

/// The centred design matrix and outputs of the toy data (base gait 0).
fn centred(d: &Dataset) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = d.len();
    let x = DMatrix::from_fn(n, 2, |j, k| d.sample(j).0[k]);
    let t = DMatrix::from_fn(n, 2, |j, k| d.sample(j).1[k]);
    let centre = |m: DMatrix<f64>| {
        let means: Vec<f64> = (0..m.ncols()).map(|k| m.column(k).mean()).collect();
        DMatrix::from_fn(m.nrows(), m.ncols(), |j, k| m[(j, k)] - means[k])
    };
    (centre(x), centre(t))
}

#[test]
fn posterior_matches_the_closed_form() {
    let data = toy_data();
    let f = fit_evidence((1, 1, 2), &[0.0, 0.0], &data).unwrap();
    let p = f
        .posterior()
        .expect("an evidence fit carries its posterior");
    let (a, b) = (p.alpha()[0], p.beta()[0]);
    // S = (αI + βXᵀX)⁻¹, m = βSXᵀt, solved directly.
    let (xc, tc) = centred(&data);
    let s = (DMatrix::identity(2, 2) * a + xc.tr_mul(&xc) * b)
        .try_inverse()
        .unwrap();
    for c in 0..2 {
        let m = &s * xc.tr_mul(&tc.column(c).into_owned()) * b;
        for k in 0..2 {
            let w = f.weight(0, c, 0, k);
            assert!((w - m[k]).abs() < 1e-10, "w[{c}][{k}] {w} against {}", m[k]);
        }
    }
    // Predictive variance at a gait off the data: (1 + 1/n)/β + x̃ᵀSx̃, x̃ = x − x̄.
    let x = [0.8, -0.6];
    let x_mean: Vec<f64> = (0..2).map(|k| data_mean(&data, k)).collect();
    let xt = DVector::from_fn(2, |k, _| x[k] - x_mean[k]);
    let want = (1.0 + 1.0 / 40.0) / b + (xt.transpose() * &s * &xt)[0];
    let mut z = [0.0; 2];
    p.project(&x, &mut z);
    assert!((p.predictive_variance(0, &z) - want).abs() < 1e-12 * want);
    // The weights' posterior std is sqrt(S[k,k]).
    let mut std = [0.0; 2];
    p.weight_std(0, &mut std);
    for k in 0..2 {
        assert!((std[k] - s[(k, k)].sqrt()).abs() < 1e-12);
    }
    // The fixed point: α = Cγ/Σ‖m‖², β = C(n − 1 − γ)/Σ residual².
    let gamma = p.effective_parameters(0);
    let (mut mm, mut res) = (0.0, 0.0);
    for c in 0..2 {
        let m = &s * xc.tr_mul(&tc.column(c).into_owned()) * b;
        mm += m.norm_squared();
        res += (tc.column(c) - &xc * &m).norm_squared();
    }
    assert!(
        (a - 2.0 * gamma / mm).abs() < 1e-6 * a,
        "α {a} against {}",
        2.0 * gamma / mm
    );
    assert!((b - 2.0 * (39.0 - gamma) / res).abs() < 1e-6 * b);
}

fn data_mean(d: &Dataset, k: usize) -> f64 {
    (0..d.len()).map(|j| d.sample(j).0[k]).sum::<f64>() / d.len() as f64
}

#[test]
fn evidence_optimum_matches_a_grid_search() {
    let data = toy_data();
    let (xc, tc) = centred(&data);
    let (q, eigvals) = bayes::eigen(xc.tr_mul(&xc));
    let r: Vec<Vec<f64>> = (0..2)
        .map(|c| {
            (q.transpose() * xc.tr_mul(&tc.column(c).into_owned()))
                .as_slice()
                .to_vec()
        })
        .collect();
    let tt: Vec<f64> = (0..2).map(|c| tc.column(c).norm_squared()).collect();
    let e = bayes::maximise_evidence(&r, &tt, &eigvals, 40);
    let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
    for i in 0..=200 {
        for j in 0..=200 {
            let alpha = 10f64.powf(-3.0 + 6.0 * i as f64 / 200.0);
            let beta = 10f64.powf(0.0 + 5.0 * j as f64 / 200.0);
            let l = bayes::log_evidence(&r, &tt, &eigvals, 40, alpha, beta);
            if l > best.0 {
                best = (l, alpha, beta);
            }
        }
    }
    assert!(
        e.log_evidence >= best.0 - 1e-9,
        "{} below the grid's {}",
        e.log_evidence,
        best.0
    );
    // The grid's step is 10^0.03 in α and 10^0.025 in β: the optimum is within a step.
    assert!(
        (e.alpha / best.1).log10().abs() <= 0.03,
        "α {} against {}",
        e.alpha,
        best.1
    );
    assert!(
        (e.beta / best.2).log10().abs() <= 0.025,
        "β {} against {}",
        e.beta,
        best.2
    );
}

/// N = 1, M = 1, C = 2, zero weights, with a posterior whose eigenbasis is the identity:
/// direction 0 was varied (λ₀ = 100), direction 1 never (λ₁ = 0).
fn model_with_posterior(alpha: f64, beta: f64, slope: f64) -> ForwardModel {
    let w = DMatrix::from_row_slice(2, 2, &[slope, slope, slope, slope]);
    let p = Posterior::new(
        vec![0.0, 0.0],
        DMatrix::identity(2, 2),
        vec![100.0, 0.0],
        vec![alpha],
        vec![beta],
        300,
    )
    .unwrap();
    ForwardModel::new((1, 1, 2), vec![0.0; 2], vec![0.0; 2], w)
        .unwrap()
        .with_posterior(p)
        .unwrap()
}

fn params(bayes: Bayes) -> AicParams {
    AicParams {
        sigma_y: 0.1,
        sigma_u: 100.0,
        sigma_x: 100.0,
        kappa_x: 0.02,
        kappa_u: 0.01,
        variant: Variant::Meanref,
        clip_gait: false,
        trust_radius: None,
        bayes,
        s_ref: vec![0.03],
    }
}

fn expected_step() -> Bayes {
    Bayes {
        regression: Regression::Evidence,
        eq7: GaitStep::Expected,
        ..Bayes::default()
    }
}

/// Eq. 7 once from gait `u`, toward reference 0.03 with x* = 0.
fn step_from(p: &AicParams, f: &ForwardModel, u: [f64; 2]) -> [f64; 2] {
    let mut st = ModelState {
        x_star: vec![0.0; 2],
        u: u.to_vec(),
    };
    aic::control(p, f, &mut st, &[0.03], &mut Scratch::new(2, 2));
    [st.u[0] - u[0], st.u[1] - u[1]]
}

#[test]
fn expected_error_step_is_the_mean_step_without_variance() {
    // α, β at the cap: the weights are known exactly, the variance term is 1e-12 of the step.
    let f = model_with_posterior(1e12, 1e12, 0.5);
    let mean = step_from(&params(Bayes::default()), &f, [0.4, -0.3]);
    let expected = step_from(&params(expected_step()), &f, [0.4, -0.3]);
    for k in 0..2 {
        assert!(
            (mean[k] - expected[k]).abs() < 1e-12,
            "{mean:?} against {expected:?}"
        );
    }
    // At the data's own centre the term is zero whatever the posterior.
    let f = model_with_posterior(1.0, 100.0, 0.5);
    let mean = step_from(&params(Bayes::default()), &f, [0.0, 0.0]);
    let expected = step_from(&params(expected_step()), &f, [0.0, 0.0]);
    assert_eq!(mean, expected);
}

#[test]
fn expected_error_step_shrinks_along_a_direction_never_varied() {
    let f = model_with_posterior(1.0, 100.0, 0.5);
    let (mean_p, exp_p) = (params(Bayes::default()), params(expected_step()));
    // Moved 0.5 along each direction: the pull is κ_u x̃ / (s_ref (α + βλ)).
    let along_varied = [0.5, 0.0];
    let along_unknown = [0.0, 0.5];
    let d0 = step_from(&exp_p, &f, along_varied)[0] - step_from(&mean_p, &f, along_varied)[0];
    let d1 = step_from(&exp_p, &f, along_unknown)[1] - step_from(&mean_p, &f, along_unknown)[1];
    let pull = |lambda: f64| -0.01 * 0.5 / (0.03 * (1.0 + 100.0 * lambda));
    assert!((d0 - pull(100.0)).abs() < 1e-15, "{d0}");
    assert!((d1 - pull(0.0)).abs() < 1e-12, "{d1}");
    assert!(
        d1 < 1000.0 * d0,
        "the unknown direction is pulled back 10⁴ times harder"
    );
}

#[test]
fn predictive_precision_is_the_fixed_one_at_the_data_and_less_away() {
    let f = model_with_posterior(1.0, 100.0, 0.0);
    let bayes = Bayes {
        regression: Regression::Evidence,
        eq6: Precision::Predictive,
        ..Bayes::default()
    };
    // y = 0, f(ū) = 0, x* = 1: the prediction's pull is the only difference.
    let estimate = |p: &AicParams, ubar: [f64; 2]| {
        let mut st = ModelState {
            x_star: vec![1.0; 2],
            u: vec![0.0; 2],
        };
        aic::estimate(p, &f, &mut st, &[0.0; 2], &ubar, 0, &mut Scratch::new(2, 2));
        st.x_star[0]
    };
    let fixed = params(Bayes::default());
    let predictive = params(bayes);
    assert_eq!(
        estimate(&fixed, [0.0, 0.0]),
        estimate(&predictive, [0.0, 0.0])
    );
    // 2 units along the direction never varied: v = (1 + 1/300)/100 + 4/1, ~400× the noise,
    // so the prediction's pull nearly vanishes and x* moves less toward it.
    let moved_fixed = 1.0 - estimate(&fixed, [0.0, 2.0]);
    let moved_pred = 1.0 - estimate(&predictive, [0.0, 2.0]);
    let prior_and_sense = 0.02 * (1.0 / 0.1 + 1.0 / 100.0);
    assert!((moved_fixed - (prior_and_sense + 0.02 / 100.0)).abs() < 1e-12);
    let share = (1.0 + 1.0 / 300.0) / 100.0 / ((1.0 + 1.0 / 300.0) / 100.0 + 4.0);
    assert!((moved_pred - (prior_and_sense + 0.02 / 100.0 * share)).abs() < 1e-12);
}

#[test]
fn precision_weighting_favours_the_model_that_knows_the_gait() {
    let mut preset = gait::testing::small_preset();
    preset.variant = Variant::Meanref;
    preset.bayes = Bayes {
        regression: Regression::Evidence,
        ensemble: Weighting::Precision,
        ..Bayes::default()
    };
    let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    let d = n * c;
    let model = |base: f64, alpha: f64| {
        let p = Posterior::new(
            vec![0.0; d],
            DMatrix::identity(d, d),
            vec![1.0; d],
            vec![alpha; m],
            vec![100.0; m],
            300,
        )
        .unwrap();
        ForwardModel::new(
            (n, m, c),
            vec![base; d],
            vec![0.0; m * c],
            DMatrix::zeros(m * c, d),
        )
        .unwrap()
        .with_posterior(p)
        .unwrap()
    };
    // Model A was fitted at the zero gait, B at 0.5 with a prior as sure as A's: the running
    // gait starts at zero, where A knows more.
    let ctl = Controller::new(
        &preset,
        Ablation::default(),
        1,
        Start::Deploy(vec![model(0.0, 1.0), model(0.5, 1.0)]),
    );
    let u = ctl.gait()[0];
    assert!(u > 0.0 && u < 0.25, "the weighted gait {u} leans to A's 0");
    // Equal weights: halfway.
    preset.bayes.ensemble = Weighting::Equal;
    let ctl = Controller::new(
        &preset,
        Ablation::default(),
        1,
        Start::Deploy(vec![model(0.0, 1.0), model(0.5, 1.0)]),
    );
    assert!((ctl.gait()[0] - 0.25).abs() < 1e-12);
}

#[test]
fn information_seeking_babbling_perturbs_more_where_the_model_is_unsure() {
    let mut preset = gait::testing::small_preset(); // N = 2, C = 4: 8 gait entries
    preset.variant = Variant::Meanref;
    preset.bootstrap.babble_periods = 2000;
    preset.bootstrap.track_periods = 1;
    preset.bayes = Bayes {
        regression: Regression::Evidence,
        babbling: gait::preset::Babbling::Information,
        ..Bayes::default()
    };
    let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    let d = n * c;
    // Direction 0 never varied (λ = 0); the others well known.
    let mut eigvals = vec![1e4; d];
    eigvals[0] = 0.0;
    let p = Posterior::new(
        vec![0.0; d],
        DMatrix::identity(d, d),
        eigvals,
        vec![1.0; m],
        vec![1.0; m],
        300,
    )
    .unwrap();
    let model = ForwardModel::new(
        (n, m, c),
        vec![0.0; d],
        vec![0.0; m * c],
        DMatrix::zeros(m * c, d),
    )
    .unwrap()
    .with_posterior(p)
    .unwrap();
    let mut ctl = Controller::new(&preset, Ablation::default(), 3, Start::Bootstrap);
    let (gamma, y_ref) = (vec![0.0; m], vec![0.0; m]);
    let mut sq = [vec![0.0; d], vec![0.0; d]]; // per increment, Σ ε² per entry
    let mut periods = [0usize; 2];
    let mut model = Some(model);
    for k in 0..8 * 4100 {
        let seen = ctl.observe(k, &gamma).unwrap();
        if seen.babble_complete {
            ctl.offer_model(model.take().unwrap_or_else(|| ctl.models()[0].clone()))
                .unwrap();
        }
        if let gait::Stage::Babble { increment, .. } = seen.stage
            && seen.period_boundary
        {
            let i = increment as usize - 1;
            for (s, e) in sq[i].iter_mut().zip(ctl.noise()) {
                *s += e * e;
            }
            periods[i] += 1;
        }
        ctl.act(&y_ref).unwrap();
    }
    let var = |i: usize, j: usize| sq[i][j] / periods[i] as f64 / 0.04; // in units of σ_b²
    assert!(periods.iter().all(|&p| p > 1500), "{periods:?}");
    // Increment 1: Gaussian, σ_b² everywhere. Increment 2: 4σ_b² along the unknown direction,
    // (8 − 4)/7 along each known one; the same total.
    for j in 0..d {
        assert!(
            (var(0, j) - 1.0).abs() < 0.1,
            "increment 1, entry {j}: {}",
            var(0, j)
        );
    }
    assert!(
        (var(1, 0) - 4.0).abs() < 0.4,
        "unknown direction: {}",
        var(1, 0)
    );
    for j in 1..d {
        assert!(
            (var(1, j) - 4.0 / 7.0).abs() < 0.06,
            "entry {j}: {}",
            var(1, j)
        );
    }
    let total: f64 = (0..d).map(|j| var(1, j)).sum();
    assert!((total / d as f64 - 1.0).abs() < 0.06, "budget {total}");
}

#[test]
fn precision_weighted_step_shrinks_as_the_gait_leaves_the_data() {
    let f = model_with_posterior(1.0, 100.0, 0.5);
    let weighted = params(Bayes {
        regression: Regression::Evidence,
        eq7: GaitStep::Precision,
        ..Bayes::default()
    });
    let mean = params(Bayes::default());
    // At the data the weight is v(x̄)/v(x̄) = 1: the paper's step.
    assert_eq!(
        step_from(&weighted, &f, [0.0, 0.0]),
        step_from(&mean, &f, [0.0, 0.0])
    );
    // 0.5 along the unknown direction: v = (1 + 1/300)/100 + 0.25/1, so the step is that
    // many times smaller.
    let noise = (1.0 + 1.0 / 300.0) / 100.0;
    let share = noise / (noise + 0.25);
    let (a, b) = (
        step_from(&weighted, &f, [0.0, 0.5]),
        step_from(&mean, &f, [0.0, 0.5]),
    );
    for k in 0..2 {
        assert!(
            (a[k] - share * b[k]).abs() < 1e-15,
            "{a:?} against {share} × {b:?}"
        );
    }
}

#[test]
fn a_world_model_file_keeps_the_posterior_and_names_a_bad_one() {
    let f = fit_evidence((1, 1, 2), &[0.0, 0.0], &toy_data()).unwrap();
    let wm = gait::world_model::WorldModel::from_models((1, 1, 2), std::slice::from_ref(&f), None);
    let text = serde_json::to_string(&wm).unwrap();
    let back: gait::world_model::WorldModel = serde_json::from_str(&text).unwrap();
    assert_eq!(
        back.to_models().unwrap(),
        vec![f.clone()],
        "bit for bit, posterior included"
    );
    assert!(
        back.numbers().count() > wm.models[0].weights.len() * 2 + 4,
        "the checksum covers it"
    );
    let mut bad = back.clone();
    bad.models[0].posterior.as_mut().unwrap().alpha[0] = -1.0;
    let e = bad.to_models().unwrap_err();
    assert!(
        e.contains("models[0].posterior") && e.contains("alpha[0]"),
        "{e}"
    );
    let mut short = back;
    short.models[0].posterior.as_mut().unwrap().eigvals.pop();
    let e = short.to_models().unwrap_err();
    assert!(e.contains("models[0].posterior.eigvals"), "{e}");
}
