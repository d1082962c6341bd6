//! `gaitctl experiment table1`: the paper's Table I protocol (docs/DESIGN.md §5). One bootstrap
//! per trial seed with the walking preset, then every ablation × scenario from that checkpoint:
//! goal (100 m, 100 m), turngo, 30 minutes, a leg held from minute 3 to 21. Runs are spread over
//! `--jobs` threads; each run is deterministic, so the table does not depend on the scheduling.

use crate::args::RobotArg;
use crate::error::CliError;
use gait::Ablation;
use gait::reference::Strategy;
use services::experiment::{self, NavigateConfig, WalkConfig};
use sim::Terrain;
use std::collections::VecDeque;
use std::path::Path;
use std::sync::Mutex;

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
            include_str!("../../examples/scenarios/table1-front.toml"),
        )),
    ),
    (
        "Middle",
        Some((
            "examples/scenarios/table1-middle.toml",
            include_str!("../../examples/scenarios/table1-middle.toml"),
        )),
    ),
    (
        "Hind",
        Some((
            "examples/scenarios/table1-hind.toml",
            include_str!("../../examples/scenarios/table1-hind.toml"),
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

#[derive(serde::Serialize, Clone)]
struct Run {
    trial: u64,
    ablation: String,
    scenario: String,
    report: experiment::NavigateReport,
}

/// Runs `gaitctl experiment table1`.
pub fn run(
    trials: u64,
    jobs: usize,
    minutes: f64,
    robot: &RobotArg,
    out: &Path,
) -> Result<(), CliError> {
    let (robot, _) = robot.load()?;
    let preset = services::presets::load(services::presets::WALKING)?;
    std::fs::create_dir_all(out)
        .map_err(|e| CliError::other(format!("cannot create {}: {e}", out.display())))?;
    let wall = std::time::Instant::now();
    let mut scenarios = Vec::new();
    for (column, file) in SCENARIOS {
        let s = match file {
            Some((path, text)) => {
                services::scenario::Scenario::parse(Path::new(path), text, &robot, preset.hyper.dt)
                    .map_err(CliError::other)?
            }
            None => services::scenario::Scenario::default(),
        };
        scenarios.push((column, s));
    }
    // 1. One bootstrap per trial, in parallel.
    let bootstrapped = parallel_map(jobs, (1..=trials).collect(), |seed| {
        let cfg = WalkConfig {
            preset: preset.clone(),
            robot: robot.clone(),
            terrain: Terrain::Flat,
            goal: (20.0, 0.0),
            seed,
        };
        experiment::walk(&cfg, |_| {}).map(|(report, h)| {
            let c = h.aic.controller();
            (
                seed,
                report,
                services::files::checkpoint_of(c, None),
                c.models().to_vec(),
            )
        })
    });
    let mut boots = Vec::new();
    for r in bootstrapped {
        let (seed, report, cp, models) = r.map_err(CliError::other)?;
        eprintln!(
            "trial {seed}: bootstrapped, last tracking stage {:+.2} m",
            report.final_distance_toward_goal_m
        );
        services::files::write_checkpoint(&out.join(format!("checkpoint-{seed}.json")), &cp)?;
        boots.push((seed, cp, models));
    }
    // 2. Every trial × ablation × scenario.
    let mut jobs_list = Vec::new();
    for (seed, ..) in &boots {
        for a in ABLATIONS {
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
            goal: (100.0, 100.0),
            minutes,
            strategy: Strategy::Turngo,
            ablation: a.parse::<Ablation>().expect("known ablation"),
            scenario: scenarios
                .iter()
                .find(|s| s.0 == column)
                .map(|s| s.1.clone())
                .unwrap_or_default(),
            seed,
        };
        let run = experiment::navigate(&cfg, cp, models.clone(), |_| {}).map(|report| Run {
            trial: seed,
            ablation: a.into(),
            scenario: column.into(),
            report,
        });
        eprint!(
            "\r{}/{total} runs",
            done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1
        );
        run
    });
    eprintln!();
    let mut all = Vec::new();
    for r in results {
        all.push(r.map_err(CliError::other)?);
    }
    all.sort_by(|a, b| {
        (a.trial, &a.ablation, &a.scenario).cmp(&(b.trial, &b.ablation, &b.scenario))
    });
    std::fs::write(
        out.join("table1.json"),
        serde_json::to_vec_pretty(&all).expect("serialises"),
    )
    .map_err(CliError::other)?;

    println!(
        "Table I: distance toward the goal (m) in {minutes} minutes, mean (std) over {trials} trials; the paper's beside ours"
    );
    println!(
        "{:<17} {:<6} {:>24} {:>24} {:>24} {:>24}",
        "Control", "WM", "Front", "Middle", "Hind", "None"
    );
    for (row, a) in ABLATIONS.iter().enumerate() {
        let (control, wm) = a.rsplit_once('-').expect("ablation names");
        let mut line = format!("{:<17} {:<6}", control, wm);
        for (col, (scenario, _)) in SCENARIOS.iter().enumerate() {
            let xs: Vec<f64> = all
                .iter()
                .filter(|r| r.ablation == *a && r.scenario == *scenario)
                .map(|r| r.report.distance_toward_goal_m)
                .collect();
            let mean = xs.iter().sum::<f64>() / xs.len() as f64;
            let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>()
                / (xs.len().max(2) - 1) as f64)
                .sqrt();
            let paper = PAPER.get(row).map_or("      ".to_string(), |p| {
                format!("{:5.1}({:.1})", p[col].0, p[col].1)
            });
            line += &format!(
                " {:>11} {:>12}",
                format!("{mean:.1}({std:.1})"),
                format!("[{paper}]")
            );
        }
        println!("{line}");
    }
    println!(
        "[paper's Table I]; runs in {}/table1.json; {:.1} min wall on {jobs} threads",
        out.display(),
        wall.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// `f` over `items` on `jobs` threads; results in the order of `items`, whatever the scheduling.
fn parallel_map<T: Send, R: Send>(jobs: usize, items: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let queue = Mutex::new(items.into_iter().enumerate().collect::<VecDeque<_>>());
    let results = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1) {
            s.spawn(|| {
                // Take the next item and release the lock at once: a guard in a `while let`
                // condition would live through the body and serialise the workers.
                loop {
                    let next = queue.lock().expect("queue").pop_front();
                    let Some((i, item)) = next else { break };
                    let r = f(item);
                    results.lock().expect("results").push((i, r));
                }
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}
