//! A simulated PhantomX-like hexapod: the default robot wherever there is no real one.
//!
//! One robot ([`world`]) on one of two physics engines ([`engine`]): rapier3d multibody legs
//! with force-based position motors (always built) or MuJoCo with position actuators (cargo
//! feature `mujoco`); terrains that never run out ([`terrain`]), the servo-side faults and the operator's hand ([`Sim::set_servo_faults`],
//! [`Sim::displace`]), the T265 pose stream in its own conventions
//! ([`t265`]), and the hand-tuned tripod baseline ([`tripod`]). Bitwise deterministic: a run is
//! fully described by (robot file, terrain, seed, faults, commands).
//!
//! ```no_run
//! let robot = hal::robot::RobotFile::load(std::path::Path::new("robots/phantomx.toml")).unwrap();
//! let mut sim = sim::Sim::new(&robot, sim::Terrain::Flat);
//! let mut v = [0.0; 18];
//! for _ in 0..3000 {
//!     sim::tripod::command(sim.time(), &mut v);
//!     sim.step_command(&v);
//! }
//! println!("walked {:.2} m", sim.body_state().position[0]);
//! ```

#![warn(missing_docs)]

pub mod ax_bus;
pub mod contacts;
pub mod engine;
pub mod feet;
#[cfg(feature = "mujoco")]
mod mujoco;
mod rapier;
pub mod sensing;
pub mod t265;
pub mod terrain;
pub mod tripod;
pub mod world;

pub use engine::{Engine, EngineError};
pub use terrain::Terrain;
pub use world::{BodyState, DT, JointState, Sim};
