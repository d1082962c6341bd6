//! The HEBI and T265 backends' code paths, run against the stand-in libraries
//! (`hal/standins`), and HEBI's real library from the `hebi-py` wheel (its version only: no
//! lookup, nothing on the network).

use hal::hebi::HebiBus;
use hal::pose::PoseSource;
use hal::pose::realsense::T265Source;
use hal::robot::RobotFile;
use hal::robot::backends::{HebiConfig, ServoBusConfig, T265Config};
use hal::servo::{JointReading, ServoBus, ServoCommand};
use std::path::PathBuf;
use std::process::Command;

/// The stand-ins' cdylib, built into this test's own target directory.
fn standins() -> PathBuf {
    let release = std::env::current_exe().unwrap();
    let profile_dir = release.parent().unwrap().parent().unwrap().to_path_buf();
    let target = profile_dir.parent().unwrap();
    let mut build = Command::new(env!("CARGO"));
    build
        .args(["build", "-p", "standins", "--target-dir"])
        .arg(target);
    if profile_dir.ends_with("release") {
        build.arg("--release");
    }
    let status = build.status().expect("cargo runs");
    assert!(status.success(), "the stand-ins build");
    profile_dir.join("libstandins.so")
}

fn daisy_bus(library: &str) -> HebiConfig {
    let (daisy, _) = RobotFile::open("daisy").unwrap();
    let ServoBusConfig::Hebi(h) = daisy.servo_bus else {
        unreachable!()
    };
    HebiConfig {
        library: library.into(),
        ..h
    }
}

#[test]
fn hebi_modules_take_the_command_lifetime_and_their_feedback_maps_to_the_legs() {
    let lib = standins();
    let (daisy, _) = RobotFile::open("daisy").unwrap();
    let maps = (0..18)
        .map(|j| (daisy.joint_map(j).sign, daisy.joint_map(j).offset))
        .collect();
    let mut bus = HebiBus::open(&daisy_bus(lib.to_str().unwrap()), maps).unwrap();
    // SAFETY: the stand-in's own test hooks, `int32_t f(void)`.
    let lifetime = unsafe {
        let l = libloading::Library::new(&lib).unwrap();
        let f: libloading::Symbol<extern "C" fn() -> i32> =
            l.get(b"standin_hebi_command_lifetime_ms\0").unwrap();
        f()
    };
    assert_eq!(lifetime, 100, "the robot file's command lifetime");
    let mut targets = daisy.standing_pose();
    let r2_femur = daisy.joint_index("R2 femur").unwrap();
    targets[r2_femur] = 0.4;
    let limits = [f64::INFINITY; 18];
    let mut readings = [JointReading {
        age_ticks: u32::MAX,
        ..Default::default()
    }; 18];
    // L1's joints limp: their modules get no position and stay where they are.
    let command = ServoCommand {
        targets: &targets,
        torque_off: 0b111,
        torque_limit: &limits,
    };
    for _ in 0..20 {
        let r = bus.exchange(&command, &mut readings).unwrap();
        assert_eq!((r.read, r.timeouts), (18, 0));
    }
    assert!(readings.iter().all(|r| r.age_ticks == 0));
    // A mirrored module (sign −1) reads back in the joint's own sign.
    assert!(
        (readings[r2_femur].state.position - 0.4).abs() < 1e-6,
        "{:?}",
        readings[r2_femur]
    );
    let l2_femur = daisy.joint_index("L2 femur").unwrap();
    assert!((readings[l2_femur].state.position - daisy.joint(l2_femur).stand).abs() < 1e-6);
    assert_eq!(
        readings[1].state.position, 0.0,
        "L1 femur limp: never driven"
    );
    let probed = bus.probe().unwrap();
    assert_eq!((probed.len(), probed[3].id.as_str()), (18, "hexapod/base3"));
}

#[test]
fn a_t265_stream_arrives_aged_and_its_lost_tracking_is_rejected_by_the_pose_reader() {
    let lib = standins();
    let cfg = T265Config {
        library: lib.to_str().unwrap().into(),
        serial: "STANDIN".into(),
    };
    let mut camera = T265Source::open(&cfg).unwrap();
    let mut reader = services::process::pose::PoseTask::new([0.1, 0.0, 0.04], 1);
    let tick_ns = 10_000_000;
    let mut taken = 0;
    for k in 100..150 {
        let reading = camera.poll(services::stack::bus::unix_ns()).unwrap();
        let reading = reading.expect("a pose each poll");
        // Stamped in global time 20 ms before it was handed out, less the moments between
        // the reader reading its clock and the poll: some two ticks old.
        let age = reading.age_ns.expect("global time is the host's clock");
        assert!((19_000_000..1_000_000_000).contains(&age), "age {age} ns");
        if let Some(o) = reader.read(k, &reading, tick_ns) {
            assert!((o.head - 0.1).abs() < 1e-6, "forward at 0.1 m/s: {o:?}");
            assert_eq!(
                o.tick,
                k - age / tick_ns,
                "stamped with the tick it was measured"
            );
            taken += 1;
        }
    }
    assert_eq!(
        (taken, reader.rejected()),
        (45, 5),
        "every 10th pose has confidence 0"
    );
    // On the camera's own clock a frame's age is unknown: it is the tick it arrived at.
    let hw = T265Config {
        serial: "STANDIN-HWCLOCK".into(),
        ..cfg.clone()
    };
    let r = T265Source::open(&hw).unwrap().poll(0).unwrap().unwrap();
    assert_eq!(r.age_ns, None);
    assert_eq!(reader.read(200, &r, tick_ns).map(|o| o.tick), Some(200));
    let wrong = T265Config {
        serial: "0000".into(),
        ..cfg
    };
    let e = T265Source::open(&wrong).err().unwrap().to_string();
    assert!(e.contains("no T265 pose stream for serial 0000"), "{e}");
}

#[test]
fn a_missing_library_is_a_clear_error_naming_what_was_looked_for() {
    let e = HebiBus::open(&daisy_bus("libhebi-not-here.so.2"), vec![(1.0, 0.0); 18])
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("cannot load HEBI's C library from `libhebi-not-here.so.2`"),
        "{e}"
    );
    assert!(
        e.contains("searched") && e.contains("servo_bus.library"),
        "{e}"
    );
    let cfg = T265Config {
        library: "/nowhere/librealsense2.so.2.53".into(),
        serial: String::new(),
    };
    let e = T265Source::open(&cfg).err().unwrap().to_string();
    assert!(
        e.contains("cannot load librealsense from `/nowhere/librealsense2.so.2.53`"),
        "{e}"
    );
}

/// The `hebi-py` wheel's library (installed by `.ci/run`): it loads and says its version.
/// Fails, never skips, when the wheel is absent (`pip install hebi-py==2.16.0`).
#[test]
fn hebis_own_library_from_the_wheel_loads_and_reports_its_version() {
    let out = Command::new("python3")
        .args([
            "-c",
            "import importlib.util as u; print(u.find_spec('hebi').submodule_search_locations[0])",
        ])
        .output()
        .expect("python3 runs");
    let dir = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(
        out.status.success() && !dir.is_empty(),
        "the hebi-py wheel is not installed: pip install hebi-py==2.16.0 ({})",
        String::from_utf8_lossy(&out.stderr)
    );
    // The wheel's `libhebi.so*` entries are not real links: the versioned file is the library.
    let lib = PathBuf::from(dir).join("lib/libhebi.so.2.27.0");
    let (major, minor, _) = hal::hebi::library_version(lib.to_str().unwrap()).unwrap();
    assert_eq!((major, minor), (2, 27));
}
