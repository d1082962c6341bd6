//! Robot files: body, links, legs, joints, servos and sensor mounting, checked on load.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The body: a box.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Box size (x, y, z), m.
    pub size: [f64; 3],
    /// Mass, kg.
    pub mass: f64,
}

/// The links of each leg (all legs alike).
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Links {
    /// Coxa length, m.
    pub coxa_length: f64,
    /// Coxa mass, kg.
    pub coxa_mass: f64,
    /// Femur length, m.
    pub femur_length: f64,
    /// Femur mass, kg.
    pub femur_mass: f64,
    /// Tibia length, m.
    pub tibia_length: f64,
    /// Tibia mass, kg.
    pub tibia_mass: f64,
    /// Radius of the foot's sphere, m.
    pub foot_radius: f64,
    /// Friction coefficient of the foot on the ground.
    pub friction: f64,
}

/// One leg: its name and where it is mounted.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Leg {
    /// L1 … R3 (left/right, front to hind).
    pub name: String,
    /// Mount point on the body (x, y), m.
    pub mount: [f64; 2],
    /// Direction the leg points, rad counter-clockwise from body x.
    pub yaw: f64,
}

/// One joint of every leg: limits, standing angle and command scale.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// Lower and upper limit, rad.
    pub limits: [f64; 2],
    /// The standing pose's angle, rad (command 0).
    pub stand: f64,
    /// rad per unit of normalised command.
    pub scale: f64,
}

/// The three joints of a leg.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Joints {
    /// Body–coxa (yaw of the leg).
    pub coxa: Joint,
    /// Coxa–femur (lift).
    pub femur: Joint,
    /// Femur–tibia (knee).
    pub tibia: Joint,
}

/// The servo model: a PD position loop with a torque limit.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Servo {
    /// Proportional gain, N·m/rad.
    pub kp: f64,
    /// Derivative gain, N·m·s/rad.
    pub kd: f64,
    /// Torque limit, N·m.
    pub max_torque: f64,
}

/// Where the tracking camera sits.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct T265Mount {
    /// Camera position in the body frame, m; it looks along body x.
    pub mount: [f64; 3],
}

/// What a reading can be, and how old it may be when used. A reading outside these ranges is a
/// broken sensor or a bad frame: it is rejected and counted, never fed into the estimate (a
/// finite 1e308 would overflow it for good). The defaults are far beyond anything the robot
/// can do, so a good reading is never refused.
#[derive(Deserialize, serde::Serialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Sensors {
    /// |heading| and |side| velocity at most, m/s.
    pub max_speed: f64,
    /// |roll|, |pitch| and |yaw| rate at most, rad/s.
    pub max_angular_rate: f64,
    /// |x| and |y| of the odometry frame at most, m.
    pub max_travel: f64,
    /// |effort| of a joint at most, N·m.
    pub max_effort: f64,
    /// |velocity| of a joint at most, rad/s.
    pub max_joint_velocity: f64,
    /// A joint's angle at most this far outside its limits, rad.
    pub position_margin: f64,
    /// Servo feedback older than this is stale, ms.
    pub feedback_max_age_ms: f64,
    /// Odometry older than this is stale, ms.
    pub odometry_max_age_ms: f64,
}

impl Default for Sensors {
    fn default() -> Self {
        Sensors {
            max_speed: 5.0,
            max_angular_rate: 50.0,
            max_travel: 10_000.0,
            max_effort: 50.0,
            max_joint_velocity: 200.0,
            position_margin: 1.0,
            feedback_max_age_ms: 30.0,
            odometry_max_age_ms: 50.0,
        }
    }
}

/// A robot file (docs/FORMATS.md), checked on load.
#[derive(Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// The robot's name.
    pub name: String,
    /// Free text: what the robot is, where its numbers come from.
    #[serde(default)]
    pub description: String,
    /// The body.
    pub body: Body,
    /// The legs' links.
    pub links: Links,
    /// The legs, in joint order.
    pub legs: Vec<Leg>,
    /// The joints of every leg.
    pub joints: Joints,
    /// The servos.
    pub servo: Servo,
    /// The tracking camera.
    pub t265: T265Mount,
    /// Plausible readings and their maximum age (absent: [`Sensors::default`]).
    #[serde(default)]
    pub sensors: Sensors,
}

/// The robot files shipped under `robots/`, built into the binary, by name.
pub const BUILTIN: [(&str, &str); 1] = [("phantomx", include_str!("../../robots/phantomx.toml"))];

