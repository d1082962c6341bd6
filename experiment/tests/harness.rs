//! The harness applies the processes' rules as the stack does (services/tests/rules.rs has the
//! rules themselves).

use experiment::harness::Harness;
use gait::reference::Strategy;
use gait::{Ablation, Controller, Start};
use ipc_schema::frames::ServoFeedback;
use services::process::aic::AicTask;

use services::testing::short_preset;

#[test]
fn the_harness_rejects_and_counts_a_nan_in_a_feedback_frame_as_the_stack_does() {
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT).unwrap();
    let preset = short_preset();
    let ctl = Controller::new(&preset, Ablation::default(), 1, Start::Bootstrap);
    let aic = AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0));
    let sim = sim::Sim::new(&robot, sim::Terrain::Flat);
    let mut h = Harness::new(&robot, sim, aic, 0, 1);
    for _ in 0..50 {
        h.tick().unwrap();
    }
    let k = h.last_command().tick + 1;
    let mut bad = ServoFeedback {
        tick: k,
        n: 18,
        ..ServoFeedback::default()
    };
    bad.effort[4] = f64::NAN;
    assert!(!h.deliver_feedback(&bad, k));
    let short = ServoFeedback {
        n: 17,
        effort: [0.0; 24],
        ..bad
    };
    assert!(!h.deliver_feedback(&short, k));
    let future = ServoFeedback {
        tick: k + 5,
        effort: [0.0; 24],
        ..bad
    };
    assert!(!h.deliver_feedback(&future, k));
    assert_eq!(h.aic.rejected(), 3);
    // The last good frame stays: the loop goes on, finite.
    for _ in 0..50 {
        h.tick().unwrap();
        assert!(h.last_command().v[..18].iter().all(|v| v.is_finite()));
    }
    assert_eq!(
        h.aic.rejected(),
        3,
        "the simulator's own frames are all valid"
    );
}
