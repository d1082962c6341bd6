//! A domain keeps one stack apart from every other on the machine: its own iceoryx2 prefix and
//! root path (shared/notes/iceoryx2.md, "Isolation"), so parallel tests and experiments never
//! see each other's services or nodes.

use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::path::PathBuf;

/// An iceoryx2 domain of one stack.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

/// A name that cannot be a domain's.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("domain name `{0}`: expected 1 to {MAX_NAME} of a-z, 0-9, '-' and '_'")]
pub struct DomainNameError(pub String);

/// The longest domain name: a process's wake-up listener is a Unix socket whose path (at most
/// 108 bytes) holds the name twice, in the root path and the prefix; with 23 characters every
/// process of the stack failed to start ("ListenerCreateError::ResourceCreationFailed").
pub const MAX_NAME: usize = 22;

impl Domain {
    /// The domain of this name (1 to [`MAX_NAME`] of a-z, 0-9, '-' and '_').
    ///
    /// ```
    /// use services::stack::domain::Domain;
    /// assert!(Domain::new("robot").is_ok());
    /// assert!(Domain::new(&"x".repeat(23)).is_err(), "its listener's socket path would not fit");
    /// ```
    pub fn new(name: &str) -> Result<Self, DomainNameError> {
        let ok = !name.is_empty()
            && name.len() <= MAX_NAME
            && name
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_');
        if ok {
            Ok(Domain { name: name.into() })
        } else {
            Err(DomainNameError(name.into()))
        }
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Prefix of every shared-memory file of this domain in /dev/shm.
    pub fn prefix(&self) -> String {
        format!("aicgait_{}_", self.name)
    }

    /// iceoryx2's root path for this domain (node and service records).
    pub fn root(&self) -> PathBuf {
        PathBuf::from(format!("/tmp/aicgait-iox2/{}/", self.name))
    }

    /// iceoryx2's configuration for it: its prefix and root path.
    pub fn iceoryx2_config(&self) -> Config {
        let mut cfg = Config::default();
        cfg.global.prefix =
            FileName::new(self.prefix().as_bytes()).expect("domain names make valid file names");
        cfg.global.set_root_path(
            &Path::new(self.root().to_string_lossy().as_bytes()).expect("a valid root path"),
        );
        cfg
    }

    /// The domain's iceoryx2 configuration as a file (`iceoryx2.toml`), for iceoryx2's own
    /// tools: `iox2 service list`, `iox2 node list`, `iox2 service hz` see the stack's services
    /// with it (docs/DEPLOY.md, "Looking at a live robot").
    ///
    /// ```
    /// let d = services::stack::domain::Domain::new("lab").unwrap();
    /// let back: iceoryx2::config::Config = toml::from_str(&d.iceoryx2_toml()).unwrap();
    /// assert_eq!(back, d.iceoryx2_config());
    /// ```
    pub fn iceoryx2_toml(&self) -> String {
        toml::to_string(&self.iceoryx2_config()).expect("iceoryx2's configuration serialises")
    }

    /// The files this domain left in /dev/shm and its root path.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let prefix = self.prefix();
        if let Ok(dir) = std::fs::read_dir("/dev/shm") {
            for e in dir.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    out.push(e.path());
                }
            }
        }
        if self.root().exists() {
            out.push(self.root());
        }
        out
    }

    /// Removes everything of this domain from /dev/shm and its root path. Only call it when no
    /// process of the domain is alive.
    pub fn remove_all(&self) -> std::io::Result<()> {
        for p in self.leftovers() {
            if p.is_dir() {
                std::fs::remove_dir_all(&p)?;
            } else {
                std::fs::remove_file(&p)?;
            }
        }
        Ok(())
    }

    /// The stack's processes alive in this domain, from iceoryx2's node list (each node is named
    /// after its process and records its pid): what runs whether or not a supervisor does.
    pub fn live_processes(&self) -> Vec<(ipc_schema::Process, u32)> {
        let cfg = self.iceoryx2_config();
        // A node that is being created or removed while the list is read fails the whole
        // listing: read it again.
        for _ in 0..20 {
            let mut live = Vec::new();
            let listed = Node::<ipc::Service>::list(&cfg, |state| {
                if let NodeState::Alive(view) = &state
                    && let Some(details) = view.details()
                    && let Some(p) = ipc_schema::Process::from_name(details.name().as_str())
                    && let Ok(pid) = view.id().pid::<ipc::Service>()
                {
                    live.push((p, pid.value() as u32));
                }
                CallbackProgression::Continue
            });
            if listed.is_ok() {
                live.sort_by_key(|(p, _)| *p as u32);
                return live;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        Vec::new()
    }

    /// Removes the records of dead nodes of this domain (a SIGKILLed process leaves its ports
    /// behind until someone does).
    pub fn cleanup_dead_nodes(&self) -> usize {
        let cfg = self.iceoryx2_config();
        let mut dead = Vec::new();
        let _ = Node::<ipc::Service>::list(&cfg, |state| {
            if let NodeState::Dead(view) = state {
                dead.push(view);
            }
            CallbackProgression::Continue
        });
        dead.into_iter()
            .filter(|view| view.clone().try_remove_stale_resources().is_ok())
            .count()
    }
}
