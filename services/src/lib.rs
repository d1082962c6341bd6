//! The imperative shell around [`gait`]: everything that touches files. Later, the per-process
//! tasks and their shells live here too (docs/DESIGN.md §1).
//!
//! ```
//! let preset = services::presets::load("phantomx-sim").unwrap();
//! assert_eq!((preset.sizes.n, preset.sizes.m, preset.hyper.c), (18, 23, 4));
//! ```

pub mod atomic;
pub mod experiment;
pub mod files;
pub mod harness;
pub mod presets;
pub mod tasks;
