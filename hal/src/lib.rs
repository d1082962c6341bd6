//! The hardware boundary: what a robot is ([`robot`]: body, legs, joints, servos, sensor
//! mounting, from a TOML robot file), how a normalised controller command becomes joint targets
//! ([`robot::RobotFile::joint_targets`], the same mapping for the simulator and the real servo
//! bus), and the T265 pose stream's conventions ([`t265`]).
//!
//! ```
//! let robot = hal::robot::RobotFile::load(std::path::Path::new("../robots/phantomx.toml")).unwrap();
//! let mut targets = [0.0; 18];
//! robot.joint_targets(&[0.0; 18], &mut targets);
//! assert_eq!(targets[1], 0.2); // L1 femur at its standing pose
//! ```

#![warn(missing_docs)]

pub mod connect;
pub mod dynamixel;
pub mod hebi;
pub mod loader;
pub mod pose;
pub mod robot;
pub mod servo;
pub mod shipped;
pub mod t265;
