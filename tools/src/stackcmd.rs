//! The stack's commands: `up`, `down`, `status`, `goal`, `drive`, `estop`, `resume`, `kill`,
//! `restart`, and the hidden `service` that the supervisor runs for each process.

use crate::CliError;
use clap::Args;
use gait::Ablation;
use gait::reference::{Drive, Strategy};
use ipc_schema::Process;
use services::stack::client::Stack;
use services::stack::config::{ClockMode, StackConfig};
use services::stack::domain::Domain;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub const DEFAULT_DOMAIN: &str = "default";

#[derive(Args)]
pub struct UpArgs {
    /// Run against the simulated hexapod (the only backend in this build).
    #[arg(long)]
    pub sim: bool,
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: ClockArg,
    #[arg(long, default_value = DEFAULT_DOMAIN)]
    pub domain: String,
    /// Checkpoint, world model, logs (default: /tmp/aicgait-<domain>).
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Preset name or file (default: the walking preset).
    #[arg(long)]
    pub preset: Option<String>,
    /// Robot: a shipped name (phantomx) or a robot file.
    #[arg(long, default_value = hal::robot::DEFAULT)]
    pub robot: String,
    /// Deploy from this checkpoint instead of bootstrapping from the zero gait.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Goal in the robot's frame at start, m.
    #[arg(long, default_value = "20,0", value_parser = crate::experiment::parse_xy)]
    pub goal: (f64, f64),
    #[arg(long, value_enum, default_value = "turngo")]
    pub strategy: StrategyArg,
    #[arg(long, default_value = "closed-multi")]
    pub ablation: Ablation,
    #[arg(long)]
    pub increments: Option<u32>,
    #[arg(long)]
    pub babble_periods: Option<u32>,
    #[arg(long)]
    pub track_periods: Option<u32>,
    /// Stop the stack when the clock reaches this tick.
    #[arg(long)]
    pub until_tick: Option<u64>,
    /// Keep the learner's babbling journal here (default: the state directory).
    #[arg(long)]
    pub journal_dir: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ClockArg {
    Realtime,
    Lockstep,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum StrategyArg {
    Turngo,
    Anygo,
    /// Stand until `gaitctl drive` gives a reference.
    Manual,
}

/// "babble 2", "track 1", "deploy", with the stage's progress if `count`.
fn stage_text(a: &ipc_schema::supervision::AicStatus, count: bool) -> String {
    let (name, unit) = match a.stage {
        0 => ("babble", "samples"),
        1 => ("track", "periods"),
        _ => return "deploy".into(),
    };
    if count {
        format!("{name} {} ({} {unit})", a.increment, a.stage_count)
    } else {
        format!("{name} {}", a.increment)
    }
}

fn domain(name: &str) -> Result<Domain, CliError> {
    Domain::new(name).map_err(|e| CliError::input(e.to_string()))
}

fn stack(name: &str) -> Result<Stack, CliError> {
    Stack::find(&domain(name)?).map_err(|e| CliError::other(e.to_string()))
}

pub fn up(a: UpArgs) -> Result<(), CliError> {
    if !a.sim {
        return Err(CliError::input(
            "this build has no servo or T265 backend: run `gaitctl up --sim`",
        ));
    }
    let d = domain(&a.domain)?;
    let preset_name = a
        .preset
        .clone()
        .unwrap_or_else(|| services::presets::WALKING.to_string());
    // Processes resolve paths on their own: hand them absolute ones.
    let abs = |p: &PathBuf| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
    // A preset or robot: a shipped name as it is, a file made absolute.
    let name_or_abs = |spec: &str| {
        if std::path::Path::new(spec).is_file() {
            abs(&PathBuf::from(spec)).to_string_lossy().into_owned()
        } else {
            spec.to_string()
        }
    };
    let state_dir = a
        .state_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("/tmp/aicgait-{}", d.name())));
    std::fs::create_dir_all(&state_dir)
        .map_err(|e| CliError::other(format!("cannot create {}: {e}", state_dir.display())))?;
    let cfg = StackConfig {
        domain: d.name().into(),
        state_dir: abs(&state_dir),
        clock: match a.clock {
            ClockArg::Realtime => ClockMode::Realtime,
            ClockArg::Lockstep => ClockMode::Lockstep,
        },
        preset: name_or_abs(&preset_name),
        robot: name_or_abs(&a.robot),
        checkpoint: a.checkpoint.as_ref().map(abs),
        seed: a.seed,
        goal: a.goal,
        strategy: match a.strategy {
            StrategyArg::Turngo => Strategy::Turngo,
            StrategyArg::Anygo => Strategy::Anygo,
            StrategyArg::Manual => Strategy::Manual(Drive::default()),
        },
        ablation: a.ablation,
        increments: a.increments,
        babble_periods: a.babble_periods,
        track_periods: a.track_periods,
        until_tick: a.until_tick,
        terrain: sim::Terrain::Flat,
        patience_ms: 2000,
        journal_dir: a.journal_dir.as_ref().map(abs),
    };
    // Refuse a bad preset, robot or checkpoint here, not in six logs.
    cfg.preset().map_err(|e| CliError::input(e.to_string()))?;
    hal::robot::RobotFile::open(&cfg.robot).map_err(|e| CliError::input(e.to_string()))?;
    if let Some(cp) = &cfg.checkpoint {
        services::files::read_checkpoint(cp).map_err(|e| CliError::input(e.to_string()))?;
    }
    let exe = std::env::current_exe()
        .map_err(|e| CliError::other(format!("cannot find the gaitctl binary: {e}")))?;
    eprintln!(
        "up: domain `{}`, state in {}, logs in {}",
        cfg.domain,
        cfg.state_dir.display(),
        cfg.log_dir().display()
    );
    services::stack::supervisor::up(&cfg, &exe).map_err(|e| CliError::other(e.to_string()))
}

