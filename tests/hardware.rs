//! A real robot's commands against an emulated one: the PhantomX's AX servos on the AX bus
//! emulator behind a pseudo-terminal, an external tracker's datagrams on loopback UDP.
//! `gaitctl hw probe`, `jog` and `relax`; a second user of the bus refused; then `gaitctl up
//! --robot FILE` (no `--sim`) drives the emulated servos in realtime (one test in this binary,
//! so it runs alone).

mod common;
use common::{TempDir, gaitctl};

use hal::dynamixel::ax::RAD_PER_COUNT;
use hal::dynamixel::schedule::BusModel;
use hal::pose::udp::Datagram;
use sim::ax_bus::{AxBus, Served};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

/// The shipped PhantomX file with the emulator's port and a loopback pose source.
fn robot_file(dir: &TempDir, port: &str, udp: &str) -> String {
    let (_, text) = hal::robot::RobotFile::open("phantomx-ax18").unwrap();
    let text = text
        .replace(
            "port = \"/dev/ttyUSB0\"",
            &format!("port = \"{port}\"\nreply_timeout_ms = 5.0"),
        )
        .replace(
            "[pose_source]\nbackend = \"t265\"",
            &format!("[pose_source]\nbackend = \"udp\"\nbind = \"{udp}\"\nmax_age_ms = 200.0"),
        );
    let path = dir.join("phantomx-emulated.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn ok(args: &[&str]) -> String {
    let o = gaitctl(args);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    assert!(o.status.success(), "gaitctl {args:?}: {out}{err}");
    out.into_owned()
}

/// A tracker sending the robot standing still at 100 Hz until dropped.
struct Tracker(Arc<AtomicBool>, Option<std::thread::JoinHandle<()>>);

impl Tracker {
    fn start(to: String) -> Tracker {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let t = std::thread::spawn(move || {
            let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut sequence = 0;
            while !s.load(Ordering::Relaxed) {
                sequence += 1;
                let d = Datagram {
                    sequence,
                    source_ns: services::stack::bus::unix_ns(),
                    confidence: 3,
                    position: [0.0, 0.0, 0.1],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                    velocity: [0.0; 3],
                    angular_velocity: [0.0; 3],
                };
                let _ = tx.send_to(&d.encode(), &to);
                std::thread::sleep(Duration::from_millis(10));
            }
        });
        Tracker(stop, Some(t))
    }
}

impl Drop for Tracker {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
        let _ = self.1.take().map(|t| t.join());
    }
}

