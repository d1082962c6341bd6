//! Writing a file so that a crash leaves either the old file or the new one, never a torn mix:
//! a temporary file beside the target, fsync, rename over the target, fsync the directory.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Replaces `path` with `bytes` atomically. On error the target is untouched and the
/// temporary file is removed.
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        sync_dir(path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Creates `path` through a temporary file that `finish` renames into place; dropped without
/// `finish` (an error half way), it removes the temporary file, so no partial output is left.
pub struct AtomicFile {
    tmp: PathBuf,
    target: PathBuf,
    file: Option<io::BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (into a temporary file beside it).
    pub fn create(path: &Path) -> io::Result<Self> {
        let tmp = temp_path(path);
        let file = File::create(&tmp)?;
        Ok(AtomicFile {
            tmp,
            target: path.to_path_buf(),
            file: Some(io::BufWriter::with_capacity(1 << 20, file)),
        })
    }

    /// Where to write.
    pub fn writer(&mut self) -> &mut impl Write {
        self.file.as_mut().expect("not finished")
    }

    /// Flushes, fsyncs and renames the file into place.
    pub fn finish(mut self) -> io::Result<()> {
        let file = self
            .file
            .take()
            .expect("not finished")
            .into_inner()
            .map_err(|e| e.into_error())?;
        file.sync_all()?;
        fs::rename(&self.tmp, &self.target)?;
        sync_dir(&self.target)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.is_some() {
            self.file = None;
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp.{}", std::process::id()))
}

fn sync_dir(path: &Path) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    File::open(dir)?.sync_all()
}

/// A thread that writes each file content it is handed to `path`, atomically (see [`write`]):
/// a status file's fsync never stalls a process's loop. It ends when the sender is dropped;
/// `who` names the process in its complaints.
pub fn writer_thread(
    path: std::path::PathBuf,
    who: &'static str,
) -> std::sync::mpsc::Sender<Vec<u8>> {
    let (tx, rx) = std::sync::mpsc::channel::<Vec<u8>>();
    std::thread::spawn(move || {
        for bytes in rx {
            if let Err(e) = write(&path, &bytes) {
                eprintln!("{who}: cannot write {}: {e}", path.display());
            }
        }
    });
    tx
}

/// A status file a process rewrites off its loop (`pose.json`, `deadman.json`): a value is
/// handed to its [`writer_thread`] when it differs from the last one written, at most once a
/// second, so an offer at every tick costs a comparison and a clock read.
pub struct StatusFile<T> {
    out: std::sync::mpsc::Sender<Vec<u8>>,
    saved: Option<(std::time::Instant, T)>,
}

impl<T: serde::Serialize + PartialEq + Clone> StatusFile<T> {
    /// The file at `path`, written by a thread of its own; `who` names the process.
    pub fn new(path: std::path::PathBuf, who: &'static str) -> Self {
        StatusFile {
            out: writer_thread(path, who),
            saved: None,
        }
    }

    /// Writes `value` if it is the first, or changed and the last write is a second old.
    pub fn offer(&mut self, value: &T) {
        let now = std::time::Instant::now();
        let due = self.saved.as_ref().is_none_or(|(at, last)| {
            last != value && now - *at >= std::time::Duration::from_secs(1)
        });
        if due {
            let json = serde_json::to_vec_pretty(value).expect("a status serialises");
            let _ = self.out.send(json);
            self.saved = Some((now, value.clone()));
        }
    }
}
