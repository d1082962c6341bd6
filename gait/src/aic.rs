//! Active Inference Control for one model (Algorithm 1, Lines 12–13): the state estimate of
//! eq. (6) and the gait update of eq. (7).

use crate::bayes::Posterior;
use crate::model::ForwardModel;
use crate::preset::{GaitStep, Precision, Variant};
use serde::{Deserialize, Serialize};

/// What one model of the ensemble carries while the robot walks: its estimate x*ᵢ (M·C) and its
/// gait uᵢ (N·C).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ModelState {
    /// The estimate x*ᵢ (M·C).
    pub x_star: Vec<f64>,
    /// The gait uᵢ (N·C).
    pub u: Vec<f64>,
}

impl ModelState {
    /// As a model joins: x*ᵢ = bᵢ, uᵢ = u'ᵢ.
    pub fn joining(model: &ForwardModel) -> Self {
        ModelState {
            x_star: model.bias().to_vec(),
            u: model.base_gait().to_vec(),
        }
    }
}

/// The constants of eqs. (6) and (7), with the ablation's σ_y, σ_u already applied.
#[derive(Clone, Debug, PartialEq)]
pub struct AicParams {
    /// σ_y: the sensory precision's variance (eq. 6).
    pub sigma_y: f64,
    /// σ_u: the reference's variance (eqs. 6, 7).
    pub sigma_u: f64,
    /// σ_x: the prior's variance (eq. 6).
    pub sigma_x: f64,
    /// κ_x: the estimator's step (eq. 6).
    pub kappa_x: f64,
    /// κ_u: the gait's step (eq. 7).
    pub kappa_u: f64,
    /// Which form of the update (docs/DESIGN.md §3).
    pub variant: Variant,
    /// Clamp each model's gait to [−1, 1] after its update.
    pub clip_gait: bool,
    /// Keep each model's gait within this distance of its base gait (None: unbounded).
    pub trust_radius: Option<f64>,
    /// s_ref[m], one per modality.
    pub s_ref: Vec<f64>,
    /// What the models' posteriors are used for (issue 28).
    pub bayes: crate::preset::Bayes,
}

impl AicParams {
    /// Eq. 7's bounds on one gait entry `u` whose base gait entry is `base`: the trust region,
    /// then the clip.
    pub fn bound(&self, u: f64, base: f64) -> f64 {
        let u = match self.trust_radius {
            Some(r) => u.clamp(base - r, base + r),
            None => u,
        };
        if self.clip_gait {
            u.clamp(-1.0, 1.0)
        } else {
            u
        }
    }
}

/// Preallocated room for one update, so the loop never allocates.
#[derive(Clone, Debug)]
pub struct Scratch {
    dx: Vec<f64>,
    prediction: Vec<f64>,
    error: Vec<f64>,
    step: Vec<f64>,
    /// An input in a posterior's eigenbasis (N·C).
    pub(crate) z: Vec<f64>,
    /// Per modality: eq. (6)'s prediction precision (the first M of M·C entries).
    precision: Vec<f64>,
}

impl Scratch {
    /// Room for sizes N·C and M·C.
    pub fn new(nc: usize, mc: usize) -> Self {
        Scratch {
            dx: vec![0.0; nc],
            prediction: vec![0.0; mc],
            error: vec![0.0; mc],
            step: vec![0.0; nc],
            z: vec![0.0; nc],
            precision: vec![0.0; mc], // M used; M·C is what it knows
        }
    }

    /// f(ū) of the last [`estimate`] (M·C).
    pub fn prediction(&self) -> &[f64] {
        &self.prediction
    }
}

/// Eq. (6): x* ← x* + κ_x[(y − x*)/σ_y + (f(ū) − x*)/σ_u − (x* − b)/σ_x], elementwise.
/// (Divisions as multiplications by 1/σ: a division costs as much as a pass over the row.)
/// A modality whose bit is set in `absent` has no good reading (odometry stale or dropped):
/// its sensory precision 1/σ_y is zero, so its estimate leans on the prediction and the prior.
pub fn estimate(
    p: &AicParams,
    model: &ForwardModel,
    state: &mut ModelState,
    y: &[f64],
    ubar: &[f64],
    absent: u64,
    s: &mut Scratch,
) {
    model.predict(ubar, &mut s.dx, &mut s.prediction);
    let (iy, iu, ix) = (1.0 / p.sigma_y, 1.0 / p.sigma_u, 1.0 / p.sigma_x);
    // Per modality the prediction's precision: 1/σ_u, or the model's own (`eq6 = "predictive"`).
    let predictive = match (p.bayes.eq6, model.posterior()) {
        (Precision::Predictive, Some(post)) => {
            // s.dx holds ū − u' from the prediction.
            post.project(&s.dx, &mut s.z);
            for (m, q) in s.precision.iter_mut().enumerate().take(model.m) {
                *q = iu * post.noise_variance(m) / post.predictive_variance(m, &s.z);
            }
            true
        }
        _ => false,
    };
    if absent != 0 || predictive {
        if !predictive {
            s.precision[..model.m].fill(iu);
        }
        let c = model.c;
        for (i, x) in state.x_star.iter_mut().enumerate() {
            let iy = if absent & (1 << (i / c)) != 0 {
                0.0
            } else {
                iy
            };
            let (yv, f, b) = (y[i], s.prediction[i], model.bias()[i]);
            *x += p.kappa_x * ((yv - *x) * iy + (f - *x) * s.precision[i / c] - (*x - b) * ix);
        }
        return;
    }
    for (((x, &yv), &f), &b) in state
        .x_star
        .iter_mut()
        .zip(y)
        .zip(&s.prediction)
        .zip(model.bias())
    {
        *x += p.kappa_x * ((yv - *x) * iy + (f - *x) * iu - (*x - b) * ix);
    }
}

