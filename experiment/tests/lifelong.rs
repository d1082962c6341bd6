//! Lifelong learning on site in the harness: a leg that stops answering is noticed, a model is
//! learned for it while the robot walks, and the first models get the weight back once the leg
//! answers again.

use experiment::harness::Harness;
use gait::Controller;
use gait::reference::Strategy;
use services::process::aic::AicTask;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The default preset with `[lifelong]` on and short: a few periods to calibrate, a window of 4,
/// an on-site increment of 12 periods.
pub fn short_lifelong(mut preset: gait::Preset) -> gait::Preset {
    preset.lifelong = gait::preset::Lifelong {
        enabled: true,
        settle_periods: 1,
        calibrate_periods: 4,
        window_periods: 4,
        sustain_periods: 2,
        babble_periods: 12,
        ..Default::default()
    };
    preset.validate().unwrap();
    preset
}

#[test]
fn a_paralysed_leg_starts_one_increment_and_its_end_recalls_the_first_models() {
    let cp_path = root().join("tests/fixtures/short-walk/checkpoint.json");
    let (cp, models) = services::files::read_checkpoint(&cp_path).unwrap();
    let preset = short_lifelong(services::presets::load(&cp.preset).unwrap());
    let first = cp.state.last_tick.map_or(0, |k| k + 1);
    let ctl = Controller::restore(&preset, cp.ablation, cp.seed, models, cp.state).unwrap();
    let robot = hal::robot::RobotFile::load(&root().join("robots/phantomx.toml")).unwrap();
    let sim = sim::Sim::new(&robot, sim::Terrain::Flat);
    let mut h = Harness::new(
        &robot,
        sim,
        AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0)),
        first,
        1,
    );
    let scenario = root().join("examples/scenarios/lifelong-paralysis.toml");
    h.play(&services::scenario::Scenario::load(&scenario, &robot, sim::DT).unwrap())
        .unwrap();
    let (mut notices, mut joined) = (Vec::new(), None);
    let mut seen = Vec::new();
    for i in 0..(75.0 / sim::DT) as u64 {
        let out = h.tick().unwrap();
        if let Some(n) = out.observed.notice {
            notices.push((i, n));
        }
        if out.fit.is_some() {
            joined = Some(i);
        }
        if i % 125 == 0 {
            let w = h.aic.controller().situation_weights().to_vec();
            seen.push((i as f64 * sim::DT, w));
        }
    }
    let learned: Vec<_> = notices.iter().filter(|(_, n)| n.recall.is_none()).collect();
    assert_eq!(
        learned.len(),
        1,
        "one increment, started by the paralysis: {notices:?}"
    );
    let (at, _) = learned[0];
    assert!(
        (10.0..25.0).contains(&(*at as f64 * sim::DT)),
        "{notices:?}"
    );
    // The leg answers again at 40 s: the change is noticed, and the first models are recalled.
    let recalled = notices.iter().find(|(k, _)| *k as f64 * sim::DT > 40.0);
    assert_eq!(
        recalled.map(|(_, n)| n.recall),
        Some(Some(0)),
        "{notices:?}"
    );
    let joined = joined.expect("the on-site model joined");
    assert!(joined as f64 * sim::DT < 39.0, "{joined}");
    assert_eq!(h.aic.controller().models().len(), 3);
    // While the leg is held the on-site model carries the gait; once it answers again, the
    // bootstrap's models carry it alone for the trial, with the gait they walked with before.
    let at = |t: f64| &seen.iter().find(|(s, _)| *s >= t).unwrap().1;
    let paralysed = at(38.0);
    assert!(paralysed[1] > 0.99, "{seen:?}");
    let recall = recalled.unwrap().0 as f64 * sim::DT;
    assert_eq!(at(recall + 1.0), &[1.0, 0.0], "{seen:?}");
    let trial = f64::from(preset.lifelong.recall_periods) * 1.25;
    assert_eq!(at(recall + trial - 2.0), &[1.0, 0.0], "{seen:?}");
}
