//! The linear forward model of eq. (1):
//! f[m,c](ū) = b[m,c] + Σ_{n,d} w[m,c; n,d] (ū[n,d] − u'[n,d]).

use nalgebra::DMatrix;

/// One model of the world model: base gait u' (N·C), bias b (M·C), weights w (M·C × N·C).
#[derive(Clone, Debug, PartialEq)]
pub struct ForwardModel {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) c: usize,
    pub(crate) base_gait: Vec<f64>,
    pub(crate) bias: Vec<f64>,
    /// Row m·C + c, column n·C + d; column-major, so each column is contiguous.
    pub(crate) weights: DMatrix<f64>,
    /// The same weights row-major (the transpose, column-major), built once: eq. (7)'s
    /// product wᵀe then streams contiguous memory exactly as eq. (1)'s product does.
    weights_t: Vec<f64>,
    /// What it knows about its weights, when fitted by the evidence (crate::bayes).
    pub(crate) posterior: Option<Box<crate::bayes::Posterior>>,
}

/// The largest magnitude a model's number may have: fitted models hold numbers below 1.
pub const PLAUSIBLE: f64 = 1e6;

/// Sizes that do not fit together, or numbers no fitted model holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShapeError(pub String);

impl std::fmt::Display for ShapeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ShapeError {}

impl ForwardModel {
    /// A model of sizes (N, M, C) from its base gait, bias and weights, checked.
    pub fn new(
        (n, m, c): (usize, usize, usize),
        base_gait: Vec<f64>,
        bias: Vec<f64>,
        weights: DMatrix<f64>,
    ) -> Result<Self, ShapeError> {
        if base_gait.len() != n * c {
            return Err(ShapeError(format!(
                "base gait has {} entries, expected N·C = {}",
                base_gait.len(),
                n * c
            )));
        }
        if bias.len() != m * c {
            return Err(ShapeError(format!(
                "bias has {} entries, expected M·C = {}",
                bias.len(),
                m * c
            )));
        }
        if weights.shape() != (m * c, n * c) {
            return Err(ShapeError(format!(
                "weights are {}×{}, expected M·C × N·C = {}×{}",
                weights.nrows(),
                weights.ncols(),
                m * c,
                n * c
            )));
        }
        let finite = base_gait
            .iter()
            .chain(&bias)
            .chain(weights.iter())
            .all(|x| x.is_finite());
        if !finite {
            return Err(ShapeError("the model holds a NaN or an infinity".into()));
        }
        // Fitted models hold numbers below 1 in magnitude; a finite 1e308 would overflow
        // eq. (6) and poison the estimate for good.
        let implausible = |what: &str, v: &[f64]| {
            v.iter().position(|x| x.abs() > PLAUSIBLE).map(|i| {
                ShapeError(format!(
                    "{what}[{i}] = {:e} is beyond ±{PLAUSIBLE:e}, more than any fitted model holds",
                    v[i]
                ))
            })
        };
        if let Some(e) = implausible("base_gait", &base_gait).or_else(|| implausible("bias", &bias))
        {
            return Err(e);
        }
        if let Some(i) = weights.iter().position(|x| x.abs() > PLAUSIBLE) {
            let (r, k) = (i % weights.nrows(), i / weights.nrows());
            return Err(ShapeError(format!(
                "weights[{r}][{k}] = {:e} is beyond ±{PLAUSIBLE:e}, more than any fitted model holds",
                weights[(r, k)]
            )));
        }
        let weights_t = weights.transpose().as_slice().to_vec();
        Ok(ForwardModel {
            n,
            m,
            c,
            base_gait,
            bias,
            weights,
            weights_t,
            posterior: None,
        })
    }

    /// The same model, carrying its posterior (its sizes checked against the model's).
    pub fn with_posterior(mut self, p: crate::bayes::Posterior) -> Result<Self, ShapeError> {
        if p.inputs() != self.n * self.c || p.alpha().len() != self.m {
            return Err(ShapeError(format!(
                "posterior over {} inputs and {} modalities, the model has N·C = {} and M = {}",
                p.inputs(),
                p.alpha().len(),
                self.n * self.c,
                self.m
            )));
        }
        self.posterior = Some(Box::new(p));
        Ok(self)
    }

    /// Its posterior, when fitted by the evidence.
    pub fn posterior(&self) -> Option<&crate::bayes::Posterior> {
        self.posterior.as_deref()
    }

    /// (N, M, C).
    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.n, self.m, self.c)
    }

    /// The base gait u' it was babbled around (N·C).
    pub fn base_gait(&self) -> &[f64] {
        &self.base_gait
    }

    /// The bias b (M·C).
    pub fn bias(&self) -> &[f64] {
        &self.bias
    }

    /// The weights W (M·C × N·C).
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.weights
    }

    /// w[m,c; n,d].
    pub fn weight(&self, m: usize, c: usize, n: usize, d: usize) -> f64 {
        self.weights[(m * self.c + c, n * self.c + d)]
    }

    /// out = f(ū), eq. (1). `dx` is scratch of N·C entries.
    pub fn predict(&self, ubar: &[f64], dx: &mut [f64], out: &mut [f64]) {
        for ((d, &u), &b) in dx.iter_mut().zip(ubar).zip(&self.base_gait) {
            *d = u - b;
        }
        out.copy_from_slice(&self.bias);
        accumulate_columns(self.weights.as_slice(), dx, out);
    }

    /// out[j] = Σ_i w[i, j] e[i]: the transpose product that eq. (7) needs.
    pub fn transpose_times(&self, e: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        accumulate_columns(&self.weights_t, e, out);
    }
}

/// out += A x for A column-major with out.len() rows: the sum for each output runs over the
/// columns in order, (((o + a₀x₀) + a₁x₁) + …), whatever the blocking. `BLOCK` columns share one
/// pass over `out`, so `out` is loaded and stored that much less often; the loop is bound by
/// streaming A from cache (docs/RESULTS.md).
fn accumulate_columns(a: &[f64], x: &[f64], out: &mut [f64]) {
    accumulate_blocked::<BLOCK>(a, x, out);
}

const BLOCK: usize = 8;

fn accumulate_blocked<const K: usize>(a: &[f64], x: &[f64], out: &mut [f64]) {
    let rows = out.len();
    debug_assert_eq!(a.len(), rows * x.len());
    let mut blocks = a.chunks_exact(K * rows).zip(x.chunks_exact(K));
    for (cols, d) in &mut blocks {
        let c: [&[f64]; K] = std::array::from_fn(|k| &cols[k * rows..(k + 1) * rows]);
        for (i, o) in out.iter_mut().enumerate() {
            let mut s = *o;
            for k in 0..K {
                s += c[k][i] * d[k];
            }
            *o = s;
        }
    }
    let done = x.len() - x.len() % K;
    for (col, &d) in a[done * rows..].chunks_exact(rows).zip(&x[done..]) {
        for (o, &a0) in out.iter_mut().zip(col) {
            *o += a0 * d;
        }
    }
}
