//! `gaitctl soak`: an hour (or M minutes) of chaos on a realtime simulated stack, then what must
//! hold after it (services::control::soak).

use crate::error::CliError;
use crate::up::UpArgs;
use clap::Args;
use services::control::soak::{self, Played};

/// `gaitctl soak`.
#[derive(Args)]
pub struct SoakArgs {
    /// How long the stack runs, minutes of wall time (the chaos leaves its first and last
    /// 10 s alone).
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..))]
    pub minutes: u32,
    /// Print the report as JSON (docs/FORMATS.md, "Soak report").
    #[arg(long)]
    pub json: bool,
    /// The stack's flags, as `gaitctl up --sim` takes them (`--seed` also seeds the schedule;
    /// without bootstrap flags, the bootstrap is sized to end at about 40 % of the run).
    #[command(flatten)]
    pub up: UpArgs,
}

/// Runs the soak; exit status 1 when an invariant does not hold.
pub fn run(mut a: SoakArgs) -> Result<(), CliError> {
    let ticks = u64::from(a.minutes) * 60 * 100;
    prepare(&mut a, ticks)?;
    // The supervisor runs in this process, as `up`'s does: a closed terminal must not stop it.
    // SAFETY: setting one signal's disposition before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_IGN) };
    let cfg = a.up.config()?;
    let (robot, _) = a.up.robot.load()?;
    let events = soak::schedule(cfg.seed, ticks, robot.legs.len(), robot.joint_count());
    let exe = std::env::current_exe()
        .map_err(|e| CliError::other(format!("cannot find the gaitctl binary: {e}")))?;
    let (minutes, n, domain) = (a.minutes, events.len(), &cfg.domain);
    let (dir, rec) = (
        cfg.state_dir.display(),
        cfg.record.as_ref().expect("set").display(),
    );
    eprintln!(
        "soak: {minutes} min, {n} events, domain `{domain}`, state in {dir}, recording in {rec}"
    );
    // Progress on stderr: each event as played, and the tick about each minute.
    let say = |tick: u64, played: Option<&Played>| match played {
        Some(p) => eprintln!("soak: {p}"),
        None if tick % 6000 < 500 => eprintln!("soak: tick {tick} of {ticks}"),
        None => {}
    };
    let report = soak::run(&cfg, &exe, &events, say).map_err(CliError::other)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("serialises")
        );
    } else {
        print!("{report}");
    }
    match report.failures() {
        f if f.is_empty() => Ok(()),
        f => Err(CliError::other(format!(
            "the soak failed: {}",
            f.join("; ")
        ))),
    }
}

/// The simulator, the run's end, a new state directory and recording, and a bootstrap that
/// leaves time to navigate.
fn prepare(a: &mut SoakArgs, ticks: u64) -> Result<(), CliError> {
    let up = &mut a.up;
    up.sim = true;
    up.until_tick = Some(ticks);
    let domain = up.domain.domain()?;
    let state = soak::state_dir(up.state_dir.as_deref(), domain.name()).map_err(CliError::input)?;
    if up.record.is_none() && up.record_into.is_none() {
        up.record = Some(state.join("recording"));
    }
    up.state_dir = Some(state);
    let b = &mut up.bootstrap;
    if b.increments.is_none() && b.babble_periods.is_none() && b.track_periods.is_none() {
        let name = up.preset.as_deref().unwrap_or(services::presets::WALKING);
        let preset = services::presets::load(name).map_err(CliError::input)?;
        let s = soak::bootstrap(&preset, ticks);
        (b.increments, b.babble_periods, b.track_periods) =
            (s.increments, s.babble_periods, s.track_periods);
    }
    Ok(())
}
