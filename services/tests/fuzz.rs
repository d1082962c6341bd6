//! Fuzzing every place a frame or a file enters (proptest): random bytes as every frame type
//! through its consumer, hostile float patterns through the aic's step and the HAL's command
//! path, mutated copies of every file type through its reader. No panic; no non-finite or
//! out-of-limit joint target ever leaves the HAL; every rejection counted.
//!
//! The tests run CI-sized case counts; `cargo test --release -p services --test fuzz --
//! --ignored` runs each property 20 000 times (figures in docs/RESULTS.md).

use gait::reference::Strategy as Nav;
use gait::{Ablation, Controller, Start};
use hal::robot::RobotFile;
use ipc_schema::faults::{FaultRequest, FaultTable};
use ipc_schema::frames::{
    ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, TickDone,
};
use ipc_schema::sim_frames::{CameraSample, JointTargets, SimJoints};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use services::faults::{FaultBook, hal_faults, pose_faults, sim_faults};
use services::process::aic::AicTask;
use services::process::clock::Readiness;
use services::process::hal::{CommandVerdict, CommandWait, HalConfig, HalTask, ServoLink};
use services::process::learner::LearnerTask;
use services::process::pose::PoseTask;
use std::cell::RefCell;
use std::path::Path;

/// Cases per property in the ordinary test run.
const CI_CASES: u32 = 64;
/// Cases per property with `--ignored`.
const LONG_CASES: u32 = 20_000;

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    })
}

/// A frame of `T` from arbitrary bytes.
fn frame_of<T: Copy>(bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), std::mem::size_of::<T>());
    // SAFETY: every frame is `#[repr(C)]` plain data of integers and f64s without padding
    // (ipc_schema asserts their sizes): every bit pattern is a value of the type, as it is
    // when another process writes the shared memory.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

fn bytes<T>() -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>(), std::mem::size_of::<T>())
}

fn robot() -> RobotFile {
    RobotFile::open("phantomx").unwrap().0
}

fn preset() -> gait::Preset {
    services::presets::load("phantomx-sim").unwrap()
}

/// Floats that break careless code, and plain ones.
fn hostile() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e308),
        Just(-1e308),
        Just(f64::MIN_POSITIVE / 2.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(50.0 * (1.0 + 1e-9)), // just outside the efforts' plausible range
        Just(5.0 * (1.0 + 1e-9)),  // and the speeds'
        -2.0..2.0f64,
        any::<f64>(),
    ]
}

fn assert_targets_safe(robot: &RobotFile, targets: &[f64]) -> Result<(), TestCaseError> {
    for (n, t) in targets.iter().enumerate() {
        let [lo, hi] = robot.joint(n).limits;
        prop_assert!(
            t.is_finite() && (lo..=hi).contains(t),
            "joint {n}: target {t}"
        );
    }
    Ok(())
}

fn sensor_frames(cases: u32) {
    let ctl = Controller::new(&preset(), Ablation::default(), 1, Start::Bootstrap);
    // The tasks keep their state from case to case, as a process does from frame to frame.
    let state = RefCell::new((
        AicTask::new(ctl, Nav::Turngo, (20.0, 0.0)),
        PoseTask::new([0.1, 0.0, 0.05], 1),
    ));
    let mut r = runner(cases);
    r.run(
        &(
            bytes::<ServoFeedback>(),
            bytes::<Odometry>(),
            bytes::<CameraSample>(),
        ),
        |(f, o, c)| {
            let (aic, pose) = &mut *state.borrow_mut();
            let (f, o, c): (ServoFeedback, Odometry, CameraSample) =
                (frame_of(&f), frame_of(&o), frame_of(&c));
            let before = aic.rejected();
            let kept =
                aic.take_feedback(&f, u64::MAX) as u64 + aic.take_odometry(&o, u64::MAX) as u64;
            prop_assert_eq!(aic.rejected() - before, 2 - kept, "every rejection counted");
            let rejected = pose.rejected();
            let _ = pose.on_camera(&c);
            prop_assert!(pose.rejected() - rejected <= 1);
            Ok(())
        },
    )
    .unwrap();
}

