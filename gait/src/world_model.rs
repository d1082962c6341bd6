//! The files users keep (shared/DESIGN.md §6), as plain serde types: the world model and the
//! checkpoint. Reading, checksumming and atomic writing are the shell's (`services::files`).
//!
//! World model: `{"format": "aicgait-world-model", "version": 1, "n": N, "m": M, "c": C,
//! "models": [{"base_gait": [N][C], "bias": [M][C], "weights": [M*C][N*C]}], "provenance":
//! {...}, "checksum": "crc32:…"}`, weights row m·C + c, column n·C + d. Fields a reader does not
//! know are ignored.

use crate::controller::ControllerState;
use crate::model::ForwardModel;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

pub const WORLD_MODEL_FORMAT: &str = "aicgait-world-model";
pub const CHECKPOINT_FORMAT: &str = "aicgait-checkpoint";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct WorldModel {
    pub format: String,
    pub version: u32,
    pub n: usize,
    pub m: usize,
    pub c: usize,
    pub models: Vec<ModelRecord>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ModelRecord {
    pub base_gait: Vec<Vec<f64>>,
    pub bias: Vec<Vec<f64>>,
    pub weights: Vec<Vec<f64>>,
}

/// Where a world model came from. Every field is optional for a reader.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(default)]
pub struct Provenance {
    pub preset: Option<String>,
    pub robot: Option<String>,
    pub robot_hash: Option<String>,
    pub joint_names: Vec<String>,
    pub sensor_names: Vec<String>,
    pub sensor_units: Vec<String>,
    pub ridge: Option<f64>,
    pub seed: Option<u64>,
    pub samples_per_model: Vec<usize>,
    /// Free text: what produced the file.
    pub note: Option<String>,
}

/// The controller's state together with its world model: enough to continue exactly.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub format: String,
    pub version: u32,
    pub preset: String,
    pub ablation: crate::preset::Ablation,
    pub seed: u64,
    pub world_model: WorldModel,
    pub state: ControllerState,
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
                ForwardModel::new((n, m, c), base_gait, bias, weights)
                    .map_err(|e| format!("models[{i}]: {e}"))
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
