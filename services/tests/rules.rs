//! The processes' rules, with made-up frames and no processes: what the shells and the harness
//! both rely on.

use gait::reference::Strategy;
use gait::{Ablation, Controller, Start};
use ipc_schema::frames::{Odometry, ServoFeedback};
use services::harness::Harness;
use services::process::aic::AicTask;
use services::process::clock::Clock;
use services::process::learner::LearnerTask;

fn short_preset() -> gait::Preset {
    let mut p = services::presets::load(services::presets::WALKING).unwrap();
    p.bootstrap.increments = 1;
    p.bootstrap.babble_periods = 12;
    p.bootstrap.track_periods = 2;
    p
}

#[test]
fn in_lockstep_the_command_is_held_until_the_model_arrives_and_then_released() {
    let preset = short_preset();
    let ctl = Controller::new(&preset, Ablation::default(), 1, Start::Bootstrap);
    let mut aic = AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0));
    let sizes = aic.controller().sizes();
    let mut learner = LearnerTask::new(sizes, preset.bootstrap.ridge);
    let mut clock = Clock::new(0, preset.period_ticks());
    // Made-up sensors: a little of everything, varying with the tick.
    let mut feedback = ServoFeedback {
        n: 18,
        ..ServoFeedback::default()
    };
    let mut held = 0;
    for _ in 0..20 * 125 {
        let tick = clock.tick();
        let x = (tick.k as f64 * 0.37).sin();
        feedback.tick = tick.k;
        feedback.effort[..18]
            .iter_mut()
            .enumerate()
            .for_each(|(i, e)| *e = x * i as f64 * 0.01);
        let odometry = Odometry {
            tick: tick.k,
            head: 0.01 * x,
            ..Odometry::default()
        };
        assert!(aic.take_feedback(&feedback, tick.k) && aic.take_odometry(&odometry, tick.k));
        let observed = aic.observe(&tick);
        let frame = if observed.sample {
            let sample = *aic.period_sample();
            learner
                .on_sample(&sample)
                .unwrap()
                .map(|(f, _)| Box::new(*f))
        } else {
            None
        };
        if observed.babble_complete {
            assert!(aic.holds_command(&observed, true), "lockstep holds");
            assert!(!aic.holds_command(&observed, false), "realtime goes on");
            aic.offer(frame.as_deref().expect("the last sample fits"))
                .unwrap();
            assert!(!aic.holds_command(&observed, true), "released by the model");
            held += 1;
        } else {
            assert!(!aic.holds_command(&observed, true));
        }
        assert!(aic.act(&tick).v[..18].iter().all(|v| v.is_finite()));
    }
    assert_eq!(held, 1);
    assert_eq!(aic.controller().models().len(), 1);
}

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
