//! Ridge regression from babbling samples to a forward model (Section IV-B, "Fit").
//!
//! For each output (m, c): minimise Σ_j (y_j[m,c] − b − w·(ū_j − u'))² + λ‖w‖² (a sum over
//! samples, the bias not penalised). Every output shares the same inputs, so one Cholesky
//! factorisation of XcᵀXc + λI serves them all (Xc: the centred inputs).

use crate::model::ForwardModel;
use nalgebra::{DMatrix, DVector};
use std::fmt;

/// The samples of one babbling stage, as flat rows: ū_j (N·C) and y_j (M·C).
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    nc: usize,
    mc: usize,
    ubar: Vec<f64>,
    y: Vec<f64>,
}

impl Dataset {
    /// An empty dataset of samples (ū: N·C, y: M·C).
    pub fn new(nc: usize, mc: usize) -> Self {
        Dataset {
            nc,
            mc,
            ubar: Vec::new(),
            y: Vec::new(),
        }
    }

    /// The same, with room for `samples`.
    pub fn with_capacity(nc: usize, mc: usize, samples: usize) -> Self {
        Dataset {
            nc,
            mc,
            ubar: Vec::with_capacity(nc * samples),
            y: Vec::with_capacity(mc * samples),
        }
    }

    /// Adds one sample.
    pub fn push(&mut self, ubar: &[f64], y: &[f64]) {
        assert_eq!(
            (ubar.len(), y.len()),
            (self.nc, self.mc),
            "sample sizes (N·C, M·C)"
        );
        self.ubar.extend_from_slice(ubar);
        self.y.extend_from_slice(y);
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.ubar.len() / self.nc.max(1)
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.ubar.is_empty()
    }

    /// Sample j: (ū, y).
    pub fn sample(&self, j: usize) -> (&[f64], &[f64]) {
        (
            &self.ubar[j * self.nc..(j + 1) * self.nc],
            &self.y[j * self.mc..(j + 1) * self.mc],
        )
    }
}

/// Why a fit failed.
#[derive(Clone, Debug, PartialEq)]
pub enum FitError {
    /// The dataset is empty.
    NoSamples,
    /// The base gait's length is not the dataset's N·C.
    BaseGaitSize {
        /// N·C.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// A sample holds a NaN or an infinity.
    NotFinite {
        /// Its index.
        sample: usize,
    },
    /// λ < 0.
    NegativeRidge(f64),
    /// XcᵀXc + λI is not positive definite: with λ = 0, the samples do not span the gait space.
    Singular,
}

impl fmt::Display for FitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FitError::NoSamples => f.write_str("no samples to fit"),
            FitError::BaseGaitSize { expected, found } => {
                write!(f, "base gait has {found} entries, the samples have N·C = {expected}")
            }
            FitError::NotFinite { sample } => write!(f, "sample {sample} holds a NaN or an infinity"),
            FitError::NegativeRidge(l) => write!(f, "ridge λ = {l} is negative"),
            FitError::Singular => {
                f.write_str("the normal equations are singular: with λ = 0 the samples must span every gait direction")
            }
        }
    }
}

impl std::error::Error for FitError {}

/// How a model is fitted (`bayes.regression` in a preset).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Ridge with this λ, no posterior (the paper's fit).
    Ridge(f64),
    /// Bayesian: α, β per modality by the evidence; the model carries its posterior.
    Evidence,
}

/// Fits f by `method` (see [`fit`], [`fit_evidence`]).
pub fn fit_with(
    sizes: (usize, usize, usize),
    base_gait: &[f64],
    data: &Dataset,
    method: Method,
) -> Result<ForwardModel, FitError> {
    match method {
        Method::Ridge(ridge) => fit(sizes, base_gait, data, ridge),
        Method::Evidence => fit_evidence(sizes, base_gait, data),
    }
}

/// The centred problem: inputs ū − u' and outputs, their means and centred matrices.
struct Centred {
    x_mean: DVector<f64>,
    y_mean: DVector<f64>,
    xc: DMatrix<f64>,
    yc: DMatrix<f64>,
}

