//! `gaitctl experiment table1`: the paper's Table I protocol (docs/DESIGN.md §5). One bootstrap
//! per trial seed with the preset (the walking preset unless `--preset`), then every ablation ×
//! scenario from that checkpoint:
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

pub mod plan;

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
}

impl Spec {
    /// `ablations` (comma-separated, or all of them when `None`) checked against [`ABLATIONS`].
    pub fn new(
        trials: u64,
        minutes: f64,
        preset: Option<String>,
        ablations: Option<&str>,
    ) -> Result<Spec, CliError> {
        let ablations = match ablations {
            None => ABLATIONS.to_vec(),
            Some(list) => {
                let names: Vec<&str> = list.split(',').map(str::trim).collect();
                if let Some(bad) = names.iter().find(|n| !ABLATIONS.contains(n)) {
                    return Err(CliError::input(format!(
                        "--ablations: `{bad}` is not an ablation: expected some of {}",
                        ABLATIONS.join(", ")
                    )));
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
        })
    }

    /// The preset, loaded.
    fn load_preset(&self) -> Result<gait::Preset, CliError> {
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

/// Runs `gaitctl experiment table1`.
pub fn run(
    spec: &Spec,
    jobs: usize,
    robot: &RobotArg,
    engine: sim::Engine,
    out: &Path,
) -> Result<(), CliError> {
    let (trials, minutes) = (spec.trials, spec.minutes);
    let (robot, _) = robot.load()?;
    let preset = spec.load_preset()?;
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
        let cfg = WalkConfig::bootstrap(preset.clone(), robot.clone(), engine, seed);
        experiment::walk(&cfg, |_| {}).map(|(report, h)| {
            let c = h.aic.controller();
            (
                seed,
                report,
                services::files::checkpoint_of(
                    c,
                    Some(gait::world_model::Provenance {
                        engine: Some(engine.name().into()),
                        ..Default::default()
                    }),
                ),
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
            // Table I keeps per-run summaries, not 100 full recordings.
            record: None,
        };
        let run = experiment::navigate(&cfg, cp, models.clone(), |_| {}).map(|report| Run {
            trial: seed,
            ablation: a.into(),
            scenario: column.into(),
            report: serde_json::to_value(report).expect("a report serialises"),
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
    write_table(&mut all, spec, out)?;
    println!(
        "{:.1} min wall on {jobs} threads",
        wall.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// table1.json, table1.md and table1.svg into `out` from `all` (sorted here), and the table on
/// stdout.
fn write_table(all: &mut [Run], spec: &Spec, out: &Path) -> Result<(), CliError> {
    let (trials, minutes, preset) = (spec.trials, spec.minutes, &spec.preset);
    all.sort_by(|a, b| {
        (a.trial, &a.ablation, &a.scenario).cmp(&(b.trial, &b.ablation, &b.scenario))
    });
    std::fs::write(
        out.join("table1.json"),
        serde_json::to_vec_pretty(&all).expect("serialises"),
    )
    .map_err(CliError::other)?;
    let table = Table::of(all, &spec.ablations);
    let title = format!(
        "Table I ({preset}): distance toward the goal (m) in {minutes} minutes, mean (std) over {trials} trials; the paper's beside ours"
    );
    let paired = paired_markdown(all, &spec.ablations);
    println!("{title}");
    print!("{}", table.text());
    print!("{paired}");
    let md = format!("{title}\n\n{}\n{paired}", table.markdown());
    std::fs::write(out.join("table1.md"), md).map_err(CliError::other)?;
    table
        .svg(&out.join("table1.svg"), &title)
        .map_err(|e| CliError::other(format!("table1.svg: {e}")))?;
    println!(
        "[paper's Table I]; runs in {}/table1.json, the table in table1.md and table1.svg",
        out.display()
    );
    Ok(())
}

/// `f` over `items` on `jobs` threads; results in the order of `items`, whatever the scheduling.
pub(crate) fn parallel_map<T: Send, R: Send>(
    jobs: usize,
    items: Vec<T>,
    f: impl Fn(T) -> R + Sync,
) -> Vec<R> {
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

/// Table I's cells: per ablation (row) and scenario (column), ours as mean (std) and the
/// paper's.
struct Table {
    rows: Vec<Row>,
}

/// One ablation: its control and world-model columns, then (ours, the paper's) per scenario.
type Row = (String, String, Vec<(String, String)>);

/// Per column, in how many trials closed-multi went further than each other row, paired by
/// trial (issue 18's bar: ahead in at least 7 of 10); empty without a closed-multi row and
/// another.
fn paired_markdown(all: &[Run], ablations: &[&str]) -> String {
    const OURS: &str = "closed-multi";
    if !ablations.contains(&OURS) || ablations.len() < 2 {
        return String::new();
    }
    let distance = |trial: u64, a: &str, column: &str| {
        all.iter()
            .find(|r| r.trial == trial && r.ablation == a && r.scenario == column)
            .map(Run::distance)
    };
    let mut out = String::from("| closed-multi ahead, paired by trial |");
    out += &SCENARIOS.map(|(c, _)| format!(" {c} |")).concat();
    out += "\n|---|";
    out += &"---:|".repeat(SCENARIOS.len());
    out += "\n";
    for other in ablations.iter().filter(|a| **a != OURS) {
        out += &format!("| than {other} |");
        for (column, _) in SCENARIOS {
            let pairs: Vec<(f64, f64)> = all
                .iter()
                .filter(|r| r.ablation == OURS && r.scenario == column)
                .filter_map(|r| Some((r.distance(), distance(r.trial, other, column)?)))
                .collect();
            let ahead = pairs.iter().filter(|(ours, theirs)| ours > theirs).count();
            out += &format!(" {ahead}/{} |", pairs.len());
        }
        out += "\n";
    }
    out
}

impl Table {
    fn of(all: &[Run], ablations: &[&str]) -> Table {
        let rows = ablations
            .iter()
            .map(|a| {
                let row = ABLATIONS.iter().position(|x| x == a).expect("an ablation");
                let (control, wm) = a.rsplit_once('-').expect("ablation names");
                let cells = SCENARIOS
                    .iter()
                    .enumerate()
                    .map(|(col, (scenario, _))| {
                        let xs: Vec<f64> = all
                            .iter()
                            .filter(|r| r.ablation == *a && r.scenario == *scenario)
                            .map(Run::distance)
                            .collect();
                        let paper = PAPER.get(row).map_or(String::new(), |p| {
                            format!("{:.1}({:.1})", p[col].0, p[col].1)
                        });
                        if xs.is_empty() {
                            // A planned table collected before every run is in.
                            return ("–".into(), paper);
                        }
                        let (mean, std) = crate::seeds::mean_std(&xs);
                        (format!("{mean:.1}({std:.1})"), paper)
                    })
                    .collect();
                (control.to_string(), wm.to_string(), cells)
            })
            .collect();
        Table { rows }
    }

    fn text(&self) -> String {
        let mut out = format!(
            "{:<17} {:<6} {:>24} {:>24} {:>24} {:>24}\n",
            "Control", "WM", "Front", "Middle", "Hind", "None"
        );
        for (control, wm, cells) in &self.rows {
            out += &format!("{control:<17} {wm:<6}");
            for (ours, paper) in cells {
                let paper = if paper.is_empty() {
                    "      ".into()
                } else {
                    paper.clone()
                };
                out += &format!(" {ours:>11} {:>12}", format!("[{paper}]"));
            }
            out += "\n";
        }
        out
    }

    fn markdown(&self) -> String {
        let mut out = String::from("| Control | WM |");
        for (scenario, _) in SCENARIOS {
            out += &format!(" {scenario} | {scenario} (paper) |");
        }
        out += "\n|---|---|";
        out += &"---:|---:|".repeat(SCENARIOS.len());
        out += "\n";
        for (control, wm, cells) in &self.rows {
            out += &format!("| {control} | {wm} |");
            for (ours, paper) in cells {
                let paper = if paper.is_empty() { "–" } else { paper };
                out += &format!(" {ours} | {paper} |");
            }
            out += "\n";
        }
        out
    }

    fn svg(&self, path: &Path, title: &str) -> Result<(), Box<dyn std::error::Error>> {
        use plotters::prelude::*;
        crate::report::register_font();
        let (w, row_h) = (1100u32, 36i32);
        let h = (self.rows.len() as i32 + 2) * row_h + 20;
        let root = SVGBackend::new(path, (w, h as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        let style = ("sans-serif", 15).into_font().color(&BLACK);
        let bold = ("sans-serif", 15)
            .into_font()
            .style(FontStyle::Bold)
            .color(&BLACK);
        root.draw_text(
            title,
            &("sans-serif", 13).into_font().color(&BLACK),
            (10, 8),
        )?;
        let cols: Vec<i32> = vec![10, 170, 240, 455, 670, 885];
        let header = ["Control", "WM", "Front", "Middle", "Hind", "None"];
        for (x, text) in cols.iter().zip(header) {
            root.draw_text(text, &bold, (*x, row_h))?;
        }
        for (i, (control, wm, cells)) in self.rows.iter().enumerate() {
            let y = (i as i32 + 2) * row_h;
            root.draw(&PathElement::new(
                vec![(10, y - 8), (w as i32 - 10, y - 8)],
                BLACK.mix(0.2),
            ))?;
            root.draw_text(control, &style, (cols[0], y))?;
            root.draw_text(wm, &style, (cols[1], y))?;
            for (c, (ours, paper)) in cells.iter().enumerate() {
                let text = if paper.is_empty() {
                    ours.clone()
                } else {
                    format!("{ours}  [{paper}]")
                };
                root.draw_text(&text, &style, (cols[c + 2], y))?;
            }
        }
        root.present()?;
        Ok(())
    }
}
