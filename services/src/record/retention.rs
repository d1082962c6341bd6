//! Recordings on a robot's disk: `gaitctl up --record-into ROOT` records each start of the
//! stack into a directory of its own under ROOT, named by its UTC start time, and `--retain-gb`
//! caps what ROOT holds: at each start the oldest runs go first, never the one starting.

use std::path::{Path, PathBuf};

/// A new run's directory under `root`: `2026-12-16T21-30-42Z` (UTC, sortable), a suffix
/// added when two starts share a second.
pub fn new_run_dir(root: &Path, unix_s: i64) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(root)?;
    let name = utc_name(unix_s);
    for n in 0.. {
        let dir = match n {
            0 => root.join(&name),
            n => root.join(format!("{name}-{n}")),
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    unreachable!("some suffix is free")
}

/// "2026-12-16T21-30-42Z".
///
/// ```
/// assert_eq!(services::record::retention::utc_name(0), "1970-01-01T00-00-00Z");
/// assert_eq!(services::record::retention::utc_name(1_797_456_642), "2026-12-16T21-30-42Z");
/// ```
pub fn utc_name(unix_s: i64) -> String {
    let (days, secs) = (unix_s.div_euclid(86_400), unix_s.rem_euclid(86_400));
    // Howard Hinnant's civil-from-days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}-{:02}-{:02}Z",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// Which runs to remove so that what stays fits `cap` bytes: the oldest first (the runs are
/// given oldest first), never `current`.
///
/// ```
/// use services::record::retention::to_remove;
/// let runs = [("a", 40), ("b", 40), ("c", 40), ("now", 10)];
/// assert_eq!(to_remove(&runs, 100, "now"), ["a"]);
/// assert_eq!(to_remove(&runs, 5, "now"), ["a", "b", "c"], "never the current run");
/// ```
pub fn to_remove<'a>(runs: &[(&'a str, u64)], cap: u64, current: &str) -> Vec<&'a str> {
    let mut total: u64 = runs.iter().map(|r| r.1).sum();
    let mut out = Vec::new();
    for (name, bytes) in runs {
        if total <= cap {
            break;
        }
        if *name != current {
            total -= bytes;
            out.push(*name);
        }
    }
    out
}

/// Applies the cap to `root`'s run directories (its subdirectories, by name, oldest first),
/// keeping `current`; returns what it removed.
pub fn apply(root: &Path, cap: u64, current: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut runs: Vec<(String, u64)> = Vec::new();
    for e in std::fs::read_dir(root)? {
        let e = e?;
        if e.file_type()?.is_dir() {
            runs.push((
                e.file_name().to_string_lossy().into_owned(),
                size(&e.path())?,
            ));
        }
    }
    runs.sort();
    let current = current
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let view: Vec<(&str, u64)> = runs.iter().map(|(n, b)| (n.as_str(), *b)).collect();
    let mut removed = Vec::new();
    for name in to_remove(&view, cap, &current) {
        let path = root.join(name);
        std::fs::remove_dir_all(&path)?;
        removed.push(path);
    }
    Ok(removed)
}

/// Bytes of the files under `dir`.
fn size(dir: &Path) -> std::io::Result<u64> {
    let mut total = 0;
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let meta = e.metadata()?;
        total += if meta.is_dir() {
            size(&e.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}
