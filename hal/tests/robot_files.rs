//! Robot files: version 1 still loads, version 2's backends load, and every bad setting is
//! refused with the file and the field named.

use hal::robot::RobotFile;
use hal::robot::backends::{PoseSourceConfig, ServoBusConfig};
use std::path::Path;

fn shipped(name: &str) -> String {
    hal::robot::BUILTIN
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| t.to_string())
        .unwrap()
}

fn refused(text: &str) -> String {
    let e = RobotFile::parse(Path::new("robots/mine.toml"), text).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("robots/mine.toml"), "names the file: {msg}");
    msg
}

#[test]
fn every_shipped_robot_loads_and_version_1_means_the_simulator() {
    for (name, _) in hal::robot::BUILTIN {
        let (r, _) = RobotFile::open(name).unwrap();
        assert_eq!(r.joint_count(), 18, "{name}");
    }
    let (px, _) = RobotFile::open("phantomx").unwrap();
    assert_eq!(px.version, 1);
    assert_eq!(
        (&px.servo_bus, &px.pose_source),
        (&ServoBusConfig::Sim, &PoseSourceConfig::Sim)
    );
    let (daisy, _) = RobotFile::open("daisy").unwrap();
    let ServoBusConfig::Hebi(h) = &daisy.servo_bus else {
        panic!("the Daisy has HEBI modules")
    };
    assert_eq!(
        (h.family.as_str(), h.names[3].as_str()),
        ("hexapod", "base3")
    );
    assert!(matches!(daisy.pose_source, PoseSourceConfig::T265(_)));
    // Per-joint overrides: the right femurs are mirrored.
    let n = daisy.joint_index("R2 femur").unwrap();
    assert_eq!(
        (daisy.joint(n).sign, daisy.joint(n - 3 * 3).sign),
        (-1.0, 1.0)
    );
    let (ax, _) = RobotFile::open("phantomx-ax18").unwrap();
    let ServoBusConfig::Dynamixel(d) = &ax.servo_bus else {
        panic!("a Dynamixel bus")
    };
    assert_eq!((d.ids[0], d.baud), (2, 1_000_000));
    assert!(ax.ax_model().is_some());
}

#[test]
fn bad_backend_settings_name_their_field() {
    let ax = shipped("phantomx-ax18");
    let cases = [
        (
            ax.replace("ids = [2, 4,", "ids = [2, 2,"),
            "servo_bus.ids[1]",
        ),
        (
            ax.replace("port = \"/dev/ttyUSB0\"", "port = \"\""),
            "servo_bus.port",
        ),
        (
            ax.replace("port = \"/dev/ttyUSB0\"\n", ""),
            "missing field `port`",
        ),
        (
            ax.replace("name = \"R2 tibia\"", "name = \"R7 tibia\""),
            "joint[4].name",
        ),
        (
            ax.replace(
                "[joints.femur]\nlimits = [-1.7, 1.7]",
                "[joints.femur]\nlimits = [1.7, -1.7]",
            ),
            "joints.femur.limits",
        ),
        (
            ax.replace(
                "name = \"R1 femur\"\nsign = -1.0",
                "name = \"R1 femur\"\nlimits = [0.5, 0.1]",
            ),
            "joint[0] (R1 femur).limits",
        ),
        (
            ax.replace("backend = \"dynamixel\"", "backend = \"can\""),
            "unknown variant `can`",
        ),
        (
            ax.replace("model = \"AX-18A\"", "model = \"MX-28\""),
            "servo.model",
        ),
        (
            ax.replace("ids = [2, 4, 6, ", "ids = [4, 6, "),
            "servo_bus.ids",
        ),
        (ax.replace("version = 2", "version = 1"), "`version` is 1"),
        (ax.replace("version = 2", "version = 3"), "`version` is 3"),
        (
            ax.replace("budget_ms = 7.0", "budget_ms = 12.0"),
            "servo_bus.budget_ms",
        ),
        (
            ax.replace(
                "backend = \"t265\"",
                "backend = \"udp\"\nbind = \"nowhere\"",
            ),
            "pose_source.bind",
        ),
    ];
    for (text, field) in cases {
        let msg = refused(&text);
        assert!(msg.contains(field), "{field}: {msg}");
    }
    let daisy = shipped("daisy");
    let msg = refused(&daisy.replace("\"base3\", \"shoulder3\"", "\"base1\", \"shoulder3\""));
    assert!(msg.contains("servo_bus.names[3]"), "{msg}");
}

#[test]
fn a_bad_robot_file_names_the_field() {
    let text = shipped("phantomx");
    let cases = [
        (text.replace("mass = 0.84\n", ""), "mass"),
        (
            text.replace("mass = 0.84", "mass = -0.84"),
            "`body.mass` is -0.84",
        ),
        (
            text.replace("femur_mass = 0.040", "femur_mass = 0.0"),
            "links.femur_mass",
        ),
        (
            text.replace(
                "limits = [-1.7, 1.7]\nstand = 0.2",
                "limits = [1.7, -1.7]\nstand = 0.2",
            ),
            "joints.femur.limits",
        ),
        (text.replace("kp = 8.0", "kp = \"stiff\""), "kp"),
    ];
    for (bad, needle) in cases {
        let err = RobotFile::parse(Path::new("robots/bad.toml"), &bad)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("robots/bad.toml") && err.contains(needle),
            "{needle}: {err}"
        );
    }
}
