//! `gaitctl experiment seeds`: what each seed of a preset learns, and how fast and how surely it
//! then walks (issue 18). Per seed one bootstrap, then a navigation toward a goal ahead, free
//! and with a leg held the whole time; per seed the fit and the gait after each increment, the
//! distance, the speed and the course's verdict; over the seeds the median speed, how many went
//! forward, and the share of its free speed each keeps with the leg held. Each run is
//! deterministic, so the table does not depend on the scheduling.

use crate::error::{ExperimentError, InputError, StudyError, create_dir, write};
use crate::navigate::{NavigateConfig, NavigateReport, navigate};
use crate::stats::{mean_std, median, parallel_map};
use crate::walk::{WalkConfig, WalkReport, walk};
use gait::reference::Strategy;
use hal::robot::RobotFile;
use sim::Terrain;
use std::path::{Path, PathBuf};

/// What the seeds run.
pub struct SeedsSpec {
    /// Seeds 1 ..= trials.
    pub trials: u64,
    /// The preset, with its bootstrap schedule as it should run.
    pub preset: gait::Preset,
    /// What the preset was called on the command line: a shipped name or a file.
    pub label: String,
    /// Minutes of each navigation.
    pub minutes: f64,
    /// In the start frame, m.
    pub goal: (f64, f64),
    /// The leg held from the navigation's first tick to its last.
    pub held: String,
    /// The grounds of the navigations, each from the same bootstraps (on flat ground).
    pub terrains: Vec<String>,
    /// What the robot senses, in the bootstraps and the navigations.
    pub sensing: sim::sensing::Sensing,
}

/// One seed: its bootstrap and, per ground, its two navigations.
#[derive(serde::Serialize)]
pub struct Seed {
    /// The seed.
    pub seed: u64,
    /// Its bootstrap.
    pub walk: WalkReport,
    /// Its navigations, per ground in the spec's order.
    pub grounds: Vec<Ground>,
}

/// A seed's navigations on one ground: free, and with the leg held.
#[derive(serde::Serialize)]
pub struct Ground {
    /// The ground, as named in the spec.
    pub terrain: String,
    /// The navigation with every leg free.
    pub free: NavigateReport,
    /// The navigation with the spec's leg held.
    pub held: NavigateReport,
}

/// A seed has run on a ground, for a progress display.
pub struct Progress<'a> {
    /// The seed.
    pub seed: u64,
    /// The ground.
    pub terrain: &'a str,
    /// Its navigation with every leg free.
    pub free: &'a NavigateReport,
    /// With the leg held.
    pub held: &'a NavigateReport,
}

/// The seeds written: `seeds.json` (every run) and `seeds.md` (the table).
#[derive(Clone, Debug)]
pub struct Written {
    /// The table, as in `seeds.md`.
    pub markdown: String,
    /// Where it was written.
    pub dir: PathBuf,
}

/// Distance toward the goal over the navigation's duration, m/s.
fn speed(r: &NavigateReport) -> f64 {
    r.distance_toward_goal_m / (r.minutes * 60.0)
}

/// Runs the seeds of `spec` on `robot` and `engine` into `out`, on `jobs` threads.
pub fn run(
    spec: &SeedsSpec,
    jobs: usize,
    robot: &RobotFile,
    engine: sim::Engine,
    out: &Path,
    progress: impl Fn(Progress) + Sync,
) -> Result<Written, StudyError> {
    let leg = robot.leg_index(&spec.held).map_err(InputError::from)?;
    if !spec.minutes.is_finite() || spec.minutes <= 0.0 {
        return Err(InputError::flag("--minutes", spec.minutes, "expected a duration > 0").into());
    }
    // Each terrain checked before any run; shaped per seed in the run.
    for t in &spec.terrains {
        Terrain::named(t, 1).map_err(|e| InputError::flag("--terrains", t, e))?;
    }
    create_dir(out)?;
    let seeds = parallel_map(jobs, (1..=spec.trials).collect(), |seed| {
        one_seed(spec, robot, engine, leg, seed, &progress)
    });
    let seeds: Vec<Seed> = seeds.into_iter().collect::<Result<_, _>>()?;
    write(
        &out.join("seeds.json"),
        &serde_json::to_vec_pretty(&seeds).expect("serialises"),
    )?;
    let markdown = markdown(spec, &seeds);
    write(&out.join("seeds.md"), markdown.as_bytes())?;
    Ok(Written {
        markdown,
        dir: out.into(),
    })
}

