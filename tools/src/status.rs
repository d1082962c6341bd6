//! `gaitctl status` and `gaitctl learner status`: what a running stack says about itself.

use crate::args::{DomainArg, JsonArg};
use crate::error::CliError;
use clap::{Args, Subcommand};
use services::control::snapshot::{ProcessView, Snapshot};
use std::time::Duration;

/// `--domain` and `--json`.
#[derive(Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub domain: DomainArg,
    #[command(flatten)]
    pub json: JsonArg,
}

/// `gaitctl learner …`.
#[derive(Subcommand)]
pub enum LearnerCommand {
    /// Increment, stage, samples collected and journaled, last fit time, the world model's models.
    Status(StatusArgs),
}

/// `gaitctl status`.
pub fn status(a: StatusArgs) -> Result<(), CliError> {
    let stack = a.domain.stack()?;
    let snap = stack.snapshot(Duration::from_millis(1500))?;
    if crate::output::json(a.json, &snap) {
        return Ok(());
    }
    let st = &snap;
    println!(
        "domain {}  state {}",
        st.domain,
        stack.state_dir().display()
    );
    let dash = || "-".to_string();
    println!(
        "tick {}  stage {}  models {}  goal {}  hal {}{}",
        st.tick.map_or_else(dash, |t| t.to_string()),
        st.stage.clone().unwrap_or_else(dash),
        st.models.map_or_else(dash, |m| m.to_string()),
        st.goal
            .map_or_else(dash, |g| format!("({:.2}, {:.2})", g[0], g[1])),
        st.hal.state.clone().unwrap_or_else(dash),
        if st.hal.estop_flag {
            " (e-stop set)"
        } else {
            ""
        }
    );
    print_processes(&st.processes);
    if let Some(a) = &st.aic {
        print_streams(st, a);
    }
    if let Some(r) = &st.recorder {
        println!("{}", recorder_line(r));
    }
    if let Some(sv) = &st.servos {
        println!("{}", servo_line(sv));
    }
    if let Some(d) = &st.deadman {
        println!(
            "dead-man: {} heartbeats taken; refused {} malformed, {} replayed",
            d.heartbeats, d.malformed, d.replayed
        );
    }
    if !st.faults.is_empty() || !st.frozen.is_empty() {
        println!("faults:");
        for f in &st.faults {
            println!("{}", crate::fault::view_line(f));
        }
        for f in &st.frozen {
            println!(
                "      freeze {} (pid {}) by the supervisor",
                f.process, f.pid
            );
        }
    }
    Ok(())
}

fn print_processes(processes: &[ProcessView]) {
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
    for p in processes {
        let f = |v: Option<String>| v.unwrap_or_else(|| "-".into());
        println!(
            "{:<8} {:>7} {:>5} {:>8} {:>10} {:>8} {:>8} {:>9} {:>9} {:>8}  {}",
            p.name,
            p.pid,
            if p.alive { "yes" } else { "no" },
            p.restarts,
            f(p.last_tick.map(|t| t.to_string())),
            f(p.tick_rate_hz.map(|r| format!("{r:.0}"))),
            f(p.deadline_misses.map(|m| m.to_string())),
            f(p.latency_us_p50.map(|l| format!("{l:.1}"))),
            f(p.latency_us_p99.map(|l| format!("{l:.1}"))),
            f(p.rejected.map(|r| r.to_string())),
            p.waiting_for.unwrap_or("")
        );
    }
}

fn print_streams(st: &Snapshot, a: &ipc_schema::supervision::AicStatus) {
    let leaning = match a.leaning {
        0 => String::new(),
        1 => "  (odometry missing: leaning on the prediction)".into(),
        2 => "  (feedback stale: leaning on the prediction)".into(),
        _ => "  (odometry and feedback missing: leaning on the prediction)".into(),
    };
    let why = match &st.streams.camera_refused {
        Some(c) if c.rejected() > 0 => format!(" ({})", c.reasons()),
        _ => String::new(),
    };
    println!(
        "streams: camera rejected {}{why}; feedback rejected {}, stale {}; odometry rejected {}, stale {}; estimate resets {}{leaning}",
        st.streams
            .camera
            .rejected
            .map_or("-".into(), |r| r.to_string()),
        a.rejected_feedback,
        a.stale_feedback,
        a.rejected_odometry,
        a.stale_odometry,
        a.resets,
    );
    let shown: Vec<String> = st
        .prediction_error
        .iter()
        .take(gait::sensors::POSE_MODALITIES)
        .map(|p| format!("{} {:.3}", p.modality, p.rms))
        .collect();
    if a.models == 0 {
        println!("prediction error: none yet (no model has joined)");
    } else if !shown.is_empty() {
        println!(
            "prediction error (RMS y - f(u), newest model): {}",
            shown.join(", ")
        );
    }
}

