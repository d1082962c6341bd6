//! The sensor vector γ and the motor vector, in the order of shared/DESIGN.md §3.
//!
//! γ = (heading velocity, side velocity, roll rate, pitch rate, yaw rate, joint efforts…);
//! joints are L1 L2 L3 R1 R2 R3 (front to hind), each coxa, femur, tibia.

/// Index of the heading velocity in γ.
pub const HEAD: usize = 0;
/// Index of the side velocity.
pub const SIDE: usize = 1;
/// Index of the roll rate.
pub const ROLL: usize = 2;
/// Index of the pitch rate.
pub const PITCH: usize = 3;
/// Index of the yaw rate.
pub const YAW: usize = 4;
/// The pose modalities come first; efforts follow, one per joint.
pub const POSE_MODALITIES: usize = 5;

/// The legs, in joint order.
pub const LEGS: [&str; 6] = ["L1", "L2", "L3", "R1", "R2", "R3"];
/// The joints of a leg, in order.
pub const JOINTS: [&str; 3] = ["coxa", "femur", "tibia"];
const POSE_NAMES: [&str; 5] = [
    "heading velocity",
    "side velocity",
    "roll rate",
    "pitch rate",
    "yaw rate",
];
const POSE_UNITS: [&str; 5] = ["m/s", "m/s", "rad/s", "rad/s", "rad/s"];

/// "R2 femur" for motor n of a hexapod with three joints per leg; "motor n" beyond that.
pub fn joint_name(n: usize) -> String {
    match LEGS.get(n / 3) {
        Some(leg) => format!("{leg} {}", JOINTS[n % 3]),
        None => format!("motor {n}"),
    }
}

/// "heading velocity", …, "R2 femur effort".
pub fn sensor_name(m: usize) -> String {
    if m < POSE_MODALITIES {
        POSE_NAMES[m].to_string()
    } else {
        format!("{} effort", joint_name(m - POSE_MODALITIES))
    }
}

/// The unit of sensor m.
pub fn sensor_unit(m: usize) -> &'static str {
    if m < POSE_MODALITIES {
        POSE_UNITS[m]
    } else {
        "N·m"
    }
}
