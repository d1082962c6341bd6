//! Fault drills on a running lockstep stack, from `gaitctl fault`: each fault's effect at the
//! process boundary from its first tick to its last, its end, `fault list`, and its survival
//! across a SIGKILL of the process that applies it. The frames are read off the stack's own
//! streams by a tap; everything is asserted in ticks.

mod common;
use common::stack::TestStack;

use ipc_schema::frames::{MotorCommand, Odometry, ServoFeedback};
use ipc_schema::sim_frames::{JointTargets, TargetsKind};
use services::stack::bus::{Bus, Stream};
use services::stack::domain::Domain;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// Every frame of stream `T` while it runs (its buffer holds 1024 ticks of lockstep).
struct Tap<T> {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Vec<T>>,
}

impl<T: Stream + Send> Tap<T> {
    fn start(domain: &str) -> Tap<T> {
        let stop = Arc::new(AtomicBool::new(false));
        let (flag, domain) = (stop.clone(), domain.to_string());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let d = Domain::new(&domain).unwrap();
            let bus = Bus::open_named(&d, "tap").unwrap();
            let inbox = bus.inbox::<T>().unwrap();
            ready_tx.send(()).unwrap();
            let mut frames = Vec::new();
            loop {
                let last = flag.load(Ordering::SeqCst);
                while let Some(f) = inbox.try_recv().unwrap() {
                    frames.push(f);
                }
                if last {
                    return frames;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        ready_rx.recv().unwrap();
        Tap { stop, thread }
    }

    fn frames(self) -> Vec<T> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().unwrap()
    }
}

/// The clock's newest tick, as it happens (`status` takes a second: thousands of ticks).
struct Clock {
    tick: Arc<std::sync::atomic::AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl Clock {
    fn start(domain: &str) -> Clock {
        let tick = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (t, flag, domain) = (tick.clone(), stop.clone(), domain.to_string());
        std::thread::spawn(move || {
            let d = Domain::new(&domain).unwrap();
            let bus = Bus::open_named(&d, "tap").unwrap();
            let inbox = bus.inbox::<ipc_schema::frames::Tick>().unwrap();
            while !flag.load(Ordering::SeqCst) {
                if let Some(k) = inbox.latest().unwrap() {
                    t.store(k.k, Ordering::SeqCst);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        Clock { tick, stop }
    }

    fn now(&self) -> u64 {
        self.tick.load(Ordering::SeqCst)
    }

    fn wait_past(&self, k: u64) {
        let t0 = std::time::Instant::now();
        while self.now() <= k {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "tick {k} never came ({})",
                self.now()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

impl Drop for Clock {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

/// Babbling for ever: the aic's commands are never the standing pose.
const BABBLE: [&str; 6] = [
    "--increments",
    "1",
    "--babble-periods",
    "100000",
    "--track-periods",
    "1",
];

fn tick(s: &serde_json::Value) -> u64 {
    s["tick"].as_u64().unwrap_or(0)
}

/// `fault …` on the stack: the (id, first tick, end tick) it printed.
fn fault(stack: &TestStack, args: &[&str]) -> (u64, u64, u64) {
    let mut a = vec!["fault"];
    a.extend_from_slice(args);
    let o = stack.cmd(&a);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // "fault 1: paralyse L2 (hold) from tick 8956 to tick 9156"
    let words: Vec<&str> = out.split_whitespace().collect();
    let id = words[1].trim_end_matches(':').parse().unwrap();
    let after = |w: &str| {
        let i = words.iter().position(|x| *x == w).unwrap();
        words[i + 2].parse::<u64>().unwrap()
    };
    (id, after("from"), after("to"))
}

fn listed(stack: &TestStack, id: u64) -> serde_json::Value {
    let o = stack.cmd(&["fault", "list", "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["faults"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["id"] == id)
        .cloned()
        .expect("listed")
}

/// The restarts `status` shows for `name`; 0 when it does not list it (once in CI a status
/// listed no process at all, a moment in a restart; the waits poll on).
fn restarts(s: &serde_json::Value, name: &str) -> u64 {
    s["processes"]
        .as_array()
        .and_then(|ps| ps.iter().find(|p| p["name"] == name))
        .and_then(|p| p["restarts"].as_u64())
        .unwrap_or(0)
}

/// The last frame per tick (a restarted process may repeat one).
fn by_tick<T: Copy>(frames: &[T], tick: impl Fn(&T) -> u64) -> BTreeMap<u64, T> {
    frames.iter().map(|f| (tick(f), *f)).collect()
}

#[test]
fn a_paralysed_leg_is_held_at_the_hal_slew_limited_from_its_first_tick_to_its_last() {
    let stack = TestStack::start("drill-paralyse", &BABBLE);
    stack.wait_for("ticks", |s| tick(s) > 300);
    let targets = Tap::<JointTargets>::start(&stack.domain);
    let commands = Tap::<MotorCommand>::start(&stack.domain);
    let (id, start, end) = fault(
        &stack,
        &[
            "paralyse",
            "--leg",
            "L2",
            "--mode",
            "hold",
            "--for",
            "600 ticks",
        ],
    );
    assert_eq!(end - start, 600);
    let clock = Clock::start(&stack.domain);
    clock.wait_past(start + 200);
    assert!(stack.cmd(&["kill", "hal"]).status.success());
    assert!(clock.now() < end - 100, "killed inside the fault");
    // A status reads the supervisor's file first, then listens for a second.
    stack.wait_for("the fault's end", |s| {
        restarts(s, "hal") == 1 && tick(s) > end + 100
    });
    let (targets, commands) = (targets.frames(), commands.frames());
    let steps = by_tick(
        &targets
            .into_iter()
            .filter(|t| t.kind == TargetsKind::Step as u32)
            .collect::<Vec<_>>(),
        |t| t.tick,
    );
    let commands = by_tick(&commands, |c| c.tick);
    let robot = hal::robot::RobotFile::open("phantomx").unwrap().0;
    let stand = robot.standing_pose();
    let l2 = 3..6;
    let off_stand = |t: &JointTargets| {
        l2.clone()
            .map(|j| (t.targets[j] - stand[j]).abs())
            .fold(0.0, f64::max)
    };
    assert!(
        off_stand(&steps[&(start - 1)]) > 1e-3,
        "babbling before the fault"
    );
    let mut held_from = None;
    for k in start..end {
        let Some(t) = steps.get(&k) else { continue };
        if let Some(prev) = steps.get(&(k - 1)) {
            for j in l2.clone() {
                let step = (t.targets[j] - prev.targets[j]).abs();
                assert!(step <= 0.1 + 1e-12, "tick {k}: joint {j} jumped {step} rad");
            }
            assert!(
                off_stand(t) <= off_stand(prev) + 1e-12,
                "tick {k}: toward the standing pose"
            );
        }
        if off_stand(t) < 1e-12 {
            held_from.get_or_insert(k);
        } else {
            assert!(
                held_from.is_none(),
                "tick {k}: left the standing pose inside the fault"
            );
        }
        let c = commands[&k];
        assert!(
            l2.clone().any(|j| c.v[j].abs() > 1e-4),
            "tick {k}: the aic's command for L2 is its own (babbling), untouched"
        );
    }
    let held_from = held_from.expect("the leg reaches its standing pose");
    assert!(
        held_from - start <= 10,
        "held from tick {held_from}, {} ticks in",
        held_from - start
    );
    assert!(
        steps.range(start..end).count() > 500,
        "the tap saw the fault's ticks"
    );
    assert!(
        off_stand(&steps[&(end + 5)]) > 1e-3,
        "the aic's gait returns after the fault"
    );
    let entry = listed(&stack, id);
    assert_eq!(
        (entry["start_tick"].as_u64(), entry["end_tick"].as_u64()),
        (Some(start), Some(end))
    );
    assert_eq!(entry["active"], false);
    assert_eq!(entry["kind"], "paralyse");
}

#[test]
fn a_pose_dropout_passes_nothing_on_and_the_aic_leans_on_its_prediction() {
    let stack = TestStack::start("drill-dropout", &BABBLE);
    stack.wait_for("ticks", |s| tick(s) > 300);
    let odometry = Tap::<Odometry>::start(&stack.domain);
    // Lockstep runs some 2000 ticks a second: long enough for the kill to land inside.
    let (id, start, end) = fault(&stack, &["pose-dropout", "--for", "30s"]);
    assert_eq!(end - start, 3000);
    let clock = Clock::start(&stack.domain);
    clock.wait_past(start + 100);
    assert!(stack.cmd(&["kill", "pose"]).status.success());
    assert!(clock.now() < end - 100, "killed inside the dropout");
    let s = stack.wait_for("the fault's end", |s| {
        restarts(s, "pose") == 1 && tick(s) > end + 100
    });
    let frames = by_tick(&odometry.frames(), |o| o.tick);
    assert!(frames.contains_key(&(start - 1)) && frames.contains_key(&end));
    assert_eq!(
        frames.range(start..end).count(),
        0,
        "nothing inside the dropout"
    );
    assert!(
        frames.range(end..end + 50).count() >= 49,
        "the stream returns"
    );
    // Odometry is stale after 50 ms (5 ticks): from the 6th tick of the dropout to its end.
    assert_eq!(
        s["streams"]["odometry"]["stale"].as_u64(),
        Some(end - start - 5)
    );
    let camera_rejected = s["streams"]["camera"]["rejected"].as_u64().unwrap();
    assert!(
        camera_rejected > 0,
        "the restarted reader counts what it drops"
    );
    let log = std::fs::read_to_string(stack.dir.join("logs/aic.log")).unwrap();
    assert!(
        log.contains(&format!(
            "tick {}: no fresh odometry: leaning on the prediction",
            start + 5
        )) && log.contains(&format!("tick {end}: fresh readings again")),
        "{log}"
    );
    assert_eq!(listed(&stack, id)["active"], false);
}

#[test]
fn late_feedback_is_stale_for_exactly_the_faults_ticks_and_a_turn_shows_in_the_odometry() {
    let stack = TestStack::start("drill-latency", &BABBLE);
    stack.wait_for("ticks", |s| tick(s) > 300);
    let feedback = Tap::<ServoFeedback>::start(&stack.domain);
    let odometry = Tap::<Odometry>::start(&stack.domain);
    // 50 ms late, beyond the 30 ms feedback may be old.
    let (_, start, end) = fault(
        &stack,
        &["feedback-latency", "--ms", "50", "--for", "200 ticks"],
    );
    stack.wait_for("the fault's end", |s| tick(s) > end + 10);
    let (_, turn_at, _) = fault(&stack, &["turn", "--deg", "45"]);
    let s = stack.wait_for("after the turn", |s| tick(s) > turn_at + 100);
    assert_eq!(
        s["streams"]["feedback"]["stale"].as_u64(),
        Some(end - start)
    );
    assert_eq!(s["streams"]["feedback"]["rejected"].as_u64(), Some(0));
    // Inside the fault every feedback frame is 5 ticks old: the HAL publishes, for tick k, the
    // state of tick k − 5.
    let frames = feedback.frames();
    let ticks: Vec<u64> = frames.iter().map(|f| f.tick).collect();
    let first_late = ticks
        .windows(2)
        .position(|w| w[1] + 4 == w[0])
        .expect("a jump back");
    assert_eq!(
        ticks[first_late + 1],
        start - 5,
        "from the fault's first tick"
    );
    let odo = by_tick(&odometry.frames(), |o| o.tick);
    let heading = |k: u64| odo[&k].heading;
    let turned = gait::reference::wrap_angle(heading(turn_at + 1) - heading(turn_at)).to_degrees();
    assert!(
        (turned - 45.0).abs() < 3.0,
        "turned {turned}° between ticks {turn_at} and {}",
        turn_at + 1
    );
    let before = gait::reference::wrap_angle(heading(turn_at) - heading(turn_at - 1)).to_degrees();
    assert!(before.abs() < 3.0, "not before the turn: {before}°");
}

#[test]
fn a_torque_limit_survives_a_restart_of_the_simulator_and_freeze_is_refused_in_lockstep() {
    let stack = TestStack::start("drill-torque", &BABBLE);
    stack.wait_for("ticks", |s| tick(s) > 300);
    let feedback = Tap::<ServoFeedback>::start(&stack.domain);
    let (_, start, end) = fault(
        &stack,
        &[
            "torque-limit",
            "--joint",
            "L1 femur",
            "--nm",
            "0",
            "--for",
            "3000 ticks",
        ],
    );
    let clock = Clock::start(&stack.domain);
    clock.wait_past(start + 300);
    assert!(stack.cmd(&["kill", "sim"]).status.success());
    assert!(clock.now() < end - 1000, "killed well inside the fault");
    stack.wait_for("the fault's end", |s| {
        restarts(s, "sim") == 1 && tick(s) > end + 1000
    });
    let fb = by_tick(&feedback.frames(), |f| f.tick);
    // The femur's (joint 1) effort, on average over a stretch: a servo with no torque
    // transmits none (the effort is what the joint applied, docs/DESIGN.md §4).
    let effort = |from: u64, to: u64| {
        let e: Vec<f64> = (from..to)
            .filter_map(|k| Some(fb.get(&k)?.effort[1].abs()))
            .collect();
        assert!(e.len() > 100, "ticks {from}..{to}: {} frames", e.len());
        e.iter().sum::<f64>() / e.len() as f64
    };
    // The taps start a second or so before the fault: healthy is measured after it.
    let (limited, healthy) = (
        effort(start + 50, start + 1000),
        effort(end + 50, end + 1000),
    );
    let after_restart = effort(end - 1000, end - 50);
    assert!(
        limited < 0.3 * healthy,
        "limited {limited} N·m vs {healthy} after the fault"
    );
    assert!(
        after_restart < 0.3 * healthy,
        "still limited after the simulator's restart: {after_restart} N·m"
    );
    let o = stack.cmd(&["fault", "freeze", "hal", "--for", "1s"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "refused: a flag the stack cannot carry out"
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot freeze `hal` in lockstep"));
}

#[test]
fn a_scenario_kills_and_estops_at_its_ticks_and_a_cleared_fault_ends_at_the_next_tick() {
    let dir = common::TempDir::new("aicgait-drill-scenario");
    let scenario = dir.join("s.toml");
    std::fs::write(
        &scenario,
        "[[event]]\nat = \"300 ticks\"\nkill = \"learner\"\n\n[[event]]\nat = \"900 ticks\"\nestop = true\n",
    )
    .unwrap();
    let mut args = BABBLE.to_vec();
    args.extend_from_slice(&["--scenario", scenario.to_str().unwrap()]);
    let stack = TestStack::start("drill-scenario", &args);
    let s = stack.wait_for("the scenario's kill and e-stop", |s| {
        restarts(s, "learner") == 1 && s["hal"]["state"] == "EStop"
    });
    assert!(tick(&s) >= 900);
    // An open-ended fault, cleared by its id.
    let o = stack.cmd(&["fault", "pose-bias", "--velocity", "0,0,-0.1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(out.contains("until cleared"), "{out}");
    let id: u64 = out
        .split_whitespace()
        .nth(1)
        .unwrap()
        .trim_end_matches(':')
        .parse()
        .unwrap();
    let start = listed(&stack, id)["start_tick"].as_u64().unwrap();
    assert_eq!(listed(&stack, id)["end_tick"], serde_json::Value::Null);
    let o = stack.cmd(&["fault", "clear", &id.to_string()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let entry = listed(&stack, id);
    let ended = entry["end_tick"].as_u64().expect("an end now");
    assert!(ended > start, "ends at a tick after its start");
    let o = stack.cmd(&["fault", "clear", &id.to_string()]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "no active fault with that id any more"
    );
}

#[test]
fn late_noisy_and_biased_odometry_and_a_push_act_for_their_ticks_and_survive_a_clock_restart() {
    let stack = TestStack::start("drill-pose", &BABBLE);
    stack.wait_for("ticks", |s| tick(s) > 300);
    let odometry = Tap::<Odometry>::start(&stack.domain);
    let clock = Clock::start(&stack.domain);
    // 30 ms late: the frame sent for the sample of tick k is tick k − 3's.
    let (_, start, end) = fault(
        &stack,
        &["pose-latency", "--ms", "30", "--for", "3000 ticks"],
    );
    clock.wait_past(start + 100);
    // The clock keeps the table in the state directory: a restarted clock goes on with it.
    assert!(stack.cmd(&["kill", "clock"]).status.success());
    assert!(clock.now() < end - 1000, "killed inside the fault");
    stack.wait_for("the clock's restart", |s| restarts(s, "clock") == 1);
    let (_, noise_at, noise_end) = fault(
        &stack,
        &["pose-noise", "--velocity", "0.5", "--for", "200 ticks"],
    );
    // Camera −z is body forward: −0.1 m/s on it reads as about +0.1 m/s of heading velocity
    // (exactly, while the robot faces as it did at start).
    clock.wait_past(noise_end + 250);
    let (_, bias_at, bias_end) = fault(
        &stack,
        &["pose-bias", "--velocity", "0,0,-0.1", "--for", "200 ticks"],
    );
    let (_, push_at, _) = fault(&stack, &["push", "--x", "0.2"]);
    stack.wait_for("all of them over", |s| {
        tick(s) > end.max(noise_end).max(bias_end).max(push_at) + 250
    });
    let frames = odometry.frames();
    // In arrival order: the ticks the reader sent, with the jump back at the fault's start.
    let ticks: Vec<u64> = frames.iter().map(|o| o.tick).collect();
    let back = ticks
        .windows(2)
        .position(|w| w[1] + 2 == w[0])
        .expect("a jump back of 3");
    assert_eq!(
        ticks[back + 1],
        start - 3,
        "3 ticks late from the fault's first tick"
    );
    let forward = ticks
        .windows(2)
        .position(|w| w[1] == w[0] + 4)
        .expect("a jump forward");
    assert_eq!(ticks[forward + 1], end, "on time again from its end");
    let by = by_tick(&frames, |o| o.tick);
    // Noise of 0.5 m/s on a robot that babbles at a few cm/s: the heading velocity jumps.
    let spread = |a: u64, b: u64| {
        let v: Vec<f64> = (a..b)
            .filter_map(|k| by.get(&k).map(|o| o.head.abs()))
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert!(spread(noise_at, noise_end) > 5.0 * spread(noise_end + 10, noise_end + 200));
    let mean_head = |a: u64, b: u64| {
        let v: Vec<f64> = (a..b).filter_map(|k| by.get(&k).map(|o| o.head)).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let biased = mean_head(bias_at, bias_end) - mean_head(bias_at - 200, bias_at);
    assert!((biased - 0.1).abs() < 0.03, "bias read as {biased} m/s");
    let moved = by[&(push_at + 1)].x - by[&push_at].x;
    assert!(
        (moved - 0.2).abs() < 0.02,
        "pushed {moved} m at tick {push_at}"
    );
}

/// The operator's dead-man switch (`up --deadman 0.5`): while `gaitctl deadman` beats, the
/// robot walks; when it stops, the HAL holds; `resume` is refused until the heartbeat is back,
/// which alone does not lift the hold; then `resume` goes through the soft start.
#[test]
fn a_silent_operator_heartbeat_holds_the_robot_until_resume() {
    let addr = {
        let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        probe.local_addr().unwrap().to_string()
    };
    let beat = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
            .args(["deadman", "--to", &addr, "--every", "0.05"])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut heart = beat();
    let stack = TestStack::start("deadman", &["--deadman", "0.5", "--deadman-bind", &addr]);
    let hal = |s: &serde_json::Value| s["hal"]["state"].as_str().unwrap_or("").to_string();
    stack.wait_for("the HAL running", |s| hal(s) == "Running");
    heart.kill().unwrap();
    let silent = std::time::Instant::now();
    heart.wait().unwrap();
    stack.wait_for("the HAL to hold", |s| hal(s) == "EStop");
    assert!(silent.elapsed() >= Duration::from_millis(500), "held early");
    let log = std::fs::read_to_string(stack.dir.join("logs/hal.log")).unwrap();
    // Checked at every tick: it holds at the first tick past the 0.5 s (lockstep ticks come
    // every few ms; the slack is for the host's stalls).
    let silence: f64 = log
        .split("dead-man: no operator heartbeat for ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        (0.5..0.75).contains(&silence),
        "held after {silence} s of silence"
    );

    let refused = stack.cmd(&["resume"]);
    assert!(!refused.status.success(), "resume without a heartbeat");
    assert_eq!(hal(&stack.status()), "EStop");
    let mut heart = beat();
    std::thread::sleep(Duration::from_millis(1000));
    assert_eq!(
        hal(&stack.status()),
        "EStop",
        "the heartbeat alone lifts nothing"
    );
    let resumed = stack.cmd(&["resume"]);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    stack.wait_for("the HAL running again", |s| hal(s) == "Running");
    heart.kill().unwrap();
    heart.wait().unwrap();
}
