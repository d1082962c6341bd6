//! `gaitctl experiment …`: learning to walk on the simulated robot.

use crate::args::{
    BootstrapArgs, EngineArg, RecordArg, RobotArg, StrategyArg, TerrainArg, parse_duration,
    parse_xy,
};
use crate::error::CliError;
use clap::Subcommand;
use gait::Ablation;
use services::experiment::{self, NavigateConfig, WalkConfig};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Bootstrap from the zero gait: B × (babble, fit, track) toward a goal in the robot's frame,
    /// re-anchored at each tracking stage (the paper's Fig. 2). Writes world_model.json and
    /// checkpoint.json into --out. With --resume CHECKPOINT --more-increments K, a deployed
    /// controller learns on site instead: K more increments around its gait.
    Walk {
        /// Preset (default: the walking preset, or with --resume the one the checkpoint names;
        /// `phantomx-sim` is the literal paper).
        #[arg(long)]
        preset: Option<String>,
        /// Continue this deployed checkpoint (needs --more-increments).
        #[arg(long, value_name = "CHECKPOINT", requires = "more_increments")]
        resume: Option<PathBuf>,
        #[command(flatten)]
        robot: RobotArg,
        /// Goal in the robot's frame, m: forward,left.
        #[arg(long, default_value = "20,0", value_parser = parse_xy, allow_hyphen_values = true)]
        goal: (f64, f64),
        #[command(flatten)]
        terrain: TerrainArg,
        #[command(flatten)]
        engine: EngineArg,
        /// Seeds the babbling, the camera's noise and rough ground.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        bootstrap: BootstrapArgs,
        /// Where world_model.json and checkpoint.json go.
        #[arg(long, default_value = "walk")]
        out: PathBuf,
        #[command(flatten)]
        record: RecordArg,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// The paper's Table I: per trial one bootstrap, then every ablation × scenario (a leg held
    /// from minute 3 to 21) for 30 minutes toward (100 m, 100 m).
    Table1 {
        #[arg(long, default_value_t = 5)]
        trials: u64,
        /// Worker threads (the machine has 2 cores).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// Minutes of each navigation.
        #[arg(long, default_value_t = 30.0)]
        minutes: f64,
        /// Preset: a shipped name or a preset file (default: the walking preset).
        #[arg(long)]
        preset: Option<String>,
        /// The rows, comma-separated (default: all five): open-single, closed-single,
        /// open-multi, closed-multi, open-loop-literal-multi.
        #[arg(long, value_name = "LIST")]
        ablations: Option<String>,
        #[command(flatten)]
        robot: RobotArg,
        #[command(flatten)]
        engine: EngineArg,
        /// Where the runs' table and checkpoints go.
        #[arg(long, default_value = "table1")]
        out: PathBuf,
        /// Run nothing: write one job per run into DIR (walk.jobs, then navigate.jobs: one
        /// shell command each, for a batch scheduler or GNU parallel) and plan.json.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["collect", "out"])]
        plan: Option<PathBuf>,
        /// Build the table (table1.json, .md, .svg) in a --plan DIR from whatever results its
        /// jobs have written.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "preset", "ablations"])]
        collect: Option<PathBuf>,
    },
    /// What each seed of a preset learns, and how fast and how surely it walks: per seed a
    /// bootstrap, then --minutes toward --goal, free and with --held held the whole time.
    /// Writes seeds.json (every report) and seeds.md (the table and its summary) into --out.
    Seeds {
        /// Preset: a shipped name or a preset file (default: the walking preset).
        #[arg(long)]
        preset: Option<String>,
        /// Seeds 1 ..= trials.
        #[arg(long, default_value_t = 10)]
        trials: u64,
        /// Minutes of each navigation.
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Goal in the start frame, m (issue 18's speed: 50 m ahead).
        #[arg(long, default_value = "50,0", value_parser = parse_xy, allow_hyphen_values = true)]
        goal: (f64, f64),
        /// The leg held through the second navigation: L1 … R3.
        #[arg(long, default_value = "L2", value_name = "LEG")]
        held: String,
        /// The navigations' grounds, comma-separated (each from the same bootstraps, on flat
        /// ground): flat, rough[:H], tiles[:H], pavement[:H], slope:DEG, steps.
        #[arg(long, default_value = "flat", value_name = "LIST")]
        terrains: String,
        #[command(flatten)]
        bootstrap: BootstrapArgs,
        /// Worker threads (the machine has 2 cores).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        #[command(flatten)]
        robot: RobotArg,
        #[command(flatten)]
        engine: EngineArg,
        /// Where seeds.json and seeds.md go.
        #[arg(long, default_value = "seeds")]
        out: PathBuf,
    },
    /// Deploy a checkpoint in a fresh world (robot at the origin facing +x) and navigate.
    Navigate {
        #[arg(long)]
        checkpoint: PathBuf,
        /// The preset the checkpoint was bootstrapped with, when it is a file (default: the
        /// shipped preset the checkpoint names).
        #[arg(long)]
        preset: Option<String>,
        /// Goal in the start frame, m.
        #[arg(long, default_value = "20,0", value_parser = parse_xy, allow_hyphen_values = true)]
        goal: (f64, f64),
        /// Minutes of navigation.
        #[arg(long, default_value_t = 30.0)]
        minutes: f64,
        /// How the reference is made from the goal (turngo or anygo).
        #[arg(long, value_enum, default_value = "turngo")]
        strategy: StrategyArg,
        /// Table I ablation: closed-multi, closed-single, open-multi, open-single, open-loop-literal-multi.
        #[arg(long, default_value = "closed-multi")]
        ablation: Ablation,
        /// Play a scenario file (docs/FORMATS.md): faults, goal and strategy changes, e-stops,
        /// in time from the navigation's start (see examples/scenarios/).
        #[arg(long, value_name = "FILE.toml", conflicts_with = "paralyse")]
        scenario: Option<PathBuf>,
        /// Hold this leg at its standing pose between --from and --to (the HAL's hold, as
        /// `gaitctl fault paralyse`): L1 … R3.
        #[arg(long, value_name = "LEG")]
        paralyse: Option<String>,
        /// Start of the paralysis, e.g. 3m or 180s.
        #[arg(long, default_value = "3m", value_parser = parse_duration)]
        from: f64,
        /// End of the paralysis.
        #[arg(long, default_value = "21m", value_parser = parse_duration)]
        to: f64,
        #[command(flatten)]
        terrain: TerrainArg,
        #[command(flatten)]
        engine: EngineArg,
        /// Seeds the camera's noise and rough ground.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        robot: RobotArg,
        #[command(flatten)]
        record: RecordArg,
        /// One JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `gaitctl experiment` command.
pub fn run(cmd: ExperimentCommand) -> Result<(), CliError> {
    match cmd {
        ExperimentCommand::Table1 {
            trials,
            jobs,
            minutes,
            preset,
            ablations,
            robot,
            engine,
            out,
            plan,
            collect,
        } => {
            let spec = crate::table1::Spec::new(trials, minutes, preset, ablations.as_deref())?;
            match (plan, collect) {
                (Some(dir), _) => crate::table1::plan::plan(&spec, &robot, engine.engine()?, &dir),
                (None, Some(dir)) => crate::table1::plan::collect(&dir),
                (None, None) => crate::table1::run(&spec, jobs, &robot, engine.engine()?, &out),
            }
        }
        ExperimentCommand::Seeds {
            preset,
            trials,
            minutes,
            goal,
            held,
            terrains,
            bootstrap,
            jobs,
            robot,
            engine,
            out,
        } => {
            if bootstrap.more_increments.is_some() {
                return Err(CliError::input(
                    "--more-increments continues a checkpoint (`walk --resume`); seeds bootstraps from the zero gait",
                ));
            }
            if !minutes.is_finite() || minutes <= 0.0 {
                return Err(CliError::input(format!(
                    "--minutes {minutes}: expected a duration > 0"
                )));
            }
            let name = preset.unwrap_or_else(|| services::presets::WALKING.into());
            let spec = crate::seeds::SeedsSpec {
                trials,
                preset: bootstrap.apply(services::presets::load(&name)?)?,
                label: name,
                minutes,
                goal,
                held,
                terrains: terrains.split(',').map(|t| t.trim().to_string()).collect(),
            };
            crate::seeds::run(&spec, jobs, &robot, engine.engine()?, &out)
        }
        ExperimentCommand::Walk {
            preset,
            resume,
            robot,
            goal,
            terrain,
            engine,
            seed,
            bootstrap,
            out,
            record,
            json,
        } => {
            let (robot_file, robot_text) = robot.load()?;
            let (preset, resume) = match &resume {
                Some(path) => {
                    let (r, p) = crate::resume::resumed(
                        path,
                        preset.as_deref(),
                        &bootstrap,
                        &robot,
                        &robot_text,
                    )?;
                    (p, Some(r))
                }
                None if bootstrap.more_increments.is_some() => {
                    return Err(CliError::input(
                        "--more-increments continues a checkpoint: give --resume CHECKPOINT",
                    ));
                }
                None => {
                    let name = preset.as_deref().unwrap_or(services::presets::WALKING);
                    (bootstrap.apply(services::presets::load(name)?)?, None)
                }
            };
            let cfg = WalkConfig {
                preset,
                robot: robot_file,
                terrain: terrain.terrain(seed)?,
                engine: engine.engine()?,
                goal,
                seed,
                record: record.path.clone(),
                resume,
            };
            if let Some(r) = &cfg.resume
                && let Some(note) =
                    services::files::engine_note(&r.checkpoint.world_model, cfg.engine.name())
            {
                eprintln!("note: {note}");
            }
            std::fs::create_dir_all(&out)
                .map_err(|e| CliError::other(format!("cannot create {}: {e}", out.display())))?;
            let new = cfg.preset.bootstrap.increments as usize
                - cfg.resume.as_ref().map_or(0, |r| r.models.len());
            let total = new as u64
                * (cfg.preset.bootstrap.babble_periods + cfg.preset.bootstrap.track_periods) as u64
                + 1;
            let bar = indicatif::ProgressBar::new(total);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] period {pos}/{len} {msg}",
                )
                .expect("template"),
            );
            let (report, harness) = experiment::walk(&cfg, |p| {
                bar.set_position(p.period);
                bar.set_message(format!(
                    "{}, {:+.2} m toward the goal",
                    p.stage, p.distance_toward_goal_m
                ));
            })?;
            bar.finish_and_clear();
            let ctl = harness.aic.controller();
            let provenance = provenance(&cfg, &robot.robot, &robot_text, &harness);
            let wm = gait::world_model::WorldModel::from_models(
                ctl.sizes(),
                ctl.models(),
                Some(provenance.clone()),
            );
            services::files::write_world_model(&out.join("world_model.json"), &wm)?;
            services::files::write_checkpoint(
                &out.join("checkpoint.json"),
                &services::files::checkpoint_of(ctl, Some(provenance)),
            )?;
            if json {
                println!("{}", serde_json::to_string(&report).expect("serialises"));
            } else {
                for i in &report.increments {
                    println!(
                        "increment {}: {:+.2} m toward the goal in {} tracking periods (fit {:.0} ms, heading R² {:.2} cross-validated, {:.2} in-sample)",
                        i.index,
                        i.distance_toward_goal_m,
                        i.track_periods,
                        i.fit_ms,
                        i.heading_r2,
                        i.heading_r2_in_sample
                    );
                }
                println!(
                    "{:.1} simulated minutes in {:.1} s ({:.0}× real time); world model and checkpoint in {}",
                    report.sim_seconds / 60.0,
                    report.wall_seconds,
                    report.sim_seconds / report.wall_seconds,
                    out.display()
                );
            }
            Ok(())
        }
        ExperimentCommand::Navigate {
            checkpoint,
            preset,
            goal,
            minutes,
            strategy,
            ablation,
            scenario,
            paralyse,
            from,
            to,
            terrain,
            engine,
            seed,
            robot,
            record,
            json,
        } => {
            let (cp, models) = services::files::read_checkpoint(&checkpoint)?;
            let preset = crate::resume::checkpoint_preset(&checkpoint, &cp, preset.as_deref())?;
            if strategy == StrategyArg::Manual {
                return Err(CliError::input(
                    "--strategy manual drives a running stack (`gaitctl drive`); navigate takes turngo or anygo",
                ));
            }
            let strategy = strategy.strategy();
            let robot = robot.load()?.0;
            let dt = preset.hyper.dt;
            let scenario = match (scenario, paralyse) {
                (Some(path), _) => {
                    let s = services::scenario::Scenario::load(&path, &robot, dt)
                        .map_err(CliError::input)?;
                    if let Some((k, p)) = s.kills(0).first() {
                        return Err(CliError::input(format!(
                            "{}: kills `{}` at tick {k}: the harness runs no processes (play it on a stack: `gaitctl up --scenario`)",
                            path.display(),
                            p.name()
                        )));
                    }
                    s
                }
                (None, Some(l)) => services::scenario::Scenario::paralysis(
                    robot.leg_index(&l).map_err(CliError::input)?,
                    from,
                    to,
                    dt,
                ),
                (None, None) => services::scenario::Scenario::default(),
            };
            if !minutes.is_finite() || minutes <= 0.0 {
                return Err(CliError::input(format!(
                    "--minutes {minutes}: expected a duration > 0"
                )));
            }
            let cfg = NavigateConfig {
                preset,
                robot,
                terrain: terrain.terrain(seed)?,
                engine: engine.engine()?,
                goal,
                minutes,
                strategy,
                ablation,
                scenario,
                seed,
                record: record.path,
            };
            if let Some(note) = services::files::engine_note(&cp.world_model, cfg.engine.name()) {
                eprintln!("note: {note}");
            }
            let report = experiment::navigate(&cfg, &cp, models, |_| {})?;
            if json {
                println!("{}", serde_json::to_string(&report).expect("serialises"));
            } else {
                println!(
                    "{:+.2} m toward the goal in {} minutes ({:.2} m left, {:.1} m walked), {:.1} s wall",
                    report.distance_toward_goal_m,
                    report.minutes,
                    report.final_distance_m,
                    report.path_length_m,
                    report.wall_seconds
                );
                let f = &report.feet;
                println!(
                    "feet over {} periods: clearance {:.1} cm, swinging {:.0} % of a period, stride {:.1} cm (means over the legs)",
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
                    println!(
                        "turn by hand at tick {}: heading error {:.0}°, {back}; distance to the goal {:.2} m at the turn, {:.2} m 60 periods later",
                        t.tick,
                        t.heading_error_deg,
                        t.distance_at_turn_m,
                        t.distance_60_periods_later_m
                    );
                }
            }
            Ok(())
        }
    }
}

