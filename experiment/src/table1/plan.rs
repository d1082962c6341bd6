//! `experiment table1 --plan DIR` and `--collect DIR`: Table I split into one job per run, for
//! a batch scheduler when one machine is too slow (issue 18). The plan writes two job lists,
//! one shell command per line, each writing its own output file:
//!
//! - `DIR/walk.jobs`: one bootstrap per trial → `DIR/trial-S/checkpoint.json` (and `walk.json`);
//! - `DIR/navigate.jobs`: every trial × ablation × scenario → `DIR/runs/S-ABLATION-COLUMN.json`,
//!   written under a temporary name and renamed, so a killed job leaves no half a result;
//!
//! and `DIR/plan.json` (what the table is). The navigate jobs need their trial's walk. Each run is
//! deterministic, so `--collect DIR` builds the same table from them as one `table1` call, from
//! whatever results exist (missing cells show as –). `GAITCTL` names the binary a job runs
//! (default: `gaitctl` on the PATH); `scripts/table1-slurm.sh` is an example array job.

use super::{Run, SCENARIOS, Spec, Written};
use crate::error::{InputError, OutputError, StudyError, create_dir};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `DIR/plan.json`: the table a plan is for.
#[derive(Serialize, Deserialize)]
struct Plan {
    trials: u64,
    minutes: f64,
    engine: String,
    robot: String,
    /// Absent in a plan from before `--preset`: the walking preset.
    #[serde(default)]
    preset: Option<String>,
    /// Absent in a plan from before `--ablations`: all of them.
    #[serde(default)]
    ablations: Option<Vec<String>>,
}

/// A plan written: its directory, and how many walks and navigations its job lists hold.
#[derive(Clone, Debug)]
pub struct Planned {
    /// The plan's directory, absolute.
    pub dir: PathBuf,
    /// Lines of `walk.jobs`.
    pub walks: u64,
    /// Lines of `navigate.jobs`.
    pub navigations: usize,
}

/// Writes the plan into `dir`; `robot` is a shipped robot's name or a robot file's path.
pub fn plan(
    spec: &Spec,
    robot: &str,
    engine: sim::Engine,
    dir: &Path,
) -> Result<Planned, StudyError> {
    let (trials, minutes) = (spec.trials, spec.minutes);
    hal::robot::RobotFile::open(robot).map_err(InputError::from)?;
    spec.load_preset()?;
    let dir = std::path::absolute(dir).map_err(|e| InputError::flag("--plan", dir.display(), e))?;
    for sub in ["runs", "scenarios"] {
        create_dir(&dir.join(sub))?;
    }
    let robot_flag = match std::path::absolute(robot) {
        Ok(p) if p.exists() => p.display().to_string(),
        _ => robot.to_string(),
    };
    // A preset file by its absolute path, so the jobs run from anywhere.
    let preset = match std::path::absolute(&spec.preset) {
        Ok(p) if p.is_file() => p.display().to_string(),
        _ => spec.preset.clone(),
    };
    let common = format!(
        "--preset {} --engine {} --sensing {} --robot {}",
        quote(&preset),
        engine.name(),
        spec.sensing,
        quote(&robot_flag)
    );
    let mut walks = String::new();
    let mut navigations = String::new();
    for trial in 1..=trials {
        let out = dir.join(format!("trial-{trial}"));
        walks += &format!(
            "mkdir -p {o} && \"${{GAITCTL:-gaitctl}}\" experiment walk --seed {trial} {common} --out {o} --json > {o}/walk.json\n",
            o = quote(&out.display().to_string()),
        );
        for &ablation in &spec.ablations {
            for (column, file) in SCENARIOS {
                let scenario = match file {
                    Some((path, text)) => {
                        let name = Path::new(path).file_name().expect("a file name");
                        let to = dir.join("scenarios").join(name);
                        write(&to, text.as_bytes())?;
                        format!(" --scenario {}", quote(&to.display().to_string()))
                    }
                    None => String::new(),
                };
                let result = run_path(&dir, trial, ablation, column);
                let result = quote(&result.display().to_string());
                navigations += &format!(
                    "\"${{GAITCTL:-gaitctl}}\" experiment navigate --checkpoint {cp} --goal 100,100 --minutes {minutes} --strategy turngo --ablation {ablation}{scenario} --seed {trial} {common} --json > {result}.tmp && mv {result}.tmp {result}\n",
                    cp = quote(&out.join("checkpoint.json").display().to_string()),
                );
            }
        }
    }
    write(&dir.join("walk.jobs"), walks.as_bytes())?;
    write(&dir.join("navigate.jobs"), navigations.as_bytes())?;
    let plan = Plan {
        trials,
        minutes,
        engine: engine.name().into(),
        robot: robot_flag,
        preset: Some(preset),
        ablations: Some(spec.ablations.iter().map(|a| a.to_string()).collect()),
    };
    write(
        &dir.join("plan.json"),
        &serde_json::to_vec_pretty(&plan).expect("serialises"),
    )?;
    Ok(Planned {
        navigations: trials as usize * spec.ablations.len() * SCENARIOS.len(),
        walks: trials,
        dir,
    })
}

/// A table collected from a plan's runs.
#[derive(Clone, Debug)]
pub struct Collected {
    /// The table, written into the plan's directory.
    pub table: Written,
    /// Runs of the plan with no result yet: their cells count the trials that have one.
    pub missing: usize,
    /// Runs in the plan.
    pub total: usize,
}

/// Builds the table in `dir` from the runs there.
pub fn collect(dir: &Path) -> Result<Collected, StudyError> {
    let plan_path = dir.join("plan.json");
    let text = std::fs::read(&plan_path)
        .map_err(|e| InputError::file(&plan_path, format!("{e} (not a --plan directory?)")))?;
    let plan: Plan = serde_json::from_slice(&text).map_err(|e| InputError::file(&plan_path, e))?;
    let ablations = plan.ablations.map(|a| a.join(","));
    let spec = Spec::new(plan.trials, plan.minutes, plan.preset, ablations.as_deref())
        .map_err(|e| InputError::file(&plan_path, e))?;
    let mut all = Vec::new();
    let mut missing = 0;
    for trial in 1..=plan.trials {
        for &ablation in &spec.ablations {
            for (column, _) in SCENARIOS {
                let path = run_path(dir, trial, ablation, column);
                let Ok(bytes) = std::fs::read(&path) else {
                    missing += 1;
                    continue;
                };
                let report: serde_json::Value =
                    serde_json::from_slice(&bytes).map_err(|e| InputError::file(&path, e))?;
                if !report["distance_toward_goal_m"].is_number() {
                    return Err(InputError::file(
                        &path,
                        "no `distance_toward_goal_m`: expected `experiment navigate --json`'s output",
                    )
                    .into());
                }
                all.push(Run {
                    trial,
                    ablation: ablation.into(),
                    scenario: column.into(),
                    report,
                });
            }
        }
    }
    let total = all.len() + missing;
    let table = super::write_table(&mut all, &spec, dir)?;
    Ok(Collected {
        table,
        missing,
        total,
    })
}

/// Where trial `trial`'s run of `ablation` under `column` writes its report.
fn run_path(dir: &Path, trial: u64, ablation: &str, column: &str) -> PathBuf {
    dir.join("runs")
        .join(format!("{trial}-{ablation}-{}.json", column.to_lowercase()))
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    crate::error::write(path, bytes)
}

/// `s` as one word for sh: in single quotes, each `'` closed, escaped and reopened.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}
