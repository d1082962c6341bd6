//! `gaitctl model inspect`: the paper's interpretability claim, made usable. Each weight
//! w[m,c; n,d] says how much sensor m at phase c moves per unit of motor n's command at phase d;
//! the strongest ones, in words, tell what the robot learned.

use crate::args::JsonArg;
use crate::error::CliError;
use clap::Subcommand;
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
        #[command(flatten)]
        json: JsonArg,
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

/// `model inspect --json`.
#[derive(Serialize)]
struct Inspected<'a> {
    file: String,
    n: usize,
    m: usize,
    c: usize,
    provenance: &'a Option<gait::world_model::Provenance>,
    checksum: &'a Option<String>,
    models: Vec<experiment::inspect::ModelReport>,
}

fn inspect(path: &Path, top: usize, json: JsonArg) -> Result<(), CliError> {
    let (wm, models) = services::files::read_world_model(path)?;
    let report = Inspected {
        file: path.display().to_string(),
        n: wm.n,
        m: wm.m,
        c: wm.c,
        provenance: &wm.provenance,
        checksum: &wm.checksum,
        models: experiment::inspect::inspect(&wm, &models, top),
    };
    crate::output::print(json, &report, text);
    Ok(())
}

fn text(r: &Inspected) -> String {
    let mut s = format!(
        "{}: {} model(s), N = {} motors, M = {} sensors, C = {} phase segments\n",
        r.file,
        r.models.len(),
        r.n,
        r.m,
        r.c
    );
    s += "  weight w = change of the sensor at its phase per unit of normalised command at the motor's phase\n";
    match r.provenance {
        Some(p) => {
            let opt = |s: &Option<String>| s.clone().unwrap_or_else(|| "-".into());
            let hash = p
                .robot_hash
                .as_ref()
                .map_or(String::new(), |h| format!(" ({h})"));
            s += &format!(
                "  preset {}, robot {}{hash}, engine {}, seed {}, ridge {}\n",
                opt(&p.preset),
                opt(&p.robot),
                opt(&p.engine),
                p.seed.map_or("-".into(), |s| s.to_string()),
                p.ridge.map_or("-".into(), |r| r.to_string())
            );
            if let Some(note) = &p.note {
                s += &format!("  {note}\n");
            }
        }
        None => s += "  no provenance recorded\n",
    }
    s += &format!("  checksum {}\n", r.checksum.as_deref().unwrap_or("none"));
    for m in &r.models {
        let samples = m
            .samples
            .map_or(String::new(), |n| format!(", fitted on {n} samples"));
        s += &format!(
            "\nmodel {} of {}{samples}: base gait max |u'| = {:.3}, max |w| = {:.3}\n",
            m.index,
            r.models.len(),
            m.base_gait_max_abs,
            m.weights_max_abs
        );
        for cpl in &m.couplings {
            let z = cpl
                .z
                .map_or(String::new(), |z| format!(" ({z:+.1} posterior std)"));
            s += &format!(
                "  {} at phase {} <- {} at phase {}: {:+.3} {}{z}\n",
                cpl.sensor, cpl.sensor_phase, cpl.motor, cpl.motor_phase, cpl.weight, cpl.unit
            );
        }
        for e in &m.evidence {
            s += &format!(
                "  evidence, {}: prior std {:.3}, noise std {:.4}, {:.1} couplings supported per output, {} weights over 2 posterior std\n",
                e.sensor, e.prior_std, e.noise_std, e.effective_parameters, e.supported
            );
        }
    }
    s
}