pub fn down(name: &str) -> Result<(), CliError> {
    let d = domain(name)?;
    match Stack::find(&d) {
        Ok(s) => {
            let pid = s.registration.supervisor_pid;
            // SAFETY: signalling the supervisor of this domain.
            unsafe { libc::kill(pid as i32, libc::SIGTERM) };
            let t0 = Instant::now();
            while services::stack::supervisor::is_alive(pid) {
                if t0.elapsed() > Duration::from_secs(30) {
                    return Err(CliError::other(format!(
                        "the supervisor (pid {pid}) did not stop within 30 s"
                    )));
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        Err(_) => {
            let stopped = services::stack::client::stop_live_processes(&d, Duration::from_secs(25));
            if stopped.is_empty() {
                eprintln!("down: no stack is up in domain `{name}`; removing what it left");
            } else {
                eprintln!(
                    "down: the supervisor of domain `{name}` was gone; stopped {}",
                    services::stack::supervisor::describe(&stopped)
                );
            }
        }
    }
    d.cleanup_dead_nodes();
    d.remove_all()
        .map_err(|e| CliError::other(format!("cannot remove the domain's files: {e}")))?;
    Ok(())
}

pub fn service(name: &str, state_dir: &std::path::Path) -> Result<(), CliError> {
    let p = Process::from_name(name).ok_or_else(|| {
        CliError::input(format!(
            "unknown process `{name}`: expected clock, hal, pose, aic, learner or sim"
        ))
    })?;
    let cfg = StackConfig::load(state_dir).map_err(|e| CliError::input(e.to_string()))?;
    services::process::run(p, &cfg).map_err(|e| CliError::other(format!("{name}: {e}")))
}

pub fn status(name: &str, json: bool) -> Result<(), CliError> {
    let s = stack(name)?;
    let st = s
        .status(Duration::from_millis(1500))
        .map_err(|e| CliError::other(e.to_string()))?;
    let hal = st.hal_state().map(|h| format!("{h:?}"));
    let a = st.aic;
    let stage = a.map(|a| stage_text(&a, true));
    if json {
        let procs: Vec<_> = st
            .processes
            .iter()
            .map(|p| {
                let h = p.heartbeat;
                serde_json::json!({
                    "name": p.name,
                    "pid": p.pid,
                    "alive": p.alive,
                    "restarts": p.restarts,
                    "last_exit": p.last_exit,
                    "last_tick": h.map(|h| h.last_tick),
                    "ticks": h.map(|h| h.ticks),
                    "tick_rate_hz": h.map(|h| (h.tick_rate_hz * 10.0).round() / 10.0),
                    "deadline_misses": h.map(|h| h.deadline_misses),
                    "latency_us_p50": h.map(|h| h.latency_ns_p50 as f64 / 1e3),
                    "latency_us_p99": h.map(|h| h.latency_ns_p99 as f64 / 1e3),
                    "rejected": h.map(|h| h.rejected),
                    "waiting_for": h.and_then(|h| services::stack::client::Status::waiting_for(&h)),
                })
            })
            .collect();
        let hb = st
            .processes
            .iter()
            .find(|p| p.name == "hal")
            .and_then(|p| p.heartbeat);
        let out = serde_json::json!({
            "domain": st.domain,
            "tick": a.map(|a| a.tick),
            "stage": stage,
            "models": a.map(|a| a.models),
            "goal": a.map(|a| a.goal),
            "pose": a.map(|a| a.pose),
            "awaiting_model": a.map(|a| a.awaiting_model == 1),
            "world_model_crc": a.map(|a| format!("{:08x}", a.world_model_crc)),
            "command_digest": a.map(|a| format!("{:016x}", a.command_digest)),
            "hal": {
                "state": hal,
                "estop_flag": st.estop_flag,
                "last_command_tick": hb.map(|h| h.last_command_tick),
                "hold_tick": hb.and_then(|h| (h.hold_tick != u64::MAX).then_some(h.hold_tick)),
                "hold_last_command_tick": hb.and_then(|h| (h.hold_tick != u64::MAX).then_some(h.hold_last_command_tick)),
            },
            "processes": procs,
        });
        println!("{out}");
        return Ok(());
    }
    println!("domain {}  state {}", st.domain, s.state_dir().display());
    println!(
        "tick {}  stage {}  models {}  goal {}  hal {}{}",
        a.map_or("-".into(), |a| a.tick.to_string()),
        stage.unwrap_or_else(|| "-".into()),
        a.map_or("-".into(), |a| a.models.to_string()),
        a.map_or("-".into(), |a| format!(
            "({:.2}, {:.2})",
            a.goal[0], a.goal[1]
        )),
        hal.unwrap_or_else(|| "-".into()),
        if st.estop_flag { " (e-stop set)" } else { "" }
    );
    println!(
        "{:<8} {:>7} {:>5} {:>8} {:>10} {:>8} {:>8} {:>9} {:>9} {:>8}  waiting for",
        "process",
        "pid",
        "alive",
        "restarts",
        "last tick",
        "ticks/s",
        "misses",
        "p50 µs",
        "p99 µs",
        "rejected"
    );
    for p in &st.processes {
        let h = p.heartbeat;
        let f = |v: Option<String>| v.unwrap_or_else(|| "-".into());
        println!(
            "{:<8} {:>7} {:>5} {:>8} {:>10} {:>8} {:>8} {:>9} {:>9} {:>8}  {}",
            p.name,
            p.pid,
            if p.alive { "yes" } else { "no" },
            p.restarts,
            f(h.map(|h| h.last_tick.to_string())),
            f(h.map(|h| format!("{:.0}", h.tick_rate_hz))),
            f(h.map(|h| h.deadline_misses.to_string())),
            f(h.map(|h| format!("{:.1}", h.latency_ns_p50 as f64 / 1e3))),
            f(h.map(|h| format!("{:.1}", h.latency_ns_p99 as f64 / 1e3))),
            f(h.map(|h| h.rejected.to_string())),
            h.and_then(|h| services::stack::client::Status::waiting_for(&h))
                .unwrap_or("")
        );
    }
    Ok(())
}

pub fn goal(name: &str, g: (f64, f64)) -> Result<(), CliError> {
    stack(name)?
        .set_goal(g)
        .map_err(|e| CliError::other(e.to_string()))
}

pub fn drive(name: &str, d: Drive) -> Result<(), CliError> {
    stack(name)?
        .drive(d)
        .map_err(|e| CliError::other(e.to_string()))
}

pub fn estop(name: &str) -> Result<(), CliError> {
    stack(name)?
        .estop()
        .map_err(|e| CliError::other(e.to_string()))
}

pub fn resume(name: &str) -> Result<(), CliError> {
    stack(name)?
        .resume()
        .map_err(|e| CliError::other(e.to_string()))
}

pub fn kill(name: &str, process: &str, signal: i32) -> Result<(), CliError> {
    let pid = stack(name)?
        .signal(process, signal)
        .map_err(|e| CliError::input(e.to_string()))?;
    eprintln!("sent signal {signal} to `{process}` (pid {pid})");
    Ok(())
}

pub fn learner_status(name: &str, json: bool) -> Result<(), CliError> {
    let s = stack(name)?;
    let (l, a) = s
        .learner_status(Duration::from_millis(1500))
        .map_err(|e| CliError::other(e.to_string()))?;
    let sup = s.supervisor_state();
    let proc_ = sup.processes.iter().find(|p| p.name == "learner");
    let wm_path = services::process::learner::world_model_path(s.state_dir());
    let wm = services::files::read_world_model(&wm_path);
    let samples: Vec<usize> = match &wm {
        Ok((w, _)) => w
            .provenance
            .as_ref()
            .map(|p| p.samples_per_model.clone())
            .unwrap_or_default(),
        Err(_) => Vec::new(),
    };
    use ipc_schema::supervision::JournalState;
    let journal = match l.map(|l| JournalState::from_u32(l.journal_state)) {
        Some(Some(JournalState::Ok)) => "ok",
        Some(Some(JournalState::NoSpace)) => "disk full: samples wait in memory",
        Some(_) => "failing (see the learner's log)",
        None => "-",
    };
    let stage = a.map(|a| stage_text(&a, false));
    if json {
        let out = serde_json::json!({
            "alive": proc_.map(|p| p.alive),
            "pid": proc_.map(|p| p.pid),
            "restarts": proc_.map(|p| p.restarts),
            "increment": l.map(|l| l.increment),
            "stage": stage,
            "collected": l.map(|l| l.collected),
            "journaled": l.map(|l| l.journaled),
            "backlog": l.map(|l| l.backlog),
            "journal": journal,
            "last_fit_ms": l.map(|l| l.last_fit_us as f64 / 1e3),
            "dropped_bytes": l.map(|l| l.dropped_bytes),
            "world_model_refused": l.map(|l| l.world_model_refused == 1),
            "world_model": wm_path,
            "models": wm.as_ref().map(|(w, _)| w.models.len()).ok(),
            "samples_per_model": samples,
            "world_model_error": wm.as_ref().err().map(|e| e.to_string()),
        });
        println!("{out}");
        return Ok(());
    }
    match proc_ {
        Some(p) => println!(
            "learner: {}, pid {}, restarts {}",
            if p.alive { "alive" } else { "not running" },
            p.pid,
            p.restarts
        ),
        None => println!("learner: not started"),
    }
    let Some(l) = l else {
        println!("no status from the learner yet");
        return Ok(());
    };
    println!(
        "increment {} (stage {}): {} samples collected; journal: {} records, backlog {}, {journal}",
        l.increment,
        stage.unwrap_or_else(|| "-".into()),
        l.collected,
        l.journaled,
        l.backlog
    );
    if l.last_fit_us > 0 {
        println!("last fit: {:.1} ms", l.last_fit_us as f64 / 1e3);
    }
    match &wm {
        Ok((w, _)) => {
            println!(
                "world model {}: {} model(s)",
                wm_path.display(),
                w.models.len()
            );
            for (i, n) in samples.iter().enumerate() {
                println!("  model {}: fitted on {n} babbling periods", i + 1);
            }
        }
        Err(_) if !wm_path.exists() => println!("world model: none yet (no increment fitted)"),
        Err(e) => println!("world model: {e}"),
    }
    if l.dropped_bytes > 0 {
        println!(
            "at start: cut {} bytes (a torn or damaged tail) off the journal's end",
            l.dropped_bytes
        );
    }
    if l.world_model_refused == 1 {
        println!(
            "at start: the world-model file was damaged: refused, kept as world_model.json.refused, rebuilt from the journal"
        );
    }
    Ok(())
}
