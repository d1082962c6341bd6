//! One task per process (docs/DESIGN.md §1–2), each a plain step function over frames: the
//! multi-process stack wraps each in a process shell; the in-process harness
//! ([`crate::harness`]) wires them directly. Nothing here knows whether it shares a process.

pub mod aic;
pub mod clock;
pub mod hal;
pub mod learner;
pub mod pose;
