//! Files shipped inside the binary (the robot files of `robots/`, the presets of `config/`), so
//! that a name works from any directory: one rule for naming a shipped file or a file of yours.

use std::path::{Path, PathBuf};

/// A folder of files built into the binary, by name.
#[derive(Clone, Copy, Debug)]
pub struct Shipped {
    /// The folder in the repository, e.g. `robots`: shipped files are named `DIR/NAME.toml` in
    /// errors.
    pub dir: &'static str,
    /// (name, text) of each.
    pub files: &'static [(&'static str, &'static str)],
}

/// What a name or path refers to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Found {
    /// A file of yours, to be read.
    File(PathBuf),
    /// A shipped file: how errors name it, and its text.
    Shipped {
        /// `DIR/NAME.toml`.
        path: PathBuf,
        /// Its text.
        text: &'static str,
    },
}

impl Shipped {
    /// A path (anything with a `/` or ending `.toml`) or a shipped name; `None` for a name
    /// that is not shipped.
    ///
    /// ```
    /// let robots = hal::shipped::Shipped { dir: "robots", files: &[("phantomx", "…")] };
    /// assert!(matches!(robots.find("phantomx"), Some(hal::shipped::Found::Shipped { .. })));
    /// assert!(matches!(robots.find("./mine.toml"), Some(hal::shipped::Found::File(_))));
    /// assert_eq!(robots.find("daisy"), None);
    /// ```
    pub fn find(&self, name_or_path: &str) -> Option<Found> {
        if name_or_path.ends_with(".toml") || name_or_path.contains('/') {
            return Some(Found::File(PathBuf::from(name_or_path)));
        }
        self.files
            .iter()
            .find(|(n, _)| *n == name_or_path)
            .map(|(name, text)| Found::Shipped {
                path: Path::new(self.dir).join(format!("{name}.toml")),
                text,
            })
    }

    /// The shipped names, comma-separated, for an error that lists them.
    pub fn names(&self) -> String {
        self.files
            .iter()
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join(", ")
    }
}