fn centre(
    sizes: (usize, usize, usize),
    base_gait: &[f64],
    data: &Dataset,
) -> Result<Centred, FitError> {
    let (n, m, c) = sizes;
    let (nc, mc) = (n * c, m * c);
    assert_eq!(
        (data.nc, data.mc),
        (nc, mc),
        "dataset sizes match the model sizes"
    );
    if base_gait.len() != nc {
        return Err(FitError::BaseGaitSize {
            expected: nc,
            found: base_gait.len(),
        });
    }
    let s = data.len();
    if s == 0 {
        return Err(FitError::NoSamples);
    }
    if let Some(j) = (0..s).find(|&j| {
        let (u, y) = data.sample(j);
        !u.iter().chain(y).all(|v| v.is_finite())
    }) {
        return Err(FitError::NotFinite { sample: j });
    }
    // Inputs relative to the base gait, then centred; outputs centred.
    let x = DMatrix::from_fn(s, nc, |j, k| data.ubar[j * nc + k] - base_gait[k]);
    let y = DMatrix::from_fn(s, mc, |j, k| data.y[j * mc + k]);
    let x_mean = DVector::from_fn(nc, |k, _| x.column(k).sum() / s as f64);
    let y_mean = DVector::from_fn(mc, |k, _| y.column(k).sum() / s as f64);
    let xc = DMatrix::from_fn(s, nc, |j, k| x[(j, k)] - x_mean[k]);
    let yc = DMatrix::from_fn(s, mc, |j, k| y[(j, k)] - y_mean[k]);
    Ok(Centred {
        x_mean,
        y_mean,
        xc,
        yc,
    })
}

/// Fits a Bayesian f (crate::bayes): per modality, α and β at the evidence's maximum, the mean
/// weights the ridge solution for λ = α/β, and the posterior carried by the model.
pub fn fit_evidence(
    sizes: (usize, usize, usize),
    base_gait: &[f64],
    data: &Dataset,
) -> Result<ForwardModel, FitError> {
    let (n, m, c) = sizes;
    let (nc, mc) = (n * c, m * c);
    let k = centre(sizes, base_gait, data)?;
    if data.len() < 2 {
        return Err(FitError::NoSamples);
    }
    let (q, eigvals) = crate::bayes::eigen(k.xc.tr_mul(&k.xc));
    let r_all = q.tr_mul(&k.xc.tr_mul(&k.yc)); // N·C × M·C: Qᵀ Xcᵀ t per output
    let mut weights = DMatrix::zeros(mc, nc);
    let (mut alpha, mut beta) = (Vec::with_capacity(m), Vec::with_capacity(m));
    for modality in 0..m {
        let outputs = modality * c..(modality + 1) * c;
        let r: Vec<Vec<f64>> = outputs
            .clone()
            .map(|j| r_all.column(j).iter().copied().collect())
            .collect();
        let tt: Vec<f64> = outputs
            .clone()
            .map(|j| k.yc.column(j).norm_squared())
            .collect();
        let e = crate::bayes::maximise_evidence(&r, &tt, &eigvals, data.len());
        for (j, rj) in outputs.zip(&r) {
            let mean: Vec<f64> = rj
                .iter()
                .zip(&eigvals)
                .map(|(ri, l)| e.beta * ri / (e.alpha + e.beta * l))
                .collect();
            let w = &q * DVector::from_vec(mean);
            weights.row_mut(j).copy_from(&w.transpose());
        }
        alpha.push(e.alpha);
        beta.push(e.beta);
    }
    let bias = &k.y_mean - &weights * &k.x_mean;
    if !weights.iter().chain(bias.iter()).all(|v| v.is_finite()) {
        return Err(FitError::Singular);
    }
    let posterior = crate::bayes::Posterior::new(
        k.x_mean.as_slice().to_vec(),
        q,
        eigvals,
        alpha,
        beta,
        data.len(),
    )
    .map_err(|_| FitError::Singular)?;
    ForwardModel::new(sizes, base_gait.to_vec(), bias.as_slice().to_vec(), weights)
        .and_then(|f| f.with_posterior(posterior))
        .map_err(|_| FitError::Singular)
}

