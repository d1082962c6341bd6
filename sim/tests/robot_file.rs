//! The robot file as the simulator reads it. What the simulated robot does on each engine is
//! in tests/engines.rs.

use hal::robot::RobotFile;
use std::path::Path;

#[test]
fn a_bad_robot_file_names_the_field() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/phantomx.toml"
    ))
    .unwrap();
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
