//! The `clock` process: the tick source of the stack. Lockstep: tick k + 1 starts when the HAL
//! and the pose reader have both published the state that becomes γ_{k+1}. Realtime: tick k is
//! due at t0 + k·Δt (absolute deadlines); after an overrun it skips to the tick that is due and
//! counts the ticks it missed, so k and p follow wall time and never drift.

pub mod lateness;
pub mod shell;
pub mod task;

pub use task::{Clock, DT_NS, Readiness, RealtimeGrid};
