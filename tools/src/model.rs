//! `gaitctl model inspect`: the paper's interpretability claim, made usable. Each weight
//! w[m,c; n,d] says how much sensor m at phase c moves per unit of motor n's command at phase d;
//! the strongest ones, in words, tell what the robot learned.

use crate::error::CliError;
use clap::Subcommand;
use gait::ForwardModel;
use gait::sensors::{self, POSE_MODALITIES};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// `gaitctl model …`.
#[derive(Subcommand)]
pub enum ModelCommand {
    /// Sizes, provenance and, per model, the strongest couplings in words.
    Inspect {
        #[arg(value_name = "WM.json")]
        world_model: PathBuf,
        /// Couplings listed per pose modality (and for the joint efforts together).
        #[arg(long, default_value_t = 3)]
        top: usize,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `gaitctl model` command.
pub fn run(cmd: ModelCommand) -> Result<(), CliError> {
    match cmd {
        ModelCommand::Inspect {
            world_model,
            top,
            json,
        } => inspect(&world_model, top, json),
    }
}

#[derive(Serialize)]
struct Coupling {
    sensor: String,
    sensor_phase: usize,
    motor: String,
    motor_phase: usize,
    weight: f64,
    unit: String,
}

#[derive(Serialize)]
struct ModelReport {
    index: usize,
    samples: Option<usize>,
    base_gait_max_abs: f64,
    weights_max_abs: f64,
    couplings: Vec<Coupling>,
}

struct Names {
    joints: Vec<String>,
    sensors: Vec<String>,
    units: Vec<String>,
}

fn inspect(path: &Path, top: usize, json: bool) -> Result<(), CliError> {
    let (wm, models) = services::files::read_world_model(path)?;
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
    let reports: Vec<ModelReport> = models
        .iter()
        .enumerate()
        .map(|(i, f)| ModelReport {
            index: i + 1,
            samples: prov.samples_per_model.get(i).copied(),
            base_gait_max_abs: f.base_gait().iter().fold(0.0, |a: f64, x| a.max(x.abs())),
            weights_max_abs: f.weights().iter().fold(0.0, |a: f64, x| a.max(x.abs())),
            couplings: strongest(f, &names, top),
        })
        .collect();

    if json {
        let out = serde_json::json!({
            "file": path.display().to_string(),
            "n": wm.n, "m": wm.m, "c": wm.c,
            "provenance": wm.provenance,
            "checksum": wm.checksum,
            "models": reports,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).expect("serialises")
        );
        return Ok(());
    }
    println!(
        "{}: {} model(s), N = {} motors, M = {} sensors, C = {} phase segments",
        path.display(),
        models.len(),
        wm.n,
        wm.m,
        wm.c
    );
    println!(
        "  weight w = change of the sensor at its phase per unit of normalised command at the motor's phase"
    );
    match &wm.provenance {
        Some(p) => {
            let opt = |s: &Option<String>| s.clone().unwrap_or_else(|| "-".into());
            let hash = p
                .robot_hash
                .as_ref()
                .map_or(String::new(), |h| format!(" ({h})"));
            println!(
                "  preset {}, robot {}{hash}, engine {}, seed {}, ridge {}",
                opt(&p.preset),
                opt(&p.robot),
                opt(&p.engine),
                p.seed.map_or("-".into(), |s| s.to_string()),
                p.ridge.map_or("-".into(), |r| r.to_string())
            );
            if let Some(note) = &p.note {
                println!("  {note}");
            }
        }
        None => println!("  no provenance recorded"),
    }
    println!("  checksum {}", wm.checksum.as_deref().unwrap_or("none"));
    for r in &reports {
        let samples = r
            .samples
            .map_or(String::new(), |s| format!(", fitted on {s} samples"));
        println!(
            "\nmodel {} of {}{samples}: base gait max |u'| = {:.3}, max |w| = {:.3}",
            r.index,
            reports.len(),
            r.base_gait_max_abs,
            r.weights_max_abs
        );
        for cpl in &r.couplings {
            println!(
                "  {} at phase {} <- {} at phase {}: {:+.3} {}",
                cpl.sensor, cpl.sensor_phase, cpl.motor, cpl.motor_phase, cpl.weight, cpl.unit
            );
        }
    }
    Ok(())
}

/// The `top` largest |w| for each pose modality, then the `top` largest over all efforts.
fn strongest(f: &ForwardModel, names: &Names, top: usize) -> Vec<Coupling> {
    let (n, m, c) = f.sizes();
    let groups: Vec<Vec<usize>> = (0..POSE_MODALITIES.min(m))
        .map(|s| vec![s])
        .chain(std::iter::once((POSE_MODALITIES..m).collect()))
        .collect();
    let mut out = Vec::new();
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
            out.push(Coupling {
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
