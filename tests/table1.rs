//! The experiments over many seeds. Table I split into jobs (`experiment table1 --plan`,
//! `--collect`) gives the table of one `table1` call: every run is deterministic, wherever and
//! in whatever order it runs. `experiment seeds` reports each seed, on any number of threads
//! the same.

mod common;
use common::{TempDir, gaitctl};
use std::process::Command;

fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_planned_table1_run_job_by_job_collects_to_the_table_of_one_call() {
    let dir = TempDir::new("aicgait-table1-plan");
    let (whole, planned) = (dir.join("whole"), dir.join("planned"));
    let table = ["experiment", "table1", "--trials", "1", "--minutes", "0.1"];
    let mut args = table.to_vec();
    args.extend(["--out", whole.to_str().unwrap()]);
    ok(&gaitctl(&args));
    let mut args = table.to_vec();
    args.extend(["--plan", planned.to_str().unwrap()]);
    ok(&gaitctl(&args));
    // As a scheduler would: one line at a time, each its own shell, this build's binary.
    let run = |line: &str| {
        let status = Command::new("bash")
            .args(["-c", line])
            .env("GAITCTL", env!("CARGO_BIN_EXE_gaitctl-under-test"))
            .status()
            .unwrap();
        assert!(status.success(), "{line}");
    };
    let jobs = |name: &str| std::fs::read_to_string(planned.join(name)).unwrap();
    let (walks, navigations) = (jobs("walk.jobs"), jobs("navigate.jobs"));
    assert_eq!(walks.lines().count(), 1);
    assert_eq!(
        navigations.lines().count(),
        5 * 4,
        "every ablation × scenario"
    );
    walks.lines().for_each(run);
    let lines: Vec<&str> = navigations.lines().collect();
    lines[..19].iter().copied().for_each(run);
    let collect = [
        "experiment",
        "table1",
        "--collect",
        planned.to_str().unwrap(),
    ];
    // One run still out: collected all the same, its cell empty, and said.
    let o = gaitctl(&collect);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("1 of 20 runs have no result yet"));
    run(lines[19]);
    ok(&gaitctl(&collect));
    let md = |d: &std::path::Path| std::fs::read_to_string(d.join("table1.md")).unwrap();
    assert_eq!(md(&planned), md(&whole), "the same table");
    // Beside the table, closed-multi against each other row, paired by trial.
    for other in [
        "open-single",
        "closed-single",
        "open-multi",
        "open-loop-literal-multi",
    ] {
        assert!(
            md(&whole).contains(&format!("| than {other} |")),
            "{}",
            md(&whole)
        );
    }
    // The runs' distances, one by one (the reports' wall times differ).
    let distances = |d: &std::path::Path| -> Vec<f64> {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("table1.json")).unwrap()).unwrap();
        v.as_array()
            .unwrap()
            .iter()
            .map(|r| r["report"]["distance_toward_goal_m"].as_f64().unwrap())
            .collect()
    };
    assert_eq!(distances(&planned), distances(&whole));
    let o = gaitctl(&["experiment", "table1", "--collect", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a --plan directory"));
}

#[test]
fn experiment_seeds_reports_each_seed_free_and_held_the_same_on_one_thread_or_two() {
    let dir = TempDir::new("aicgait-seeds");
    let seeds = |jobs: &str, out: &std::path::Path| {
        let o = gaitctl(&[
            "experiment",
            "seeds",
            "--trials",
            "2",
            "--minutes",
            "0.5",
            "--babble-periods",
            "30",
            "--track-periods",
            "10",
            "--terrains",
            "flat,slope:3",
            "--jobs",
            jobs,
            "--out",
            out.to_str().unwrap(),
        ]);
        ok(&o);
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("seeds.json")).unwrap()).unwrap();
        let md = std::fs::read_to_string(out.join("seeds.md")).unwrap();
        (v, md)
    };
    let (one, md) = seeds("1", &dir.join("one"));
    let (two, _) = seeds("2", &dir.join("two"));
    let distances = |v: &serde_json::Value, run: &str| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .flat_map(|s| s["grounds"].as_array().unwrap().iter())
            .map(|g| g[run]["distance_toward_goal_m"].as_f64().unwrap())
            .collect()
    };
    for run in ["free", "held"] {
        assert_eq!(distances(&one, run), distances(&two, run), "{run}");
    }
    // The held leg is held: the HAL's hold changes where the robot goes.
    assert_ne!(distances(&one, "free"), distances(&one, "held"));
    let first = &one[0];
    assert_eq!(first["seed"], 1);
    assert_eq!(first["walk"]["increments"].as_array().unwrap().len(), 3);
    let grounds = first["grounds"].as_array().unwrap();
    assert_eq!(grounds.len(), 2, "one per terrain, from the same bootstrap");
    assert_eq!(
        (
            grounds[0]["terrain"].as_str(),
            grounds[1]["terrain"].as_str()
        ),
        (Some("flat"), Some("slope:3"))
    );
    assert!(grounds[0]["free"]["course"]["verdict"].is_string());
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| 1 |") || l.starts_with("| 2 |"))
            .count(),
        2,
        "{md}"
    );
    assert!(
        md.contains("| flat |") && md.contains("| slope:3 |"),
        "{md}"
    );
    let bad = dir.join("bad");
    for (flag, value, named) in [("--held", "L7", "L7"), ("--terrains", "flat,moon", "moon")] {
        let o = gaitctl(&[
            "experiment",
            "seeds",
            flag,
            value,
            "--out",
            bad.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(named));
    }
    assert!(!bad.exists(), "refused before anything is written");
}
