//! The realtime stack (one test in this binary, so it runs alone): the learner is SIGKILLed and
//! restarted 5 times within a minute while the robot babbles, and the 10 ms loop does not notice;
//! then a drill: the learner frozen for 3 s and the middle leg paralysed for 30 s, and again the
//! loop does not notice, while status shows each fault's start and end. The whole run is
//! recorded (`--record`), with an aic SIGKILLed at the end, and the recording replays bit for
//! bit: learner kills and freeze, the aic's restart and the paralysis in it (the run ends
//! babbling: no model joins within it).
//! Asserted in counts the processes keep (ticks, skipped ticks, ticks without a command), each
//! compared with a minute without kills on the same stack. This machine stalls at times, kills or
//! not: a trial is such a pair of minutes, and the bar must hold in one of two trials; the drill
//! likewise, in one of two drills (one host stall of the aic is 5 ticks without a command).

mod common;
use common::{TempDir, gaitctl, root};

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn status(domain: &str) -> Option<serde_json::Value> {
    let o = gaitctl(&["status", "--json", "--domain", domain]);
    o.status
        .success()
        .then(|| serde_json::from_slice(&o.stdout).unwrap())
}

fn counts(s: &serde_json::Value) -> (u64, u64, u64) {
    let p = |n: &str| {
        s["processes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == n)
            .unwrap()
            .clone()
    };
    (
        p("clock")["last_tick"].as_u64().unwrap_or(0),
        p("clock")["deadline_misses"].as_u64().unwrap_or(0),
        p("hal")["deadline_misses"].as_u64().unwrap_or(0),
    )
}

#[test]
fn killing_freezing_the_learner_and_a_paralysis_do_not_disturb_the_10_ms_loop() {
    let domain = format!("t-rt-{}", std::process::id());
    let dir = TempDir::new("aicgait-stack-rt");
    let rec = TempDir::new("aicgait-stack-rt-rec");
    let mut up = Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
        .args([
            "up",
            "--sim",
            "--clock",
            "realtime",
            "--domain",
            &domain,
            "--record",
            rec.to_str().unwrap(),
            "--state-dir",
        ])
        .arg(&*dir)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let start = loop {
        if let Some(s) = status(&domain)
            && s["hal"]["state"] == "Running"
            && s["tick"].as_u64().is_some_and(|t| t > 200)
        {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the stack did not come up"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    // Host stalls come and go (tens of ms, now and then): a trial is a quiet minute and a minute
    // with 5 kills; up to 2 trials, and the bar must hold in one of them.
    let mut outcomes: Vec<Trial> = Vec::new();
    let mut before = start;
    let mut kills = 0;
    for _trial in 0..2 {
        std::thread::sleep(Duration::from_secs(60));
        let quiet = status(&domain).unwrap();
        for _ in 0..5 {
            std::thread::sleep(Duration::from_secs(11));
            assert!(
                gaitctl(&["kill", "learner", "--domain", &domain])
                    .status
                    .success()
            );
            kills += 1;
        }
        std::thread::sleep(Duration::from_secs(5));
        let killed = status(&domain).unwrap();
        let trial = judge(&dir, &before, &quiet, &killed);
        eprintln!("{}", trial.text);
        let ok = trial.ok;
        outcomes.push(trial);
        before = killed;
        if ok {
            break;
        }
    }
    let quiet = outcomes.last().unwrap();
    // A drill lasts about 40 s: no more than a quiet interval of that length, give or take 2.
    let bar = |misses: u64, per_minute: u64| misses as f64 <= per_minute as f64 * 40.0 / 60.0 + 2.0;
    let mut drills = Vec::new();
    for _attempt in 0..2 {
        let (misses, gaps, text) = drill(&domain, &dir);
        eprintln!("drill: {text}");
        let ok = bar(misses, quiet.misses) && bar(gaps, quiet.gaps);
        drills.push((ok, text));
        if ok {
            break;
        }
    }
    let last = status(&domain).unwrap();
    // The aic SIGKILLed: the supervisor restarts it from its checkpoint.
    assert!(
        gaitctl(&["kill", "aic", "--domain", &domain])
            .status
            .success()
    );
    std::thread::sleep(Duration::from_secs(4));
    let _ = gaitctl(&["down", "--domain", &domain]);
    let _ = up.wait();
    let out = gaitctl(&["replay", rec.to_str().unwrap(), "--verify", "--json"]);
    assert!(
        out.status.success(),
        "the realtime recording replays: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("replay --verify: {v}");
    assert!(v["incarnations"].as_u64().unwrap() >= 2, "{v}");
    assert!(
        v["bus_commands"].as_u64().unwrap() * 10 >= v["commands"].as_u64().unwrap() * 9,
        "most commands also caught on the bus: {v}"
    );
    let learner = last["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "learner")
        .unwrap()
        .clone();
    assert_eq!(learner["restarts"], kills, "every kill restarted");
    assert!(quiet.ok, "no trial met the bar: {outcomes:#?}");
    assert!(
        drills.last().unwrap().0,
        "both drills disturbed the loop: {drills:#?} (quiet: {})",
        quiet.text
    );
}

fn fault(domain: &str, args: &[&str]) -> String {
    let mut a = vec!["fault"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["--domain", domain]);
    let o = gaitctl(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Overruns in ticks (a, b] as the clock logs them, one line per overrun, and overruns within
/// 10 ticks of each other as one stall: a host stall of 100 ms is one miss of 10 ticks.
fn stalls_between(dir: &Path, a: u64, b: u64) -> usize {
    let log = std::fs::read_to_string(dir.join("logs/clock.log")).unwrap_or_default();
    let mut stalls: Vec<u64> = Vec::new();
    for k in log.lines().filter_map(|l| {
        l.strip_prefix("clock: tick ")?
            .split(':')
            .next()?
            .parse::<u64>()
            .ok()
    }) {
        if stalls.last().is_none_or(|&l| k > l + 10) {
            stalls.push(k);
        }
    }
    stalls.iter().filter(|&&k| k > a && k <= b).count()
}

/// The learner frozen 3 s and L2 paralysed 30 s: (overruns, ticks without a command, what
/// was seen). Status shows both faults, with their start and end.
fn drill(domain: &str, dir: &Path) -> (u64, u64, String) {
    let before = status(domain).unwrap();
    let (k0, _, h0) = counts(&before);
    let thawed_before = before["thawed"].as_array().map_or(0, Vec::len);
    let frozen = fault(domain, &["freeze", "learner", "--for", "3s"]);
    assert!(frozen.contains("frozen for 3.00 s"), "{frozen}");
    let paralysed = fault(domain, &["paralyse", "--leg", "L2", "--for", "30s"]);
    let during = status(domain).unwrap();
    let last = |s: &serde_json::Value, key: &str| s[key].as_array().unwrap().last().cloned();
    let entry = last(&during, "faults").unwrap();
    assert_eq!(entry["kind"], "paralyse", "{during:#}");
    assert_eq!(entry["active"], true);
    let start = entry["start_tick"].as_u64().unwrap();
    assert_eq!(entry["end_tick"].as_u64(), Some(start + 3000));
    assert!(
        during["frozen"].as_array().unwrap().len() == 1
            || during["thawed"].as_array().unwrap().len() == thawed_before + 1,
        "the freeze shows: {during:#}"
    );
    std::thread::sleep(Duration::from_secs(36));
    let after = status(domain).unwrap();
    let (k1, _, h1) = counts(&after);
    assert_eq!(
        last(&after, "faults").unwrap()["active"],
        false,
        "the paralysis ended"
    );
    let thawed = &last(&after, "thawed").unwrap();
    let held_ms =
        thawed["until_unix_ms"].as_u64().unwrap() - thawed["from_unix_ms"].as_u64().unwrap();
    assert!((2900..4000).contains(&held_ms), "frozen {held_ms} ms");
    assert!(k1 - k0 > 3_000, "ticks went on: {k0} → {k1}");
    let misses = stalls_between(dir, k0, k1) as u64;
    (
        misses,
        h1 - h0,
        format!(
            "ticks {k0} → {k1}, {misses} overruns, {} ticks without a command, learner frozen {held_ms} ms; {}",
            h1 - h0,
            paralysed.trim()
        ),
    )
}

/// One trial: a quiet minute and a minute with kills.
#[derive(Debug)]
struct Trial {
    /// Whether the minute with kills was no worse than the quiet one, give or take 2.
    ok: bool,
    /// The quiet minute's overruns (host stalls) and ticks without a command.
    misses: u64,
    gaps: u64,
    /// What was measured.
    text: String,
}

fn judge(
    dir: &Path,
    start: &serde_json::Value,
    quiet: &serde_json::Value,
    killed: &serde_json::Value,
) -> Trial {
    let (k0, c0, h0) = counts(start);
    let (k1, c1, h1) = counts(quiet);
    let (k2, c2, h2) = counts(killed);
    let (quiet_misses, kill_misses) = (
        stalls_between(dir, k0, k1) as u64,
        stalls_between(dir, k1, k2) as u64,
    );
    // The command stream: ticks the HAL had no command for.
    let (quiet_gaps, kill_gaps) = (h1 - h0, h2 - h1);
    // Ticks never stopped: about 100 per second, skipped ones counted by the clock.
    let ticking = k1 - k0 > 5_000 && k2 - k1 > 5_000;
    let ok = ticking && kill_misses <= quiet_misses + 2 && kill_gaps <= quiet_gaps + 2;
    let text = format!(
        "{}: ticks {k0} → {k1} → {k2}; quiet minute {quiet_misses} overruns ({} ticks), {quiet_gaps} ticks without a command; with kills {kill_misses} overruns ({} ticks), {kill_gaps}",
        if ok { "ok" } else { "not met" },
        c1 - c0,
        c2 - c1
    );
    Trial {
        ok,
        misses: quiet_misses,
        gaps: quiet_gaps,
        text,
    }
}
