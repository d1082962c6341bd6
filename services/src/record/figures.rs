//! The data of the paper's figures, read off a recording (`gaitctl report` draws them): every
//! series is what the recording holds, point for point, so a test can check a figure's data
//! against the file rather than trust an image.

use super::channels::{raw_topic, stage_name};
use super::reader::{self, Item, ReadError};
use ipc_schema::frames::{MotorCommand, Odometry, Tick};
use ipc_schema::supervision::AicStatus;
use ipc_schema::wire::Frame;
use serde::Serialize;
use std::path::Path;

/// A stretch of one stage, for Fig. 2's bands.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct StageSpan {
    /// `babble`, `track` or `deploy`.
    pub stage: String,
    /// Its increment.
    pub increment: u32,
    /// From, s.
    pub from_s: f64,
    /// To, s.
    pub to_s: f64,
}

/// One modality's reference and estimate over time (Fig. 4 left).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ModalitySeries {
    /// Its name.
    pub name: String,
    /// Its unit.
    pub unit: String,
    /// (t s, y_ref).
    pub reference: Vec<(f64, f64)>,
    /// (t s, x*).
    pub estimate: Vec<(f64, f64)>,
}

/// One gait period's command in a leg's coxa/femur plane (Fig. 3).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct GaitLoop {
    /// The tick the period starts at.
    pub from_tick: u64,
    /// (coxa v, femur v), one per tick.
    pub points: Vec<(f64, f64)>,
}

/// One model's phase × phase weights of a sensor against a joint (Fig. 6).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct WeightMap {
    /// The model, from 1.
    pub model: usize,
    /// cells[c][d]: the weight of the joint in motor phase d on the sensor in phase c.
    pub cells: Vec<Vec<f64>>,
    /// supported[c][d]: the weight is over twice its posterior std, so the data supports the
    /// coupling (a Bayesian model's; empty for a ridge fit).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub supported: Vec<Vec<bool>>,
}

/// Everything `gaitctl report` draws.
#[derive(Clone, Debug, Serialize, PartialEq, Default)]
pub struct Figures {
    /// Fig. 2: (t s, distance to the goal m), one per status.
    pub goal_distance: Vec<(f64, f64)>,
    /// Fig. 2: the stages.
    pub stages: Vec<StageSpan>,
    /// Fig. 4 left: the pose modalities' references and estimates.
    pub modalities: Vec<ModalitySeries>,
    /// Fig. 4 left: (t s, ‖u‖).
    pub gait_norm: Vec<(f64, f64)>,
    /// Fig. 4 right: (x, y, heading) per odometry frame.
    pub trajectory: Vec<(f64, f64, f64)>,
    /// Fig. 4 right: the goals, in order.
    pub goals: Vec<(f64, f64)>,
    /// Fig. 3: the leg and its joints.
    pub gait_leg: String,
    /// Fig. 3: the first period after the first model joined (or the first), and the last.
    pub gaits: Vec<GaitLoop>,
    /// Fig. 6: the sensor and the joint.
    pub weight_pair: (String, String),
    /// Fig. 6: each model of the last world model attached.
    pub weight_maps: Vec<WeightMap>,
    /// Each file as read: what it held, what is damaged, where it was cut.
    pub files: Vec<reader::FileSummary>,
}

/// Which leg Fig. 3 draws and which joint Fig. 6 maps (default: the right-middle leg, R2).
#[derive(Clone, Debug)]
pub struct FigureChoice {
    /// The leg of Fig. 3 (its coxa and femur).
    pub leg: usize,
    /// The joint of Fig. 6 (motor index).
    pub joint: usize,
    /// The sensor of Fig. 6 (modality index; heading velocity by default).
    pub sensor: usize,
}

impl Default for FigureChoice {
    fn default() -> Self {
        FigureChoice {
            leg: 4,
            joint: 4 * 3 + 1,
            sensor: gait::sensors::HEAD,
        }
    }
}

/// The figures of the run at `path`; `progress` is told each file as it is read.
pub fn figures(
    path: &Path,
    choice: &FigureChoice,
    mut progress: impl FnMut(&Path),
) -> Result<Figures, ReadError> {
    let mut f = Figures::empty(choice);
    let (status_topic, odo_topic, cmd_topic, tick_topic) = (
        raw_topic::<AicStatus>(),
        raw_topic::<Odometry>(),
        raw_topic::<MotorCommand>(),
        raw_topic::<Tick>(),
    );
    let mut t0: Option<u64> = None;
    let mut first_model_tick: Option<u64> = None;
    let mut periods: Vec<u64> = Vec::new();
    let mut commands: Vec<(u64, f64, f64)> = Vec::new();
    let mut last_wm: Option<Vec<u8>> = None;
    let (coxa, femur) = (choice.leg * 3, choice.leg * 3 + 1);
    for file in reader::files_of(path)? {
        progress(&file);
        let read = reader::read(&file, |item| match item {
            Item::Message {
                topic,
                publish_ns,
                data,
                ..
            } => {
                let mut t = |ns: u64| (ns.saturating_sub(*t0.get_or_insert(ns))) as f64 * 1e-9;
                if topic == status_topic {
                    let Some(s) = AicStatus::from_bytes(data) else {
                        return;
                    };
                    add_status(&mut f, &s, t(publish_ns));
                    if s.models > 0 {
                        first_model_tick.get_or_insert(s.tick);
                    }
                } else if topic == odo_topic {
                    if let Some(o) = Odometry::from_bytes(data) {
                        f.trajectory.push((o.x, o.y, o.heading));
                    }
                } else if topic == tick_topic {
                    if let Some(k) = Tick::from_bytes(data).filter(|k| k.p == 0) {
                        periods.push(k.k);
                    }
                } else if topic == cmd_topic
                    && let Some(c) = MotorCommand::from_bytes(data)
                    && (c.n as usize) > femur
                {
                    commands.push((c.tick, c.v[coxa], c.v[femur]));
                }
            }
            Item::Attachment { name, data, .. } if name.starts_with("world_model") => {
                last_wm = Some(data.to_vec());
            }
            _ => {}
        })?;
        f.files.extend(read);
    }
    f.gaits = gait_loops(&periods, &commands, first_model_tick);
    if let Some(bytes) = last_wm {
        f.weight_maps = weight_maps(&bytes, choice);
    }
    Ok(f)
}

