//! The multi-process stack's plumbing (docs/DESIGN.md §2): frames through iceoryx2 shared
//! memory ([`bus`]) in a domain of its own ([`domain`]), the stack's configuration
//! ([`config`]), the supervisor that starts, watches and restarts the processes
//! ([`supervisor`]), how tools talk to a running stack ([`client`]) and drill faults on it ([`drill`]). The processes
//! themselves are in [`crate::process`].

pub mod bus;
pub mod client;
pub mod config;
pub mod domain;
pub mod drill;
pub mod supervisor;
