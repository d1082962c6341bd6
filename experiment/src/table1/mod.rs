//! `gaitctl experiment table1`: the paper's Table I protocol (docs/DESIGN.md §5). One bootstrap
//! per trial seed with the preset (the walking preset unless `--preset`), then every ablation ×
//! scenario from that checkpoint:
//! goal (100 m, 100 m), turngo, 30 minutes, a leg held from minute 3 to 21. Runs are spread over
//! `--jobs` threads; each run is deterministic, so the table does not depend on the scheduling.

use crate::error::{InputError, OutputError, StudyError, create_dir, write};
use crate::navigate::{NavigateConfig, navigate};
use crate::stats::parallel_map;
use crate::walk::{WalkConfig, walk};
use gait::Ablation;
use gait::reference::Strategy;
use hal::robot::RobotFile;
use services::scenario::Scenario;
use sim::Terrain;
use std::path::{Path, PathBuf};

pub mod plan;
mod table;
use table::{Table, paired_markdown};

/// The rows Table I can have, in its order.
pub const ABLATIONS: [&str; 5] = [
    "open-single",
    "closed-single",
    "open-multi",
    "closed-multi",
    "open-loop-literal-multi",
];
/// (column, its scenario file: a leg held from minute 3 to 21), shipped in the binary.
pub const SCENARIOS: [(&str, Option<(&str, &str)>); 4] = [
    (
        "Front",
        Some((
            "examples/scenarios/table1-front.toml",
            include_str!("../../../examples/scenarios/table1-front.toml"),
        )),
    ),
    (
        "Middle",
        Some((
            "examples/scenarios/table1-middle.toml",
            include_str!("../../../examples/scenarios/table1-middle.toml"),
        )),
    ),
    (
        "Hind",
        Some((
            "examples/scenarios/table1-hind.toml",
            include_str!("../../../examples/scenarios/table1-hind.toml"),
        )),
    ),
    ("None", None),
];
/// The paper's Table I, mean (std) in metres, rows as ABLATIONS (no literal open-loop row).
const PAPER: [[(f64, f64); 4]; 4] = [
    [(-0.4, 0.0), (-1.8, 0.1), (-0.7, 0.0), (-0.3, 0.1)],
    [(7.0, 2.1), (7.1, 2.2), (8.1, 1.7), (11.5, 1.1)],
    [(4.4, 0.1), (12.8, 0.3), (6.3, 0.5), (9.6, 0.3)],
    [(9.9, 8.6), (12.3, 4.7), (15.5, 0.3), (15.9, 0.3)],
];

/// What a table is: its trials, navigations and preset, and the ablations it has rows for.
#[derive(Clone, Debug)]
pub struct Spec {
    /// Trials (seeds 1 ..= trials).
    pub trials: u64,
    /// Minutes of each navigation.
    pub minutes: f64,
    /// The preset: a shipped name or a preset file, as given.
    pub preset: String,
    /// The rows, a subset of [`ABLATIONS`] in its order.
    pub ablations: Vec<&'static str>,
    /// What the robot senses, in the bootstraps and the navigations.
    pub sensing: sim::sensing::Sensing,
}

impl Spec {
    /// `ablations` (comma-separated, or all of them when `None`) checked against [`ABLATIONS`].
    pub fn new(
        trials: u64,
        minutes: f64,
        preset: Option<String>,
        ablations: Option<&str>,
    ) -> Result<Spec, InputError> {
        let ablations = match ablations {
            None => ABLATIONS.to_vec(),
            Some(list) => {
                let names: Vec<&str> = list.split(',').map(str::trim).collect();
                if let Some(bad) = names.iter().find(|n| !ABLATIONS.contains(n)) {
                    return Err(InputError::flag(
                        "--ablations",
                        list,
                        format!(
                            "`{bad}` is not an ablation: expected some of {}",
                            ABLATIONS.join(", ")
                        ),
                    ));
                }
                ABLATIONS
                    .into_iter()
                    .filter(|a| names.contains(a))
                    .collect()
            }
        };
        Ok(Spec {
            trials,
            minutes,
            preset: preset.unwrap_or_else(|| services::presets::WALKING.into()),
            ablations,
            sensing: sim::sensing::Sensing::Ideal,
        })
    }

    /// The preset, loaded.
    pub fn load_preset(&self) -> Result<gait::Preset, InputError> {
        Ok(services::presets::load(&self.preset)?)
    }
}

/// One navigation of the table: `report` is `experiment navigate --json`'s object.
#[derive(serde::Serialize, Clone)]
struct Run {
    trial: u64,
    ablation: String,
    scenario: String,
    report: serde_json::Value,
}

impl Run {
    fn distance(&self) -> f64 {
        self.report["distance_toward_goal_m"]
            .as_f64()
            .unwrap_or(f64::NAN)
    }
}

/// How a table is coming along, for a progress display.
#[derive(Clone, Copy, Debug)]
pub enum Progress {
    /// Trial `seed` is bootstrapped; its last tracking stage made `distance_m` toward its goal.
    Bootstrapped {
        /// The trial's seed.
        seed: u64,
        /// Its last tracking stage's distance toward the goal, m.
        distance_m: f64,
    },
    /// `done` of `total` navigations have run.
    Navigated {
        /// Runs done.
        done: usize,
        /// Runs in the table.
        total: usize,
    },
}

/// A table written: the runs in `table1.json`, the table in `table1.md` and `table1.svg`.
#[derive(Clone, Debug)]
pub struct Written {
    /// The table's title.
    pub title: String,
    /// The table as aligned text, ours beside the paper's in brackets.
    pub text: String,
    /// Closed-multi against each other row, paired by trial, as Markdown (empty without a
    /// closed-multi row and another).
    pub paired: String,
    /// Where it was written.
    pub dir: PathBuf,
}

