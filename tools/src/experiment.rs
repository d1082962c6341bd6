//! `gaitctl experiment …`: learning to walk on the simulated robot.

use crate::args::{
    BootstrapArgs, EngineArg, JsonArg, RobotArg, RunArgs, StrategyArg, parse_duration, parse_xy,
};
use crate::error::CliError;
use crate::output;
use clap::{Args, Subcommand};
use experiment::navigate::{NavigateConfig, NavigateReport};
use experiment::walk::{WalkConfig, WalkReport};
use experiment::{seeds, table1};
use gait::Ablation;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Bootstrap from the zero gait: B × (babble, fit, track) toward a goal in the robot's frame,
    /// re-anchored at each tracking stage (the paper's Fig. 2). Writes world_model.json and
    /// checkpoint.json into --out. With --resume CHECKPOINT --more-increments K, a deployed
    /// controller learns on site instead: K more increments around its gait.
    Walk(WalkArgs),
    /// The paper's Table I: per trial one bootstrap, then every ablation × scenario (a leg held
    /// from minute 3 to 21) for 30 minutes toward (100 m, 100 m).
    Table1(Table1Args),
    /// What each seed of a preset learns, and how fast and how surely it walks: per seed a
    /// bootstrap, then --minutes toward --goal, free and with --held held the whole time.
    /// Writes seeds.json (every report) and seeds.md (the table and its summary) into --out.
    Seeds(SeedsArgs),
    /// Deploy a checkpoint in a fresh world (robot at the origin facing +x) and navigate.
    Navigate(NavigateArgs),
}

/// `gaitctl experiment walk`.
#[derive(Args)]
pub struct WalkArgs {
    /// Preset (default: the walking preset, or with --resume the one the checkpoint names;
    /// `phantomx-sim` is the literal paper).
    #[arg(long)]
    pub preset: Option<String>,
    /// Continue this deployed checkpoint (needs --more-increments).
    #[arg(long, value_name = "CHECKPOINT", requires = "more_increments")]
    pub resume: Option<PathBuf>,
    /// Goal in the robot's frame, m: forward,left.
    #[arg(long, default_value = "20,0", value_parser = parse_xy, allow_hyphen_values = true)]
    pub goal: (f64, f64),
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub bootstrap: BootstrapArgs,
    /// Where world_model.json and checkpoint.json go.
    #[arg(long, default_value = "walk")]
    pub out: PathBuf,
    #[command(flatten)]
    pub json: JsonArg,
}

/// `gaitctl experiment table1`.
#[derive(Args)]
pub struct Table1Args {
    #[arg(long, default_value_t = 5)]
    pub trials: u64,
    /// Worker threads (the machine has 2 cores).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Minutes of each navigation.
    #[arg(long, default_value_t = 30.0)]
    pub minutes: f64,
    /// Preset: a shipped name or a preset file (default: the walking preset).
    #[arg(long)]
    pub preset: Option<String>,
    /// The rows, comma-separated (default: all five): open-single, closed-single,
    /// open-multi, closed-multi, open-loop-literal-multi.
    #[arg(long, value_name = "LIST")]
    pub ablations: Option<String>,
    #[command(flatten)]
    pub robot: RobotArg,
    #[command(flatten)]
    pub engine: EngineArg,
    /// Where the runs' table and checkpoints go.
    #[arg(long, default_value = "table1")]
    pub out: PathBuf,
    /// Run nothing: write one job per run into DIR (walk.jobs, then navigate.jobs: one
    /// shell command each, for a batch scheduler or GNU parallel) and plan.json.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["collect", "out"])]
    pub plan: Option<PathBuf>,
    /// Build the table (table1.json, .md, .svg) in a --plan DIR from whatever results its
    /// jobs have written.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "preset", "ablations"])]
    pub collect: Option<PathBuf>,
}