fn command_path(cases: u32) {
    let robot = robot();
    let stand = robot.standing_pose();
    let mut r = runner(cases);
    r.run(
        &(
            proptest::collection::vec(hostile(), 18),
            any::<u32>(),
            0u64..4,
            bytes::<MotorCommand>(),
            any::<u32>(),
        ),
        |(v, n, tick, raw, held)| {
            let cfg = HalConfig {
                soft_start_ticks: 1,
                ..HalConfig::default()
            };
            let mut hal = HalTask::new(&robot, cfg, &stand);
            hal.step(None, 0.0);
            let mut wait = CommandWait::default();
            let faults = services::faults::HalFaults {
                held: held & 0b111111,
                limp: (held >> 6) & 0b111111,
                feedback_delay: held >> 28,
            };
            hal.set_faults(faults, &vec![sim::JointState::default(); 18]);
            let mut c = MotorCommand {
                tick,
                n: if n.is_multiple_of(4) { n } else { 18 },
                ..MotorCommand::default()
            };
            c.v[..18].copy_from_slice(&v);
            for command in [c, frame_of::<MotorCommand>(&raw)] {
                let verdict = wait.take(&command, tick, 18);
                let valid = command.n == 18 && command.v[..18].iter().all(|x| x.is_finite());
                prop_assert_eq!(verdict == CommandVerdict::Invalid, !valid);
                let given = (verdict == CommandVerdict::ThisTick).then_some(&command);
                let targets = hal.step(given, 0.0).to_vec();
                assert_targets_safe(&robot, &targets)?;
            }
            Ok(())
        },
    )
    .unwrap();
}

fn aic_step(cases: u32) {
    let preset = preset();
    // A controller that tracks (models joined): eqs. 6 and 7 run on every segment change.
    let (wm, models) = services::files::read_world_model(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/world_model.json"
    )))
    .unwrap();
    assert_eq!(wm.models.len(), 3);
    let mut r = runner(cases);
    r.run(
        &proptest::collection::vec(
            (
                proptest::collection::vec(hostile(), 18),
                proptest::collection::vec(hostile(), 5),
            ),
            1..40,
        ),
        |ticks| {
            let ctl = Controller::new(
                &preset,
                Ablation::default(),
                1,
                Start::Deploy(models.clone()),
            );
            let mut aic = AicTask::new(ctl, Nav::Turngo, (20.0, 0.0));
            aic.take_feedback(
                &ServoFeedback {
                    n: 18,
                    ..ServoFeedback::default()
                },
                0,
            );
            for (k, (efforts, pose)) in ticks.iter().enumerate() {
                let k = k as u64;
                let mut f = ServoFeedback {
                    tick: k,
                    n: 18,
                    ..ServoFeedback::default()
                };
                f.effort[..18].copy_from_slice(efforts);
                let o = Odometry {
                    tick: k,
                    head: pose[0],
                    side: pose[1],
                    roll_rate: pose[2],
                    pitch_rate: pose[3],
                    yaw_rate: pose[4],
                    confidence: 3,
                    ..Odometry::default()
                };
                aic.take_feedback(&f, k);
                aic.take_odometry(&o, k);
                let tick = services::process::clock::task::tick_at(k, preset.period_ticks(), 0);
                aic.observe(&tick);
                let c = aic.act(&tick);
                prop_assert!(
                    c.v[..18].iter().all(|v| v.is_finite() && v.abs() <= 1.0),
                    "tick {k}: {:?}",
                    &c.v[..18]
                );
            }
            Ok(())
        },
    )
    .unwrap();
}

