//! Dynamixel protocol 1.0 for the PhantomX's AX-12A / AX-18A servos, through a U2D2 or USB2AX.
//!
//! [`protocol`] the packets, [`ax`] the servo's control table and units, [`schedule`] the bus's
//! timing model and each tick's plan, [`port`] the serial port, [`bus`] the backend.
//!
//! Written here rather than taken from `rustypot`: its reads block for the port's timeout on
//! each call and it brings clap, env_logger and signal-hook into a robot's build; protocol 1.0
//! is a page of the e-manual.

pub mod ax;
pub mod bus;
pub mod port;
pub mod protocol;
pub mod schedule;

pub use bus::{BusCounters, DynamixelBus, DynamixelSettings};
