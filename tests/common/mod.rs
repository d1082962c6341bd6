//! What the integration tests of `gaitctl` share: the repository root and the binary, run from it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub use services::testing::TempDir;

pub mod stack;

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// `gaitctl ARGS` from the repository root, as a user runs it.
pub fn gaitctl(args: &[&str]) -> Output {
    gaitctl_in(&root(), args)
}

/// `gaitctl ARGS` run from `dir`.
pub fn gaitctl_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("gaitctl runs")
}
