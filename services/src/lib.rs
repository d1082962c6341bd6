//! The imperative shell around [`gait`]: the stack's processes ([`process`]: one folder each,
//! its task and its shell side by side, and the runner that drives them), the in-process harness
//! that runs the same tasks, the multi-process stack's plumbing over iceoryx2 ([`stack`]), and
//! everything that touches files (docs/DESIGN.md §1).
//!
//! ```
//! let preset = services::presets::load("phantomx-sim").unwrap();
//! assert_eq!((preset.sizes.n, preset.sizes.m, preset.hyper.c), (18, 23, 4));
//! ```

#![warn(missing_docs)]

pub mod atomic;
pub mod control;
pub mod faults;
pub mod files;
pub mod journal;
pub mod presets;
pub mod process;
pub mod record;
pub mod replay;
pub mod resume;
pub mod scenario;
pub mod stack;
#[cfg(feature = "testing")]
pub mod testing;
