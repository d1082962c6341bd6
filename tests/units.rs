//! The systemd units (deploy/systemd/) as `gaitctl install-units` renders them: systemd's own
//! checker passes them, none holds a setting that would take the stack's shared memory away,
//! the unit graph restarts no loop unit when the learner or the recorder restarts, and
//! `--dry-run` prints exactly what deploy/systemd/ holds with the paths substituted.

mod common;

use common::{TempDir, gaitctl, root};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const LOOP: [&str; 4] = [
    "aicgait-clock.service",
    "aicgait-hal.service",
    "aicgait-pose.service",
    "aicgait-aic.service",
];

fn install(prefix: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "install-units",
        "--prefix",
        prefix.to_str().unwrap(),
        "--user",
        "root",
    ];
    args.extend_from_slice(extra);
    let o = gaitctl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Every file under `dir`, by its path below it.
fn files(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let name = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(name, std::fs::read_to_string(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn rendered_units_pass_systemd_analyze_verify_and_hold_nothing_forbidden() {
    let prefix = TempDir::new("aicgait-units-verify");
    install(
        &prefix,
        &["--realtime", "--robot", "robots/phantomx-ax18.toml"],
    );
    let units = prefix.join("etc/systemd/system");
    let mut names: Vec<String> = files(&units)
        .keys()
        .filter(|n| !n.contains(".d/"))
        .cloned()
        .collect();
    names.sort();
    assert_eq!(names.len(), 9, "{names:?}");
    let o = std::process::Command::new("systemd-analyze")
        .arg("verify")
        .args(&names)
        .current_dir(&units)
        .output()
        .expect("systemd-analyze (Debian's systemd package; .ci/run installs it)");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.trim().is_empty(), "{err}");
    // iceoryx2's root path is under /tmp and its segments in /dev/shm; these would hide or
    // remove them from the stack's other processes.
    for (name, text) in files(&units) {
        for forbidden in [
            "PrivateTmp=",
            "PrivateDevices=",
            "RemoveIPC=",
            "DynamicUser=",
        ] {
            assert!(
                !text.lines().any(|l| l.trim_start().starts_with(forbidden)),
                "{name} sets {forbidden}"
            );
        }
    }
}

/// A unit's settings: key → every value (space-separated lists split).
fn settings(text: &str) -> BTreeMap<String, Vec<String>> {
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('#') || line.starts_with('[') || line.is_empty() {
            continue;
        }
        let (k, v) = line.split_once('=').expect("key=value");
        let e = out.entry(k.to_string()).or_default();
        e.extend(v.split_whitespace().map(str::to_string));
    }
    out
}

/// The units a stop or restart of `from` carries to, by systemd's rules: a unit that
/// `Requires=`, `Requisite=`, `BindsTo=` or is `PartOf=` a stopped or restarted unit goes with
/// it (`Wants=` carries nothing).
fn carried(
    units: &BTreeMap<String, BTreeMap<String, Vec<String>>>,
    from: &str,
) -> BTreeSet<String> {
    let mut hit = BTreeSet::from([from.to_string()]);
    let mut todo = vec![from.to_string()];
    while let Some(u) = todo.pop() {
        for (name, s) in units {
            let depends = ["Requires", "Requisite", "BindsTo", "PartOf"]
                .iter()
                .any(|k| s.get(*k).is_some_and(|v| v.contains(&u)));
            if depends && hit.insert(name.clone()) {
                todo.push(name.clone());
            }
        }
    }
    hit
}

#[test]
fn restarting_the_learner_or_the_recorder_restarts_no_loop_unit() {
    let units: BTreeMap<String, BTreeMap<String, Vec<String>>> =
        files(&root().join("deploy/systemd"))
            .into_iter()
            .filter(|(n, _)| n.ends_with(".service") || n.ends_with(".target"))
            .map(|(n, t)| (n, settings(&t)))
            .collect();
    for from in ["aicgait-learner.service", "aicgait-recorder.service"] {
        let c = carried(&units, from);
        assert_eq!(
            c,
            BTreeSet::from([from.to_string()]),
            "{from} carries to {c:?}"
        );
    }
    // The check can fail: the target and the preparation carry to every process.
    let all = carried(&units, "aicgait-prepare.service");
    assert!(LOOP.iter().all(|u| all.contains(*u)), "{all:?}");
    // Every unit is part of the target; the target wants the stack's processes.
    for (name, s) in &units {
        if name != "aicgait.target" {
            assert_eq!(s["PartOf"], ["aicgait.target"], "{name}");
        }
    }
    // Every process's unit tells systemd when it serves; the loop's three are watched.
    for (name, s) in &units {
        if name.ends_with(".service") && name != "aicgait-prepare.service" {
            assert_eq!(s["Type"], ["notify"], "{name}");
            assert_eq!(s["Restart"], ["always"], "{name}");
        }
    }
    for u in [
        "aicgait-clock.service",
        "aicgait-hal.service",
        "aicgait-aic.service",
    ] {
        assert_eq!(units[u]["WatchdogSec"], ["1s"], "{u}");
    }
    let wants = &units["aicgait.target"]["Wants"];
    for u in LOOP
        .iter()
        .chain(&["aicgait-learner.service", "aicgait-prepare.service"])
    {
        assert!(wants.contains(&u.to_string()), "the target wants {u}");
    }
    for (name, s) in &units {
        for k in ["Requires", "BindsTo"] {
            let on = s.get(k).into_iter().flatten();
            assert!(
                !on.clone()
                    .any(|u| u.contains("learner") || u.contains("recorder")),
                "{name}: {k}= on the learner or the recorder"
            );
        }
    }
}

#[test]
fn dry_run_prints_what_deploy_systemd_holds_with_the_paths_substituted() {
    let printed = install(Path::new("/opt/robot"), &["--dry-run", "--realtime"]);
    let exe = std::fs::canonicalize(env!("CARGO_BIN_EXE_gaitctl-under-test")).unwrap();
    let deploy = files(&root().join("deploy/systemd"));
    let sub = |t: &str| {
        t.replace("@GAITCTL@", exe.to_str().unwrap())
            .replace("@USER@", "root")
            .replace("@CONFIG_DIR@", "/opt/robot/etc/aicgait")
            .replace("@STATE_DIR@", "/opt/robot/var/lib/aicgait")
    };
    let mut expected = BTreeMap::new();
    for (name, text) in &deploy {
        let path = match name.strip_prefix("realtime/") {
            Some(dropin) => format!("/opt/robot/etc/systemd/system/{dropin}"),
            None if name == "aicgait.env" => "/opt/robot/etc/aicgait/aicgait.env".into(),
            None => format!("/opt/robot/etc/systemd/system/{name}"),
        };
        expected.insert(path, sub(text));
    }
    let mut shown = BTreeMap::new();
    for block in printed.split("==> ").skip(1) {
        let (path, text) = block.split_once('\n').unwrap();
        shown.insert(path.to_string(), text.to_string());
    }
    assert_eq!(shown, expected);
    assert!(
        !Path::new("/opt/robot").exists(),
        "a dry run writes nothing"
    );
}
