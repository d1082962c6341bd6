//! The multi-process stack as a user runs it: `gaitctl up` in a domain of its own per test (so
//! these tests run in parallel), then status, kill, estop and down against it. Everything runs in
//! lockstep and is asserted in ticks, never in wall time.

mod common;
use common::stack::TestStack;
use common::{gaitctl, root};

use experiment::harness::Harness;
use services::process::aic::CommandDigest;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SHORT: [&str; 6] = [
    "--increments",
    "2",
    "--babble-periods",
    "10",
    "--track-periods",
    "5",
];

/// The in-process harness over the same bootstrap: the command stream's digest and the
/// world model's CRC.
fn harness_run(seed: u64, ticks: u64, engine: sim::Engine) -> (CommandDigest, u32) {
    let mut preset = services::presets::load(services::presets::WALKING).unwrap();
    preset.bootstrap.increments = 2;
    preset.bootstrap.babble_periods = 10;
    preset.bootstrap.track_periods = 5;
    let ctl = gait::Controller::new(
        &preset,
        gait::Ablation::default(),
        seed,
        gait::Start::Bootstrap,
    );
    let (digest, c) = harness_on(engine, ctl, 0, seed, ticks, None);
    let wm = gait::world_model::WorldModel::from_models(c.sizes(), c.models(), None);
    let crc = services::files::world_model_checksum(&wm);
    (
        digest,
        u32::from_str_radix(crc.trim_start_matches("crc32:"), 16).unwrap(),
    )
}

/// `ctl` in the in-process harness from tick `first`, heading for (20, 0) as `gaitctl up` does
/// by default: the digest of its commands over `ticks` ticks, and the controller at the end.
fn harness_commands(
    ctl: gait::Controller,
    first: u64,
    seed: u64,
    ticks: u64,
    scenario: Option<&Path>,
) -> (CommandDigest, gait::Controller) {
    harness_on(sim::Engine::Rapier, ctl, first, seed, ticks, scenario)
}

/// [`harness_commands`] on `engine`.
fn harness_on(
    engine: sim::Engine,
    ctl: gait::Controller,
    first: u64,
    seed: u64,
    ticks: u64,
    scenario: Option<&Path>,
) -> (CommandDigest, gait::Controller) {
    let robot = hal::robot::RobotFile::load(&root().join("robots/phantomx.toml")).unwrap();
    let sim = sim::Sim::with_engine(&robot, sim::Terrain::Flat, engine).unwrap();
    let aic =
        services::process::aic::AicTask::new(ctl, gait::reference::Strategy::Turngo, (20.0, 0.0));
    let mut h = Harness::new(&robot, sim, aic, first, seed);
    if let Some(path) = scenario {
        let s = services::scenario::Scenario::load(path, &robot, sim::DT).unwrap();
        h.play(&s).unwrap();
    }
    let mut digest = CommandDigest::default();
    for _ in 0..ticks {
        h.tick().unwrap();
        digest.add(h.last_command());
    }
    (digest, h.aic.controller().clone())
}

#[test]
fn lockstep_stacks_in_parallel_domains_match_the_harness_bit_for_bit() {
    // Two increments of 10 + 5 periods (two model hand-offs) and a little deploy.
    let ticks = 30 * 125 + 250;
    let until = ticks.to_string();
    let mut args = SHORT.to_vec();
    args.extend_from_slice(&["--until-tick", &until]);
    let mut a_args = args.clone();
    a_args.extend_from_slice(&["--seed", "1"]);
    let mut b_args = args.clone();
    b_args.extend_from_slice(&["--seed", "2"]);
    // Side by side on one machine: neither may see the other's frames.
    let mut a = TestStack::start("par-a", &a_args);
    let mut b = TestStack::start("par-b", &b_args);
    let (ra, rb) = (a.wait_finished(), b.wait_finished());
    for (seed, r) in [(1, ra), (2, rb)] {
        assert_matches_harness(&r, seed, ticks, sim::Engine::Rapier);
    }
}