/// Seed `seed`: its bootstrap, then on each ground a navigation free and one with leg `leg`
/// held.
fn one_seed(
    spec: &SeedsSpec,
    robot: &RobotFile,
    engine: sim::Engine,
    leg: usize,
    seed: u64,
    progress: &(impl Fn(Progress) + Sync),
) -> Result<Seed, ExperimentError> {
    let preset = &spec.preset;
    let cfg = WalkConfig {
        sensing: spec.sensing,
        ..WalkConfig::bootstrap(preset.clone(), robot.clone(), engine, seed)
    };
    let (report, h) = walk(&cfg, |_| {})?;
    let c = h.aic.controller();
    let cp = services::files::checkpoint_of(c, None);
    let models = c.models().to_vec();
    let nav = |terrain, scenario| NavigateConfig {
        preset: preset.clone(),
        robot: robot.clone(),
        terrain,
        engine,
        sensing: spec.sensing,
        goal: spec.goal,
        minutes: spec.minutes,
        strategy: Strategy::Turngo,
        ablation: gait::Ablation::default(),
        scenario,
        seed,
        record: None,
    };
    let whole = spec.minutes * 60.0 + 1.0;
    let hold = services::scenario::Scenario::paralysis(leg, 0.0, whole, preset.hyper.dt);
    let mut grounds = Vec::new();
    for name in &spec.terrains {
        let t = Terrain::named(name, seed).expect("checked before any run");
        let free = navigate(&nav(t, Default::default()), &cp, models.clone(), |_| {})?;
        let held = navigate(&nav(t, hold.clone()), &cp, models.clone(), |_| {})?;
        progress(Progress {
            seed,
            terrain: name,
            free: &free,
            held: &held,
        });
        grounds.push(Ground {
            terrain: name.clone(),
            free,
            held,
        });
    }
    Ok(Seed {
        seed,
        walk: report,
        grounds,
    })
}

/// The per-seed table on the first ground, then a summary per ground.
fn markdown(spec: &SeedsSpec, seeds: &[Seed]) -> String {
    let mut out = format!(
        "Seeds of `{}`: bootstrap on flat ground, then {} minutes toward ({}, {}) m, free and with {} held\n\n",
        spec.label, spec.minutes, spec.goal.0, spec.goal.1, spec.held
    );
    out += &format!("On {}:\n\n", spec.terrains[0]);
    out += "| seed | heading R² per increment (cross-validated) | excursion from u' at the end | coupling ‖∂v/∂u‖ | toward the goal | speed | course | with the leg held | share kept |\n";
    out += "|---:|---|---:|---:|---:|---:|---|---:|---:|\n";
    for s in seeds {
        let r2: Vec<String> = s
            .walk
            .increments
            .iter()
            .map(|i| format!("{:.2}", i.heading_r2))
            .collect();
        let (f, h) = (&s.grounds[0].free, &s.grounds[0].held);
        out += &format!(
            "| {} | {} | {:.2} | {:.3} | {:.1} m | {:.3} m/s | {:?} | {:.1} m | {:.0} % |\n",
            s.seed,
            r2.join(", "),
            f.gait_end.excursion_mean,
            f.gait_start.heading_coupling_norm,
            f.distance_toward_goal_m,
            speed(f),
            f.course.verdict,
            h.distance_toward_goal_m,
            100.0 * share(h, f),
        );
    }
    out += &format!(
        "\n| ground | median speed | seeds forward | distance, mean (std) | the least | with {} held: median speed | its share of the free median | the median seed's own share |\n",
        spec.held
    );
    out += "|---|---:|---:|---:|---:|---:|---:|---:|\n";
    for (g, terrain) in spec.terrains.iter().enumerate() {
        let runs: Vec<&Ground> = seeds.iter().map(|s| &s.grounds[g]).collect();
        let free: Vec<f64> = runs.iter().map(|r| speed(&r.free)).collect();
        let held: Vec<f64> = runs.iter().map(|r| speed(&r.held)).collect();
        let kept: Vec<f64> = runs.iter().map(|r| share(&r.held, &r.free)).collect();
        let distances: Vec<f64> = runs.iter().map(|r| r.free.distance_toward_goal_m).collect();
        let (mean, std) = mean_std(&distances);
        out += &format!(
            "| {terrain} | {:.4} m/s | {} of {} | {mean:.1} ({std:.1}) m | {:.1} m | {:.4} m/s | {:.0} % | {:.0} % |\n",
            median(&free),
            distances.iter().filter(|d| **d > 0.0).count(),
            runs.len(),
            distances.iter().copied().fold(f64::INFINITY, f64::min),
            median(&held),
            100.0 * median(&held) / median(&free),
            100.0 * median(&kept),
        );
    }
    out
}

/// The held run's distance as a share of the free run's (0 when the free run went nowhere).
fn share(held: &NavigateReport, free: &NavigateReport) -> f64 {
    if free.distance_toward_goal_m > 0.0 {
        held.distance_toward_goal_m / free.distance_toward_goal_m
    } else {
        0.0
    }
}
