//! The fault and plausibility checks and the aic's replay log add no allocation to the 10 ms
//! path: a counting global allocator watches the HAL's, the pose reader's and the aic's tick
//! work with faults active, implausible and stale frames arriving, the estimate leaning on its
//! prediction, and every input going into the replay log (handed over as the shell does, by
//! swapping buffers).
//! (One test in this binary, so nothing else allocates on the counted thread meanwhile.)

use gait::reference::Strategy;
use gait::testing::{CountingAlloc, counted};
use gait::{Ablation, Controller, Start};
use hal::t265::PoseSample;
use ipc_schema::faults::FaultSource;
use ipc_schema::frames::{MotorCommand, Odometry, ServoFeedback};
use services::faults::{Fault, FaultBook, LegMode, hal_faults, pose_faults, sim_faults};
use services::process::aic::AicTask;
use services::process::hal::{CommandWait, HalConfig, HalTask};
use services::process::pose::PoseTask;
use std::path::Path;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn faults_and_checks_allocate_nothing_per_tick() {
    let robot = hal::robot::RobotFile::open("phantomx").unwrap().0;
    let mut book = FaultBook::default();
    let src = FaultSource::Cli;
    book.add(
        Fault::Paralyse {
            leg: 1,
            mode: LegMode::Hold,
        },
        100,
        Some(300),
        src,
        1,
    )
    .unwrap();
    book.add(
        Fault::Paralyse {
            leg: 4,
            mode: LegMode::Limp,
        },
        150,
        Some(300),
        src,
        2,
    )
    .unwrap();
    book.add(Fault::FeedbackLatency { ticks: 5 }, 200, Some(100), src, 3)
        .unwrap();
    book.add(
        Fault::PoseNoise {
            velocity: 0.1,
            angular: 0.1,
        },
        100,
        Some(300),
        src,
        4,
    )
    .unwrap();
    book.add(Fault::PoseLatency { ticks: 3 }, 250, Some(100), src, 5)
        .unwrap();
    book.add(Fault::PoseDropout, 400, Some(50), src, 6).unwrap();
    book.add(Fault::TorqueLimit { joint: 1, nm: 0.1 }, 100, None, src, 7)
        .unwrap();
    let table = *book.table();

    let (wm, models) = services::files::read_world_model(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/world_model.json"
    )))
    .unwrap();
    assert_eq!(wm.models.len(), 3);
    let preset = services::presets::load("phantomx-sim").unwrap();
    let ctl = Controller::new(&preset, Ablation::default(), 1, Start::Deploy(models));
    let mut aic = AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0));
    aic.log_inputs(0);
    // The writer thread's returned buffers, as the shell gets them back.
    let mut spare = Vec::with_capacity(1 << 16);
    let mut logged = 0;
    let cfg = HalConfig {
        soft_start_ticks: 1,
        ..HalConfig::default()
    };
    let stand = robot.standing_pose();
    let mut hal = HalTask::new(&robot, cfg, &stand);
    let mut wait = CommandWait::default();
    let mut pose = PoseTask::new(robot.t265.mount, 1);
    let joints = vec![sim::JointState::default(); 18];
    let still = PoseSample {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
        velocity: [0.0; 3],
        angular_velocity: [0.0; 3],
        tracker_confidence: 3,
    };
    let mut total = 0;
    for k in 0..1000u64 {
        let mut f = ServoFeedback {
            tick: k,
            n: 18,
            ..ServoFeedback::default()
        };
        f.effort[3] = if k % 97 == 0 { 1e308 } else { 0.1 }; // implausible now and then
        let (_, n) = counted(|| {
            let h = hal_faults(&table, k);
            let _ = sim_faults(&table, k);
            hal.set_faults(h, &joints);
            let fb = hal.feedback(k, &joints, h.feedback_delay);
            aic.take_feedback(&fb, k);
            aic.take_feedback(&f, k);
            pose.set_faults(pose_faults(&table, k));
            // Odometry stops at 600: the aic leans on its prediction from 605.
            if let Some(o) = pose.step(k, &still).filter(|_| k < 600) {
                aic.take_odometry(&Odometry { tick: k, ..o }, k);
            }
            let tick = services::process::clock::task::tick_at(k, preset.period_ticks(), 0);
            aic.observe(&tick);
            let mut c: MotorCommand = *aic.act(&tick);
            c.sender = 7;
            let verdict = wait.take(&c, k, 18);
            let given = (verdict == services::process::hal::CommandVerdict::ThisTick).then_some(&c);
            let log = aic.input_log();
            if log.len() >= services::process::aic::replay_log::HAND_OVER {
                logged += log.len();
                log.swap(&mut spare);
            }
            hal.step(given, 0.0).len()
        });
        total += n;
    }
    assert_eq!(total, 0, "allocations on the tick path");
    assert!(
        logged > 500_000,
        "the replay log took every tick's inputs: {logged} bytes"
    );
    let counts = aic.counts();
    assert!(
        counts.rejected_feedback >= 10 && counts.stale_odometry > 300,
        "{counts:?}"
    );
}