/// A stack's final report against the harness over the same `ticks` on `engine`: the same
/// commands and world model, bit for bit. Returns the harness's digest.
fn assert_matches_harness(
    r: &services::process::aic::FinalReport,
    seed: u64,
    ticks: u64,
    engine: sim::Engine,
) -> CommandDigest {
    let (digest, crc) = harness_run(seed, ticks, engine);
    assert_eq!(r.commands, ticks, "seed {seed}");
    assert_eq!(r.last_tick, Some(ticks - 1));
    assert_eq!(r.models, 2);
    assert_eq!(
        r.command_digest,
        format!("{:016x}", digest.0),
        "{engine}, seed {seed}: command streams differ"
    );
    assert_eq!(
        r.world_model_crc,
        format!("{crc:08x}"),
        "{engine}, seed {seed}: world models differ"
    );
    digest
}

/// The same on MuJoCo: the stack's simulator process and the harness step one engine alike.
#[cfg(feature = "mujoco")]
#[test]
fn a_lockstep_stack_on_mujoco_matches_the_harness_on_mujoco_bit_for_bit() {
    let ticks = 30 * 125 + 250;
    let until = ticks.to_string();
    let mut args = SHORT.to_vec();
    args.extend_from_slice(&["--until-tick", &until, "--seed", "3", "--engine", "mujoco"]);
    let mut stack = TestStack::start("mj-lock", &args);
    let r = stack.wait_finished();
    let digest = assert_matches_harness(&r, 3, ticks, sim::Engine::Mujoco);
    let (rapier, _) = harness_run(3, ticks, sim::Engine::Rapier);
    assert_ne!(digest, rapier, "the stack ran on MuJoCo, not rapier");
}

fn hal_state(s: &serde_json::Value) -> &str {
    s["hal"]["state"].as_str().unwrap_or("")
}

fn process<'a>(s: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap()
}

