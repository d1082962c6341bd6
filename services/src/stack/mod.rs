//! The multi-process stack's plumbing (docs/DESIGN.md §2): frames through iceoryx2 shared
//! memory ([`bus`]) in a domain of its own ([`domain`]), the stack's configuration
//! ([`config`]) and its state directory, every file of which [`state_dir`] names. The processes
//! are built on it (`crate::process`), and the supervisor, the tools' client and the drills on
//! both (`crate::control`).

pub mod bus;
pub mod config;
pub mod domain;
pub mod state_dir;
