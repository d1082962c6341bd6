//! What the integration tests of `gaitctl` share: the repository root and the binary, run from it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh directory under the system's temp dir, removed when dropped, unless the test is
/// failing: then it stays for the post-mortem.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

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
    Command::new(env!("CARGO_BIN_EXE_gaitctl"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("gaitctl runs")
}