/// Runs Table I on `robot` and `engine` into `out` (per trial `checkpoint-S.json`, then
/// [`Written`]'s files), on `jobs` threads.
pub fn run(
    spec: &Spec,
    jobs: usize,
    robot: &RobotFile,
    engine: sim::Engine,
    out: &Path,
    progress: impl Fn(Progress) + Sync,
) -> Result<Written, StudyError> {
    let preset = spec.load_preset()?;
    create_dir(out)?;
    let scenarios = scenarios(robot, preset.hyper.dt)?;
    let boots = bootstrap(spec, jobs, &preset, robot, engine, out, &progress)?;
    // Every trial × ablation × scenario.
    let mut jobs_list = Vec::new();
    for (seed, ..) in &boots {
        for &a in &spec.ablations {
            for (column, _) in SCENARIOS {
                jobs_list.push((*seed, a, column));
            }
        }
    }
    let total = jobs_list.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results = parallel_map(jobs, jobs_list, |(seed, a, column)| {
        let (_, cp, models) = boots.iter().find(|b| b.0 == seed).expect("bootstrapped");
        let cfg = NavigateConfig {
            preset: preset.clone(),
            robot: robot.clone(),
            terrain: Terrain::Flat,
            engine,
            sensing: spec.sensing,
            goal: (100.0, 100.0),
            minutes: spec.minutes,
            strategy: Strategy::Turngo,
            ablation: a.parse::<Ablation>().expect("known ablation"),
            scenario: scenarios
                .iter()
                .find(|s| s.0 == column)
                .map(|s| s.1.clone())
                .unwrap_or_default(),
            seed,
            // Table I keeps per-run summaries, not 100 full recordings.
            record: None,
        };
        let run = navigate(&cfg, cp, models.clone(), |_| {}).map(|report| Run {
            trial: seed,
            ablation: a.into(),
            scenario: column.into(),
            report: serde_json::to_value(report).expect("a report serialises"),
        });
        let done = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress(Progress::Navigated { done, total });
        run
    });
    let mut all = results.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(write_table(&mut all, spec, out)?)
}

/// Table I's columns: each with its scenario, parsed for `robot`.
fn scenarios(robot: &RobotFile, dt: f64) -> Result<Vec<(&'static str, Scenario)>, InputError> {
    let mut scenarios = Vec::new();
    for (column, file) in SCENARIOS {
        let s = match file {
            Some((path, text)) => Scenario::parse(Path::new(path), text, robot, dt)?,
            None => Scenario::default(),
        };
        scenarios.push((column, s));
    }
    Ok(scenarios)
}

/// A trial's bootstrap: its seed, checkpoint and models.
type Bootstrap = (u64, gait::world_model::Checkpoint, Vec<gait::ForwardModel>);

/// One bootstrap per trial, in parallel, each checkpoint written into `out`.
fn bootstrap(
    spec: &Spec,
    jobs: usize,
    preset: &gait::Preset,
    robot: &RobotFile,
    engine: sim::Engine,
    out: &Path,
    progress: &(impl Fn(Progress) + Sync),
) -> Result<Vec<Bootstrap>, StudyError> {
    let bootstrapped = parallel_map(jobs, (1..=spec.trials).collect(), |seed| {
        let cfg = WalkConfig {
            sensing: spec.sensing,
            ..WalkConfig::bootstrap(preset.clone(), robot.clone(), engine, seed)
        };
        walk(&cfg, |_| {}).map(|(report, h)| {
            let c = h.aic.controller();
            let provenance = gait::world_model::Provenance {
                engine: Some(engine.name().into()),
                ..Default::default()
            };
            let cp = services::files::checkpoint_of(c, Some(provenance));
            (seed, report, cp, c.models().to_vec())
        })
    });
    let mut boots = Vec::new();
    for r in bootstrapped {
        let (seed, report, cp, models) = r?;
        progress(Progress::Bootstrapped {
            seed,
            distance_m: report.final_distance_toward_goal_m,
        });
        services::files::write_checkpoint(&out.join(format!("checkpoint-{seed}.json")), &cp)
            .map_err(OutputError::from)?;
        boots.push((seed, cp, models));
    }
    Ok(boots)
}

/// table1.json, table1.md and table1.svg into `out` from `all` (sorted here).
fn write_table(all: &mut [Run], spec: &Spec, out: &Path) -> Result<Written, OutputError> {
    let (trials, minutes, preset) = (spec.trials, spec.minutes, &spec.preset);
    all.sort_by(|a, b| {
        (a.trial, &a.ablation, &a.scenario).cmp(&(b.trial, &b.ablation, &b.scenario))
    });
    write(
        &out.join("table1.json"),
        &serde_json::to_vec_pretty(&all).expect("serialises"),
    )?;
    let table = Table::of(all, &spec.ablations);
    let title = format!(
        "Table I ({preset}): distance toward the goal (m) in {minutes} minutes, mean (std) over {trials} trials; the paper's beside ours"
    );
    let paired = paired_markdown(all, &spec.ablations);
    let md = format!("{title}\n\n{}\n{paired}", table.markdown());
    write(&out.join("table1.md"), md.as_bytes())?;
    let svg = out.join("table1.svg");
    table.svg(&svg, &title).map_err(|e| OutputError::Draw {
        path: svg.clone(),
        message: e.to_string(),
    })?;
    Ok(Written {
        text: table.text(),
        title,
        paired,
        dir: out.into(),
    })
}