/// "servos: oldest reading 4 ticks; 1203 reads, 0 unanswered, 0 corrupted; L1 femur: …".
fn servo_line(s: &services::stack::state_dir::ServoStatus) -> String {
    let oldest = s.joints.iter().map(|j| j.age_ticks).max().unwrap_or(0);
    let trouble: Vec<String> = s
        .joints
        .iter()
        .filter_map(|j| j.warning.as_ref().map(|w| format!("{}: {w}", j.joint)))
        .collect();
    let trouble = if trouble.is_empty() {
        "no servo errors".to_string()
    } else {
        trouble.join("; ")
    };
    format!(
        "servos: oldest reading {oldest} ticks; {} reads, {} unanswered, {} corrupted; {trouble}",
        s.reads, s.timeouts, s.corrupted
    )
}

/// "recorder: run-0002.mcap, 41.2 MB, 120331 messages; dropped: none" (or per stream).
fn recorder_line(r: &services::stack::state_dir::RecorderStatus) -> String {
    let messages: u64 = r.written.values().sum();
    let dropped = if r.dropped.values().all(|n| *n == 0) {
        "none".to_string()
    } else {
        r.dropped
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(t, n)| format!("{t} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let live = r
        .live
        .as_ref()
        .map_or(String::new(), |u| format!("; live view on {u}"));
    format!(
        "recorder: {}, {:.1} MB, {messages} messages; frames dropped: {dropped}{live}",
        r.file,
        r.bytes as f64 / 1e6
    )
}

/// `gaitctl learner status`.
pub fn learner_status(args: StatusArgs) -> Result<(), CliError> {
    let l = args
        .domain
        .stack()?
        .learner_snapshot(Duration::from_millis(1500))?;
    if crate::output::json(args.json, &l) {
        return Ok(());
    }
    match (l.alive, l.pid, l.restarts) {
        (Some(alive), Some(pid), Some(restarts)) => println!(
            "learner: {}, pid {pid}, restarts {restarts}",
            if alive { "alive" } else { "not running" },
        ),
        _ => println!("learner: not started"),
    }
    let (Some(increment), Some(collected), Some(journaled), Some(backlog)) =
        (l.increment, l.collected, l.journaled, l.backlog)
    else {
        println!("no status from the learner yet");
        return Ok(());
    };
    println!(
        "increment {increment} (stage {}): {collected} samples collected; journal: {journaled} records, backlog {backlog}, {}",
        l.stage.as_deref().unwrap_or("-"),
        l.journal
    );
    if let Some(ms) = l.last_fit_ms.filter(|ms| *ms > 0.0) {
        println!("last fit: {ms:.1} ms");
    }
    match (&l.models, &l.world_model_error) {
        (Some(models), _) => {
            println!("world model {}: {models} model(s)", l.world_model.display());
            for (i, n) in l.samples_per_model.iter().enumerate() {
                println!("  model {}: fitted on {n} babbling periods", i + 1);
            }
        }
        (None, _) if !l.world_model_exists => {
            println!("world model: none yet (no increment fitted)")
        }
        (None, e) => println!("world model: {}", e.as_deref().unwrap_or("?")),
    }
    if let Some(bytes) = l.dropped_bytes.filter(|b| *b > 0) {
        println!("at start: cut {bytes} bytes (a torn or damaged tail) off the journal's end");
    }
    if l.world_model_refused == Some(true) {
        println!(
            "at start: the world-model file was damaged: refused, kept as world_model.json.refused, rebuilt from the journal"
        );
    }
    Ok(())
}
