//! Bayesian linear forward models (issue 28): each model is a posterior over its weights, with
//! its regularisation set by the evidence, so it can say what it does not know.
//!
//! For the outputs of modality m (its C segments), prior w ~ N(0, α_m⁻¹ I) and noise precision
//! β_m, over the centred inputs x̃ = (ū − u') − x̄ (Bishop, PRML §3.3–3.5; MacKay 1992). The
//! design matrix is shared by every output, so one eigendecomposition XcᵀXc = Q diag(λ) Qᵀ
//! serves every modality and every evidence iteration:
//! - posterior covariance S_m = Q diag(1 / (α_m + β_m λ_i)) Qᵀ; mean = ridge with λ = α_m/β_m;
//! - predictive variance of one output at ū: (1 + 1/n)/β_m + x̃ᵀ S_m x̃ (the 1/n: the bias's);
//! - α_m ← γ_m/‖m‖², β_m ← (n − 1 − γ_m)/‖t − Xc m‖² per output, summed over the C outputs,
//!   with γ_m = Σ_i β_m λ_i / (α_m + β_m λ_i) the number of couplings the data supports.

use nalgebra::{DMatrix, SymmetricEigen};

/// What a model knows about its own weights: the data's eigenbasis and, per modality, the
/// prior and noise precisions the evidence chose.
#[derive(Clone, Debug, PartialEq)]
pub struct Posterior {
    /// x̄: the mean of ū − u' over the samples (N·C).
    pub(crate) x_mean: Vec<f64>,
    /// Q: column i is the i-th eigenvector of XcᵀXc (N·C × N·C).
    pub(crate) eigvecs: DMatrix<f64>,
    /// λ_i ≥ 0 (N·C).
    pub(crate) eigvals: Vec<f64>,
    /// α_m (M).
    pub(crate) alpha: Vec<f64>,
    /// β_m (M).
    pub(crate) beta: Vec<f64>,
    /// n: the samples it was fitted on.
    pub(crate) samples: usize,
}

/// A posterior's parts that do not fit together, or are not precisions.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PosteriorError(pub String);

impl std::fmt::Display for PosteriorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PosteriorError {}

impl Posterior {
    /// A posterior from its parts, checked: `x_mean` and `eigvals` of N·C entries, `eigvecs`
    /// N·C × N·C, `alpha` and `beta` of M positive finite entries, at least 2 samples.
    pub fn new(
        x_mean: Vec<f64>,
        eigvecs: DMatrix<f64>,
        eigvals: Vec<f64>,
        alpha: Vec<f64>,
        beta: Vec<f64>,
        samples: usize,
    ) -> Result<Self, PosteriorError> {
        let d = x_mean.len();
        if eigvecs.shape() != (d, d) || eigvals.len() != d {
            return Err(PosteriorError(format!(
                "posterior: eigvecs {}×{} and {} eigvals for {d} inputs",
                eigvecs.nrows(),
                eigvecs.ncols(),
                eigvals.len()
            )));
        }
        if alpha.len() != beta.len() {
            return Err(PosteriorError(format!(
                "posterior: {} alphas for {} betas",
                alpha.len(),
                beta.len()
            )));
        }
        let finite = x_mean.iter().chain(eigvecs.iter()).all(|v| v.is_finite());
        if !finite || !eigvals.iter().all(|l| l.is_finite() && *l >= 0.0) {
            return Err(PosteriorError(
                "posterior: a NaN, an infinity or a negative eigenvalue".into(),
            ));
        }
        let precision = |v: &f64| v.is_finite() && *v > 0.0;
        if let Some(m) = alpha
            .iter()
            .zip(&beta)
            .position(|(a, b)| !(precision(a) && precision(b)))
        {
            return Err(PosteriorError(format!(
                "posterior: alpha[{m}] = {}, beta[{m}] = {}: precisions are finite and > 0",
                alpha[m], beta[m]
            )));
        }
        if samples < 2 {
            return Err(PosteriorError(format!(
                "posterior of {samples} samples: at least 2"
            )));
        }
        Ok(Posterior {
            x_mean,
            eigvecs,
            eigvals,
            alpha,
            beta,
            samples,
        })
    }

    /// Inputs (N·C).
    pub fn inputs(&self) -> usize {
        self.x_mean.len()
    }

    /// x̄ (N·C).
    pub fn x_mean(&self) -> &[f64] {
        &self.x_mean
    }

    /// Q (N·C × N·C).
    pub fn eigvecs(&self) -> &DMatrix<f64> {
        &self.eigvecs
    }

    /// λ (N·C).
    pub fn eigvals(&self) -> &[f64] {
        &self.eigvals
    }

