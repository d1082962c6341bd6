//! Vendors' C libraries loaded at run time (`libloading`): no link-time dependency, so a
//! build runs where the library is absent and says clearly what it looked for and where.

use libloading::Library;

/// Why a library cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    /// Not found, or not loadable.
    #[error(
        "cannot load {what} from `{name}` (searched {searched}): {source}; install it or give its path in the robot file ({field})"
    )]
    Load {
        /// What it is ("HEBI's C library").
        what: &'static str,
        /// The name or path given.
        name: String,
        /// Where the loader looked.
        searched: String,
        /// The robot file's field that names it.
        field: &'static str,
        /// What the loader said.
        source: libloading::Error,
    },
    /// Loaded, but a function is missing (another version).
    #[error("{what} `{name}` has no `{symbol}`: {expected}")]
    Symbol {
        /// What it is.
        what: &'static str,
        /// The library.
        name: String,
        /// The function.
        symbol: &'static str,
        /// The version expected.
        expected: &'static str,
    },
}

/// Where the dynamic loader looks for a bare name (a path is taken as it is).
fn searched(name: &str) -> String {
    if name.contains('/') {
        return name.to_string();
    }
    let env = std::env::var("LD_LIBRARY_PATH").unwrap_or_default();
    let mut dirs: Vec<String> = env
        .split(':')
        .filter(|d| !d.is_empty())
        .map(str::to_string)
        .collect();
    dirs.extend(["/etc/ld.so.cache", "/lib", "/usr/lib", "/usr/local/lib"].map(String::from));
    dirs.join(", ")
}

/// A loaded library and its name, for messages.
pub struct Loaded {
    /// The library.
    pub lib: Library,
    /// Its name or path.
    pub name: String,
    what: &'static str,
    expected: &'static str,
}

impl Loaded {
    /// Loads `name` (a path or a name the dynamic loader searches for).
    pub fn open(
        what: &'static str,
        name: &str,
        field: &'static str,
        expected: &'static str,
    ) -> Result<Self, LibraryError> {
        // SAFETY: loading runs the library's initialisers; these are the vendors' libraries
        // (or the test stand-ins), named by the robot file's owner.
        let lib = unsafe { Library::new(name) }.map_err(|source| LibraryError::Load {
            what,
            name: name.into(),
            searched: searched(name),
            field,
            source,
        })?;
        Ok(Loaded {
            lib,
            name: name.into(),
            what,
            expected,
        })
    }

    /// A function of the library, as a plain function pointer of type `F`.
    ///
    /// # Safety
    /// `F` must be the C signature of `symbol`.
    pub unsafe fn function<F: Copy>(&self, symbol: &'static str) -> Result<F, LibraryError> {
        let name = format!("{symbol}\0");
        // SAFETY: the caller names the symbol's true signature.
        let f = unsafe { self.lib.get::<F>(name.as_bytes()) };
        f.map(|s| *s).map_err(|_| LibraryError::Symbol {
            what: self.what,
            name: self.name.clone(),
            symbol,
            expected: self.expected,
        })
    }
}