/// `gaitctl experiment seeds`.
#[derive(Args)]
pub struct SeedsArgs {
    /// Preset: a shipped name or a preset file (default: the walking preset).
    #[arg(long)]
    pub preset: Option<String>,
    /// Seeds 1 ..= trials.
    #[arg(long, default_value_t = 10)]
    pub trials: u64,
    /// Minutes of each navigation.
    #[arg(long, default_value_t = 10.0)]
    pub minutes: f64,
    /// Goal in the start frame, m (issue 18's speed: 50 m ahead).
    #[arg(long, default_value = "50,0", value_parser = parse_xy, allow_hyphen_values = true)]
    pub goal: (f64, f64),
    /// The leg held through the second navigation: L1 … R3.
    #[arg(long, default_value = "L2", value_name = "LEG")]
    pub held: String,
    /// The navigations' grounds, comma-separated (each from the same bootstraps, on flat
    /// ground): flat, rough[:H], tiles[:H], pavement[:H], slope:DEG, steps.
    #[arg(long, default_value = "flat", value_name = "LIST")]
    pub terrains: String,
    #[command(flatten)]
    pub bootstrap: BootstrapArgs,
    /// Worker threads (the machine has 2 cores).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    #[command(flatten)]
    pub robot: RobotArg,
    #[command(flatten)]
    pub engine: EngineArg,
    /// Where seeds.json and seeds.md go.
    #[arg(long, default_value = "seeds")]
    pub out: PathBuf,
}