    /// α per modality.
    pub fn alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// β per modality.
    pub fn beta(&self) -> &[f64] {
        &self.beta
    }

    /// Samples fitted.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// γ_m: the number of couplings the data supports, per output of modality m.
    pub fn effective_parameters(&self, m: usize) -> f64 {
        let (a, b) = (self.alpha[m], self.beta[m]);
        self.eigvals.iter().map(|l| b * l / (a + b * l)).sum()
    }

    /// 1/(α_m + β_m λ_i): the posterior variance along eigenvector i.
    pub fn variance_along(&self, m: usize, i: usize) -> f64 {
        1.0 / (self.alpha[m] + self.beta[m] * self.eigvals[i])
    }

    /// z = Qᵀ x̃ with x̃ = `dx` − x̄, `dx` = ū − u' (N·C each): the input in the eigenbasis.
    pub fn project(&self, dx: &[f64], z: &mut [f64]) {
        let d = self.x_mean.len();
        let q = self.eigvecs.as_slice();
        for (i, zi) in z.iter_mut().enumerate() {
            let col = &q[i * d..(i + 1) * d];
            *zi = col
                .iter()
                .zip(dx)
                .zip(&self.x_mean)
                .map(|((q, x), m)| q * (x - m))
                .sum();
        }
    }

    /// z = Qᵀ x̃ for a gait `u` of a model babbled around `base` (x̃ = (u − base) − x̄): what
    /// [`Posterior::project`] gives for dx = u − base, without the scratch for dx.
    pub fn project_gait(&self, u: &[f64], base: &[f64], z: &mut [f64]) {
        let d = self.x_mean.len();
        let q = self.eigvecs.as_slice();
        for (i, zi) in z.iter_mut().enumerate() {
            let col = &q[i * d..(i + 1) * d];
            *zi = col
                .iter()
                .zip(u.iter().zip(base))
                .zip(&self.x_mean)
                .map(|((q, (u, b)), m)| q * ((u - b) - m))
                .sum();
        }
    }

    /// out = Q v (N·C): back from the eigenbasis.
    pub fn unproject(&self, v: &[f64], out: &mut [f64]) {
        let d = self.x_mean.len();
        out.fill(0.0);
        for (col, &vi) in self.eigvecs.as_slice().chunks_exact(d).zip(v) {
            for (o, q) in out.iter_mut().zip(col) {
                *o += q * vi;
            }
        }
    }

    /// x̃ᵀ S_m x̃ for z = [`Posterior::project`] of x̃: what the weights' uncertainty adds to one
    /// output's predictive variance.
    pub fn weight_variance(&self, m: usize, z: &[f64]) -> f64 {
        let (a, b) = (self.alpha[m], self.beta[m]);
        z.iter()
            .zip(&self.eigvals)
            .map(|(z, l)| z * z / (a + b * l))
            .sum()
    }

    /// One output's predictive variance at z, less the weights' term: noise and bias.
    pub fn noise_variance(&self, m: usize) -> f64 {
        (1.0 + 1.0 / self.samples as f64) / self.beta[m]
    }

    /// One output's predictive variance at z: (1 + 1/n)/β_m + x̃ᵀ S_m x̃.
    pub fn predictive_variance(&self, m: usize, z: &[f64]) -> f64 {
        self.noise_variance(m) + self.weight_variance(m, z)
    }

    /// The posterior standard deviation of each weight of an output of modality m (N·C):
    /// sqrt(S_m[k, k]).
    pub fn weight_std(&self, m: usize, out: &mut [f64]) {
        let d = self.x_mean.len();
        out.fill(0.0);
        for (i, col) in self.eigvecs.as_slice().chunks_exact(d).enumerate() {
            let v = self.variance_along(m, i);
            for (o, q) in out.iter_mut().zip(col) {
                *o += q * q * v;
            }
        }
        for o in out {
            *o = o.sqrt();
        }
    }
}

/// The evidence's fixed point for one modality: its α, β, the weights of its outputs in the
/// eigenbasis, and its log evidence.
#[derive(Clone, Debug, PartialEq)]
pub struct Evidence {
    /// α.
    pub alpha: f64,
    /// β.
    pub beta: f64,
    /// ln p(t | α, β), summed over the modality's outputs.
    pub log_evidence: f64,
    /// Iterations to the fixed point.
    pub iterations: usize,
}

/// The eigendecomposition of XcᵀXc, eigenvalues clamped at 0 (rounding leaves −1e-16s).
pub fn eigen(gram: DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let e = SymmetricEigen::new(gram);
    let vals = e.eigenvalues.iter().map(|l| l.max(0.0)).collect();
    (e.eigenvectors, vals)
}

