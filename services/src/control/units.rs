//! What systemd runs (`gaitctl install-units`, docs/DEPLOY.md §9): the units of
//! deploy/systemd/ (built into the binary), rendered for a `gaitctl` binary, the one user the
//! stack runs as and an installation root, with the configuration's template beside them.

use std::path::{Path, PathBuf};

/// The units, as deploy/systemd/ holds them.
pub const UNITS: [(&str, &str); 9] = [
    (
        "aicgait.target",
        include_str!("../../../deploy/systemd/aicgait.target"),
    ),
    (
        "aicgait-prepare.service",
        include_str!("../../../deploy/systemd/aicgait-prepare.service"),
    ),
    (
        "aicgait-clock.service",
        include_str!("../../../deploy/systemd/aicgait-clock.service"),
    ),
    (
        "aicgait-hal.service",
        include_str!("../../../deploy/systemd/aicgait-hal.service"),
    ),
    (
        "aicgait-pose.service",
        include_str!("../../../deploy/systemd/aicgait-pose.service"),
    ),
    (
        "aicgait-aic.service",
        include_str!("../../../deploy/systemd/aicgait-aic.service"),
    ),
    (
        "aicgait-learner.service",
        include_str!("../../../deploy/systemd/aicgait-learner.service"),
    ),
    (
        "aicgait-recorder.service",
        include_str!("../../../deploy/systemd/aicgait-recorder.service"),
    ),
    (
        "aicgait-sim.service",
        include_str!("../../../deploy/systemd/aicgait-sim.service"),
    ),
];

/// The real-time drop-ins (deploy/systemd/realtime/).
pub const REALTIME: [(&str, &str); 6] = [
    (
        "aicgait-clock.service.d/realtime.conf",
        include_str!("../../../deploy/systemd/realtime/aicgait-clock.service.d/realtime.conf"),
    ),
    (
        "aicgait-aic.service.d/realtime.conf",
        include_str!("../../../deploy/systemd/realtime/aicgait-aic.service.d/realtime.conf"),
    ),
    (
        "aicgait-hal.service.d/realtime.conf",
        include_str!("../../../deploy/systemd/realtime/aicgait-hal.service.d/realtime.conf"),
    ),
    (
        "aicgait-pose.service.d/realtime.conf",
        include_str!("../../../deploy/systemd/realtime/aicgait-pose.service.d/realtime.conf"),
    ),
    (
        "aicgait-learner.service.d/realtime.conf",
        include_str!("../../../deploy/systemd/realtime/aicgait-learner.service.d/realtime.conf"),
    ),
    (
        "aicgait-recorder.service.d/realtime.conf",
        include_str!("../../../deploy/systemd/realtime/aicgait-recorder.service.d/realtime.conf"),
    ),
];

/// The configuration's template (deploy/systemd/aicgait.env).
pub const ENV_FILE: &str = include_str!("../../../deploy/systemd/aicgait.env");

/// One file of an installation, and whether an existing one is kept (the operator's
/// configuration).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnitFile {
    /// Where it goes.
    pub path: PathBuf,
    /// What it holds.
    pub text: String,
    /// An existing file stays as it is.
    pub keep_existing: bool,
}

/// Where an installation under a root puts things.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    /// `ROOT/etc/systemd/system`.
    pub units: PathBuf,
    /// `ROOT/etc/aicgait`: the configuration and the robot file.
    pub config: PathBuf,
    /// `ROOT/var/lib/aicgait`: the stack's state directory.
    pub state: PathBuf,
}

impl Layout {
    /// The layout under `root`.
    pub fn under(root: &Path) -> Layout {
        Layout {
            units: root.join("etc/systemd/system"),
            config: root.join("etc/aicgait"),
            state: root.join("var/lib/aicgait"),
        }
    }
}

/// The units (and with `realtime` the real-time drop-ins) for the binary `exe` run as `user`
/// in `layout`, and the configuration's template.
///
/// ```
/// let layout = services::control::units::Layout::under("/opt/robot".as_ref());
/// let files = services::control::units::render("/usr/bin/gaitctl".as_ref(), "aicgait", &layout, false);
/// assert!(files.iter().any(|f| f.path.ends_with("aicgait.target")));
/// assert!(files.iter().all(|f| !f.text.contains("@GAITCTL@")));
/// ```
pub fn render(exe: &Path, user: &str, layout: &Layout, realtime: bool) -> Vec<UnitFile> {
    let fill = |text: &str| {
        text.replace("@GAITCTL@", &exe.to_string_lossy())
            .replace("@USER@", user)
            .replace("@CONFIG_DIR@", &layout.config.to_string_lossy())
            .replace("@STATE_DIR@", &layout.state.to_string_lossy())
    };
    let mut out: Vec<UnitFile> = UNITS
        .iter()
        .chain(if realtime { &REALTIME[..] } else { &[] })
        .map(|(name, text)| UnitFile {
            path: layout.units.join(name),
            text: fill(text),
            keep_existing: false,
        })
        .collect();
    out.push(UnitFile {
        path: layout.config.join("aicgait.env"),
        text: fill(ENV_FILE),
        keep_existing: true,
    });
    out
}
