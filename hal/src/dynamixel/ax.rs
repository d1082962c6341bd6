//! The AX-12A / AX-18A: control table, units and the conversions between a joint's SI values
//! and the servo's counts (<https://emanual.robotis.com/docs/en/dxl/ax/ax-18a/>).
//!
//! - Position: 1024 steps over 300°, count 512 at the servo's centre.
//! - Speed: 0.111 rpm per count, bit 10 the direction (set: clockwise, negative).
//! - Load: a PWM-based fraction of the maximum torque (1023 = 100 %) with the direction in
//!   bit 10. It is **not** an applied torque: its conversion to N·m is the robot file's
//!   `servo.load_to_nm`, a calibration (docs/DEPLOY.md says how to measure it).

use crate::servo::JointState;

/// Control-table addresses (EEPROM below 24, RAM from 24).
pub mod address {
    /// Model number (2 bytes): 12 for the AX-12A, 18 for the AX-18A.
    pub const MODEL_NUMBER: u8 = 0;
    /// Firmware version.
    pub const FIRMWARE: u8 = 2;
    /// Return delay time, 2 µs per count (EEPROM).
    pub const RETURN_DELAY: u8 = 5;
    /// Maximum torque (2 bytes, EEPROM): the torque limit's value at power-on.
    pub const MAX_TORQUE: u8 = 14;
    /// Status return level: 0 ping only, 1 reads only, 2 all (EEPROM).
    pub const STATUS_RETURN_LEVEL: u8 = 16;
    /// Which errors shut the servo down (EEPROM).
    pub const ALARM_SHUTDOWN: u8 = 18;
    /// Torque enable (RAM).
    pub const TORQUE_ENABLE: u8 = 24;
    /// Goal position (2 bytes).
    pub const GOAL_POSITION: u8 = 30;
    /// Torque limit (2 bytes, RAM): set to 0 by an alarm shutdown.
    pub const TORQUE_LIMIT: u8 = 34;
    /// Present position (2 bytes).
    pub const PRESENT_POSITION: u8 = 36;
    /// Present speed (2 bytes).
    pub const PRESENT_SPEED: u8 = 38;
    /// Present load (2 bytes).
    pub const PRESENT_LOAD: u8 = 40;
    /// Present voltage, 0.1 V per count.
    pub const PRESENT_VOLTAGE: u8 = 42;
    /// Present temperature, °C.
    pub const PRESENT_TEMPERATURE: u8 = 43;
    /// The control table's length as emulated.
    pub const TABLE_LEN: usize = 50;
}

/// One round-robin read: torque limit, position, speed, load, voltage, temperature.
pub const READ_START: u8 = address::TORQUE_LIMIT;
/// Its length in bytes.
pub const READ_LEN: u8 = 10;

/// rad per position count: 300° over 1024 steps.
pub const RAD_PER_COUNT: f64 = 300.0 / 1024.0 * std::f64::consts::PI / 180.0;
/// rad/s per speed count: 0.111 rpm.
pub const RAD_S_PER_COUNT: f64 = 0.111 * 2.0 * std::f64::consts::PI / 60.0;
/// The centre count.
pub const CENTRE: i32 = 512;
/// Torque-limit and load counts at 100 %.
pub const FULL_SCALE: u16 = 1023;

/// A model the backend knows, from its model number.
pub fn model_name(number: u16) -> Option<&'static str> {
    match number {
        12 => Some("AX-12A"),
        18 => Some("AX-18A"),
        _ => None,
    }
}

/// How one joint's angle maps to its servo's: servo = sign · joint + offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMap {
    /// +1 or −1: the servo's counting direction against the joint's.
    pub sign: f64,
    /// The servo's angle at joint angle 0, rad.
    pub offset: f64,
}

impl JointMap {
    /// The identity.
    pub const IDENTITY: JointMap = JointMap {
        sign: 1.0,
        offset: 0.0,
    };
}

/// The AX's conversions for one robot: its load calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxModel {
    /// N·m per unit of load fraction (1.0 = Present Load 1023), the robot file's calibration.
    pub load_to_nm: f64,
}

/// A sign-and-magnitude value: bit 10 is the direction (set: negative).
fn signed(raw: u16) -> f64 {
    let magnitude = f64::from(raw & 0x3FF);
    if raw & 0x400 != 0 {
        -magnitude
    } else {
        magnitude
    }
}