/// Type-II maximum likelihood of (α, β) for outputs sharing one prior and one noise level.
/// `r[j]` = Qᵀ Xcᵀ t_j and `tt[j]` = ‖t_j‖² for each output j (t centred), λ the eigenvalues,
/// n the samples (one degree of freedom went to the centring).
pub fn maximise_evidence(r: &[Vec<f64>], tt: &[f64], eigvals: &[f64], n: usize) -> Evidence {
    let outputs = r.len() as f64;
    let dof = n as f64 - 1.0;
    let total: f64 = tt.iter().sum();
    // Start from a prior as wide as the data and the noise as large as the signal.
    let (mut alpha, mut beta) = (1.0, (outputs * dof / total.max(1e-300)).min(CAP));
    let mut iterations = 0;
    for it in 1..=MAX_ITERATIONS {
        iterations = it;
        let (gamma, mm, res) = fit_at(r, tt, eigvals, alpha, beta);
        let new_alpha = (outputs * gamma / mm.max(1e-300)).clamp(1.0 / CAP, CAP);
        let new_beta = (outputs * (dof - gamma).max(1e-9) / res.max(1e-300)).clamp(1.0 / CAP, CAP);
        let converged = ((new_alpha - alpha).abs() <= TOLERANCE * alpha)
            && ((new_beta - beta).abs() <= TOLERANCE * beta);
        (alpha, beta) = (new_alpha, new_beta);
        if converged {
            break;
        }
    }
    Evidence {
        alpha,
        beta,
        log_evidence: log_evidence(r, tt, eigvals, n, alpha, beta),
        iterations,
    }
}

/// Precisions the evidence may choose: beyond them the data says nothing more.
const CAP: f64 = 1e12;
const MAX_ITERATIONS: usize = 500;
const TOLERANCE: f64 = 1e-10;

/// (γ, Σ_j ‖m_j‖², Σ_j ‖t_j − Xc m_j‖²) at (α, β).
fn fit_at(r: &[Vec<f64>], tt: &[f64], eigvals: &[f64], alpha: f64, beta: f64) -> (f64, f64, f64) {
    let gamma: f64 = eigvals.iter().map(|l| beta * l / (alpha + beta * l)).sum();
    let (mut mm, mut res) = (0.0, 0.0);
    for (rj, &t2) in r.iter().zip(tt) {
        let mut fit = t2;
        for (&ri, &l) in rj.iter().zip(eigvals) {
            let mi = beta * ri / (alpha + beta * l);
            mm += mi * mi;
            fit += -2.0 * mi * ri + l * mi * mi;
        }
        res += fit.max(0.0);
    }
    (gamma, mm, res)
}

/// ln p(t | α, β) summed over the outputs (PRML eq. 3.86), with n − 1 effective samples.
pub fn log_evidence(
    r: &[Vec<f64>],
    tt: &[f64],
    eigvals: &[f64],
    n: usize,
    alpha: f64,
    beta: f64,
) -> f64 {
    let (_, mm, res) = fit_at(r, tt, eigvals, alpha, beta);
    let (d, dof) = (eigvals.len() as f64, n as f64 - 1.0);
    let log_det: f64 = eigvals.iter().map(|l| (alpha + beta * l).ln()).sum();
    let per_output = 0.5 * d * alpha.ln() + 0.5 * dof * beta.ln()
        - 0.5 * log_det
        - 0.5 * dof * (2.0 * std::f64::consts::PI).ln();
    r.len() as f64 * per_output - 0.5 * beta * res - 0.5 * alpha * mm
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y = 2x + noise on 3 points: S and the mean by hand.
    #[test]
    fn posterior_of_one_input_matches_the_hand_solution() {
        // Centred x: −1, 0, 1 (XcᵀXc = 2); t centred: −2.1, 0.1, 2.0 (Xcᵀt = 4.1).
        let (alpha, beta) = (0.5, 4.0);
        let r = vec![vec![4.1]];
        let e = fit_at(&r, &[2.1f64.powi(2) + 0.01 + 4.0], &[2.0], alpha, beta);
        // m = β Xᵀt / (α + β XᵀX) = 16.4 / 8.5.
        let m = 16.4 / 8.5;
        assert!((e.1 - m * m).abs() < 1e-12);
        let p = Posterior::new(
            vec![0.0],
            DMatrix::from_element(1, 1, 1.0),
            vec![2.0],
            vec![alpha],
            vec![beta],
            3,
        )
        .unwrap();
        // At x̃ = 2: (1 + 1/3)/β + 4/(α + 2β).
        let mut z = [0.0];
        p.project(&[2.0], &mut z);
        let want = (4.0 / 3.0) / 4.0 + 4.0 / 8.5;
        assert!((p.predictive_variance(0, &z) - want).abs() < 1e-12);
    }
}