impl Figures {
    /// No data yet: the series named, for `choice`.
    fn empty(choice: &FigureChoice) -> Figures {
        let mut f = Figures {
            gait_leg: gait::sensors::LEGS
                .get(choice.leg)
                .map_or("?".into(), |l| l.to_string()),
            weight_pair: (
                gait::sensors::sensor_name(choice.sensor),
                gait::sensors::joint_name(choice.joint),
            ),
            ..Figures::default()
        };
        for m in 0..gait::sensors::POSE_MODALITIES {
            f.modalities.push(ModalitySeries {
                name: gait::sensors::sensor_name(m),
                unit: gait::sensors::sensor_unit(m).into(),
                reference: Vec::new(),
                estimate: Vec::new(),
            });
        }
        f
    }
}

/// The aic's status `s` at `ts` seconds into the run: Fig. 2's distance and stages, Fig. 4's
/// series and goals.
fn add_status(f: &mut Figures, s: &AicStatus, ts: f64) {
    f.goal_distance.push((ts, s.goal_distance));
    f.gait_norm.push((ts, s.gait_norm));
    for (m, series) in f.modalities.iter_mut().enumerate() {
        series.reference.push((ts, s.reference[m]));
        series.estimate.push((ts, s.estimate[m]));
    }
    let goal = (s.goal[0], s.goal[1]);
    if f.goals.last() != Some(&goal) {
        f.goals.push(goal);
    }
    let name = stage_name(s.stage);
    match f.stages.last_mut() {
        Some(span) if span.stage == name && span.increment == s.increment => span.to_s = ts,
        _ => f.stages.push(StageSpan {
            stage: name.into(),
            increment: s.increment,
            from_s: ts,
            to_s: ts,
        }),
    }
}

/// The first period (after the first model joined, if one did) and the last complete one.
fn gait_loops(periods: &[u64], commands: &[(u64, f64, f64)], after: Option<u64>) -> Vec<GaitLoop> {
    let mut starts: Vec<u64> = periods.to_vec();
    starts.sort_unstable();
    starts.dedup();
    let spans: Vec<(u64, u64)> = starts.windows(2).map(|w| (w[0], w[1])).collect();
    let first = spans
        .iter()
        .find(|(a, _)| after.is_none_or(|k| *a >= k))
        .or(spans.first());
    let last = spans.last();
    let mut by_tick: Vec<&(u64, f64, f64)> = commands.iter().collect();
    by_tick.sort_by_key(|c| c.0);
    by_tick.dedup_by_key(|c| c.0);
    let gait = |&(a, b): &(u64, u64)| GaitLoop {
        from_tick: a,
        points: by_tick
            .iter()
            .filter(|c| c.0 >= a && c.0 < b)
            .map(|c| (c.1, c.2))
            .collect(),
    };
    first
        .into_iter()
        .chain(last.filter(|l| Some(*l) != first))
        .map(gait)
        .collect()
}

/// Fig. 6's maps from a world model's file form.
fn weight_maps(bytes: &[u8], choice: &FigureChoice) -> Vec<WeightMap> {
    let Ok(wm) = serde_json::from_slice::<gait::world_model::WorldModel>(bytes) else {
        return Vec::new();
    };
    let c = wm.c;
    let models = wm.to_models().unwrap_or_default();
    wm.models
        .iter()
        .enumerate()
        .map(|(i, model)| WeightMap {
            model: i + 1,
            supported: models
                .get(i)
                .and_then(|f| f.posterior())
                .map(|p| {
                    let mut std = vec![0.0; wm.n * c];
                    p.weight_std(choice.sensor, &mut std);
                    (0..c)
                        .map(|row| {
                            let w =
                                |d: usize| models[i].weight(choice.sensor, row, choice.joint, d);
                            (0..c)
                                .map(|d| w(d).abs() > 2.0 * std[choice.joint * c + d])
                                .collect()
                        })
                        .collect()
                })
                .unwrap_or_default(),
            cells: (0..c)
                .map(|row| {
                    (0..c)
                        .map(|d| {
                            model
                                .weights
                                .get(choice.sensor * c + row)
                                .and_then(|r| r.get(choice.joint * c + d))
                                .copied()
                                .unwrap_or(f64::NAN)
                        })
                        .collect()
                })
                .collect(),
        })
        .collect()
}