/// `gaitctl experiment navigate`.
#[derive(Args)]
pub struct NavigateArgs {
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The preset the checkpoint was bootstrapped with, when it is a file (default: the
    /// shipped preset the checkpoint names).
    #[arg(long)]
    pub preset: Option<String>,
    /// Goal in the start frame, m.
    #[arg(long, default_value = "20,0", value_parser = parse_xy, allow_hyphen_values = true)]
    pub goal: (f64, f64),
    /// Minutes of navigation.
    #[arg(long, default_value_t = 30.0)]
    pub minutes: f64,
    /// How the reference is made from the goal (turngo or anygo).
    #[arg(long, value_enum, default_value = "turngo")]
    pub strategy: StrategyArg,
    /// Table I ablation: closed-multi, closed-single, open-multi, open-single, open-loop-literal-multi.
    #[arg(long, default_value = "closed-multi")]
    pub ablation: Ablation,
    /// Play a scenario file (docs/FORMATS.md): faults, goal and strategy changes, e-stops,
    /// in time from the navigation's start (see examples/scenarios/).
    #[arg(long, value_name = "FILE.toml", conflicts_with = "paralyse")]
    pub scenario: Option<PathBuf>,
    /// Hold this leg at its standing pose between --from and --to (the HAL's hold, as
    /// `gaitctl fault paralyse`): L1 … R3.
    #[arg(long, value_name = "LEG")]
    pub paralyse: Option<String>,
    /// Start of the paralysis, e.g. 3m or 180s.
    #[arg(long, default_value = "3m", value_parser = parse_duration)]
    pub from: f64,
    /// End of the paralysis.
    #[arg(long, default_value = "21m", value_parser = parse_duration)]
    pub to: f64,
    /// Learn on site: a sustained surprise starts an increment while it walks (the preset's
    /// `[lifelong]`, docs/DESIGN.md §3).
    #[arg(long)]
    pub lifelong: bool,
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub json: JsonArg,
}
/// Runs a `gaitctl experiment` command.
pub fn run(cmd: ExperimentCommand) -> Result<(), CliError> {
    match cmd {
        ExperimentCommand::Table1(a) => table1(a),
        ExperimentCommand::Seeds(a) => seeds_run(a),
        ExperimentCommand::Walk(a) => walk(a),
        ExperimentCommand::Navigate(a) => navigate(a),
    }
}

/// `experiment table1`: in one call, as a plan, or collected from a plan's runs.
fn table1(a: Table1Args) -> Result<(), CliError> {
    let mut spec = table1::Spec::new(a.trials, a.minutes, a.preset, a.ablations.as_deref())?;
    spec.sensing = a.engine.sensing;
    match (&a.plan, &a.collect) {
        (Some(dir), _) => {
            let planned = table1::plan::plan(&spec, &a.robot.robot, a.engine.engine()?, dir)?;
            print_plan(&planned);
        }
        (None, Some(dir)) => {
            let c = table1::plan::collect(dir)?;
            if c.missing > 0 {
                eprintln!(
                    "{} of {} runs have no result yet: their cells count the trials that do",
                    c.missing, c.total
                );
            }
            print_table(&c.table);
        }
        (None, None) => table1_run(&spec, a.jobs, &a.robot, &a.engine, &a.out)?,
    }
    Ok(())
}

/// `experiment navigate`: the checkpoint, its preset and the scenario checked, then the run.
fn navigate(a: NavigateArgs) -> Result<(), CliError> {
    let (cp, models) = services::files::read_checkpoint(&a.checkpoint)?;
    let preset = crate::resume::checkpoint_preset(&a.checkpoint, &cp, a.preset.as_deref())?;
    let run = a.run;
    let (robot, _) = run.robot.load()?;
    let dt = preset.hyper.dt;
    let span = (a.from, a.to);
    let scenario =
        experiment::navigate::scenario(a.scenario.as_deref(), a.paralyse, span, &robot, dt)?;
    let cfg = NavigateConfig {
        preset,
        robot,
        terrain: run.terrain.terrain(run.seed)?,
        engine: run.engine.engine()?,
        sensing: run.engine.sensing,
        goal: a.goal,
        minutes: a.minutes,
        strategy: a.strategy.strategy(),
        ablation: a.ablation,
        scenario,
        seed: run.seed,
        record: run.record.path,
    }
    .checked(a.lifelong)?;
    if let Some(note) = services::files::engine_note(&cp.world_model, cfg.engine.name()) {
        eprintln!("note: {note}");
    }
    let report = experiment::navigate::navigate(&cfg, &cp, models, |_| {})?;
    output::print(a.json, &report, navigate_text);
    Ok(())
}

fn print_plan(p: &table1::plan::Planned) {
    println!(
        "planned {} walks and {} navigations in {d}: run walk.jobs, then navigate.jobs \
         (e.g. `parallel < {d}/walk.jobs && parallel < {d}/navigate.jobs`, or \
         scripts/table1-slurm.sh), then `gaitctl experiment table1 --collect {d}`",
        p.walks,
        p.navigations,
        d = p.dir.display()
    );
}

fn print_table(t: &table1::Written) {
    println!("{}", t.title);
    print!("{}", t.text);
    print!("{}", t.paired);
    println!(
        "[paper's Table I]; runs in {}/table1.json, the table in table1.md and table1.svg",
        t.dir.display()
    );
}

fn table1_run(
    spec: &table1::Spec,
    jobs: usize,
    robot: &RobotArg,
    engine: &EngineArg,
    out: &Path,
) -> Result<(), CliError> {
    let wall = std::time::Instant::now();
    let written = table1::run(
        spec,
        jobs,
        &robot.load()?.0,
        engine.engine()?,
        out,
        |p| match p {
            table1::Progress::Bootstrapped { seed, distance_m } => {
                eprintln!("trial {seed}: bootstrapped, last tracking stage {distance_m:+.2} m")
            }
            table1::Progress::Navigated { done, total } => {
                eprint!("\r{done}/{total} runs");
                if done == total {
                    eprintln!();
                }
            }
        },
    )?;
    print_table(&written);
    println!(
        "{:.1} min wall on {jobs} threads",
        wall.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

impl SeedsArgs {
    /// What the seeds run: the preset loaded and its schedule applied.
    fn spec(&self) -> Result<seeds::SeedsSpec, CliError> {
        if self.bootstrap.more_increments.is_some() {
            return Err(CliError::input(
                "--more-increments continues a checkpoint (`walk --resume`); seeds bootstraps from the zero gait",
            ));
        }
        let name = self
            .preset
            .clone()
            .unwrap_or_else(|| services::presets::WALKING.into());
        Ok(seeds::SeedsSpec {
            trials: self.trials,
            preset: self.bootstrap.apply(services::presets::load(&name)?)?,
            label: name,
            minutes: self.minutes,
            goal: self.goal,
            held: self.held.clone(),
            terrains: self
                .terrains
                .split(',')
                .map(|t| t.trim().to_string())
                .collect(),
            sensing: self.engine.sensing,
        })
    }
}

/// `experiment seeds`.
fn seeds_run(a: SeedsArgs) -> Result<(), CliError> {
    let spec = &a.spec()?;
    let (jobs, robot, engine, out) = (a.jobs, &a.robot, &a.engine, &a.out);
    let wall = std::time::Instant::now();
    let written = seeds::run(spec, jobs, &robot.load()?.0, engine.engine()?, out, |p| {
        eprintln!(
            "seed {} on {}: {:+.1} m free, {:+.1} m with {} held, {:?}",
            p.seed,
            p.terrain,
            p.free.distance_toward_goal_m,
            p.held.distance_toward_goal_m,
            spec.held,
            p.free.course.verdict
        )
    })?;
    print!("{}", written.markdown);
    println!(
        "runs in {}/seeds.json, the table in seeds.md; {:.1} min wall on {jobs} threads",
        written.dir.display(),
        wall.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// `experiment walk`: the preset (or the checkpoint it resumes), the walk with a progress bar,
/// then the world model and checkpoint into `out`.
fn walk(a: WalkArgs) -> Result<(), CliError> {
    let (run, bootstrap, out) = (&a.run, &a.bootstrap, a.out.as_path());
    let (preset, resume) = (a.preset.as_deref(), a.resume.as_deref());
    let (robot_file, robot_text) = run.robot.load()?;
    let (preset, resume) = match resume {
        Some(path) => {
            let (r, p) = crate::resume::resumed(path, preset, bootstrap, &run.robot, &robot_text)?;
            (p, Some(r))
        }
        None if bootstrap.more_increments.is_some() => {
            return Err(CliError::input(
                "--more-increments continues a checkpoint: give --resume CHECKPOINT",
            ));
        }
        None => {
            let name = preset.unwrap_or(services::presets::WALKING);
            (bootstrap.apply(services::presets::load(name)?)?, None)
        }
    };
    let cfg = WalkConfig {
        preset,
        robot: robot_file,
        terrain: run.terrain.terrain(run.seed)?,
        engine: run.engine.engine()?,
        sensing: run.engine.sensing,
        goal: a.goal,
        seed: run.seed,
        record: run.record.path.clone(),
        resume,
    };
    if let Some(r) = &cfg.resume
        && let Some(note) =
            services::files::engine_note(&r.checkpoint.world_model, cfg.engine.name())
    {
        eprintln!("note: {note}");
    }
    experiment::error::create_dir(out)?;
    let bar = walk_bar(&cfg);
    let (report, harness) = experiment::walk::walk(&cfg, |p| {
        bar.set_position(p.period);
        bar.set_message(format!(
            "{}, {:+.2} m toward the goal",
            p.stage, p.distance_toward_goal_m
        ));
    })?;
    bar.finish_and_clear();
    let provenance = experiment::provenance::of_walk(&cfg, &run.robot.robot, &robot_text, &harness);
    experiment::provenance::save_walk(out, &harness, provenance)?;
    output::print(a.json, &report, |r| walk_text(r, out));
    Ok(())
}

/// A progress bar over the walk's gait periods.
fn walk_bar(cfg: &WalkConfig) -> indicatif::ProgressBar {
    let new = cfg.preset.bootstrap.increments as usize
        - cfg.resume.as_ref().map_or(0, |r| r.models.len());
    let b = &cfg.preset.bootstrap;
    let total = new as u64 * (b.babble_periods + b.track_periods) as u64 + 1;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] period {pos}/{len} {msg}",
        )
        .expect("template"),
    );
    bar
}

fn walk_text(report: &WalkReport, out: &Path) -> String {
    let mut s = String::new();
    for i in &report.increments {
        s += &format!(
            "increment {}: {:+.2} m toward the goal in {} tracking periods (fit {:.0} ms, heading R² {:.2} cross-validated, {:.2} in-sample)\n",
            i.index,
            i.distance_toward_goal_m,
            i.track_periods,
            i.fit_ms,
            i.heading_r2,
            i.heading_r2_in_sample
        );
    }
    s + &format!(
        "{:.1} simulated minutes in {:.1} s ({:.0}× real time); world model and checkpoint in {}\n",
        report.sim_seconds / 60.0,
        report.wall_seconds,
        report.sim_seconds / report.wall_seconds,
        out.display()
    )
}

fn navigate_text(report: &NavigateReport) -> String {
    let mut s = format!(
        "{:+.2} m toward the goal in {} minutes ({:.2} m left, {:.1} m walked), {:.1} s wall\n",
        report.distance_toward_goal_m,
        report.minutes,
        report.final_distance_m,
        report.path_length_m,
        report.wall_seconds
    );
    let f = &report.feet;
    s += &format!(
        "feet over {} periods: clearance {:.1} cm, swinging {:.0} % of a period, stride {:.1} cm (means over the legs)\n",
        f.periods,
        100.0 * f.mean_clearance_m,
        100.0 * f.mean_swing_share,
        100.0 * f.mean_stride_m
    );
    for t in &report.turns {
        let back = t
            .periods_to_recover
            .map_or("not within the run".into(), |p| {
                format!("below 20° again after {p:.1} periods")
            });
        s += &format!(
            "turn by hand at tick {}: heading error {:.0}°, {back}; distance to the goal {:.2} m at the turn, {:.2} m 60 periods later\n",
            t.tick, t.heading_error_deg, t.distance_at_turn_m, t.distance_60_periods_later_m
        );
    }
    for i in &report.noticed {
        s += &format!("{i}\n");
    }
    s
}
