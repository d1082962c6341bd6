//! `gaitctl status` and `gaitctl learner status`: what a running stack says about itself.

use crate::args::DomainArg;
use crate::error::CliError;
use clap::{Args, Subcommand};
use std::time::Duration;

/// `--domain` and `--json`.
#[derive(Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub domain: DomainArg,
    /// One JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `gaitctl learner …`.
#[derive(Subcommand)]
pub enum LearnerCommand {
    /// Increment, stage, samples collected and journaled, last fit time, the world model's models.
    Status(StatusArgs),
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

/// `gaitctl status`.
pub fn status(a: StatusArgs) -> Result<(), CliError> {
    let s = a.domain.stack()?;
    let st = s.status(Duration::from_millis(1500))?;
    let json = a.json;
    let hal = st.hal_state().map(|h| format!("{h:?}"));
    let a = st.aic;
    let stage = a.map(|a| stage_text(&a, true));
    let faults = s.fault_table()?;
    let cfg = services::stack::config::StackConfig::load(s.state_dir())?;
    let (robot, _) = hal::robot::RobotFile::open(&cfg.robot)?;
    let now = s.current_tick()?.or(st.clock_tick());
    let sup = s.supervisor_state();
    let camera_rejected = st
        .processes
        .iter()
        .find(|p| p.name == "pose")
        .and_then(|p| p.heartbeat)
        .map(|h| h.rejected);
    let prediction: Vec<(String, f64)> = a.map_or(Vec::new(), |a| {
        let m = (a.m as usize).min(a.prediction_error.len());
        (0..m)
            .map(|i| (gait::sensors::sensor_name(i), a.prediction_error[i]))
            .collect()
    });
    // The recorder's own account, as of its last chunk (it writes it each second).
    let recorder: Option<services::process::recorder::RecorderStatus> =
        std::fs::read(s.state_dir().join(services::process::recorder::STATUS_FILE))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok());
    // A robot's servos, as the HAL last wrote them.
    let servos: Option<services::process::hal::ServoStatus> = std::fs::read(
        s.state_dir()
            .join(services::process::hal::SERVO_STATUS_FILE),
    )
    .ok()
    .and_then(|b| serde_json::from_slice(&b).ok());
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
            "faults": faults.entries().iter().map(|e| crate::fault::entry_json(e, now, &robot)).collect::<Vec<_>>(),
            "frozen": sup.frozen,
            "thawed": sup.thawed,
            "streams": {
                "camera": { "rejected": camera_rejected },
                "feedback": { "rejected": a.map(|a| a.rejected_feedback), "stale": a.map(|a| a.stale_feedback) },
                "odometry": { "rejected": a.map(|a| a.rejected_odometry), "stale": a.map(|a| a.stale_odometry) },
            },
            "leaning_on_prediction": a.map(|a| serde_json::json!({
                "pose": a.leaning & 1 != 0,
                "efforts": a.leaning & 2 != 0,
            })),
            "estimate_resets": a.map(|a| a.resets),
            "prediction_error": prediction.iter().map(|(n, e)| serde_json::json!({"modality": n, "rms": e})).collect::<Vec<_>>(),
            "recorder": recorder,
            "servos": servos,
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
    if let Some(a) = a {
        let leaning = match a.leaning {
            0 => String::new(),
            1 => "  (odometry missing: leaning on the prediction)".into(),
            2 => "  (feedback stale: leaning on the prediction)".into(),
            _ => "  (odometry and feedback missing: leaning on the prediction)".into(),
        };
        println!(
            "streams: camera rejected {}; feedback rejected {}, stale {}; odometry rejected {}, stale {}; estimate resets {}{leaning}",
            camera_rejected.map_or("-".into(), |r| r.to_string()),
            a.rejected_feedback,
            a.stale_feedback,
            a.rejected_odometry,
            a.stale_odometry,
            a.resets,
        );
        let shown: Vec<String> = prediction
            .iter()
            .take(gait::sensors::POSE_MODALITIES)
            .map(|(n, e)| format!("{n} {e:.3}"))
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
    if let Some(r) = &recorder {
        println!("{}", recorder_line(r));
    }
    if let Some(sv) = &servos {
        println!("{}", servo_line(sv));
    }
    if !faults.entries().is_empty() || !sup.frozen.is_empty() {
        println!("faults:");
        for e in faults.entries() {
            println!("{}", crate::fault::entry_line(e, now, &robot));
        }
        for f in &sup.frozen {
            println!(
                "      freeze {} (pid {}) by the supervisor",
                f.process, f.pid
            );
        }
    }
    Ok(())
}

/// "servos: oldest reading 4 ticks; 1203 reads, 0 unanswered, 0 corrupted; L1 femur: …".
fn servo_line(s: &services::process::hal::ServoStatus) -> String {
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
fn recorder_line(r: &services::process::recorder::RecorderStatus) -> String {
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
    let s = args.domain.stack()?;
    let json = args.json;
    let (l, a) = s.learner_status(Duration::from_millis(1500))?;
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