#[test]
fn sigkill_of_the_aic_holds_within_3_hal_ticks_and_the_gait_resumes_with_the_same_model() {
    let stack = TestStack::start(
        "kill-aic",
        &[
            "--increments",
            "1",
            "--babble-periods",
            "10",
            "--track-periods",
            "100000",
        ],
    );
    let before = stack.wait_for("a model and a running gait", |s| {
        s["models"] == 1 && hal_state(s) == "Running"
    });
    let crc = before["world_model_crc"].clone();
    let o = stack.cmd(&["kill", "aic"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let held = stack.wait_for("the safe hold", |s| s["hal"]["hold_tick"].is_u64());
    let last = held["hal"]["hold_last_command_tick"].as_u64().unwrap();
    let hold = held["hal"]["hold_tick"].as_u64().unwrap();
    assert_eq!(hold - last, 3, "held at the 3rd HAL tick without a command");
    let after = stack.wait_for("the restarted aic driving again", |s| {
        process(s, "aic")["restarts"] == 1
            && hal_state(s) == "Running"
            && s["hal"]["last_command_tick"].as_u64().unwrap() > hold
    });
    assert_eq!(after["models"], 1);
    assert_eq!(
        after["world_model_crc"], crc,
        "the same world model after the restart"
    );
}

#[test]
fn estop_holds_across_restarts_and_resume_goes_through_the_soft_start() {
    let stack = TestStack::start("estop", &["--babble-periods", "100000"]);
    stack.wait_for("a running HAL", |s| hal_state(s) == "Running");
    let o = stack.cmd(&["estop"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(hal_state(&stack.status()), "EStop");
    for p in ["hal", "aic", "sim", "clock", "pose", "learner"] {
        let before = stack.status();
        let pid = process(&before, p)["pid"].clone();
        let tick = before["tick"].as_u64().unwrap_or(0);
        assert!(stack.cmd(&["kill", p]).status.success());
        // Restarted, and the stack ticks on (held) after it.
        let s = stack.wait_for(&format!("{p} restarted"), |s| {
            let q = process(s, p);
            q["pid"] != pid
                && q["alive"] == true
                && s["hal"]["state"].is_string()
                && process(s, "hal")["alive"] == true
                && s["tick"].as_u64().is_some_and(|t| t > tick + 100)
        });
        assert_eq!(hal_state(&s), "EStop", "e-stop survives the restart of {p}");
    }
    let o = stack.cmd(&["resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = stack.wait_for("soft start or running", |s| {
        matches!(hal_state(s), "SoftStart" | "Running")
    });
    assert_ne!(hal_state(&s), "EStop");
    stack.wait_for("running after the soft start", |s| {
        hal_state(s) == "Running"
    });
}

#[test]
fn down_leaves_no_shared_memory_of_its_domain() {
    let mut stack = TestStack::start("down", &["--babble-periods", "100000"]);
    stack.wait_for("a running HAL", |s| hal_state(s) == "Running");
    let d = services::stack::domain::Domain::new(&stack.domain).unwrap();
    assert!(
        !d.leftovers().is_empty(),
        "a running stack has shared memory"
    );
    let o = stack.cmd(&["down"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stack.up.wait().unwrap().success());
    stack.assert_no_leftovers();
    // And nothing answers any more.
    assert!(!stack.cmd(&["status"]).status.success());
}

#[test]
fn a_crashing_process_is_restarted_every_time_and_a_stalled_peer_is_named() {
    let stack = TestStack::start("restarts", &["--babble-periods", "100000"]);
    stack.wait_for("a running HAL", |s| hal_state(s) == "Running");
    // 12 crashes within well under a minute: the supervisor must not give up.
    // How long each restart took, from the supervisor's own record (supervisor.json).
    let learner = || -> (u64, u64) {
        let text = std::fs::read(stack.dir.join("supervisor.json")).unwrap_or_default();
        let v: serde_json::Value = serde_json::from_slice(&text).unwrap_or_default();
        v["processes"]
            .as_array()
            .and_then(|ps| ps.iter().find(|p| p["name"] == "learner"))
            .map_or((0, 0), |p| {
                (p["pid"].as_u64().unwrap(), p["restarts"].as_u64().unwrap())
            })
    };
    let mut took = Vec::new();
    for i in 1..=12u64 {
        let (pid, _) = learner();
        let t0 = Instant::now();
        assert!(stack.cmd(&["kill", "learner"]).status.success());
        while !(learner().1 == i && learner().0 != pid) {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "restart {i} never came"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        took.push(t0.elapsed());
    }
    took.sort();
    // Statistically, not per sample: the median restart, kill command included.
    assert!(
        took[6] < Duration::from_secs(1),
        "median restart {:?}",
        took[6]
    );
    let s = stack.wait_for("the learner alive", |s| {
        process(s, "learner")["alive"] == true
    });
    assert_eq!(process(&s, "learner")["restarts"], 12);
    // `gaitctl learner status`: every sample collected is journaled, none lost to the kills.
    let t0 = Instant::now();
    let l = loop {
        let o = stack.cmd(&["learner", "status", "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
        if v["collected"].as_u64().is_some_and(|c| c > 0) {
            break v;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "learner status: {v}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(l["restarts"], 12);
    assert_eq!(l["journal"], "ok");
    assert_eq!(l["stage"], "babble 1");
    assert_eq!(l["journaled"], l["collected"], "{l}");
    let text = std::fs::read_to_string(stack.dir.join("journal.jsonl")).unwrap();
    // (The stack runs on: the file may have grown since.)
    assert!(text.lines().count() as u64 >= l["journaled"].as_u64().unwrap());
    // A stalled simulator: the HAL says it waits for it.
    let sim_pid = process(&stack.status(), "sim")["pid"].as_u64().unwrap() as i32;
    // SAFETY: stopping and continuing a process of our own test stack.
    unsafe { libc::kill(sim_pid, libc::SIGSTOP) };
    // Whoever was talking to it when it stopped (the HAL or the pose reader) names it.
    let names_sim = |s: &serde_json::Value| {
        s["processes"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["waiting_for"] == "sim")
    };
    let s = stack.wait_for("a process to name the simulator", names_sim);
    unsafe { libc::kill(sim_pid, libc::SIGCONT) };
    assert_eq!(process(&s, "sim")["restarts"], 0);
    stack.wait_for("nobody waiting for the simulator", |s| !names_sim(s));
}

/// 3 increments of 40 babbling + 5 tracking periods, then a little deploy.
const THREE: [&str; 6] = [
    "--increments",
    "3",
    "--babble-periods",
    "40",
    "--track-periods",
    "5",
];

fn file(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn killing_the_learner_10_times_changes_nothing_in_the_world_model_or_the_checkpoint() {
    let ticks = (3 * 45 * 125 + 250).to_string();
    let mut args = THREE.to_vec();
    args.extend_from_slice(&["--until-tick", &ticks]);
    let mut reference = TestStack::start("learner-ref", &args);
    let mut killed = TestStack::start("learner-kill", &args);
    // Kill at pseudo-random moments (a fixed LCG: the same schedule every run) until 10 kills,
    // wherever they land: babbling, a fit (the aic then waits for the model), in between.
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut kills = 0;
    let mut during_wait = 0;
    let aic_state = {
        let d = services::stack::domain::Domain::new(&killed.domain).unwrap();
        move || -> bool {
            let Ok(bus) = services::stack::bus::Bus::open_named(&d, "test") else {
                return false;
            };
            let Ok(inbox) = bus.inbox::<ipc_schema::supervision::AicStatus>() else {
                return false;
            };
            std::thread::sleep(Duration::from_millis(30));
            inbox
                .latest()
                .ok()
                .flatten()
                .is_some_and(|s| s.awaiting_model == 1)
        }
    };
    let t0 = Instant::now();
    while kills < 10 && t0.elapsed() < Duration::from_secs(60) {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        std::thread::sleep(Duration::from_millis(50 + (x >> 33) % 400));
        if killed.cmd(&["kill", "learner"]).status.success() {
            kills += 1;
            during_wait += usize::from(aic_state());
        }
    }
    assert_eq!(
        kills,
        10,
        "the run ended before 10 kills: {}",
        killed.logs()
    );
    let (dr, dk) = (reference.dir.clone(), killed.dir.clone());
    let (r, k) = (reference.wait_finished(), killed.wait_finished());
    assert_eq!(r, k);
    assert_eq!(k.models, 3);
    assert_eq!(file(&dr, "world_model.json"), file(&dk, "world_model.json"));
    assert_eq!(file(&dr, "checkpoint.json"), file(&dk, "checkpoint.json"));
    eprintln!("{kills} kills, {during_wait} while the aic waited for a model");
}

#[test]
fn a_torn_journal_and_a_damaged_world_model_are_reported_and_nothing_else_is_lost() {
    // Stop in the middle of the second increment's babbling.
    let until = (45 * 125 + 20 * 125).to_string();
    let mut args = THREE.to_vec();
    args.extend_from_slice(&["--until-tick", &until]);
    let mut first = TestStack::start("damage", &args);
    let dir = first.dir.clone();
    first.wait_finished();
    let journal = file(&dir, "journal.jsonl");
    let good_wm = file(&dir, "world_model.json");
    let lines: Vec<&[u8]> = journal.split_inclusive(|&b| b == b'\n').collect();
    assert!(
        lines.len() > 41,
        "increment 1 and some of increment 2 journaled"
    );
    // A torn write: the last record half written. And one flipped digit in the world model.
    let torn = journal.len() - lines.last().unwrap().len() / 2;
    std::fs::write(dir.join("journal.jsonl"), &journal[..torn]).unwrap();
    let mut wm = good_wm.clone();
    let weights = wm.windows(9).position(|w| w == b"\"weights\"").unwrap();
    let at = (weights..wm.len())
        .find(|&i| (b'1'..=b'9').contains(&wm[i]))
        .unwrap();
    wm[at] = if wm[at] == b'9' { b'8' } else { wm[at] + 1 };
    std::fs::write(dir.join("world_model.json"), &wm).unwrap();
    // The same state directory, up again.
    // A few periods more, not enough to end the second babbling stage.
    let until = (45 * 125 + 24 * 125).to_string();
    let mut args = THREE.to_vec();
    args.extend_from_slice(&["--until-tick", &until]);
    let mut again = TestStack::start_in("damage2", &dir, &args);
    again.wait_finished();
    // Everything before the torn record is still there, byte for byte.
    let kept = file(&dir, "journal.jsonl");
    let whole = journal.len() - lines.last().unwrap().len();
    assert_eq!(&kept[..whole], &journal[..whole]);
    // The damaged file is kept aside; the rebuilt world model is the original, byte for byte.
    assert_eq!(file(&dir, "world_model.json.refused"), wm);
    assert_eq!(file(&dir, "world_model.json"), good_wm);
    let log = std::fs::read_to_string(dir.join("logs/learner.log")).unwrap();
    assert!(log.contains("incomplete (torn write)"), "{log}");
    assert!(log.contains("refused"), "{log}");
}

/// Unmounts the test's tmpfs however the test ends.
struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

fn learner_status(stack: &TestStack) -> serde_json::Value {
    let o = stack.cmd(&["learner", "status", "--json"]);
    serde_json::from_slice(&o.stdout).unwrap_or_default()
}

#[test]
fn a_full_journal_disk_is_reported_the_gait_goes_on_and_journaling_resumes() {
    // The journal on a 64 kB tmpfs: full after about a dozen samples.
    let mnt = std::env::temp_dir().join(format!("aicgait-tmpfs-{}", std::process::id()));
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!(
            "SKIPPED: mounting a tmpfs needs root (the journal's own test covers a full disk)"
        );
        return;
    }
    let _mount = Mount(mnt.clone());
    let stack = TestStack::start(
        "diskfull",
        &[
            "--babble-periods",
            "100000",
            "--journal-dir",
            mnt.to_str().unwrap(),
        ],
    );
    let t0 = Instant::now();
    let full = loop {
        let l = learner_status(&stack);
        if l["journal"]
            .as_str()
            .is_some_and(|j| j.starts_with("disk full"))
        {
            break l;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "never full: {l}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(full["backlog"].as_u64().unwrap() > 0, "{full}");
    // The gait goes on: ticks advance, the HAL is driven.
    let s1 = stack.status();
    let s2 = stack.wait_for("more ticks", |s| {
        s["tick"].as_u64().unwrap() > s1["tick"].as_u64().unwrap() + 500
    });
    assert_eq!(hal_state(&s2), "Running");
    // Space returns.
    let grown = Command::new("mount")
        .args(["-o", "remount,size=16m"])
        .arg(&mnt)
        .status()
        .unwrap();
    assert!(grown.success());
    let t0 = Instant::now();
    let ok = loop {
        let l = learner_status(&stack);
        if l["journal"] == "ok" && l["backlog"] == 0 {
            break l;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "never resumed: {l}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(ok["journaled"].as_u64().unwrap() > full["journaled"].as_u64().unwrap());
    // Nothing journaled was damaged, nothing is missing: records 0, 1, 2, … in order.
    drop(stack);
    let (_, recovered) = services::journal::Journal::open(&mnt.join("journal.jsonl")).unwrap();
    assert_eq!(recovered.dropped_bytes, 0);
    for (i, r) in recovered.records.iter().enumerate() {
        assert_eq!((r.increment, r.index), (1, i as u32));
    }
    assert!(recovered.records.len() as u64 >= ok["journaled"].as_u64().unwrap());
}

fn pids(s: &serde_json::Value) -> Vec<(String, u64)> {
    s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["pid"].as_u64().unwrap(),
            )
        })
        .collect()
}

fn alive(pid: u64) -> bool {
    services::control::supervisor::is_alive(pid as u32)
}

#[test]
fn a_sigkilled_supervisor_leaves_no_stack_running_and_down_stops_what_it_cannot_reach() {
    let mut stack = TestStack::start("orphan", &["--babble-periods", "100000"]);
    let s = stack.wait_for("a running HAL", |s| hal_state(s) == "Running");
    let procs = pids(&s);
    stack.up.kill().unwrap(); // SIGKILL of `gaitctl up`
    stack.up.wait().unwrap();
    // Every process notices its supervisor's death and stops (the HAL first walking to the
    // standing pose, as far as the servos answer).
    let t0 = Instant::now();
    while procs.iter().any(|(_, pid)| alive(*pid)) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "orphans still run: {procs:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let hal = std::fs::read_to_string(stack.dir.join("logs/hal.log")).unwrap();
    assert!(hal.contains("is gone: stopping"), "{hal}");
    // A process of the domain that runs without a supervisor (started by hand, say) is found
    // from its own record, not the supervisor's.
    let log = std::fs::File::create(stack.dir.join("logs/stray.log")).unwrap();
    let mut stray = Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
        .args(["process", "learner", "--state-dir"])
        .arg(&stack.dir)
        .stderr(log)
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let text = loop {
        let status = stack.cmd(&["status"]);
        assert!(!status.status.success());
        let text = String::from_utf8_lossy(&status.stderr).to_string();
        if text.contains("supervisor") || t0.elapsed() > Duration::from_secs(20) {
            break text;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(
        text.contains(&format!("learner (pid {})", stray.id())),
        "{text}"
    );
    let up = stack.cmd(&["up", "--sim", "--clock", "lockstep"]);
    assert_eq!(
        up.status.code(),
        Some(1),
        "up beside a live process must refuse"
    );
    assert!(String::from_utf8_lossy(&up.stderr).contains("live processes"));
    // `down` stops it before it removes anything.
    let down = stack.cmd(&["down"]);
    assert!(
        down.status.success(),
        "{}",
        String::from_utf8_lossy(&down.stderr)
    );
    assert!(
        stray.wait().unwrap().success(),
        "stopped by SIGTERM, cleanly"
    );
    stack.assert_no_leftovers();
    let d = services::stack::domain::Domain::new(&stack.domain).unwrap();
    let registration = services::control::supervisor::registration_path(&d);
    assert!(
        !registration.exists(),
        "the dead supervisor's registration is removed"
    );
}

#[test]
fn a_stack_deployed_from_the_learned_fixture_matches_the_harness_bit_for_bit() {
    let cp_path = root().join("tests/fixtures/short-walk/checkpoint.json");
    let (cp, models) = services::files::read_checkpoint(&cp_path).unwrap();
    let first = cp.state.last_tick.map_or(0, |k| k + 1);
    let ticks = 600;
    let until = (first + ticks).to_string();
    let mut stack = TestStack::start(
        "deploy",
        &[
            "--checkpoint",
            cp_path.to_str().unwrap(),
            "--until-tick",
            &until,
        ],
    );
    let r = stack.wait_finished();
    // The harness, deployed from the same checkpoint toward the same goal.
    let preset = services::presets::load(&cp.preset).unwrap();
    let ctl = gait::Controller::restore(&preset, cp.ablation, cp.seed, models, cp.state).unwrap();
    let (digest, _) = harness_commands(ctl, first, 1, ticks, None);
    assert_eq!((r.commands, r.models), (ticks, 2));
    assert_eq!(r.last_tick, Some(first + ticks - 1));
    assert_eq!(
        r.command_digest,
        format!("{:016x}", digest.0),
        "command streams differ"
    );
}

/// A stack's final report against the harness's run: the same command stream and world model,
/// bit for bit. Returns the harness's world model.
fn assert_same_run(
    r: &services::process::aic::FinalReport,
    digest: &CommandDigest,
    c: &gait::Controller,
) -> gait::world_model::WorldModel {
    assert_eq!(
        r.command_digest,
        format!("{:016x}", digest.0),
        "command streams differ"
    );
    let wm = gait::world_model::WorldModel::from_models(c.sizes(), c.models(), None);
    let crc = services::files::world_model_checksum(&wm);
    assert_eq!(
        format!("crc32:{}", r.world_model_crc),
        crc,
        "world models differ"
    );
    wm
}

/// `up --checkpoint F --more-increments 1` against `experiment walk --resume`'s controller in
/// the harness: one more increment babbled around the checkpoint's gait, fitted by a learner
/// seeded from its world model, the same commands and models bit for bit.
#[test]
fn a_stack_learning_on_from_a_checkpoint_matches_the_harness_bit_for_bit() {
    let cp_path = root().join("tests/fixtures/short-walk/checkpoint.json");
    let (cp, _) = services::files::read_checkpoint(&cp_path).unwrap();
    let first = cp.state.last_tick.map_or(0, |k| k + 1);
    // Babbling from the next period boundary, 10 periods, then 5 of tracking and a little deploy.
    let ticks = 16 * 125 + 250;
    let until = (first + ticks).to_string();
    let mut stack = TestStack::start(
        "learn-on",
        &[
            "--checkpoint",
            cp_path.to_str().unwrap(),
            "--more-increments",
            "1",
            "--babble-periods",
            "10",
            "--track-periods",
            "5",
            "--until-tick",
            &until,
        ],
    );
    let r = stack.wait_finished();
    let schedule = services::presets::Schedule {
        babble_periods: Some(10),
        track_periods: Some(5),
        ..Default::default()
    };
    let preset = schedule
        .apply(services::presets::load(&cp.preset).unwrap())
        .unwrap();
    let robot_text = std::fs::read_to_string(root().join("robots/phantomx.toml")).unwrap();
    let (resume, preset) =
        services::resume::Resume::open(&cp_path, preset, "phantomx", &robot_text, 1).unwrap();
    let (ctl, at) = resume.controller(&preset).unwrap();
    assert_eq!(at, first);
    let (digest, c) = harness_commands(ctl, first, 1, ticks, None);
    assert_eq!(c.models().len(), 3, "the new model joined in the harness");
    assert_eq!((r.commands, r.models), (ticks, 3));
    let wm = assert_same_run(&r, &digest, &c);
    // The learner's file continues the checkpoint's: its two models, then the new one.
    let (learned, _) =
        services::files::read_world_model(&stack.dir.join("world_model.json")).unwrap();
    assert_eq!(learned.models[..2], cp.world_model.models[..]);
    assert_eq!(learned.models, wm.models);
    let p = learned.provenance.unwrap();
    assert_eq!(p.samples_per_model, [60, 60, 10]);
}

/// `up --lifelong` with a short `[lifelong]` and examples/scenarios/lifelong-paralysis.toml
/// against the harness: the aic notices the held leg by itself, the learner process fits the
/// on-site increment from a moving robot's samples, and the commands and the world model are
/// the same bit for bit.
#[test]
fn lifelong_learning_in_a_lockstep_stack_matches_the_harness_bit_for_bit() {
    let cp_path = root().join("tests/fixtures/short-walk/checkpoint.json");
    let scenario = root().join("examples/scenarios/lifelong-paralysis.toml");
    let (cp, models) = services::files::read_checkpoint(&cp_path).unwrap();
    let dir = common::TempDir::new("aicgait-lifelong-preset");
    let shipped = root().join(format!("config/{}.toml", cp.preset));
    let text = std::fs::read_to_string(shipped).unwrap()
        + "\n[lifelong]\nsettle_periods = 1\ncalibrate_periods = 4\nwindow_periods = 4\n\
           sustain_periods = 2\nbabble_periods = 12\n";
    let preset_path = dir.join("preset.toml");
    std::fs::write(&preset_path, text).unwrap();
    let first = cp.state.last_tick.map_or(0, |k| k + 1);
    // The paralysis at 10 s is noticed by 25 s; 12 periods of babbling; the model joins by 40 s.
    let ticks = 4200;
    let until = (first + ticks).to_string();
    let mut stack = TestStack::start(
        "lifelong",
        &[
            "--checkpoint",
            cp_path.to_str().unwrap(),
            "--preset",
            preset_path.to_str().unwrap(),
            "--lifelong",
            "--scenario",
            scenario.to_str().unwrap(),
            "--until-tick",
            &until,
        ],
    );
    let r = stack.wait_finished();
    let schedule = services::presets::Schedule {
        lifelong: true,
        ..Default::default()
    };
    let preset = schedule
        .apply(services::presets::load(preset_path.to_str().unwrap()).unwrap())
        .unwrap();
    let ctl = gait::Controller::restore(&preset, cp.ablation, cp.seed, models, cp.state).unwrap();
    let (digest, c) = harness_commands(ctl, first, 1, ticks, Some(&scenario));
    assert_eq!(
        c.models().len(),
        3,
        "the on-site model joined in the harness"
    );
    assert_eq!((r.commands, r.models), (ticks, 3));
    assert_same_run(&r, &digest, &c);
    let log = std::fs::read_to_string(stack.dir.join("logs/aic.log")).unwrap_or_default();
    assert!(log.contains("the world changed"), "{log}");
}

/// examples/scenarios/drill.toml (a paralysis, a pose-noise window, a turn by hand and a new
/// goal) played by the harness and by a lockstep stack: the same command stream, bit for bit.
#[test]
fn a_scenario_plays_the_same_in_the_harness_and_the_lockstep_stack() {
    let cp_path = root().join("tests/fixtures/short-walk/checkpoint.json");
    let scenario = root().join("examples/scenarios/drill.toml");
    let (cp, models) = services::files::read_checkpoint(&cp_path).unwrap();
    let first = cp.state.last_tick.map_or(0, |k| k + 1);
    let ticks = 1000;
    let until = (first + ticks).to_string();
    let mut stack = TestStack::start(
        "scenario",
        &[
            "--checkpoint",
            cp_path.to_str().unwrap(),
            "--scenario",
            scenario.to_str().unwrap(),
            "--until-tick",
            &until,
        ],
    );
    let r = stack.wait_finished();
    let preset = services::presets::load(&cp.preset).unwrap();
    let ctl = gait::Controller::restore(
        &preset,
        cp.ablation,
        cp.seed,
        models.clone(),
        cp.state.clone(),
    )
    .unwrap();
    let (digest, _) = harness_commands(ctl, first, 1, ticks, Some(&scenario));
    assert_eq!(r.commands, ticks);
    assert_eq!(
        r.command_digest,
        format!("{:016x}", digest.0),
        "command streams differ"
    );
    // And the scenario changed the run: without it the stream is another.
    let ctl = gait::Controller::restore(&preset, cp.ablation, cp.seed, models, cp.state).unwrap();
    let (plain, _) = harness_commands(ctl, first, 1, ticks, None);
    assert_ne!(plain.0, digest.0);
    let faults: Vec<services::faults::Stored> =
        serde_json::from_slice(&std::fs::read(stack.dir.join("faults.json")).unwrap()).unwrap();
    assert_eq!(
        faults.len(),
        3,
        "the scenario's faults, kept in the state directory"
    );
    assert!(faults.iter().all(|f| f.source == "scenario"));
}

#[test]
fn drive_refuses_a_non_finite_reference_and_clamps_one_beyond_the_bounds() {
    let nan = gaitctl(&["drive", "--head", "NaN", "--domain", "t-no-such-stack"]);
    assert_eq!(nan.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&nan.stderr).contains("--head NaN: expected a finite number"));
    let stack = TestStack::start(
        "drive",
        &["--strategy", "manual", "--babble-periods", "100000"],
    );
    stack.wait_for("a running HAL", |s| hal_state(s) == "Running");
    let o = stack.cmd(&["drive", "--head", "1e308", "--yaw", "-0.05"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--head 1e308 clamped to 0.03"), "{err}");
    let op: serde_json::Value =
        serde_json::from_slice(&std::fs::read(stack.dir.join("operator.json")).unwrap()).unwrap();
    assert_eq!(
        (op["drive"]["head"].as_f64(), op["drive"]["yaw"].as_f64()),
        (Some(0.03), Some(-0.05))
    );
}
