//! `gaitctl soak`: an hour (or M minutes) of chaos on a realtime simulated stack, then what must
//! hold after it (services::control::soak).

use crate::error::CliError;
use crate::up::UpArgs;
use clap::Args;
use services::control::soak::{self, Played, SoakReport};
use std::path::PathBuf;

/// `gaitctl soak`.
#[derive(Args)]
pub struct SoakArgs {
    /// How long the stack runs, minutes of wall time (the chaos leaves its first and last
    /// 10 s alone).
    #[arg(long, default_value_t = 60.0)]
    pub minutes: f64,
    /// Print the report as JSON (the keys of docs/FORMATS.md, "Soak").
    #[arg(long)]
    pub json: bool,
    /// The stack's flags, as `gaitctl up --sim` takes them (`--seed` also seeds the schedule;
    /// without bootstrap flags, the bootstrap is sized to end at about 40 % of the run).
    #[command(flatten)]
    pub up: UpArgs,
}

/// Runs the soak; exit status 1 when an invariant does not hold.
pub fn run(mut a: SoakArgs) -> Result<(), CliError> {
    if !(a.minutes.is_finite() && a.minutes >= 1.0) {
        return Err(CliError::input(format!(
            "--minutes {}: expected at least 1",
            a.minutes
        )));
    }
    let ticks = (a.minutes * 60.0 * 100.0) as u64;
    prepare(&mut a, ticks)?;
    let cfg = a.up.config()?;
    let (robot, _) = a.up.robot.load()?;
    let events = soak::schedule(cfg.seed, ticks, robot.legs.len(), robot.joint_count());
    let exe = std::env::current_exe()
        .map_err(|e| CliError::other(format!("cannot find the gaitctl binary: {e}")))?;
    eprintln!(
        "soak: {} min, {} events, domain `{}`, state in {}, recording in {}",
        a.minutes,
        events.len(),
        cfg.domain,
        cfg.state_dir.display(),
        cfg.record.as_ref().expect("set above").display()
    );
    let report = soak::run(&cfg, &exe, &events, |tick, played| say(tick, ticks, played))
        .map_err(CliError::other)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("serialises")
        );
    } else {
        print!("{}", text(&report));
    }
    let failures = report.failures();
    if failures.is_empty() {
        return Ok(());
    }
    Err(CliError::other(format!(
        "the soak failed: {}",
        failures.join("; ")
    )))
}

/// The simulator, the run's end, a new state directory and recording, and a bootstrap that
/// leaves time to navigate.
fn prepare(a: &mut SoakArgs, ticks: u64) -> Result<(), CliError> {
    let up = &mut a.up;
    up.sim = true;
    up.until_tick = Some(ticks);
    let state = match &up.state_dir {
        Some(dir) => dir.clone(),
        None => fresh_dir(&format!("/tmp/aicgait-soak-{}", up.domain.domain()?.name()))?,
    };
    if state.join(services::stack::state_dir::JOURNAL).exists() {
        return Err(CliError::input(format!(
            "--state-dir {}: holds a journal of an earlier run; a soak counts its own samples: give a new directory",
            state.display()
        )));
    }
    if up.record.is_none() && up.record_into.is_none() {
        up.record = Some(state.join("recording"));
    }
    up.state_dir = Some(state);
    let b = &mut up.bootstrap;
    if b.increments.is_none() && b.babble_periods.is_none() && b.track_periods.is_none() {
        let preset =
            services::presets::load(up.preset.as_deref().unwrap_or(services::presets::WALKING))
                .map_err(CliError::input)?;
        let periods = (0.4 * ticks as f64 / 2.0 / f64::from(preset.period_ticks())) as u32;
        b.increments = Some(2);
        b.babble_periods = Some((periods * 4 / 5).max(4));
        b.track_periods = Some((periods / 5).max(1));
    }
    Ok(())
}

/// `base` with the time appended: a directory no earlier soak used.
fn fresh_dir(base: &str) -> Result<PathBuf, CliError> {
    let dir = PathBuf::from(format!("{base}-{}", services::stack::bus::unix_ms() / 1000));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CliError::other(format!("cannot create {}: {e}", dir.display())))?;
    Ok(dir)
}

/// Progress on stderr: each event as played, and the tick every few seconds.
fn say(tick: u64, end: u64, played: Option<&Played>) {
    match played {
        Some(p) => match &p.refused {
            None => eprintln!("soak: tick {:>6}: {}", p.played, p.what),
            Some(why) => eprintln!("soak: tick {:>6}: {}: refused: {why}", p.played, p.what),
        },
        None if tick % 6000 < 500 => {
            eprintln!("soak: tick {tick} of {end}");
        }
        None => {}
    }
}

/// The report as a person reads it.
fn text(r: &SoakReport) -> String {
    let refused = r.events.iter().filter(|e| e.refused.is_some()).count();
    let mut out = format!(
        "soak: {} ticks, {} events played ({refused} refused)\n",
        r.ticks,
        r.events.len()
    );
    out += &format!(
        "samples: {} journaled ({} recorded), {} lost, {} duplicated; {} models learned\n",
        r.samples_journaled, r.samples_recorded, r.samples_lost, r.samples_duplicated, r.models
    );
    out += &format!(
        "ticks: {} recorded, {} counted as dropped, {} unaccounted\n",
        r.ticks_recorded, r.ticks_dropped, r.frames_unaccounted
    );
    out += &format!(
        "longest run without a command: {} ticks (the HAL holds after {})\n",
        r.max_ticks_without_command, r.safe_hold_bound
    );
    out += &format!(
        "replay --verify: {}\n",
        if r.replay_verified {
            "passes".to_string()
        } else {
            r.replay_problems.join("; ")
        }
    );
    out += &format!(
        "left after down: {} processes, {} shared-memory files\n",
        r.leaked_processes.len(),
        r.leaked_shm.len()
    );
    for (p, m) in &r.rss {
        out += &format!(
            "memory: {p:<8} {:>7} kB → {:>7} kB ({:+.1} %)\n",
            m.early_kb, m.late_kb, m.growth_pct
        );
    }
    out
}
