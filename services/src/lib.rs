//! The imperative shell around [`gait`]: the per-process tasks ([`tasks`]), the in-process
//! harness, the multi-process stack over iceoryx2 ([`stack`]), and everything that touches files
//! (docs/DESIGN.md §1).
//!
//! ```
//! let preset = services::presets::load("phantomx-sim").unwrap();
//! assert_eq!((preset.sizes.n, preset.sizes.m, preset.hyper.c), (18, 23, 4));
//! ```

pub mod atomic;
pub mod experiment;
pub mod files;
pub mod harness;
pub mod journal;
pub mod presets;
pub mod stack;
pub mod tasks;
pub mod testing;
