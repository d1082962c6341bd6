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

/// What the independent reader of recordings (`scripts/check-recording.py`: Foxglove's Python
/// `mcap` package and a JSON Schema validator, none of our code) says of `args`.
pub fn independent_reader(args: &[&str]) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/check-recording.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "the independent reader failed (it needs the Python packages that scripts/test installs in target/test-env: run scripts/test once, then put target/test-env/bin first on PATH): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the reader prints JSON")
}

/// The walking preset with a short bootstrap (one increment of 12 babbling and 2 tracking
/// periods): the rules' tests, in the stack's crate and the harness's.
pub fn short_preset() -> gait::Preset {
    let mut p = crate::presets::load(crate::presets::WALKING).expect("a shipped preset");
    p.bootstrap.increments = 1;
    p.bootstrap.babble_periods = 12;
    p.bootstrap.track_periods = 2;
    p
}
