//! gaitctl as a user runs it: the shipped example, and every kind of bad input the issue names.

mod common;
use common::{TempDir, gaitctl, gaitctl_in, root};

use std::path::{Path, PathBuf};
use std::process::Output;

fn temp_dir(name: &str) -> TempDir {
    TempDir::new(&format!("aicgait-cli-{name}"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Writes a trace with the example's first rows, after `edit` changed them.
fn edited_trace(dir: &Path, edit: impl FnOnce(&mut Vec<String>)) -> PathBuf {
    let text = std::fs::read_to_string(root().join("examples/trace.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().take(50).map(str::to_string).collect();
    edit(&mut lines);
    let path = dir.join("trace.csv");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

#[test]
fn offline_replays_the_example_bit_for_bit() {
    let dir = temp_dir("replay");
    let out = dir.join("out.csv");
    let o = gaitctl(&[
        "offline",
        "--world-model",
        "examples/world_model.json",
        "--trace",
        "examples/trace.csv",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = read_rows(&out);
    let header: Vec<String> = ["k", "phase", "segment"]
        .iter()
        .map(|s| s.to_string())
        .chain((0..18).map(|i| format!("v_{i}")))
        .collect();
    assert_eq!(rows[0], header);
    let recorded = read_rows(&root().join("examples/commands.csv"));
    assert_eq!(rows.len(), recorded.len());
    for (k, (row, rec)) in rows[1..].iter().zip(&recorded[1..]).enumerate() {
        assert_eq!(row[0], k.to_string());
        let segment: usize = row[2].parse().unwrap();
        let p = (k + 1) % 125;
        assert_eq!(segment, 4 * p / 125, "segment at k = {k}");
        let phase: f64 = row[1].parse().unwrap();
        assert!((phase - std::f64::consts::TAU * p as f64 / 125.0).abs() < 1e-12);
        for (ours, theirs) in row[3..].iter().zip(rec) {
            assert_eq!(
                ours.parse::<f64>().unwrap().to_bits(),
                theirs.parse::<f64>().unwrap().to_bits(),
                "tick {k}"
            );
            let digits = ours
                .split('e')
                .next()
                .unwrap()
                .chars()
                .filter(char::is_ascii_digit)
                .collect::<String>();
            assert!(
                ours == "0" || digits.trim_start_matches('0').len() >= 9,
                "`{ours}` has 9 significant digits"
            );
        }
    }
}

fn assert_refused(o: &Output, dir: &Path, needles: &[&str]) {
    assert_eq!(
        o.status.code(),
        Some(2),
        "exit status 2; stderr: {}",
        stderr(o)
    );
    let err = stderr(o);
    for n in needles {
        assert!(err.contains(n), "stderr names `{n}`: {err}");
    }
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(
        !left
            .iter()
            .any(|f| f.to_string_lossy().starts_with(".out.csv")),
        "no temporary file left: {left:?}"
    );
}

fn offline(trace: &Path, out: &Path, extra: &[&str]) -> Output {
    offline_with(Path::new("examples/world_model.json"), trace, out, extra)
}

/// `gaitctl offline` with world model `wm`.
fn offline_with(wm: &Path, trace: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "offline",
        "--world-model",
        wm.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    gaitctl(&args)
}

#[test]
fn offline_refuses_a_wrong_column_count_naming_file_and_line() {
    let dir = temp_dir("columns");
    let trace = edited_trace(&dir, |l| {
        let short: Vec<&str> = l[30].split(',').take(45).collect();
        l[30] = short.join(",");
    });
    let out = dir.join("out.csv");
    let o = offline(&trace, &out, &[]);
    assert_refused(
        &o,
        &dir,
        &["trace.csv", "line 31", "45 columns, expected 46"],
    );
    assert!(!out.exists(), "no partial output");
}

#[test]
fn offline_refuses_nan_and_keeps_an_existing_output() {
    let dir = temp_dir("nan");
    let trace = edited_trace(&dir, |l| {
        let mut f: Vec<String> = l[12].split(',').map(str::to_string).collect();
        f[3] = "NaN".into();
        l[12] = f.join(",");
    });
    let out = dir.join("out.csv");
    std::fs::write(&out, "earlier results\n").unwrap();
    let o = offline(&trace, &out, &[]);
    assert_refused(
        &o,
        &dir,
        &[
            "trace.csv",
            "line 13",
            "column 4 (gamma_3)",
            "expected a finite number",
        ],
    );
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        "earlier results\n",
        "nothing already stored is lost"
    );
}

#[test]
fn offline_refuses_a_bad_header() {
    let dir = temp_dir("header");
    let trace = edited_trace(&dir, |l| l[0] = l[0].replace("yref_0", "y_ref_0"));
    let o = offline(&trace, &dir.join("out.csv"), &[]);
    assert_refused(&o, &dir, &["line 1", "gamma_0..gamma_22,yref_0..yref_22"]);
}

#[test]
fn offline_refuses_a_model_that_does_not_fit_the_preset() {
    let dir = temp_dir("sizes");
    let o = offline(
        &root().join("examples/trace.csv"),
        &dir.join("out.csv"),
        &["--preset", "daisy"],
    );
    assert_refused(
        &o,
        &dir,
        &[
            "examples/world_model.json",
            "C = 4",
            "expected N = 18, M = 23, C = 6",
            "daisy",
        ],
    );
}

#[test]
fn offline_refuses_a_damaged_world_model() {
    let dir = temp_dir("damaged");
    let mut text = std::fs::read_to_string(root().join("examples/world_model.json")).unwrap();
    // Change one digit of one weight: still valid JSON, caught by the checksum.
    let at = text.find("\"weights\":[[").unwrap() + 13;
    let digit = text[at..]
        .find(|c: char| c.is_ascii_digit() && c != '0')
        .unwrap()
        + at;
    let replacement = if &text[digit..=digit] == "7" {
        "8"
    } else {
        "7"
    };
    text.replace_range(digit..=digit, replacement);
    let wm = dir.join("wm.json");
    std::fs::write(&wm, text).unwrap();
    let out = dir.join("out.csv");
    let o = offline_with(&wm, Path::new("examples/trace.csv"), &out, &[]);
    assert_refused(&o, &dir, &["wm.json", "checksum"]);
}

#[test]
fn a_bad_preset_file_is_named_with_its_key() {
    let dir = temp_dir("preset");
    let good = std::fs::read_to_string(root().join("config/phantomx-sim.toml")).unwrap();
    let cases = [
        (
            good.replace("sigma_y = 0.1", "sigma_y = -0.1"),
            vec!["bad.toml", "hyper.sigma_y", "> 0"],
        ),
        (
            good.replace("kappa_u = 0.01", "kappa_u = \"fast\""),
            vec!["bad.toml", "line 20", "kappa_u", "expected f64"],
        ),
        (
            good.replace("sigma_x = 100.0", "sigma_x = 100.0\nsigma_z = 1.0"),
            vec!["bad.toml", "sigma_z"],
        ),
        (
            good.replace("kappa_x = 0.02\n", ""),
            vec!["bad.toml", "kappa_x"],
        ),
        (
            good.replace("N = 18", "N = 99"),
            vec!["bad.toml", "sizes.N", "24"],
        ),
    ];
    for (text, needles) in cases {
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = dir.join("out.csv");
        let o = offline(
            &root().join("examples/trace.csv"),
            &out,
            &["--preset", path.to_str().unwrap()],
        );
        assert_refused(&o, &dir, &needles);
    }
}

#[test]
fn model_inspect_says_what_was_learned() {
    let o = gaitctl(&["model", "inspect", "examples/world_model.json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("3 model(s), N = 18 motors, M = 23 sensors, C = 4 phase segments"));
    assert!(text.contains("preset phantomx-sim"));
    assert!(text.contains("fitted on 120 samples"));
    // The toy plant's yaw rate is 0.08·(left coxae − right coxae): the model found it.
    let yaw = text
        .lines()
        .find(|l| l.contains("yaw rate at phase"))
        .unwrap();
    assert!(
        yaw.contains("coxa at phase") && yaw.contains("+0.07"),
        "{yaw}"
    );
    let o = gaitctl(&[
        "model",
        "inspect",
        "examples/world_model.json",
        "--json",
        "--top",
        "1",
    ]);
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["models"].as_array().unwrap().len(), 3);
    assert_eq!(json["models"][0]["couplings"].as_array().unwrap().len(), 6);
    assert_eq!(
        json["models"][0]["couplings"][0]["sensor"],
        "heading velocity"
    );
}

#[test]
fn sim_tripod_reports_json_and_refuses_bad_input() {
    // Away from the repository: the shipped robot is built into the binary.
    let away = temp_dir("away");
    let o = gaitctl_in(&away, &["sim", "tripod", "--seconds", "20", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "distance_m",
        "heading_change_deg",
        "sim_seconds",
        "wall_seconds",
        "real_time_factor",
    ] {
        assert!(json[key].is_number(), "{key} in {json}");
    }
    assert!(
        json["distance_m"].as_f64().unwrap() > 1.3,
        "the tripod walks forward: {json}"
    );
    assert_eq!(json["sim_seconds"].as_f64().unwrap(), 20.0);
    let dir = temp_dir("sim");
    let o = gaitctl(&["sim", "tripod", "--seconds", "1", "--paralyse", "L4"]);
    assert_refused(&o, &dir, &["unknown leg `L4`", "L1, L2, L3, R1, R2, R3"]);
    let o = gaitctl(&["sim", "tripod", "--seconds", "1", "--robot", "hexa"]);
    assert_refused(&o, &dir, &["unknown robot `hexa`", "phantomx"]);
    let bad = dir.join("robot.toml");
    let text = std::fs::read_to_string(root().join("robots/phantomx.toml")).unwrap();
    std::fs::write(
        &bad,
        text.replace("coxa_mass = 0.030", "coxa_mass = -0.030"),
    )
    .unwrap();
    let o = gaitctl(&[
        "sim",
        "tripod",
        "--seconds",
        "1",
        "--robot",
        bad.to_str().unwrap(),
    ]);
    assert_refused(&o, &dir, &["robot.toml", "links.coxa_mass", "-0.03"]);
}

#[test]
fn the_engine_flag_names_what_this_build_lacks_and_a_real_robot_has_none() {
    let dir = temp_dir("engine");
    let o = gaitctl(&[
        "sim",
        "tripod",
        "--seconds",
        "5",
        "--engine",
        "mujoco",
        "--json",
    ]);
    if cfg!(feature = "mujoco") {
        assert!(o.status.success(), "{}", stderr(&o));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(json["engine"], "mujoco");
        assert!(json["distance_m"].as_f64().unwrap() > 0.3, "{json}");
    } else {
        assert_refused(
            &o,
            &dir,
            &["no mujoco engine", "--features mujoco", "fetch-mujoco.sh"],
        );
    }
    let o = gaitctl(&["sim", "tripod", "--seconds", "1", "--engine", "bullet"]);
    assert_refused(&o, &dir, &["bullet", "rapier", "mujoco"]);
    let o = gaitctl(&["up", "--engine", "mujoco", "--domain", "engine-x"]);
    let needle = if cfg!(feature = "mujoco") {
        "a real robot has no engine"
    } else {
        "no mujoco engine"
    };
    assert_refused(&o, &dir, &["--engine mujoco", needle]);
}

#[test]
fn a_terrain_spec_is_checked_and_only_a_simulated_robot_takes_one() {
    let dir = temp_dir("terrain");
    let o = gaitctl(&[
        "sim",
        "tripod",
        "--seconds",
        "5",
        "--terrain",
        "tiles:0.5cm",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gaitctl(&["sim", "tripod", "--seconds", "1", "--terrain", "rough:deep"]);
    assert_refused(&o, &dir, &["rough:deep", "rough:1.5cm", "slope:DEG"]);
    let o = gaitctl(&["up", "--terrain", "rough", "--domain", "terrain-x"]);
    assert_refused(&o, &dir, &["--terrain rough", "up --sim"]);
}

#[test]
fn experiment_walk_and_navigate_speak_json_and_write_their_files() {
    let dir = temp_dir("walk");
    let out = dir.join("run");
    let o = gaitctl(&[
        "experiment",
        "walk",
        "--increments",
        "1",
        "--babble-periods",
        "60",
        "--track-periods",
        "8",
        "--seed",
        "4",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let inc = &json["increments"][0];
    assert_eq!(
        (
            inc["index"].as_u64(),
            inc["babble_periods"].as_u64(),
            inc["track_periods"].as_u64()
        ),
        (Some(1), Some(60), Some(8))
    );
    for key in ["distance_toward_goal_m", "fit_ms", "heading_r2"] {
        assert!(inc[key].is_number(), "{key}: {json}");
    }
    for key in [
        "final_distance_toward_goal_m",
        "sim_seconds",
        "wall_seconds",
    ] {
        assert!(json[key].is_number(), "{key}: {json}");
    }
    assert!(out.join("world_model.json").exists() && out.join("checkpoint.json").exists());
    let inspect = gaitctl(&[
        "model",
        "inspect",
        out.join("world_model.json").to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&inspect.stdout).contains("fitted on 60 samples"));
    let cp = out.join("checkpoint.json");
    let o = gaitctl(&[
        "experiment",
        "navigate",
        "--checkpoint",
        cp.to_str().unwrap(),
        "--minutes",
        "0.2",
        "--json",
        "--paralyse",
        "R1",
        "--from",
        "2s",
        "--to",
        "5s",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "distance_toward_goal_m",
        "final_distance_m",
        "path_length_m",
        "minutes",
        "wall_seconds",
    ] {
        assert!(json[key].is_number(), "{key}: {json}");
    }
    // Bad input names what was wrong.
    let o = gaitctl(&[
        "experiment",
        "navigate",
        "--checkpoint",
        dir.join("none.json").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("none.json"));
    let o = gaitctl(&[
        "experiment",
        "walk",
        "--goal",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("expected X,Y"), "{}", stderr(&o));
}

#[test]
fn walk_resume_learns_on_from_a_checkpoint_and_refuses_what_it_cannot_continue() {
    let dir = temp_dir("resume");
    let cp = root().join("tests/fixtures/short-walk/checkpoint.json");
    let out = dir.join("run");
    let walk = |extra: &[&str]| {
        let mut args = vec![
            "experiment",
            "walk",
            "--resume",
            cp.to_str().unwrap(),
            "--babble-periods",
            "10",
            "--track-periods",
            "3",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        gaitctl(&args)
    };
    let o = walk(&["--more-increments", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["increments"][0]["index"].as_u64(), Some(3), "{json}");
    assert_eq!(json["increments"].as_array().unwrap().len(), 1);
    let (wm, _) = services::files::read_world_model(&out.join("world_model.json")).unwrap();
    let (old, _) = services::files::read_checkpoint(&cp).unwrap();
    assert_eq!(
        wm.models[..2],
        old.world_model.models[..],
        "its models kept"
    );
    assert_eq!(wm.provenance.unwrap().samples_per_model, [60, 60, 10]);
    let refused = |o: Output, needle: &str| {
        assert_eq!(o.status.code(), Some(2), "{needle}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    };
    refused(
        walk(&["--more-increments", "7"]),
        "7 more increments after its 2 models make 9; a world model holds at most 8",
    );
    refused(walk(&["--more-increments", "0"]), "expected at least 1");
    refused(
        walk(&["--more-increments", "1", "--preset", "phantomx-sim"]),
        "bootstrapped with preset `phantomx-sim-meanref-clip-window2`, but --preset is `phantomx-sim`",
    );
    let text = std::fs::read_to_string(root().join("robots/phantomx.toml")).unwrap();
    let other = dir.join("other.toml");
    std::fs::write(&other, format!("{text}\n# another robot\n")).unwrap();
    refused(
        walk(&["--more-increments", "1", "--robot", other.to_str().unwrap()]),
        "made with robot `phantomx`",
    );
    refused(
        walk(&["--more-increments", "1", "--increments", "3"]),
        "--increments",
    );
    refused(walk(&[]), "--more-increments");
    let o = gaitctl(&["experiment", "walk", "--more-increments", "1"]);
    refused(o, "give --resume CHECKPOINT");
    let o = gaitctl(&[
        "up",
        "--sim",
        "--more-increments",
        "1",
        "--domain",
        "t-no-cp",
    ]);
    refused(o, "give --checkpoint FILE");
}

#[test]
fn navigate_takes_the_preset_file_a_checkpoint_was_bootstrapped_with() {
    let dir = temp_dir("preset-file");
    let text =
        std::fs::read_to_string(root().join("config/phantomx-sim-meanref-clip.toml")).unwrap();
    let preset = dir.join("mine.toml");
    std::fs::write(
        &preset,
        text.replace("name = \"phantomx-sim-meanref-clip\"", "name = \"mine\""),
    )
    .unwrap();
    let out = dir.join("run");
    let o = gaitctl(&[
        "experiment",
        "walk",
        "--preset",
        preset.to_str().unwrap(),
        "--increments",
        "1",
        "--babble-periods",
        "60",
        "--track-periods",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cp = out.join("checkpoint.json");
    let nav = |extra: &[&str]| {
        let mut args = vec![
            "experiment",
            "navigate",
            "--checkpoint",
            cp.to_str().unwrap(),
            "--minutes",
            "0.05",
        ];
        args.extend_from_slice(extra);
        gaitctl(&args)
    };
    let o = nav(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("unknown preset `mine`"),
        "{}",
        stderr(&o)
    );
    let o = nav(&["--preset", "phantomx-sim"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("bootstrapped with preset `mine`"),
        "{}",
        stderr(&o)
    );
    let o = nav(&["--preset", preset.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_gaitctl-under-test"))
        .args([
            "model",
            "inspect",
            "examples/world_model.json",
            "--top",
            "50",
        ])
        .current_dir(common::root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader is gone before the first line
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("panicked") && !stderr.contains("Broken pipe"),
        "{stderr}"
    );
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
}

/// The learned fixture (tests/fixtures/short-walk) is what its command makes today.
#[test]
fn the_learned_fixture_is_not_stale() {
    let fixture = root().join("tests/fixtures/short-walk");
    let command = std::fs::read_to_string(fixture.join("command.txt")).unwrap();
    let out = TempDir::new("aicgait-fixture");
    let mut args: Vec<&str> = command.split_whitespace().collect();
    args.extend(["--out", out.to_str().unwrap()]);
    let o = gaitctl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for file in ["world_model.json", "checkpoint.json"] {
        assert!(
            std::fs::read(fixture.join(file)).unwrap() == std::fs::read(out.join(file)).unwrap(),
            "{file} is stale: regenerate it with scripts/make-fixture.sh and commit it"
        );
    }
}

/// One sensor value of 1e308 in a trace (finite; it would saturate the gait for good): refused,
/// naming the file, line and column, with no output.
#[test]
fn offline_refuses_an_implausible_reading_naming_line_and_column() {
    let dir = temp_dir("implausible");
    let text = std::fs::read_to_string(root().join("examples/trace.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut row: Vec<String> = lines[31].split(',').map(String::from).collect();
    row[7] = "1e308".into();
    lines[31] = row.join(",");
    let trace = dir.join("trace.csv");
    std::fs::write(&trace, lines.join("\n") + "\n").unwrap();
    let out = dir.join("out.csv");
    let o = offline_with(&root().join("examples/world_model.json"), &trace, &out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("trace.csv, line 32") && err.contains("column 8 (gamma_7) is 1e308"),
        "{err}"
    );
    assert!(!out.exists(), "no output file");
}

/// A world model that parses and has no checksum, but one weight of 1e308 (the controller's
/// commands would overflow): refused before anything runs, naming the file and the weight.
#[test]
fn offline_refuses_a_world_model_with_an_implausible_weight() {
    let dir = temp_dir("overflow");
    let mut wm: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root().join("examples/world_model.json")).unwrap())
            .unwrap();
    wm["models"][0]["weights"][0][0] = serde_json::json!(1e308);
    wm.as_object_mut().unwrap().remove("checksum");
    let wm_path = dir.join("wm.json");
    std::fs::write(&wm_path, serde_json::to_vec(&wm).unwrap()).unwrap();
    let out = dir.join("out.csv");
    let o = offline_with(&wm_path, Path::new("examples/trace.csv"), &out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("wm.json") && err.contains("weights[0][0] = 1e308"),
        "{err}"
    );
    assert!(!out.exists(), "no output file");
}

/// The paper's Fig. 5a: turned 45° by hand during a turngo navigation, the controller turns back
/// (the heading error below 20° again within 60 gait periods). Ten seeds of a full bootstrap:
/// docs/RESULTS.md; here the learned fixture.
#[test]
fn a_turn_by_hand_is_turned_back_within_60_periods() {
    let o = gaitctl(&[
        "experiment",
        "navigate",
        "--checkpoint",
        "tests/fixtures/short-walk/checkpoint.json",
        "--minutes",
        "1.5",
        "--scenario",
        "examples/scenarios/turn-45.toml",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let turn = &r["turns"][0];
    assert!(turn["heading_error_deg"].as_f64().unwrap() > 30.0, "{r}");
    let periods = turn["periods_to_recover"].as_f64().expect("recovered");
    assert!(periods < 60.0, "{periods} periods");
}

/// A bad scenario is refused before anything starts, naming file, line and field: by
/// `experiment navigate` and by `up` (no stack comes up), and a kill needs a stack.
#[test]
fn a_bad_scenario_is_refused_naming_file_line_and_field() {
    let dir = temp_dir("scenario");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[[event]]\nat = \"1s\"\ngoal = [1.0, 0.0]\n\n[[event]]\nat = \"2s\"\nfault = { kind = \"torque-limit\", joint = \"L9 femur\", nm = 0.1 }\n",
    )
    .unwrap();
    let nav = |path: &Path| {
        gaitctl(&[
            "experiment",
            "navigate",
            "--checkpoint",
            "tests/fixtures/short-walk/checkpoint.json",
            "--minutes",
            "0.1",
            "--scenario",
            path.to_str().unwrap(),
        ])
    };
    let o = nav(&bad);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("bad.toml, line 5: event 2: `fault.joint`") && err.contains("L9 femur"),
        "{err}"
    );
    let state = dir.join("state");
    let o = gaitctl(&[
        "up",
        "--sim",
        "--clock",
        "lockstep",
        "--domain",
        &format!("t-badscn-{}", std::process::id()),
        "--state-dir",
        state.to_str().unwrap(),
        "--scenario",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("line 5"), "{}", stderr(&o));
    assert!(!state.join("supervisor.json").exists(), "nothing started");
    let kill = dir.join("kill.toml");
    std::fs::write(&kill, "[[event]]\nat = \"1s\"\nkill = \"learner\"\n").unwrap();
    let o = nav(&kill);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("the harness runs no processes"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn recordings_refuse_what_they_cannot_do_and_a_tripod_run_reads_back() {
    let dir = temp_dir("record");
    let tripod = dir.join("tripod.mcap");
    let o = gaitctl(&[
        "sim",
        "tripod",
        "--seconds",
        "2",
        "--record",
        tripod.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let py = services::testing::independent_reader(&[tripod.to_str().unwrap()]);
    for topic in [
        "/frames/tick",
        "/frames/motor_command",
        "/frames/servo_feedback",
        "/pose",
    ] {
        assert_eq!(py["topics"][topic]["count"], 200, "{topic}: {py}");
    }
    // A tripod has no aic: nothing to replay, said so (exit 2).
    let o = gaitctl(&["replay", tripod.to_str().unwrap(), "--verify"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("has no replay log"), "{}", stderr(&o));
    let o = gaitctl(&["replay", tripod.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--verify, or --preset"),
        "{}",
        stderr(&o)
    );
    // Not a recording at all.
    let bogus = dir.join("bogus.mcap");
    std::fs::write(&bogus, b"not mcap").unwrap();
    let o = gaitctl(&[
        "report",
        bogus.to_str().unwrap(),
        "--out",
        dir.join("r").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is not an MCAP file"), "{}", stderr(&o));
    // A run's directory that holds a recording already is not recorded into again.
    let used = dir.join("used");
    std::fs::create_dir_all(&used).unwrap();
    std::fs::copy(&tripod, used.join("run-0001.mcap")).unwrap();
    let o = gaitctl(&[
        "up",
        "--sim",
        "--domain",
        &format!("t-rec-used-{}", std::process::id()),
        "--state-dir",
        dir.join("state").to_str().unwrap(),
        "--record",
        used.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("holds a recording already"),
        "{}",
        stderr(&o)
    );
    // The live view needs the recorder.
    let o = gaitctl(&["up", "--sim", "--foxglove"]);
    assert_eq!(o.status.code(), Some(2));
}

/// `up --record-into ROOT --retain-gb G` (a robot's units start with the same flags each time):
/// each start records into a new directory named by its UTC start time, and the oldest runs
/// go first until ROOT fits the cap, never the run starting. `--prepare` does it without
/// starting anything.
#[test]
fn each_start_records_into_a_new_run_and_the_oldest_go_first_past_the_cap() {
    let dir = temp_dir("retain");
    let root = dir.join("runs");
    for (name, bytes) in [
        ("2026-01-01T00-00-00Z", 600_000),
        ("2026-01-02T00-00-00Z", 300_000),
    ] {
        std::fs::create_dir_all(root.join(name)).unwrap();
        std::fs::write(root.join(name).join("run-0001.mcap"), vec![0u8; bytes]).unwrap();
    }
    let prepare = |gb: &str| {
        let o = gaitctl(&[
            "up",
            "--prepare",
            "--sim",
            "--domain",
            &format!("t-retain-{}", std::process::id()),
            "--state-dir",
            dir.join("state").to_str().unwrap(),
            "--record-into",
            root.to_str().unwrap(),
            "--retain-gb",
            gb,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let said = prepare("0.0005"); // 500 kB: the oldest (600 kB) goes, the next (300 kB) stays
    assert!(said.contains("removed the old recording"), "{said}");
    let mut runs: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    runs.sort();
    assert_eq!(runs.len(), 2, "{runs:?}");
    assert_eq!(runs[0], "2026-01-02T00-00-00Z");
    assert!(
        runs[1].ends_with('Z') && runs[1] > runs[0],
        "the new run: {runs:?}"
    );
    let cfg: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("state/stack.json")).unwrap()).unwrap();
    assert!(
        cfg["record"].as_str().unwrap().ends_with(&runs[1]),
        "the stack records into it: {cfg}"
    );
    // A cap below what is left: the old run goes; the empty runs of the two starts fit.
    prepare("0.000001");
    assert!(!root.join("2026-01-02T00-00-00Z").exists());
    assert_eq!(
        std::fs::read_dir(&root).unwrap().count(),
        2,
        "the two starts' runs"
    );
    let _ = gaitctl(&[
        "down",
        "--domain",
        &format!("t-retain-{}", std::process::id()),
    ]);
}

#[test]
fn table1_refuses_an_unknown_ablation_or_preset_and_a_collect_with_its_own_rows() {
    let dir = temp_dir("table1-refusals");
    let out = dir.join("t");
    let o = gaitctl(&[
        "experiment",
        "table1",
        "--ablations",
        "closed-multi,closed",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(&o, &dir, &["`closed` is not an ablation", "closed-single"]);
    let o = gaitctl(&[
        "experiment",
        "table1",
        "--preset",
        "phantomx-fast",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_refused(
        &o,
        &dir,
        &["phantomx-fast", "phantomx-sim-meanref-clip-window2"],
    );
    let o = gaitctl(&[
        "experiment",
        "table1",
        "--collect",
        out.to_str().unwrap(),
        "--ablations",
        "closed-multi",
    ]);
    assert_refused(&o, &dir, &["--ablations"]);
    assert!(!out.exists(), "nothing written");
}
