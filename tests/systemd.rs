//! A stack run as systemd runs it: `gaitctl up --prepare` writes its configuration, then each
//! process is started on its own with `NOTIFY_SOCKET` (and, for the loop's, `WATCHDOG_USEC`)
//! pointed at sockets of the test's. The HAL feeds its watchdog while it waits for a simulator
//! that is not there yet, and says `READY=1` only once it serves; `status`, `kill` and
//! `restart` find the processes without a supervisor; the stall hook stops the pings while
//! the process lives; SIGTERM brings `STOPPING=1`. Realtime, so one test in its binary.

mod common;

use common::TempDir;
use std::collections::BTreeMap;
use std::os::unix::net::UnixDatagram;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What one process told its notification socket, with when.
#[derive(Clone, Default)]
struct Told(Arc<Mutex<Vec<(Instant, String)>>>);

impl Told {
    fn listen(path: &Path) -> Told {
        let socket = UnixDatagram::bind(path).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let told = Told::default();
        let t = told.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            loop {
                if let Ok(n) = socket.recv(&mut buf) {
                    let text = String::from_utf8_lossy(&buf[..n]).into_owned();
                    t.0.lock().unwrap().push((Instant::now(), text));
                }
            }
        });
        told
    }

    fn all(&self) -> Vec<(Instant, String)> {
        self.0.lock().unwrap().clone()
    }

    fn pings_since(&self, t0: Instant) -> Vec<Instant> {
        self.all()
            .into_iter()
            .filter(|(t, m)| *t >= t0 && m.lines().any(|l| l == "WATCHDOG=1"))
            .map(|(t, _)| t)
            .collect()
    }

    fn first(&self, line: &str) -> Option<(Instant, String)> {
        self.all()
            .into_iter()
            .find(|(_, m)| m.lines().any(|l| l == line))
    }

    fn wait_for(&self, line: &str, within: Duration) -> (Instant, String) {
        let t0 = Instant::now();
        loop {
            if let Some(m) = self.first(line) {
                return m;
            }
            assert!(t0.elapsed() < within, "no {line} within {within:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// The processes of one stack, each started as its unit would start it.
struct Units {
    dir: PathBuf,
    domain: String,
    children: BTreeMap<&'static str, Child>,
    told: BTreeMap<&'static str, Told>,
}

const WATCHDOG_USEC: u64 = 1_000_000;

impl Units {
    fn start(&mut self, name: &'static str) {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"));
        cmd.args(["process", name, "--state-dir"])
            .arg(&self.dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log(&self.dir, name));
        if self.told.contains_key(name) {
            cmd.env("NOTIFY_SOCKET", self.dir.join(format!("{name}.notify")));
            if ["clock", "hal", "aic"].contains(&name) {
                cmd.env("WATCHDOG_USEC", WATCHDOG_USEC.to_string());
                cmd.env(
                    services::process::notify::STALL_HOOK_VAR,
                    self.dir.join(format!("stall-{name}")),
                );
            }
        }
        self.children.insert(name, cmd.spawn().unwrap());
    }

    fn gaitctl(&self, args: &[&str]) -> std::process::Output {
        let mut a = args.to_vec();
        a.extend_from_slice(&["--domain", &self.domain]);
        common::gaitctl(&a)
    }

    fn status(&self) -> serde_json::Value {
        let o = self.gaitctl(&["status", "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    }

    /// Waits for `name` to end (as systemd sees its main process end).
    fn ended(&mut self, name: &str) -> std::process::ExitStatus {
        let child = self.children.get_mut(name).unwrap();
        let t0 = Instant::now();
        loop {
            if let Some(s) = child.try_wait().unwrap() {
                return s;
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "{name} did not end");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Units {
    fn drop(&mut self) {
        for c in self.children.values_mut() {
            // SAFETY: our own children.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        for c in self.children.values_mut() {
            let _ = c.wait();
        }
        let _ = self.gaitctl(&["down"]);
    }
}

fn log(dir: &Path, name: &str) -> std::fs::File {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(format!("{name}.log")))
        .unwrap()
}

fn alive(status: &serde_json::Value, name: &str) -> bool {
    status["processes"]
        .as_array()
        .unwrap()
        .iter()
        .any(|p| p["name"] == name && p["alive"] == true)
}

#[test]
fn processes_run_as_systemd_runs_them_notify_feed_their_watchdog_and_answer_the_cli() {
    let tmp = TempDir::new("aicgait-systemd-t");
    let dir = tmp.to_path_buf();
    let domain = format!("t-sd-{}", std::process::id());
    let prepared = common::gaitctl(&[
        "up",
        "--prepare",
        "--sim",
        "--domain",
        &domain,
        "--state-dir",
        dir.to_str().unwrap(),
    ]);
    assert!(
        prepared.status.success(),
        "{}",
        String::from_utf8_lossy(&prepared.stderr)
    );
    assert!(dir.join("stack.json").is_file());
    let mut units = Units {
        dir: dir.clone(),
        domain,
        children: BTreeMap::new(),
        told: BTreeMap::new(),
    };
    for name in ["clock", "hal", "aic", "learner"] {
        let t = Told::listen(&dir.join(format!("{name}.notify")));
        units.told.insert(name, t);
    }

    // The HAL alone: nothing to serve, but its loop's idle passes feed the watchdog.
    let t0 = Instant::now();
    units.start("hal");
    std::thread::sleep(Duration::from_millis(2500));
    let hal = units.told["hal"].clone();
    let pings = hal.pings_since(t0);
    assert!(pings.len() >= 4, "{} pings in 2.5 s", pings.len());
    let widest = pings.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    assert!(
        widest < Duration::from_micros(WATCHDOG_USEC),
        "a gap of {widest:?} between pings"
    );
    assert!(hal.first("READY=1").is_none(), "READY before it serves");

    // The rest, one by one: the HAL serves once the simulator and the clock run.
    for name in ["sim", "pose", "learner", "aic", "clock"] {
        units.start(name);
    }
    let (ready_at, ready) = hal.wait_for("READY=1", Duration::from_secs(30));
    assert!(ready.contains("STATUS=running; tick "), "{ready}");
    units.told["learner"].wait_for("READY=1", Duration::from_secs(30));
    units.told["aic"].wait_for("READY=1", Duration::from_secs(30));
    assert!(ready_at > t0 + Duration::from_millis(2500));

    // status, kill and restart, with no supervisor: from the domain's node list.
    let t1 = Instant::now();
    let mut s = units.status();
    while !(["clock", "hal", "pose", "aic", "learner", "sim"]
        .iter()
        .all(|p| alive(&s, p)))
    {
        assert!(t1.elapsed() < Duration::from_secs(30), "{s:#}");
        std::thread::sleep(Duration::from_millis(100));
        s = units.status();
    }
    let learner_pid = units.children["learner"].id();
    let procs = s["processes"].as_array().unwrap();
    let shown = procs.iter().find(|p| p["name"] == "learner").unwrap();
    assert_eq!(shown["pid"], learner_pid, "{s:#}");
    let l = units.gaitctl(&["learner", "status", "--json"]);
    assert!(l.status.success(), "{}", String::from_utf8_lossy(&l.stderr));
    let k = units.gaitctl(&["kill", "learner"]);
    assert!(k.status.success(), "{}", String::from_utf8_lossy(&k.stderr));
    assert_eq!(units.ended("learner").signal(), Some(libc::SIGKILL));
    units.start("learner"); // systemd's Restart=always
    let r = units.gaitctl(&["restart", "aic"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(units.ended("aic").success(), "a clean stop on SIGTERM");
    let aic = units.told["aic"].clone();
    assert!(aic.first("STOPPING=1").is_some(), "the aic said it stops");
    units.start("aic");

    // The stall hook: the HAL's loop stops, the process does not, and neither do the pings of
    // anyone else; when it ends, the pings come back.
    let stall = dir.join("stall-hal");
    std::fs::write(&stall, b"").unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let stalled = Instant::now();
    std::thread::sleep(Duration::from_millis(2000));
    assert!(hal.pings_since(stalled).is_empty(), "a stalled loop pings");
    assert!(
        units
            .children
            .get_mut("hal")
            .unwrap()
            .try_wait()
            .unwrap()
            .is_none()
    );
    assert!(
        !units.told["clock"].pings_since(stalled).is_empty(),
        "the clock's own loop goes on pinging"
    );
    std::fs::remove_file(&stall).unwrap();
    let back = Instant::now();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(!hal.pings_since(back).is_empty(), "pings resume");

    // A clean stop says so.
    // SAFETY: our own child.
    unsafe { libc::kill(units.children["hal"].id() as i32, libc::SIGTERM) };
    units.ended("hal");
    assert!(hal.first("STOPPING=1").is_some());
}