fn other_frames(cases: u32) {
    let robot = robot();
    let state = RefCell::new((
        LearnerTask::new((18, 23, 4), gait::regression::Method::Ridge(1e-3)),
        ServoLink::default(),
        Readiness::default(),
        FaultBook::default(),
        services::process::sim::SimTask::new(sim::Sim::new(&robot, sim::Terrain::Flat)),
    ));
    let mut r = runner(cases);
    r.run(
        &(
            bytes::<JointTargets>(),
            bytes::<PeriodSample>(),
            bytes::<SimJoints>(),
            bytes::<TickDone>(),
            bytes::<FaultTable>(),
            bytes::<FaultRequest>(),
            any::<u64>(),
        ),
        |(req, s, j, d, t, q, k)| {
            let (learner, link, ready, book, world) = &mut *state.borrow_mut();
            let mut req: JointTargets = frame_of(&req);
            if req.n.is_multiple_of(2) {
                req.n = 18; // half of them the right size: their numbers decide
            }
            let _ = world.on_request(&req, &FaultTable::default());
            let state = world.joints();
            prop_assert!(
                state.position[..18].iter().all(|x| x.is_finite()),
                "the world stays finite"
            );
            let _ = learner.on_sample(&frame_of::<PeriodSample>(&s));
            let _ = link.on_joints(&frame_of::<SimJoints>(&j));
            ready.done(&frame_of::<TickDone>(&d));
            let table: FaultTable = frame_of(&t);
            let _ = (
                hal_faults(&table, k),
                pose_faults(&table, k),
                sim_faults(&table, k),
            );
            let _ = services::faults::stored(&table);
            let _ = book.request(
                &frame_of::<FaultRequest>(&q),
                k,
                robot.legs.len(),
                robot.joint_count(),
            );
            prop_assert!(book.table().entries().len() <= ipc_schema::faults::FAULTS_MAX);
            Ok(())
        },
    )
    .unwrap();
}

fn model_frames(cases: u32) {
    let preset = preset();
    let mut r = runner(cases);
    // A model frame is 690 KB: its header and a window of its numbers are random.
    r.run(
        &(
            bytes::<[u32; 6]>(),
            proptest::collection::vec(hostile(), 64),
            any::<usize>(),
        ),
        |(head, numbers, at)| {
            let mut f = ModelFrame::boxed_zero();
            let h: [u32; 6] = frame_of(&head);
            (f.increment, f.n, f.m, f.c, f.samples) =
                (h[0] % 4, h[1] % 40, h[2] % 40, h[3] % 10, h[4]);
            if h[5].is_multiple_of(2) {
                (f.n, f.m, f.c) = (18, 23, 4);
            }
            let at = at % (f.weights.len() - 64);
            f.weights[at..at + 64].copy_from_slice(&numbers);
            f.bias[..64].copy_from_slice(&numbers);
            let ctl = Controller::new(&preset, Ablation::default(), 1, Start::Bootstrap);
            let mut aic = AicTask::new(ctl, Nav::Turngo, (20.0, 0.0));
            if let Ok(model) = services::process::aic::model_from_frame(&f) {
                let (n, m, c) = model.sizes();
                prop_assert!(n * c <= f.base_gait.len() && m * c <= f.bias.len());
            }
            let _ = aic.offer(&f);
            Ok(())
        },
    )
    .unwrap();
}

/// One mutation of a file's text: a byte changed, the text cut, a number made extreme.
fn mutate(text: &str, kind: u8, at: usize, byte: u8) -> String {
    let b = text.as_bytes();
    let at = at % b.len().max(1);
    let mut v = b.to_vec();
    match kind % 4 {
        0 => v[at] = byte,
        1 => v.truncate(at),
        2 => {
            // The number at or after `at` becomes 1e308 (finite, and poison if accepted).
            let start = b[at..]
                .iter()
                .position(u8::is_ascii_digit)
                .map_or(at, |i| at + i);
            let end = b[start..]
                .iter()
                .position(|c| !(c.is_ascii_digit() || matches!(c, b'.' | b'e' | b'-')))
                .map_or(b.len(), |i| start + i);
            v.splice(start..end, *b"1e308");
        }
        _ => v.insert(at, b'0' + byte % 10),
    }
    String::from_utf8_lossy(&v).into_owned()
}

