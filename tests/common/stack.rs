//! A stack brought up by `gaitctl up --sim --clock lockstep` in a domain of its own, for the
//! tests that drive one.
#![allow(dead_code)]

use super::{TempDir, gaitctl, root};
use services::process::aic::FinalReport;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A stack brought up by `gaitctl up` in its own domain and state directory; brought down
/// (and checked for leftovers) when dropped.
pub struct TestStack {
    pub domain: String,
    pub dir: PathBuf,
    pub up: Child,
    /// The state directory when this stack made it: removed after `down`.
    owned: Option<TempDir>,
}

impl TestStack {
    pub fn start(name: &str, extra: &[&str]) -> TestStack {
        let dir = TempDir::new(&format!("aicgait-stack-t-{name}"));
        let mut stack = Self::start_in(name, &dir, extra);
        stack.owned = Some(dir);
        stack
    }

    /// Up in `dir` as it is (a stack continuing from what an earlier one left there).
    pub fn start_in(name: &str, dir: &Path, extra: &[&str]) -> TestStack {
        let domain = format!("t-{name}-{}", std::process::id());
        let mut args = vec![
            "up",
            "--sim",
            "--clock",
            "lockstep",
            "--domain",
            &domain,
            "--state-dir",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        // The supervisor's own lines are not read: no pipe that could fill up and block it.
        let up = Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
            .args(&args)
            .current_dir(root())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("gaitctl up starts");
        TestStack {
            domain,
            dir: dir.to_path_buf(),
            up,
            owned: None,
        }
    }

    pub fn cmd(&self, args: &[&str]) -> Output {
        let mut a = args.to_vec();
        a.extend_from_slice(&["--domain", &self.domain]);
        gaitctl(&a)
    }

    pub fn try_status(&self) -> Option<serde_json::Value> {
        let o = self.cmd(&["status", "--json"]);
        o.status
            .success()
            .then(|| serde_json::from_slice(&o.stdout).expect("status prints JSON"))
    }

    pub fn status(&self) -> serde_json::Value {
        self.try_status().expect("the stack is up")
    }

    /// Polls `status` until `pred` holds (the stack runs much faster than real time, so a few
    /// seconds of wall time are thousands of ticks).
    pub fn wait_for(
        &self,
        what: &str,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let t0 = Instant::now();
        loop {
            // Before the supervisor has registered, there is no stack to ask.
            let s = self.try_status().unwrap_or_default();
            if !s.is_null() && pred(&s) {
                return s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "timed out waiting for {what}; last status {s:#}\nlogs: {}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    pub fn logs(&self) -> String {
        let mut out = String::new();
        for p in ["clock", "hal", "pose", "aic", "learner", "sim"] {
            let text =
                std::fs::read_to_string(self.dir.join(format!("logs/{p}.log"))).unwrap_or_default();
            out += &format!("\n== {p}\n{text}");
        }
        out
    }

    /// Waits for an `--until-tick` stack to finish on its own.
    pub fn wait_finished(&mut self) -> FinalReport {
        let t0 = Instant::now();
        loop {
            if let Some(status) = self.up.try_wait().unwrap() {
                assert!(status.success(), "gaitctl up failed: {}", self.logs());
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(120),
                "stack did not finish: {}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        self.assert_no_leftovers();
        serde_json::from_slice(&std::fs::read(self.dir.join("aic-final.json")).unwrap()).unwrap()
    }

    pub fn assert_no_leftovers(&self) {
        let d = services::stack::domain::Domain::new(&self.domain).unwrap();
        assert_eq!(
            d.leftovers(),
            Vec::<PathBuf>::new(),
            "shared memory left behind"
        );
    }
}

impl Drop for TestStack {
    fn drop(&mut self) {
        if self.up.try_wait().ok().flatten().is_none() {
            let _ = self.cmd(&["down"]);
            let _ = self.up.wait();
        }
    }
}