/// The robot the commands use unless told otherwise.
pub const DEFAULT: &str = "phantomx";

/// Why a robot file cannot be used.
#[derive(Debug, Error)]
pub enum RobotError {
    /// Neither a shipped robot nor a file.
    #[error("unknown robot `{name}`: expected one of {known} or a path to a .toml file")]
    UnknownName {
        /// The name given.
        name: String,
        /// The shipped robots.
        known: String,
    },
    /// The file cannot be read.
    #[error("cannot read robot file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not TOML of this format.
    #[error("robot file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A value outside what the robot can be.
    #[error("robot file {path}: `{field}` is {found}, expected {expected}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, dotted.
        field: String,
        /// Its value.
        found: String,
        /// What it must be.
        expected: &'static str,
    },
}

/// A leg or joint name the robot file does not have.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("unknown {what} `{name}`: expected one of {known}")]
pub struct UnknownName {
    /// "leg" or "joint".
    pub what: &'static str,
    /// The name given.
    pub name: String,
    /// What the robot has.
    pub known: String,
}

/// The joint types of a leg, in joint order.
pub const JOINT_TYPES: [&str; 3] = ["coxa", "femur", "tibia"];

impl RobotFile {
    /// A shipped robot by name, or a robot file by path (anything with a `/` or ending
    /// `.toml`), with the text it was parsed from (provenance hashes it).
    pub fn open(name_or_path: &str) -> Result<(Self, String), RobotError> {
        if name_or_path.ends_with(".toml") || name_or_path.contains('/') {
            let path = Path::new(name_or_path);
            let text = std::fs::read_to_string(path).map_err(|source| RobotError::Read {
                path: path.into(),
                source,
            })?;
            return Ok((Self::parse(path, &text)?, text));
        }
        match BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            Some((name, text)) => Ok((
                Self::parse(Path::new(&format!("robots/{name}.toml")), text)?,
                text.to_string(),
            )),
            None => Err(RobotError::UnknownName {
                name: name_or_path.into(),
                known: BUILTIN.map(|(n, _)| n).join(", "),
            }),
        }
    }

    /// Reads and checks a robot file.
    pub fn load(path: &Path) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Read {
            path: path.into(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parses and checks robot-file text; `path` names it in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Self, RobotError> {
        let robot: RobotFile = toml::from_str(text).map_err(|e| RobotError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        robot
            .validate()
            .map_err(|(field, found, expected)| RobotError::Invalid {
                path: path.into(),
                field,
                found,
                expected,
            })?;
        Ok(robot)
    }

    fn validate(&self) -> Result<(), (String, String, &'static str)> {
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((field.to_string(), v.to_string(), "a finite number > 0"))
            }
        };
        positive("body.mass", self.body.mass)?;
        for (i, s) in self.body.size.iter().enumerate() {
            positive(&format!("body.size[{i}]"), *s)?;
        }
        let l = &self.links;
        for (f, v) in [
            ("links.coxa_length", l.coxa_length),
            ("links.coxa_mass", l.coxa_mass),
            ("links.femur_length", l.femur_length),
            ("links.femur_mass", l.femur_mass),
            ("links.tibia_length", l.tibia_length),
            ("links.tibia_mass", l.tibia_mass),
            ("links.foot_radius", l.foot_radius),
            ("links.friction", l.friction),
            ("servo.kp", self.servo.kp),
            ("servo.max_torque", self.servo.max_torque),
        ] {
            positive(f, v)?;
        }
        if !(self.servo.kd.is_finite() && self.servo.kd >= 0.0) {
            return Err((
                "servo.kd".into(),
                self.servo.kd.to_string(),
                "a finite number >= 0",
            ));
        }
        let sn = &self.sensors;
        for (f, v) in [
            ("sensors.max_speed", sn.max_speed),
            ("sensors.max_angular_rate", sn.max_angular_rate),
            ("sensors.max_travel", sn.max_travel),
            ("sensors.max_effort", sn.max_effort),
            ("sensors.max_joint_velocity", sn.max_joint_velocity),
            ("sensors.position_margin", sn.position_margin),
            ("sensors.feedback_max_age_ms", sn.feedback_max_age_ms),
            ("sensors.odometry_max_age_ms", sn.odometry_max_age_ms),
        ] {
            positive(f, v)?;
        }
        if self.legs.len() != 6 {
            return Err((
                "legs".into(),
                format!("{} legs", self.legs.len()),
                "6 legs (L1 L2 L3 R1 R2 R3)",
            ));
        }
        for (name, j) in self.joint_types() {
            let [lo, hi] = j.limits;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err((
                    format!("joints.{name}.limits"),
                    format!("[{lo}, {hi}]"),
                    "[lower, upper] with lower < upper",
                ));
            }
            if !(lo..=hi).contains(&j.stand) {
                return Err((
                    format!("joints.{name}.stand"),
                    j.stand.to_string(),
                    "a standing angle within the limits",
                ));
            }
            positive(&format!("joints.{name}.scale"), j.scale)?;
        }
        Ok(())
    }

    fn joint_types(&self) -> [(&'static str, &Joint); 3] {
        [
            ("coxa", &self.joints.coxa),
            ("femur", &self.joints.femur),
            ("tibia", &self.joints.tibia),
        ]
    }

    /// Joint `n` (legs in file order, each coxa, femur, tibia).
    pub fn joint(&self, n: usize) -> &Joint {
        self.joint_types()[n % 3].1
    }

    /// Joints in command order (legs × 3).
    pub fn joint_count(&self) -> usize {
        3 * self.legs.len()
    }

    /// "L1 coxa", … in joint order.
    pub fn joint_names(&self) -> Vec<String> {
        (0..self.joint_count())
            .map(|n| format!("{} {}", self.legs[n / 3].name, JOINT_TYPES[n % 3]))
            .collect()
    }

    /// A leg's index from its name (`L1` … `R3`, any case).
    pub fn leg_index(&self, name: &str) -> Result<usize, UnknownName> {
        self.legs
            .iter()
            .position(|l| l.name.eq_ignore_ascii_case(name))
            .ok_or_else(|| UnknownName {
                what: "leg",
                name: name.into(),
                known: self
                    .legs
                    .iter()
                    .map(|l| l.name.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// A joint's index from its name: `L2 femur`, `L2.femur` or `L2-femur`, any case.
    pub fn joint_index(&self, name: &str) -> Result<usize, UnknownName> {
        let wanted = name.replace(['.', '-', '_'], " ").to_ascii_lowercase();
        let names = self.joint_names();
        names
            .iter()
            .position(|n| n.to_ascii_lowercase() == wanted)
            .ok_or_else(|| UnknownName {
                what: "joint",
                name: name.into(),
                known: format!("{} … {}", names[0], names[names.len() - 1]),
            })
    }

    /// The standing pose, joint by joint.
    pub fn standing_pose(&self) -> Vec<f64> {
        (0..self.joint_count())
            .map(|n| self.joint(n).stand)
            .collect()
    }

    /// The controller's normalised command to joint targets: stand + scale·v, clamped to the
    /// joint limits. The simulator and the real servo HAL both use exactly this.
    pub fn joint_targets(&self, v: &[f64], targets: &mut [f64]) {
        for (n, (t, &vn)) in targets.iter_mut().zip(v).enumerate() {
            let j = self.joint(n);
            *t = (j.stand + j.scale * vn).clamp(j.limits[0], j.limits[1]);
        }
    }

    /// The whole robot's mass, kg.
    pub fn total_mass(&self) -> f64 {
        let l = &self.links;
        self.body.mass + self.legs.len() as f64 * (l.coxa_mass + l.femur_mass + l.tibia_mass)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phantomx() -> RobotFile {
        RobotFile::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../robots/phantomx.toml"
        )))
        .unwrap()
    }

    #[test]
    fn commands_map_to_stand_plus_scale_times_v_clamped_to_the_limits() {
        let r = phantomx();
        assert_eq!(r.joint_names()[4], "L2 femur");
        assert!((r.total_mass() - 1.5).abs() < 1e-9, "1.5 kg in all");
        let mut v = [0.0; 18];
        v[0] = 1.0; // L1 coxa: 0 + 0.32
        v[1] = -1.0; // L1 femur: 0.2 − 0.25
        v[2] = 0.5; // L1 tibia: −0.2 + 0.125
        v[3] = 10.0; // L2 coxa: 3.2 rad, clamped to the 1.2 rad limit
        v[5] = -20.0; // L2 tibia: −5.2, clamped to −1.7
        let mut t = [0.0; 18];
        r.joint_targets(&v, &mut t);
        assert_eq!(&t[..6], &[0.32, 0.2 - 0.25, -0.2 + 0.125, 1.2, 0.2, -1.7]);
        assert_eq!(t[6..], r.standing_pose()[6..]);
    }
}