fn provenance(
    cfg: &WalkConfig,
    robot: &str,
    robot_text: &str,
    h: &services::harness::Harness,
) -> gait::world_model::Provenance {
    let (n, m, _) = h.aic.controller().sizes();
    gait::world_model::Provenance {
        preset: Some(cfg.preset.name.clone()),
        robot: Some(robot.to_string()),
        robot_hash: Some(services::files::crc32_label(robot_text.as_bytes())),
        joint_names: cfg.robot.joint_names(),
        sensor_names: (0..m).map(gait::sensors::sensor_name).collect(),
        sensor_units: (0..m)
            .map(|i| gait::sensors::sensor_unit(i).to_string())
            .collect(),
        ridge: Some(cfg.preset.bootstrap.ridge),
        engine: Some(cfg.engine.name().to_string()),
        seed: Some(cfg.seed),
        samples_per_model: h.learner.samples_per_model(),
        note: Some(match &cfg.resume {
            None => format!(
                "gaitctl experiment walk on {}, {}, {n} joints, goal {:?} in the robot's frame",
                cfg.terrain, cfg.engine, cfg.goal
            ),
            Some(r) => format!(
                "gaitctl experiment walk --resume: models 1–{} from a checkpoint, the rest learned on {}, {}, goal {:?} in the robot's frame",
                r.models.len(),
                cfg.terrain,
                cfg.engine,
                cfg.goal
            ),
        }),
    }
}
