//! Three minutes of chaos (`gaitctl soak --minutes 3`): every process SIGKILLed in turn, the
//! learner and the recorder frozen, faults of every kind, on a realtime stack that records,
//! bootstraps and then navigates; then every invariant of the hour-long soak (docs/RESULTS.md,
//! "An hour of chaos"). One test in this binary: it runs alone, as realtime tests must.

mod common;
use common::{TempDir, gaitctl};

#[test]
fn three_minutes_of_chaos_lose_nothing_and_leave_nothing() {
    let dir = TempDir::new("aicgait-soak-t");
    let domain = format!("t-soak-{}", std::process::id());
    let state = dir.join("state");
    let o = gaitctl(&[
        "soak",
        "--minutes",
        "3",
        "--seed",
        "1",
        "--domain",
        &domain,
        "--state-dir",
        state.to_str().unwrap(),
        "--json",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    let r: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("soak --json printed no report ({e}): {err}"));
    assert!(o.status.success(), "{r:#}\n{err}");
    // What was played: every process killed, freezes, faults, none refused.
    let events = r["events"].as_array().unwrap();
    for p in ["clock", "hal", "pose", "aic", "learner", "recorder", "sim"] {
        assert!(
            events.iter().any(|e| e["what"] == format!("kill {p}")),
            "{p} was not killed: {r:#}"
        );
    }
    assert!(events.iter().all(|e| e["refused"].is_null()), "{r:#}");
    // The invariants, each as the report gives it.
    assert!(r["samples_journaled"].as_u64().unwrap() > 0, "{r:#}");
    assert_eq!(r["samples_lost"], 0, "{r:#}");
    assert_eq!(r["samples_duplicated"], 0, "{r:#}");
    assert_eq!(r["frames_unaccounted"], 0, "{r:#}");
    assert!(
        r["max_ticks_without_command"].as_u64() <= r["safe_hold_bound"].as_u64(),
        "{r:#}"
    );
    assert_eq!(r["replay_verified"], true, "{r:#}");
    assert_eq!(r["leaked_processes"], serde_json::json!([]), "{r:#}");
    assert_eq!(r["leaked_shm"], serde_json::json!([]), "{r:#}");
    let rss = r["rss_growth_pct"].as_object().unwrap();
    assert!(rss.len() >= 6, "memory of every process: {r:#}");
}
