//! The files users keep (shared/DESIGN.md §6), as plain serde types: the world model and the
//! checkpoint. Reading, checksumming and atomic writing are the shell's (`services::files`).
//!
//! World model: `{"format": "aicgait-world-model", "version": 1, "n": N, "m": M, "c": C,
//! "models": [{"base_gait": [N][C], "bias": [M][C], "weights": [M*C][N*C]}], "provenance":
//! {...}, "checksum": "crc32:…"}`, weights row m·C + c, column n·C + d. Fields a reader does not
//! know are ignored.

use crate::bayes::Posterior;
use crate::controller::ControllerState;
use crate::model::ForwardModel;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// `format` of a world-model file.
pub const WORLD_MODEL_FORMAT: &str = "aicgait-world-model";
/// `format` of a checkpoint.
pub const CHECKPOINT_FORMAT: &str = "aicgait-checkpoint";
/// The files' version.
pub const FORMAT_VERSION: u32 = 1;

/// A world model's file form (docs/FORMATS.md).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct WorldModel {
    /// [`WORLD_MODEL_FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// Motors (N).
    pub n: usize,
    /// Sensors (M).
    pub m: usize,
    /// Phase segments (C).
    pub c: usize,
    /// The models, in increment order.
    pub models: Vec<ModelRecord>,
    /// Where it came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
    /// `crc32:xxxxxxxx` over its numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

/// One model, as rows.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ModelRecord {
    /// u', N rows of C.
    pub base_gait: Vec<Vec<f64>>,
    /// b, M rows of C.
    pub bias: Vec<Vec<f64>>,
    /// W, M·C rows of N·C.
    pub weights: Vec<Vec<f64>>,
    /// What the model knows about its weights, when fitted by the evidence (absent: a ridge
    /// fit, which knows nothing of it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posterior: Option<PosteriorRecord>,
}

/// A model's posterior (gait::bayes::Posterior), as rows.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PosteriorRecord {
    /// x̄, N·C.
    pub x_mean: Vec<f64>,
    /// Q, N·C rows of N·C: row k, column i is entry k of eigenvector i.
    pub eigvecs: Vec<Vec<f64>>,
    /// λ, N·C.
    pub eigvals: Vec<f64>,
    /// α per modality, M.
    pub alpha: Vec<f64>,
    /// β per modality, M.
    pub beta: Vec<f64>,
    /// Samples it was fitted on.
    pub samples: usize,
}

impl PosteriorRecord {
    fn of(p: &Posterior) -> Self {
        let q = p.eigvecs();
        PosteriorRecord {
            x_mean: p.x_mean().to_vec(),
            eigvecs: (0..q.nrows())
                .map(|r| q.row(r).iter().copied().collect())
                .collect(),
            eigvals: p.eigvals().to_vec(),
            alpha: p.alpha().to_vec(),
            beta: p.beta().to_vec(),
            samples: p.samples(),
        }
    }

    fn numbers(&self) -> impl Iterator<Item = f64> + '_ {
        self.x_mean
            .iter()
            .chain(self.eigvecs.iter().flatten())
            .chain(&self.eigvals)
            .chain(&self.alpha)
            .chain(&self.beta)
            .copied()
    }

    fn to_posterior(&self, nc: usize, m: usize, field: &str) -> Result<Posterior, String> {
        let q = flatten(&self.eigvecs, nc, nc, &format!("{field}.eigvecs"))?;
        let vector = |v: &[f64], len: usize, name: &str| {
            flatten(&[v.to_vec()], 1, len, &format!("{field}.{name}"))
        };
        Posterior::new(
            vector(&self.x_mean, nc, "x_mean")?,
            DMatrix::from_row_slice(nc, nc, &q),
            vector(&self.eigvals, nc, "eigvals")?,
            vector(&self.alpha, m, "alpha")?,
            vector(&self.beta, m, "beta")?,
            self.samples,
        )
        .map_err(|e| format!("`{field}`: {e}"))
    }
}

/// Where a world model came from. Every field is optional for a reader.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(default)]
pub struct Provenance {
    /// The preset it was bootstrapped with.
    pub preset: Option<String>,
    /// The robot (a name or a file).
    pub robot: Option<String>,
    /// `crc32:…` of the robot file's text.
    pub robot_hash: Option<String>,
    /// Joint names, in motor order.
    pub joint_names: Vec<String>,
    /// Sensor names, in modality order.
    pub sensor_names: Vec<String>,
    /// Their units.
    pub sensor_units: Vec<String>,
    /// The regression's λ.
    pub ridge: Option<f64>,
    /// The physics engine it was learned on (`rapier`, `mujoco`; none for a real robot).
    pub engine: Option<String>,
    /// The run's seed.
    pub seed: Option<u64>,
    /// Babbling periods each model was fitted on.
    pub samples_per_model: Vec<usize>,
    /// Free text: what produced the file.
    pub note: Option<String>,
}