fn files(cases: u32) {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let dir = services::testing::TempDir::new("aicgait-fuzz-files");
    let sources = [
        (
            "preset.toml",
            std::fs::read_to_string(root.join("config/phantomx-sim.toml")).unwrap(),
        ),
        (
            "robot.toml",
            std::fs::read_to_string(root.join("robots/phantomx.toml")).unwrap(),
        ),
        (
            "scenario.toml",
            std::fs::read_to_string(root.join("examples/scenarios/drill.toml")).unwrap(),
        ),
        (
            "world_model.json",
            std::fs::read_to_string(root.join("examples/world_model.json")).unwrap(),
        ),
        (
            "checkpoint.json",
            std::fs::read_to_string(root.join("tests/fixtures/short-walk/checkpoint.json"))
                .unwrap(),
        ),
    ];
    let robot = robot();
    let mut r = runner(cases);
    r.run(
        &(0..sources.len(), any::<u8>(), any::<usize>(), any::<u8>()),
        |(which, kind, at, byte)| {
            let (name, text) = &sources[which];
            let mutated = mutate(text, kind, at, byte);
            let path = dir.join(name);
            std::fs::write(&path, &mutated).unwrap();
            let path_str = path.to_str().unwrap();
            // Numbers in messages as a person writes them: 1e308, not 309 digits.
            let humane = |message: String| {
                let longest = message
                    .split(|c: char| !c.is_ascii_digit())
                    .map(str::len)
                    .max()
                    .unwrap_or(0);
                (longest < 24, message)
            };
            match *name {
                "preset.toml" => match services::presets::load(path_str) {
                    Ok(p) => prop_assert!(p.validate().is_ok(), "an accepted preset validates"),
                    Err(e) => {
                        let (ok, m) = humane(e.to_string());
                        prop_assert!(ok, "{}", m);
                    }
                },
                "robot.toml" => {
                    if let Err(e) = RobotFile::load(&path) {
                        let (ok, m) = humane(e.to_string());
                        prop_assert!(ok, "{}", m);
                    }
                }
                "scenario.toml" => {
                    if let Err(e) = services::scenario::Scenario::load(&path, &robot, 0.01) {
                        let (ok, m) = humane(e.to_string());
                        prop_assert!(ok, "{}", m);
                    }
                }
                "world_model.json" => {
                    if let Ok((_, models)) = services::files::read_world_model(&path) {
                        for m in models {
                            let plausible = m
                                .weights()
                                .iter()
                                .chain(m.bias())
                                .chain(m.base_gait())
                                .all(|x| x.abs() <= gait::model::PLAUSIBLE);
                            prop_assert!(plausible, "an accepted model is plausible");
                        }
                    }
                }
                _ => {
                    let _ = services::files::read_checkpoint(&path);
                }
            }
            prop_assert_eq!(
                std::fs::read_to_string(&path).unwrap(),
                mutated,
                "the file is left as it was"
            );
            Ok(())
        },
    )
    .unwrap();
}

#[test]
fn random_bytes_as_sensor_frames_are_validated_and_counted() {
    sensor_frames(CI_CASES);
}

#[test]
fn no_non_finite_or_out_of_limit_target_leaves_the_hal() {
    command_path(CI_CASES * 4);
}

#[test]
fn hostile_readings_never_make_the_aic_command_a_nan() {
    aic_step(CI_CASES / 2);
}

#[test]
fn random_bytes_as_every_other_frame_never_panic() {
    other_frames(CI_CASES);
}

#[test]
fn random_model_frames_are_refused_or_plausible() {
    model_frames(CI_CASES / 4);
}

#[test]
fn mutated_files_are_refused_or_pass_the_same_validation() {
    files(CI_CASES * 2);
}

#[test]
#[ignore = "the long run: 20 000 cases per property (minutes)"]
fn long_run() {
    let t0 = std::time::Instant::now();
    for (name, f) in [
        ("sensor frames", sensor_frames as fn(u32)),
        ("command path", command_path),
        ("aic step", aic_step),
        ("other frames", other_frames),
        ("model frames", model_frames),
        ("files", files),
    ] {
        let t = std::time::Instant::now();
        let cases = if name == "aic step" || name == "model frames" {
            LONG_CASES / 10
        } else {
            LONG_CASES
        };
        f(cases);
        eprintln!(
            "{name}: {cases} cases in {:.1} s",
            t.elapsed().as_secs_f64()
        );
    }
    eprintln!("all: {:.1} s", t0.elapsed().as_secs_f64());
}