/// Fits f with base gait u' to the samples. `sizes` is (N, M, C).
pub fn fit(
    sizes: (usize, usize, usize),
    base_gait: &[f64],
    data: &Dataset,
    ridge: f64,
) -> Result<ForwardModel, FitError> {
    let nc = sizes.0 * sizes.2;
    if !(ridge >= 0.0 && ridge.is_finite()) {
        return Err(FitError::NegativeRidge(ridge));
    }
    let Centred {
        x_mean,
        y_mean,
        xc,
        yc,
    } = centre(sizes, base_gait, data)?;
    let mut gram = xc.tr_mul(&xc);
    for k in 0..nc {
        gram[(k, k)] += ridge;
    }
    let rhs = xc.tr_mul(&yc);
    let chol = gram.cholesky().ok_or(FitError::Singular)?;
    let w_t = chol.solve(&rhs); // N·C × M·C
    let weights = w_t.transpose();
    let bias = &y_mean - &weights * &x_mean;
    if !weights.iter().chain(bias.iter()).all(|v| v.is_finite()) {
        return Err(FitError::Singular);
    }
    ForwardModel::new(sizes, base_gait.to_vec(), bias.as_slice().to_vec(), weights)
        .map_err(|_| FitError::Singular)
}

/// Coefficient of determination of `model` on `data` for the period mean of modality m
/// (the mean over its C segments), the quantity the gait update steers.
pub fn r_squared(model: &ForwardModel, data: &Dataset, m: usize) -> f64 {
    let (mut obs, mut pred) = (
        Vec::with_capacity(data.len()),
        Vec::with_capacity(data.len()),
    );
    period_means(model, data, 0..data.len(), m, &mut obs, &mut pred);
    coefficient_of_determination(&obs, &pred)
}

/// k-fold cross-validated R² of the period mean of every modality: the samples split into
/// `folds` contiguous blocks of babbling periods; each block is predicted by a model fitted on
/// the rest. One fit per fold serves all M modalities. M entries.
pub fn cross_validated_r2(
    sizes: (usize, usize, usize),
    base_gait: &[f64],
    data: &Dataset,
    method: Method,
    folds: usize,
) -> Result<Vec<f64>, FitError> {
    let m = sizes.1;
    let s = data.len();
    let folds = folds.clamp(2, s.max(2));
    let mut obs = vec![Vec::with_capacity(s); m];
    let mut pred = vec![Vec::with_capacity(s); m];
    for f in 0..folds {
        let (lo, hi) = (f * s / folds, (f + 1) * s / folds);
        let mut train = Dataset::with_capacity(data.nc, data.mc, s - (hi - lo));
        for j in (0..lo).chain(hi..s) {
            let (u, y) = data.sample(j);
            train.push(u, y);
        }
        let model = fit_with(sizes, base_gait, &train, method)?;
        // One prediction per held-out sample serves every modality.
        let c = model.c;
        let (mut dx, mut out) = (vec![0.0; data.nc], vec![0.0; data.mc]);
        for j in lo..hi {
            let (u, y) = data.sample(j);
            model.predict(u, &mut dx, &mut out);
            for (i, (o, p)) in obs.iter_mut().zip(&mut pred).enumerate() {
                o.push(period_mean(y, i, c));
                p.push(period_mean(&out, i, c));
            }
        }
    }
    Ok(obs
        .iter()
        .zip(&pred)
        .map(|(o, p)| coefficient_of_determination(o, p))
        .collect())
}

/// The mean over its C segments of modality m in `v` (M·C).
fn period_mean(v: &[f64], m: usize, c: usize) -> f64 {
    v[m * c..(m + 1) * c].iter().sum::<f64>() / c as f64
}

/// Observed and predicted period means of modality m over the samples `js`.
fn period_means(
    model: &ForwardModel,
    data: &Dataset,
    js: std::ops::Range<usize>,
    m: usize,
    obs: &mut Vec<f64>,
    pred: &mut Vec<f64>,
) {
    let c = model.c;
    let (mut dx, mut out) = (vec![0.0; data.nc], vec![0.0; data.mc]);
    for j in js {
        let (u, y) = data.sample(j);
        model.predict(u, &mut dx, &mut out);
        obs.push(period_mean(y, m, c));
        pred.push(period_mean(&out, m, c));
    }
}

/// 1 − SS_res/SS_tot; for observations without variance, 1 if predicted exactly, else −∞.
fn coefficient_of_determination(obs: &[f64], pred: &[f64]) -> f64 {
    let mean = obs.iter().sum::<f64>() / obs.len() as f64;
    let ss_tot: f64 = obs.iter().map(|o| (o - mean).powi(2)).sum();
    let ss_res: f64 = obs.iter().zip(pred).map(|(o, p)| (o - p).powi(2)).sum();
    match (ss_tot == 0.0, ss_res == 0.0) {
        (false, _) => 1.0 - ss_res / ss_tot,
        (true, true) => 1.0,
        (true, false) => f64::NEG_INFINITY,
    }
}