/// The controller's state together with its world model: enough to continue exactly.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// The preset's name.
    pub preset: String,
    /// The ablation it ran.
    pub ablation: crate::preset::Ablation,
    /// The run's seed.
    pub seed: u64,
    /// The world model.
    pub world_model: WorldModel,
    /// The controller's state.
    pub state: ControllerState,
    /// `crc32:xxxxxxxx` over the state's JSON and the world model's numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

impl WorldModel {
    /// The file form of models (sizes taken from the first; all must agree).
    pub fn from_models(
        (n, m, c): (usize, usize, usize),
        models: &[ForwardModel],
        provenance: Option<Provenance>,
    ) -> Self {
        let records = models
            .iter()
            .map(|f| ModelRecord {
                base_gait: f.base_gait().chunks(c).map(<[f64]>::to_vec).collect(),
                bias: f.bias().chunks(c).map(<[f64]>::to_vec).collect(),
                weights: (0..m * c)
                    .map(|r| f.weights().row(r).iter().copied().collect())
                    .collect(),
                posterior: f.posterior().map(PosteriorRecord::of),
            })
            .collect();
        WorldModel {
            format: WORLD_MODEL_FORMAT.into(),
            version: FORMAT_VERSION,
            n,
            m,
            c,
            models: records,
            provenance,
            checksum: None,
        }
    }

    /// Every number of every model, in file order: the input of the checksum.
    pub fn numbers(&self) -> impl Iterator<Item = f64> + '_ {
        self.models.iter().flat_map(|r| {
            r.base_gait
                .iter()
                .chain(&r.bias)
                .chain(&r.weights)
                .flat_map(|row| row.iter().copied())
                .chain(r.posterior.iter().flat_map(PosteriorRecord::numbers))
        })
    }

    /// The runtime models, after checking the header, every shape and every number; the
    /// error names the field.
    pub fn to_models(&self) -> Result<Vec<ForwardModel>, String> {
        if self.format != WORLD_MODEL_FORMAT {
            return Err(format!(
                "`format` is \"{}\", expected \"{WORLD_MODEL_FORMAT}\"",
                self.format
            ));
        }
        if self.version != FORMAT_VERSION {
            return Err(format!(
                "`version` is {}, this build reads version {FORMAT_VERSION}",
                self.version
            ));
        }
        let (n, m, c) = (self.n, self.m, self.c);
        self.models
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let base_gait = flatten(&r.base_gait, n, c, &format!("models[{i}].base_gait"))?;
                let bias = flatten(&r.bias, m, c, &format!("models[{i}].bias"))?;
                let w = flatten(&r.weights, m * c, n * c, &format!("models[{i}].weights"))?;
                let weights = DMatrix::from_row_slice(m * c, n * c, &w);
                let model = ForwardModel::new((n, m, c), base_gait, bias, weights)
                    .map_err(|e| format!("models[{i}]: {e}"))?;
                match &r.posterior {
                    None => Ok(model),
                    Some(p) => model
                        .with_posterior(p.to_posterior(
                            n * c,
                            m,
                            &format!("models[{i}].posterior"),
                        )?)
                        .map_err(|e| format!("models[{i}].posterior: {e}")),
                }
            })
            .collect()
    }
}

/// Row-major flattening of `rows` × `cols` numbers, naming the field on a bad shape or number.
fn flatten(data: &[Vec<f64>], rows: usize, cols: usize, field: &str) -> Result<Vec<f64>, String> {
    if data.len() != rows {
        return Err(format!(
            "`{field}` has {} rows, expected {rows}",
            data.len()
        ));
    }
    let mut out = Vec::with_capacity(rows * cols);
    for (r, row) in data.iter().enumerate() {
        if row.len() != cols {
            return Err(format!(
                "`{field}[{r}]` has {} entries, expected {cols}",
                row.len()
            ));
        }
        if let Some(k) = row.iter().position(|x| !x.is_finite()) {
            return Err(format!("`{field}[{r}][{k}]` is not a finite number"));
        }
        out.extend_from_slice(row);
    }
    Ok(out)
}
