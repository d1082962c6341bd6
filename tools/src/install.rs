//! `gaitctl install-units`: the systemd units of deploy/systemd/ for this binary, a user, and
//! an installation root; the configuration's template and the robot file beside them.

use crate::error::CliError;
use clap::Args;
use services::control::units::{Layout, UnitFile, render};
use std::path::{Path, PathBuf};

/// `gaitctl install-units`.
#[derive(Args)]
pub struct InstallArgs {
    /// The root everything goes under and the units name: units in PREFIX/etc/systemd/system,
    /// configuration in PREFIX/etc/aicgait, state in PREFIX/var/lib/aicgait.
    #[arg(long, default_value = "/")]
    pub prefix: PathBuf,
    /// The one user the whole stack runs as (its shared memory is that user's only).
    #[arg(long, default_value = "aicgait")]
    pub user: String,
    /// Copy this robot file to the configuration (robot.toml), unless one is there.
    #[arg(long, value_name = "FILE.toml")]
    pub robot: Option<PathBuf>,
    /// Also the opt-in real-time drop-ins: SCHED_FIFO in tick order, memory locked, the loop's
    /// CPU apart from the learner's.
    #[arg(long)]
    pub realtime: bool,
    /// Print what it would write, and write nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// `gaitctl install-units`.
pub fn run(a: InstallArgs) -> Result<(), CliError> {
    let exe = std::env::current_exe()
        .and_then(std::fs::canonicalize)
        .map_err(|e| CliError::other(format!("cannot find the gaitctl binary: {e}")))?;
    let root = std::path::absolute(&a.prefix)
        .map_err(|e| CliError::input(format!("--prefix {}: {e}", a.prefix.display())))?;
    let layout = Layout::under(&root);
    let mut out = render(&exe, &a.user, &layout, a.realtime);
    if let Some(robot) = &a.robot {
        let text = std::fs::read_to_string(robot)
            .map_err(|e| CliError::input(format!("--robot {}: {e}", robot.display())))?;
        hal::robot::RobotFile::parse(robot, &text).map_err(CliError::input)?;
        out.push(UnitFile {
            path: layout.config.join("robot.toml"),
            text,
            keep_existing: true,
        });
    }
    if a.dry_run {
        for o in &out {
            print!("==> {}\n{}", o.path.display(), o.text);
        }
        return Ok(());
    }
    for o in &out {
        write(o)?;
    }
    create_state_dir(&layout.state, &a.user)?;
    println!(
        "then: systemctl daemon-reload && systemctl enable --now aicgait.target (docs/DEPLOY.md, \"systemd\")"
    );
    Ok(())
}

fn write(o: &UnitFile) -> Result<(), CliError> {
    let fail =
        |e: std::io::Error| CliError::other(format!("cannot write {}: {e}", o.path.display()));
    if o.keep_existing && o.path.exists() {
        println!("kept {} (already there)", o.path.display());
        return Ok(());
    }
    std::fs::create_dir_all(o.path.parent().expect("has a parent")).map_err(fail)?;
    std::fs::write(&o.path, &o.text).map_err(fail)?;
    println!("wrote {}", o.path.display());
    Ok(())
}

/// The state directory, owned by the stack's user when we may give it away (root).
fn create_state_dir(state: &Path, user: &str) -> Result<(), CliError> {
    std::fs::create_dir_all(state)
        .map_err(|e| CliError::other(format!("cannot create {}: {e}", state.display())))?;
    let name = std::ffi::CString::new(user).map_err(|_| CliError::input("--user: a NUL byte"))?;
    // SAFETY: getpwnam reads the user database; the record is copied out at once.
    let ids = unsafe {
        let pw = libc::getpwnam(name.as_ptr());
        (!pw.is_null()).then(|| ((*pw).pw_uid, (*pw).pw_gid))
    };
    match ids {
        Some((uid, gid)) => {
            let path = std::ffi::CString::new(state.as_os_str().as_encoded_bytes())
                .map_err(|_| CliError::input("a state directory with a NUL byte"))?;
            // SAFETY: chown of a path we own; failure (not root) is reported, not fatal.
            if unsafe { libc::chown(path.as_ptr(), uid, gid) } != 0 {
                eprintln!(
                    "install-units: {} stays yours ({}): chown it to `{user}`",
                    state.display(),
                    std::io::Error::last_os_error()
                );
            }
        }
        None => eprintln!(
            "install-units: no user `{user}` yet: `useradd --system --groups dialout,plugdev {user}`, then chown {}",
            state.display()
        ),
    }
    println!("state in {}", state.display());
    Ok(())
}
