//! Helpers for this workspace's tests (not part of the API).

use std::path::{Path, PathBuf};

/// A fresh directory `<temp>/<name>-<pid>`, removed when dropped, unless the thread is
/// panicking (a failing test): then it stays for the post-mortem.
pub struct TempDir(PathBuf);

impl TempDir {
    /// A new directory `<tmp>/<name>-<n>`.
    pub fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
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