#[test]
fn hw_commands_and_a_stack_drive_an_emulated_phantomx() {
    let dir = TempDir::new("aicgait-hw-t");
    let (master, slave) = serialport::TTYPort::pair().unwrap();
    let port = serialport::SerialPort::name(&slave).unwrap();
    drop(slave); // gaitctl opens it by its path, as a robot's /dev/ttyUSB0
    let (robot, _) = hal::robot::RobotFile::open("phantomx-ax18").unwrap();
    let hal::robot::backends::ServoBusConfig::Dynamixel(d) = &robot.servo_bus else {
        unreachable!()
    };
    let model = BusModel {
        baud: 1_000_000,
        usb_latency_us: 1000.0,
        return_delay_us: 0.0,
    };
    let served = Served::start(master, AxBus::new(&d.ids, model));
    let udp = {
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        probe.local_addr().unwrap().to_string()
    };
    let file = robot_file(&dir, &port, &udp);

    let _tracker = Tracker::start(udp.clone());

    // Probe writes nothing: the servos keep their factory settings.
    let out = ok(&["hw", "probe", "--robot", &file]);
    assert!(
        out.contains("pose: external pose over UDP") && out.contains("ms old)"),
        "the tracker's datagrams and their age: {out}"
    );
    assert!(
        out.contains("18 of 18 servos answer") && out.contains("AX-18A"),
        "{out}"
    );
    assert!(out.contains("L1 coxa"), "{out}");
    served.with(|b| {
        assert!(
            b.servos
                .iter()
                .all(|s| s.eeprom_writes == 0 && !s.torque_on())
        )
    });

    // Jog: L1 femur (servo id 4) to 0.5 rad; the bus is set up for driving on the way.
    ok(&[
        "hw", "jog", "--robot", &file, "--joint", "L1 femur", "--to", "0.5", "--speed", "5",
    ]);
    let goal = 512 + (0.5 / RAD_PER_COUNT).round() as u16;
    served.wait_until(|b| b.servos.iter().find(|s| s.table[3] == 4).unwrap().goal() == goal);
    let o = gaitctl(&[
        "hw", "jog", "--robot", &file, "--joint", "L1 femur", "--to", "2.5",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("within [-1.7, 1.7]"),
        "{err}"
    );

    // A second user of the bus is refused while the first holds it.
    let held = hal::robot::RobotFile::parse(
        std::path::Path::new(&file),
        &std::fs::read_to_string(&file).unwrap(),
    )
    .unwrap();
    let lock = hal::connect::lock_bus(&held).unwrap();
    let o = gaitctl(&["hw", "relax", "--robot", &file]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("is driven by another process (pid"),
        "{err}"
    );
    drop(lock);
    ok(&["hw", "relax", "--robot", &file]);
    served.wait_until(|b| b.servos.iter().all(|s| !s.torque_on()));

    // The stack on the emulated robot, realtime, 15 s, with an operator's dead-man switch.
    let state = dir.join("state");
    let domain = format!("t-hw-{}", std::process::id());
    let deadman = {
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        probe.local_addr().unwrap().to_string()
    };
    let ticks_before = served.with(|b| b.stats.ticks);
    let t0 = Instant::now();
    let mut up = Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
        .args([
            "up",
            "--robot",
            &file,
            "--domain",
            &domain,
            "--until-tick",
            "1500",
            "--deadman",
            "60",
            "--deadman-bind",
            &deadman,
            "--state-dir",
        ])
        .arg(&state)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let log =
        |p: &str| std::fs::read_to_string(state.join(format!("logs/{p}.log"))).unwrap_or_default();
    bad_input_over_the_wire(&state, &domain, &udp, &deadman, &log);
    let status = up.wait().unwrap();
    assert!(
        status.success(),
        "up failed after {:?}: hal {} pose {}",
        t0.elapsed(),
        log("hal"),
        log("pose")
    );
    let ticks = served.with(|b| b.stats.ticks) - ticks_before;
    // The soft start's 100 steps, then a SYNC_WRITE per tick (the clock may skip a few).
    assert!(ticks >= 300, "{ticks} bus ticks: {}", log("hal"));
    let final_: serde_json::Value =
        serde_json::from_slice(&std::fs::read(state.join("aic-final.json")).unwrap()).unwrap();
    assert!(final_["commands"].as_u64().unwrap() >= 250, "{final_}");
    assert!(!log("hal").contains("does not answer"), "{}", log("hal"));
    assert!(
        !std::fs::read_dir(&state)
            .unwrap()
            .any(|e| e.unwrap().file_name() == "sim"),
        "no simulator ran"
    );
    let stack: serde_json::Value =
        serde_json::from_slice(&std::fs::read(state.join("stack.json")).unwrap()).unwrap();
    assert_eq!(stack["hardware"], true);
    // Nothing the fuzz sent crashed a process.
    let sup: serde_json::Value =
        serde_json::from_slice(&std::fs::read(state.join("supervisor.json")).unwrap()).unwrap();
    for p in sup["processes"].as_array().unwrap() {
        assert_eq!(p["restarts"], 0, "{sup:#}");
    }
    // The HAL's account of the servos (what `gaitctl status` shows).
    let servos: services::process::hal::ServoStatus =
        serde_json::from_slice(&std::fs::read(state.join("servos.json")).unwrap()).unwrap();
    assert_eq!(servos.joints.len(), 18);
    // A host stall can make a read time out and its late answer be refused as corrupted (CI
    // saw 1 and 1 in 1 590 reads, then 11 and 11 in 1 497 with the emulator below the loop's
    // priority; with it above, and late answers taken, 0 in 6 loaded runs: docs/RESULTS.md).
    // The HAL counts and drops them. A bus that loses frames on its own would show far more.
    assert!(
        servos.reads > 500 && (servos.timeouts + servos.corrupted) * 100 <= servos.reads,
        "{servos:?}"
    );
    assert!(
        servos
            .joints
            .iter()
            .all(|j| j.age_ticks <= 4 && j.errors == "none"),
        "{servos:?}"
    );
}

/// Datagrams the fuzz sent, by the reason each must be refused for.
#[derive(Debug, Default, PartialEq)]
struct Sent {
    malformed: u64,
    stale: u64,
    replayed: u64,
}

/// A good pose datagram of sequence `sequence`, sent `age` ago.
fn pose_datagram(sequence: u64, age: Duration) -> Datagram {
    Datagram {
        sequence,
        source_ns: services::stack::bus::unix_ns() - age.as_nanos() as u64,
        confidence: 3,
        position: [0.0, 0.0, 0.1],
        orientation: [0.0, 0.0, 0.0, 1.0],
        velocity: [0.0; 3],
        angular_velocity: [0.0; 3],
    }
}

/// Random bytes, `least` to `least + spread - 1` of them.
fn noise(rng: &mut ChaCha8Rng, least: usize, spread: u32) -> Vec<u8> {
    let mut b = vec![0u8; least + (rng.next_u32() % spread) as usize];
    rng.fill_bytes(&mut b);
    b
}

/// Random, truncated, oversized, non-finite, stale and replayed datagrams to the pose source
/// (beside the tracker's good stream, whose sequence is far past the replayed ones).
fn fuzz_pose(to: &str, rng: &mut ChaCha8Rng) -> Sent {
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut sent = Sent::default();
    let good = pose_datagram(u64::MAX / 2, Duration::ZERO).encode();
    for i in 0..240u64 {
        let bytes = match i % 6 {
            // Random bytes, of any length but a datagram's.
            0 => {
                let b = noise(rng, 0, 300);
                if b.len() == good.len() {
                    b[1..].to_vec()
                } else {
                    b
                }
            }
            1 => good[..(rng.next_u32() as usize % good.len())].to_vec(),
            2 => [&good[..], &noise(rng, 1, 2500)].concat(),
            3 => {
                let mut b = good;
                b[24 + 8 * (rng.next_u32() as usize % 13)..][..8]
                    .copy_from_slice(&f64::NAN.to_le_bytes());
                b.to_vec()
            }
            4 => {
                sent.stale += 1;
                pose_datagram(u64::MAX / 2 + i, Duration::from_secs(10))
                    .encode()
                    .to_vec()
            }
            _ => {
                sent.replayed += 1;
                pose_datagram(1 + i % 10, Duration::ZERO).encode().to_vec()
            }
        };
        sent.malformed += u64::from(i % 6 < 4);
        tx.send_to(&bytes, to).unwrap();
        if i % 20 == 19 {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    sent
}

/// The same kinds to the dead-man switch, then good heartbeats: `(sent, heartbeats taken)`.
fn fuzz_deadman(to: &str, rng: &mut ChaCha8Rng) -> (Sent, u64) {
    use services::process::hal::deadman::Heartbeat;
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut sent = Sent::default();
    let good = Heartbeat { sequence: 5 }.encode();
    for i in 0..90u64 {
        let bytes = match i % 3 {
            0 => noise(rng, 17, 200),
            1 => good[..(rng.next_u32() as usize % good.len())].to_vec(),
            _ => [&good[..], &noise(rng, 1, 2000)].concat(),
        };
        sent.malformed += 1;
        tx.send_to(&bytes, to).unwrap();
    }
    // Sequence 5 taken, then sent again and an older one: replays.
    for sequence in [5, 5, 3] {
        tx.send_to(&Heartbeat { sequence }.encode(), to).unwrap();
    }
    sent.replayed = 2;
    for sequence in 6..=8 {
        tx.send_to(&Heartbeat { sequence }.encode(), to).unwrap();
    }
    (sent, 4)
}

/// Waits (up to 20 s) until `read` gives a value `done` accepts; the last one read.
fn wait_for<T: std::fmt::Debug>(
    what: &str,
    read: impl Fn() -> Option<T>,
    done: impl Fn(&T) -> bool,
) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = read().filter(|v| done(v)) {
            return v;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{what}: {:?}",
            read()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Bad input over the wire from another process (this one) while the stack runs: each
/// datagram refused and counted by its reason, the good stream taken again afterwards, the
/// counts in `status --json` and in `status`'s words.
fn bad_input_over_the_wire(
    state: &std::path::Path,
    domain: &str,
    pose: &str,
    deadman: &str,
    log: &dyn Fn(&str) -> String,
) {
    let dir = services::stack::state_dir::StateDir::at(state);
    let before = wait_for(
        "the pose reader taking the tracker's stream",
        || dir.read_pose(),
        |p| p.counts.accepted > 0,
    );
    // (Datagrams queued before the reader's first tick are stale when it reads them: counted.)
    let b = before.counts;
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let sent = fuzz_pose(pose, &mut rng);
    let (to_deadman, heartbeats) = fuzz_deadman(deadman, &mut rng);
    let c = wait_for(
        "every refusal counted",
        || dir.read_pose(),
        |p| p.counts.rejected() >= b.rejected() + 240,
    )
    .counts;
    let got = Sent {
        malformed: c.malformed - b.malformed,
        stale: c.stale - b.stale,
        replayed: c.duplicated + c.out_of_order - b.duplicated - b.out_of_order,
    };
    assert_eq!(got, sent, "{c:?}, before {b:?}: {}", log("pose"));
    assert_eq!(c.low_confidence, b.low_confidence, "{c:?}");
    // The good stream is taken again.
    wait_for(
        "the tracker's stream taken after the fuzz",
        || dir.read_pose(),
        |p| p.counts.accepted > c.accepted + 50,
    );
    let d = wait_for(
        "the dead-man's counts",
        || dir.read_deadman(),
        |d| d.heartbeats >= heartbeats && d.malformed + d.replayed >= 92,
    );
    assert_eq!(
        (d.heartbeats, d.malformed, d.replayed),
        (heartbeats, to_deadman.malformed, to_deadman.replayed),
        "{}",
        log("hal")
    );
    let o = gaitctl(&["status", "--json", "--domain", domain]);
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["streams"]["camera_refused"]["stale"], c.stale, "{s:#}");
    assert_eq!(s["deadman"]["replayed"], 2, "{s:#}");
    let text =
        String::from_utf8_lossy(&gaitctl(&["status", "--domain", domain]).stdout).into_owned();
    assert!(
        text.contains(&format!("malformed {}, stale {}", c.malformed, c.stale)),
        "{text}"
    );
}
