//! What a world model learned, in words (`gaitctl model inspect`): the paper's
//! interpretability claim, made usable. Each weight w[m,c; n,d] says how much sensor m at
//! phase c moves per unit of motor n's command at phase d; the strongest ones tell what the
//! robot learned.

use gait::ForwardModel;
use gait::sensors::{self, POSE_MODALITIES};
use gait::world_model::WorldModel;
use serde::Serialize;

/// One weight, named.
#[derive(Clone, Debug, Serialize)]
pub struct Coupling {
    /// The sensor (modality) it predicts.
    pub sensor: String,
    /// At this phase segment.
    pub sensor_phase: usize,
    /// The motor (joint) whose command moves it.
    pub motor: String,
    /// At this phase segment.
    pub motor_phase: usize,
    /// Sensor units per unit of normalised command.
    pub weight: f64,
    /// The sensor's unit.
    pub unit: String,
    /// The weight over its posterior standard deviation (a Bayesian model's): above 2 the
    /// data supports the coupling.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z: Option<f64>,
}

/// What the evidence chose for one modality of a Bayesian model (gait::bayes).
#[derive(Clone, Debug, Serialize)]
pub struct ModalityEvidence {
    /// The sensor (modality).
    pub sensor: String,
    /// 1/√α: how large the prior lets a weight be, in the sensor's unit per command unit.
    pub prior_std: f64,
    /// 1/√β: the noise the model cannot explain, in the sensor's unit.
    pub noise_std: f64,
    /// γ: the couplings the data supports per output, of N·C.
    pub effective_parameters: f64,
    /// Weights over twice their posterior std, of the modality's C·N·C.
    pub supported: usize,
}

/// One model of a world model.
#[derive(Clone, Debug, Serialize)]
pub struct ModelReport {
    /// From 1.
    pub index: usize,
    /// The samples it was fitted on, if the provenance says.
    pub samples: Option<usize>,
    /// max |u'| of its base gait.
    pub base_gait_max_abs: f64,
    /// max |w|.
    pub weights_max_abs: f64,
    /// The strongest couplings: per pose modality, then over all efforts.
    pub couplings: Vec<Coupling>,
    /// Per modality, what the evidence chose (empty for a ridge fit).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub evidence: Vec<ModalityEvidence>,
}

struct Names {
    joints: Vec<String>,
    sensors: Vec<String>,
    units: Vec<String>,
}

/// Per model of `wm` (whose models are `models`), the `top` strongest couplings per pose
/// modality and over the efforts, named as its provenance names the joints and sensors.
pub fn inspect(wm: &WorldModel, models: &[ForwardModel], top: usize) -> Vec<ModelReport> {
    let prov = wm.provenance.clone().unwrap_or_default();
    let pick =
        |given: &Vec<String>, count: usize, default: &dyn Fn(usize) -> String| -> Vec<String> {
            if given.len() == count {
                given.clone()
            } else {
                (0..count).map(default).collect()
            }
        };
    let names = Names {
        joints: pick(&prov.joint_names, wm.n, &sensors::joint_name),
        sensors: pick(&prov.sensor_names, wm.m, &sensors::sensor_name),
        units: pick(&prov.sensor_units, wm.m, &|m| {
            sensors::sensor_unit(m).to_string()
        }),
    };
    models
        .iter()
        .enumerate()
        .map(|(i, f)| ModelReport {
            index: i + 1,
            samples: prov.samples_per_model.get(i).copied(),
            base_gait_max_abs: f.base_gait().iter().fold(0.0, |a: f64, x| a.max(x.abs())),
            weights_max_abs: f.weights().iter().fold(0.0, |a: f64, x| a.max(x.abs())),
            couplings: strongest(f, &names, top),
            evidence: evidence(f, &names),
        })
        .collect()
}

/// Per modality of a Bayesian model, its precisions and how many couplings the data supports.
fn evidence(f: &ForwardModel, names: &Names) -> Vec<ModalityEvidence> {
    let Some(p) = f.posterior() else {
        return Vec::new();
    };
    let (n, m, c) = f.sizes();
    let mut std = vec![0.0; n * c];
    (0..m)
        .map(|s| {
            p.weight_std(s, &mut std);
            let supported = (0..c)
                .flat_map(|sc| (0..n * c).map(move |k| (sc, k)))
                .filter(|&(sc, k)| f.weights()[(s * c + sc, k)].abs() > 2.0 * std[k])
                .count();
            ModalityEvidence {
                sensor: names.sensors[s].clone(),
                prior_std: 1.0 / p.alpha()[s].sqrt(),
                noise_std: 1.0 / p.beta()[s].sqrt(),
                effective_parameters: p.effective_parameters(s),
                supported,
            }
        })
        .collect()
}

/// The `top` largest |w| for each pose modality, then the `top` largest over all efforts.
fn strongest(f: &ForwardModel, names: &Names, top: usize) -> Vec<Coupling> {
    let (n, m, c) = f.sizes();
    let groups: Vec<Vec<usize>> = (0..POSE_MODALITIES.min(m))
        .map(|s| vec![s])
        .chain(std::iter::once((POSE_MODALITIES..m).collect()))
        .collect();
    let mut out = Vec::new();
    let mut std = vec![0.0; n * c];
    for group in groups.iter().filter(|g| !g.is_empty()) {
        let mut all: Vec<(usize, usize, usize, usize, f64)> = Vec::new();
        for &s in group {
            for sc in 0..c {
                for mo in 0..n {
                    for md in 0..c {
                        all.push((s, sc, mo, md, f.weight(s, sc, mo, md)));
                    }
                }
            }
        }
        all.sort_by(|a, b| b.4.abs().total_cmp(&a.4.abs()));
        for &(s, sc, mo, md, w) in all.iter().take(top) {
            let z = f.posterior().map(|p| {
                p.weight_std(s, &mut std);
                w / std[mo * c + md]
            });
            out.push(Coupling {
                z,
                sensor: names.sensors[s].clone(),
                sensor_phase: sc,
                motor: names.joints[mo].clone(),
                motor_phase: md,
                weight: w,
                unit: names.units[s].clone(),
            });
        }
    }
    out
}
