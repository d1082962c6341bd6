//! The experiments as functions: what they refuse, with typed errors that name the flag, the
//! file and the line, before anything runs or is written.

use experiment::InputError;
use experiment::offline::{OfflineConfig, OfflineError};
use services::testing::TempDir;

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn table1_refuses_an_unknown_ablation_naming_the_flag() {
    let e = experiment::table1::Spec::new(2, 1.0, None, Some("closed-multi,closed-sideways"))
        .unwrap_err();
    assert!(
        matches!(
            &e,
            InputError::Flag {
                flag: "--ablations",
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .contains("`closed-sideways` is not an ablation"),
        "{e}"
    );
    let spec =
        experiment::table1::Spec::new(2, 1.0, None, Some("open-single, closed-multi")).unwrap();
    assert_eq!(spec.ablations, ["open-single", "closed-multi"]);
}

#[test]
fn the_offline_runner_refuses_a_bad_row_by_line_and_writes_nothing() {
    let dir = TempDir::new("aicgait-exp-offline");
    let trace = dir.join("trace.csv");
    let good = std::fs::read_to_string(root().join("examples/trace.csv")).unwrap();
    let mut lines: Vec<&str> = good.lines().take(5).collect();
    let bad = lines[3].replacen(|c: char| c.is_ascii_digit(), "x", 1);
    lines[3] = &bad;
    std::fs::write(&trace, lines.join("\n")).unwrap();
    let out = dir.join("commands.csv");
    let preset = services::presets::load("phantomx-sim").unwrap();
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).unwrap();
    let e = experiment::offline::run(&OfflineConfig {
        world_model: &root().join("examples/world_model.json"),
        trace: &trace,
        out: &out,
        preset: &preset,
        ablation: gait::Ablation::default(),
        robot: &robot,
    })
    .unwrap_err();
    match &e {
        OfflineError::Input(InputError::Line { line, .. }) => assert_eq!(*line, 4),
        _ => panic!("{e:?}"),
    }
    assert!(e.to_string().contains("trace.csv, line 4: column"), "{e}");
    assert!(!out.exists(), "nothing is written");
}

#[test]
fn the_offline_runner_replays_the_example_trace_to_the_example_commands() {
    let dir = TempDir::new("aicgait-exp-offline-ok");
    let out = dir.join("commands.csv");
    let preset = services::presets::load("phantomx-sim").unwrap();
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).unwrap();
    let ticks = experiment::offline::run(&OfflineConfig {
        world_model: &root().join("examples/world_model.json"),
        trace: &root().join("examples/trace.csv"),
        out: &out,
        preset: &preset,
        ablation: gait::Ablation::default(),
        robot: &robot,
    })
    .unwrap();
    // The example holds the commands only (v_0 …): each of ours, bit for bit.
    let expected = std::fs::read_to_string(root().join("examples/commands.csv")).unwrap();
    let ours = std::fs::read_to_string(&out).unwrap();
    let rows = |text: &str, skip: usize| -> Vec<Vec<u64>> {
        text.lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .skip(skip)
                    .map(|v| v.parse::<f64>().unwrap().to_bits())
                    .collect()
            })
            .collect()
    };
    assert_eq!(rows(&ours, 3), rows(&expected, 0), "bit for bit");
    assert_eq!(ticks as usize, expected.lines().count() - 1);
}

#[test]
fn the_seeds_refuse_a_leg_the_robot_does_not_have_before_anything_runs() {
    let dir = TempDir::new("aicgait-exp-seeds");
    let out = dir.join("seeds");
    let spec = experiment::seeds::SeedsSpec {
        sensing: Default::default(),
        trials: 1,
        preset: services::presets::load(services::presets::WALKING).unwrap(),
        label: "default".into(),
        minutes: 1.0,
        goal: (50.0, 0.0),
        held: "L7".into(),
        terrains: vec!["flat".into()],
    };
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).unwrap();
    let e =
        experiment::seeds::run(&spec, 1, &robot, sim::Engine::Rapier, &out, |_| {}).unwrap_err();
    assert!(
        matches!(e, experiment::StudyError::Input(InputError::Name(_))),
        "{e:?}"
    );
    assert!(!out.exists(), "nothing is written");
}