/// Eq. (7)'s error e (M·C) for estimate `x_star` (M·C, C segments a modality) and reference
/// `y_ref` (M): e[m,d] = (y_ref[m] − x*[m,d]) / s_ref[m] (`paper`) or
/// (y_ref[m] − (1/C) Σ_d' x*[m,d']) / s_ref[m] (`meanref`).
pub fn reference_error(p: &AicParams, x_star: &[f64], y_ref: &[f64], c: usize, error: &mut [f64]) {
    for (m, (e_row, x_row)) in error
        .chunks_exact_mut(c)
        .zip(x_star.chunks_exact(c))
        .enumerate()
    {
        match p.variant {
            crate::preset::Variant::Paper => {
                let inv = 1.0 / p.s_ref[m];
                for (e, &x) in e_row.iter_mut().zip(x_row) {
                    *e = (y_ref[m] - x) * inv;
                }
            }
            crate::preset::Variant::Meanref => {
                let mean = x_row.iter().sum::<f64>() / c as f64;
                e_row.fill((y_ref[m] - mean) / p.s_ref[m]);
            }
        }
    }
}

/// Eq. (7) with the new x*: u[n,c] ← u[n,c] + κ_u Σ_{m,d} e[m,d] w[m,d; n,c], where
/// e[m,d] = (y_ref[m] − x*[m,d]) / s_ref[m] (`paper`) or
/// e[m,d] = (y_ref[m] − (1/C) Σ_d' x*[m,d']) / s_ref[m] (`meanref`); then the optional trust
/// region and clip ([`AicParams::bound`]).
pub fn control(
    p: &AicParams,
    model: &ForwardModel,
    state: &mut ModelState,
    y_ref: &[f64],
    s: &mut Scratch,
) {
    reference_error(p, &state.x_star, y_ref, model.c, &mut s.error);
    if let (GaitStep::Precision, Some(post)) = (p.bayes.eq7, model.posterior()) {
        weigh_by_precision(post, model, &state.u, s);
    }
    model.transpose_times(&s.error, &mut s.step);
    if let (GaitStep::Expected, Some(post)) = (p.bayes.eq7, model.posterior()) {
        expected_error_pull(p, post, model, &state.u, s);
    }
    for ((u, &g), &base) in state.u.iter_mut().zip(&s.step).zip(model.base_gait()) {
        *u = p.bound(*u + p.kappa_u * g, base);
    }
}

/// Eq. (7)'s precision-weighted error: each modality's row of `s.error` times the model's
/// predictive precision at the gait u relative to the data's, v_m(x̄)/v_m(u) ≤ 1.
pub fn weigh_by_precision(post: &Posterior, model: &ForwardModel, u: &[f64], s: &mut Scratch) {
    post.project_gait(u, model.base_gait(), &mut s.z);
    for (m, row) in s.error.chunks_exact_mut(model.c).enumerate() {
        let w = post.noise_variance(m) / post.predictive_variance(m, &s.z);
        for e in row {
            *e *= w;
        }
    }
}

/// Eq. (7)'s expected-error term: the variance of the predicted reference quantities at the
/// gait u, Σ_m g_m x̃ᵀ S_m x̃ / 2, has the gradient Q diag(h) Qᵀ x̃ with
/// h_i = Σ_m g_m / (α_m + β_m λ_i), g_m = 1/s_ref[m] (C/s_ref[m] for the per-segment `paper`
/// error, whose C segments each carry the variance). Subtracted from the step in `s.step`:
/// the step pulls back toward the data along the directions the model is unsure of.
pub fn expected_error_pull(
    p: &AicParams,
    post: &Posterior,
    model: &ForwardModel,
    u: &[f64],
    s: &mut Scratch,
) {
    post.project_gait(u, model.base_gait(), &mut s.z);
    let per_segment = match p.variant {
        Variant::Paper => model.c as f64,
        Variant::Meanref => 1.0,
    };
    for (i, z) in s.z.iter_mut().enumerate() {
        let h: f64 = (0..model.m)
            .filter(|&m| p.s_ref[m].is_finite())
            .map(|m| per_segment / p.s_ref[m] * post.variance_along(m, i))
            .sum();
        *z *= h;
    }
    // s.dx is free again: Q (h ⊙ z) into it, then off the step.
    post.unproject(&s.z, &mut s.dx);
    for (g, pull) in s.step.iter_mut().zip(&s.dx) {
        *g -= pull;
    }
}
