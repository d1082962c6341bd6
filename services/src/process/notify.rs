//! systemd's notification protocol (sd_notify(3), through the `sd-notify` crate), spoken by the
//! runner's loop itself: `READY=1` once the process serves, `STATUS=` lines beside its
//! heartbeat, `WATCHDOG=1` from the loop's own passes (idle ones included, never from another
//! thread, so a stalled loop stops the pings while the process lives) and `STOPPING=1` at a
//! clean stop. Without `NOTIFY_SOCKET` (`gaitctl up`, the harness) it sends nothing.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// A test hook: while the file this variable names exists, the loop stalls in its pass (the
/// process and its threads live on), so a test can see the watchdog's pings stop. Never set in
/// a unit file.
pub const STALL_HOOK_VAR: &str = "AICGAIT_TEST_STALL_FILE";

/// The pings per watchdog interval (`WATCHDOG_USEC`): systemd asks for at least two.
const PINGS_PER_INTERVAL: u32 = 3;

/// What the runner tells the service manager.
pub struct Notifier {
    enabled: bool,
    ping_every: Option<Duration>,
    last_ping: Option<Instant>,
    ready: bool,
    stall: Option<PathBuf>,
}

impl Notifier {
    /// From the environment systemd gives a `Type=notify` unit (`NOTIFY_SOCKET`, and with
    /// `WatchdogSec=` also `WATCHDOG_USEC` and `WATCHDOG_PID`).
    ///
    /// ```standalone_crate
    /// // A process of its own: it sets NOTIFY_SOCKET, as systemd does.
    /// use services::process::notify::Notifier;
    /// let path = std::env::temp_dir().join(format!("notify-doc-{}", std::process::id()));
    /// let manager = std::os::unix::net::UnixDatagram::bind(&path).unwrap();
    /// // SAFETY: set before any thread of this example starts.
    /// unsafe { std::env::set_var("NOTIFY_SOCKET", &path) };
    /// let mut n = Notifier::from_env();
    /// n.ready("tick 0");
    /// n.ready("tick 1"); // once only
    /// n.stopping();
    /// let mut buf = [0u8; 64];
    /// let got = manager.recv(&mut buf).unwrap();
    /// assert_eq!(&buf[..got], b"READY=1\nSTATUS=tick 0\n");
    /// let got = manager.recv(&mut buf).unwrap();
    /// assert_eq!(&buf[..got], b"STOPPING=1\n");
    /// std::fs::remove_file(&path).unwrap();
    /// ```
    pub fn from_env() -> Self {
        Notifier {
            enabled: std::env::var_os("NOTIFY_SOCKET").is_some(),
            ping_every: sd_notify::watchdog_enabled().map(|d| d / PINGS_PER_INTERVAL),
            last_ping: None,
            ready: false,
            stall: std::env::var_os(STALL_HOOK_VAR).map(PathBuf::from),
        }
    }

    /// Whether a service manager listens.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// One pass of the loop: the watchdog's ping when it is due (and the stall hook).
    pub fn pass(&mut self) {
        if let Some(file) = &self.stall {
            while file.exists() {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        let Some(every) = self.ping_every else {
            return;
        };
        if self.last_ping.is_none_or(|t| t.elapsed() >= every) {
            self.last_ping = Some(Instant::now());
            self.send(&[NotifyState::Watchdog]);
        }
    }

    /// `READY=1` (once), with what it does.
    pub fn ready(&mut self, status: &str) {
        if !self.ready {
            self.ready = true;
            self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
        }
    }

    /// Whether `READY=1` went out.
    pub fn is_ready(&self) -> bool {
        self.ready
    }

    /// A `STATUS=` line (`systemctl status` shows the last).
    pub fn status(&self, line: &str) {
        self.send(&[NotifyState::Status(line)]);
    }

    /// `STOPPING=1`: a clean stop begins.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }

    fn send(&self, states: &[NotifyState]) {
        if self.enabled {
            // A manager that went away cannot be told; the loop goes on regardless.
            let _ = sd_notify::notify(states);
        }
    }
}
