//! The processes' rules, with made-up frames and no processes: what the shells and the harness
//! both rely on (the harness's side: experiment/tests/harness.rs).

use gait::reference::Strategy;
use gait::{Ablation, Controller, Start};
use ipc_schema::frames::{Odometry, ServoFeedback};
use services::process::aic::AicTask;
use services::process::clock::Clock;
use services::process::learner::LearnerTask;

use services::testing::short_preset;

#[test]
fn in_lockstep_the_command_is_held_until_the_model_arrives_and_then_released() {
    let preset = short_preset();
    let ctl = Controller::new(&preset, Ablation::default(), 1, Start::Bootstrap);
    let mut aic = AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0));
    let sizes = aic.controller().sizes();
    let mut learner = LearnerTask::new(sizes, preset.bayes.method(preset.bootstrap.ridge));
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