fn to_signed(v: f64) -> u16 {
    let magnitude = v.abs().round().min(f64::from(FULL_SCALE)) as u16;
    if v < 0.0 && magnitude > 0 {
        magnitude | 0x400
    } else {
        magnitude
    }
}

impl AxModel {
    /// The goal-position count of a joint target.
    ///
    /// ```
    /// use hal::dynamixel::ax::{AxModel, JointMap};
    /// let ax = AxModel { load_to_nm: 1.8 };
    /// assert_eq!(ax.position_count(0.0, JointMap::IDENTITY), 512);
    /// assert_eq!(ax.position_count(10.0, JointMap::IDENTITY), 1023, "clamped to the range");
    /// ```
    pub fn position_count(&self, joint: f64, map: JointMap) -> u16 {
        let servo = map.sign * joint + map.offset;
        let count = (servo / RAD_PER_COUNT).round() as i64 + i64::from(CENTRE);
        count.clamp(0, 1023) as u16
    }

    /// A joint's angle from its servo's position count.
    pub fn joint_angle(&self, count: u16, map: JointMap) -> f64 {
        let servo = f64::from(i32::from(count & 0x3FF) - CENTRE) * RAD_PER_COUNT;
        (servo - map.offset) * map.sign
    }

    /// A joint's state from the servo's present position, speed and load.
    pub fn joint_state(&self, position: u16, speed: u16, load: u16, map: JointMap) -> JointState {
        JointState {
            position: self.joint_angle(position, map),
            velocity: signed(speed) * RAD_S_PER_COUNT * map.sign,
            effort: signed(load) / f64::from(FULL_SCALE) * self.load_to_nm * map.sign,
        }
    }

    /// The counts a servo would report for a joint's true state (the emulator's side).
    pub fn counts(&self, s: &JointState, map: JointMap) -> (u16, u16, u16) {
        (
            self.position_count(s.position, map),
            to_signed(s.velocity * map.sign / RAD_S_PER_COUNT),
            to_signed(s.effort * map.sign / self.load_to_nm * f64::from(FULL_SCALE)),
        )
    }

    /// A true state as the servo reports it: its counts, read back. The simulator backend
    /// applies this too, so that it and the Dynamixel backend see the same numbers.
    pub fn quantize(&self, s: &JointState, map: JointMap) -> JointState {
        let (p, v, l) = self.counts(s, map);
        self.joint_state(p, v, l, map)
    }

    /// A target as the servo will hold it (its goal count, read back).
    pub fn quantize_target(&self, target: f64, map: JointMap) -> f64 {
        self.joint_angle(self.position_count(target, map), map)
    }

    /// The torque-limit count for a limit in N·m (infinity: 100 %).
    pub fn torque_limit_count(&self, limit_nm: f64, stall_nm: f64) -> u16 {
        if limit_nm.is_finite() {
            (limit_nm / stall_nm * f64::from(FULL_SCALE))
                .round()
                .clamp(0.0, f64::from(FULL_SCALE)) as u16
        } else {
            FULL_SCALE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_read_back_within_half_a_step_and_quantizing_twice_changes_nothing() {
        let ax = AxModel { load_to_nm: 1.8 };
        let map = JointMap {
            sign: -1.0,
            offset: 0.1,
        };
        for x in [-1.2, -0.3, 0.0, 0.2, 0.77] {
            let s = JointState {
                position: x,
                velocity: 2.0 * x,
                effort: 0.5 * x,
            };
            let q = ax.quantize(&s, map);
            assert!((q.position - x).abs() <= RAD_PER_COUNT / 2.0 + 1e-12);
            assert!((q.velocity - 2.0 * x).abs() <= RAD_S_PER_COUNT / 2.0 + 1e-12);
            assert!((q.effort - 0.5 * x).abs() <= 1.8 / 1023.0 / 2.0 + 1e-12);
            assert_eq!(ax.quantize(&q, map), q);
        }
        // Direction in bit 10.
        assert_eq!(signed(0x400 | 5), -5.0);
        assert_eq!(to_signed(-5.0), 0x405);
        assert_eq!(ax.torque_limit_count(0.9, 1.8), 512);
    }
}
