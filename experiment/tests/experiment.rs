//! Learning to walk, CI-sized: short stages, and one full default walk.

use experiment::navigate::{NavigateConfig, navigate};
use experiment::walk::{WalkConfig, WalkReport, walk};
use gait::Stage;
use hal::robot::RobotFile;
use sim::Terrain;
use std::path::Path;

fn robot() -> RobotFile {
    RobotFile::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/phantomx.toml"
    )))
    .unwrap()
}

fn short(increments: u32, babble: u32, track: u32, seed: u64) -> WalkConfig {
    let mut preset = services::presets::load(services::presets::WALKING).unwrap();
    preset.bootstrap.increments = increments;
    preset.bootstrap.babble_periods = babble;
    preset.bootstrap.track_periods = track;
    WalkConfig::bootstrap(preset, robot(), sim::Engine::Rapier, seed)
}

fn without_timing(mut r: WalkReport) -> WalkReport {
    r.wall_seconds = 0.0;
    for i in &mut r.increments {
        i.fit_ms = 0.0;
    }
    r
}

#[test]
fn a_short_bootstrap_is_reproducible_and_faithful_to_its_data() {
    let cfg = short(1, 60, 30, 5);
    let (a, ha) = walk(&cfg, |_| {}).unwrap();
    let (b, hb) = walk(&cfg, |_| {}).unwrap();
    let bytes = |h: &experiment::harness::Harness| {
        let c = h.aic.controller();
        serde_json::to_vec(&gait::world_model::WorldModel::from_models(
            c.sizes(),
            c.models(),
            None,
        ))
        .unwrap()
    };
    assert_eq!(bytes(&ha), bytes(&hb), "identical world-model bytes");
    let (a, b) = (without_timing(a), without_timing(b));
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap(),
        "identical JSON but for timing"
    );
    assert_eq!(a.increments.len(), 1);
    let r2 = &a.increments[0].r2_by_modality;
    assert_eq!(r2.len(), 23, "every modality");
    assert_eq!(r2["heading velocity"], a.increments[0].heading_r2);
    assert_eq!(a.sim_seconds, b.sim_seconds);
    // Faithful to its data: in-sample heading R² well above 0.
    let fit = &a.increments[0];
    assert!(
        fit.heading_r2_in_sample > 0.3,
        "in-sample heading R² {}",
        fit.heading_r2_in_sample
    );
    // A step of eq. 7 driven by a heading error alone is predicted to raise heading velocity.
    let c = ha.aic.controller();
    let model = &c.models()[0];
    let (n, m, cs) = model.sizes();
    let mut e = vec![0.0; m * cs];
    e[..cs].fill(1.0 / c.preset().hyper.s_ref_head); // y_ref above the estimate, heading only
    let step: Vec<f64> = (0..n * cs)
        .map(|j| {
            (0..m * cs)
                .map(|i| model.weights()[(i, j)] * e[i])
                .sum::<f64>()
                * c.preset().hyper.kappa_u
        })
        .collect();
    let predicted: f64 = (0..cs)
        .map(|d| {
            (0..n * cs)
                .map(|j| model.weights()[(d, j)] * step[j])
                .sum::<f64>()
        })
        .sum::<f64>()
        / cs as f64;
    assert!(
        predicted > 0.0,
        "the heading step raises predicted heading velocity ({predicted})"
    );
}

#[test]
fn the_harness_stage_machine_freezes_joins_at_a_boundary_and_keeps_the_gait_continuous() {
    let cfg = short(2, 60, 20, 3);
    let sim = sim::Sim::new(&cfg.robot, cfg.terrain);
    let ctl = gait::Controller::new(
        &cfg.preset,
        gait::Ablation::default(),
        cfg.seed,
        gait::Start::Bootstrap,
    );
    let aic =
        services::process::aic::AicTask::new(ctl, gait::reference::Strategy::Turngo, (20.0, 0.0));
    let mut h = experiment::harness::Harness::new(&cfg.robot, sim, aic, 0, cfg.seed);
    let mut frozen: Option<Vec<gait::aic::ModelState>> = None;
    let mut joins = Vec::new();
    loop {
        let before = (
            h.aic.controller().gait().to_vec(),
            h.aic.controller().models().len(),
        );
        let out = h.tick().unwrap();
        let c = h.aic.controller();
        if out.observed.stage.is_babbling() {
            let states = c.model_states().to_vec();
            match &frozen {
                Some(f) => assert_eq!(
                    f, &states,
                    "models frozen while babbling (tick {})",
                    out.tick.k
                ),
                None => frozen = Some(states),
            }
            assert_eq!(
                c.gait(),
                before.0.as_slice(),
                "the gait is frozen while babbling"
            );
        } else {
            frozen = None;
        }
        if c.models().len() > before.1 {
            assert!(
                out.observed.period_boundary && out.tick.p == 0,
                "joins at a period boundary"
            );
            let jump = c
                .gait()
                .iter()
                .zip(&before.0)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(jump < 0.05, "gait continuous across the join ({jump})");
            joins.push(out.tick.k);
        }
        if out.observed.stage == Stage::Deploy {
            break;
        }
    }
    assert_eq!(joins.len(), 2, "both models joined");
}

#[test]
fn navigate_holds_the_paralysed_leg_at_the_hal_exactly_inside_its_window() {
    let cfg = short(1, 80, 10, 2);
    let (_, h) = walk(&cfg, |_| {}).unwrap();
    let cp = services::files::checkpoint_of(h.aic.controller(), None);
    let models = h.aic.controller().models().to_vec();
    let nav = NavigateConfig {
        preset: cfg.preset.clone(),
        robot: cfg.robot.clone(),
        terrain: Terrain::Flat,
        engine: sim::Engine::Rapier,
        sensing: Default::default(),
        goal: (5.0, 0.0),
        minutes: 0.15, // 9 s
        strategy: gait::reference::Strategy::Turngo,
        ablation: gait::Ablation::default(),
        // R2, from 3 s to 6 s.
        scenario: services::scenario::Scenario::paralysis(4, 3.0, 6.0, sim::DT),
        seed: 2,
        record: None,
    };
    let stand = cfg.robot.standing_pose();
    let (mut held, mut outside) = (0, 0);
    let mut t0 = None;
    let mut mapped = vec![0.0; 18];
    let mut last = cfg.robot.standing_pose();
    navigate(&nav, &cp, models, |h| {
        let start = *t0.get_or_insert(h.sim.time() - sim::DT);
        let t = h.sim.time() - sim::DT - start; // the step just taken began at t
        let applied = h.sim.applied_targets();
        cfg.robot
            .joint_targets(&h.last_command().v[..18], &mut mapped);
        for j in 12..15 {
            // The HAL's hold goes through its slew limit: toward the standing pose, 0.1 rad
            // a tick at most, then there.
            assert!(
                (applied[j] - last[j]).abs() <= 0.1 + 1e-12,
                "t = {t}: jumped"
            );
            if (3.0..6.0).contains(&t) {
                let (now, before) = ((applied[j] - stand[j]).abs(), (last[j] - stand[j]).abs());
                assert!(
                    now <= before + 1e-12,
                    "t = {t}: R2 moves toward its standing pose"
                );
                if now < 1e-12 {
                    held += 1;
                }
            } else if (mapped[j] - applied[j]).abs() < 1e-12 {
                outside += 1;
            }
        }
        last.copy_from_slice(applied);
    })
    .unwrap();
    assert!(
        held >= 3 * 290,
        "held from within 10 ticks of the window's start ({held})"
    );
    assert!(
        outside > 3 * 200,
        "outside the window R2 follows its commands ({outside})"
    );
}

#[test]
fn one_full_default_walk_learns_to_go_toward_the_goal() {
    let preset = services::presets::load(services::presets::WALKING).unwrap();
    let cfg = WalkConfig {
        preset,
        robot: robot(),
        terrain: Terrain::Flat,
        engine: sim::Engine::Rapier,
        sensing: Default::default(),
        goal: (20.0, 0.0),
        seed: 1,
        record: None,
        resume: None,
    };
    let (report, _) = walk(&cfg, |_| {}).unwrap();
    let d: Vec<f64> = report
        .increments
        .iter()
        .map(|i| i.distance_toward_goal_m)
        .collect();
    assert_eq!(d.len(), 3);
    assert!(
        d[2] > 0.0 && d[2] > d[0],
        "last tracking stage {d:?} moves toward the goal, more than the first"
    );
    assert!(
        (report.sim_seconds - (1.0 + 3.0 * 415.0 * 1.25)).abs() < 1.5,
        "≈ 26 simulated minutes: {}",
        report.sim_seconds
    );
}

/// The lift diagnosis adds up: the femur span's change over a navigation is the sum of the
/// per-update steps its three modality groups made (up to what the clip and the span's kinks
/// make of a sum of separate steps), and the feet's figures come with the report.
#[test]
fn the_lift_push_accounts_for_the_change_of_the_femur_span() {
    let cp_path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/short-walk/checkpoint.json"
    ));
    let (cp, models) = services::files::read_checkpoint(cp_path).unwrap();
    let nav = NavigateConfig {
        preset: services::presets::load(&cp.preset).unwrap(),
        robot: robot(),
        terrain: Terrain::rough(2),
        engine: sim::Engine::Rapier,
        sensing: Default::default(),
        goal: (20.0, 0.0),
        minutes: 2.0,
        strategy: gait::reference::Strategy::Turngo,
        ablation: gait::Ablation::default(),
        scenario: services::scenario::Scenario::default(),
        seed: 2,
        record: None,
    };
    let r = navigate(&nav, &cp, models, |_| {}).unwrap();
    let p = &r.lift_push;
    assert_eq!(p.updates, 2 * 60 * 100 / 125 * 4, "one per segment change");
    let summed = (p.heading + p.other_pose + p.efforts) * p.updates as f64;
    let actual = r.gait_end.femur_span - r.gait_start.femur_span;
    assert!(
        actual.abs() > 0.01 && (summed - actual).abs() < 0.25 * actual.abs(),
        "summed {summed:.4} against {actual:.4}"
    );
    assert!(r.feet.periods >= 94 && r.feet_last_minute.periods >= 47);
    // The course: a period per 125 ticks, a minute per 6000, the minutes adding up to the run.
    assert_eq!((r.course.periods, r.course.minutes.len()), (96, 2));
    let made: f64 = r.course.minutes.iter().map(|m| m.toward_goal_m).sum();
    assert!((made - r.distance_toward_goal_m).abs() < 1e-9, "{made}");
    assert!(r.course.minutes.iter().all(|m| m.free_energy.is_finite()));
    let coupling = &r.gait_end.heading_coupling;
    assert_eq!(
        (coupling.len(), coupling[0].len()),
        (18, 4),
        "a row of C per joint"
    );
    assert!((0.0..0.05).contains(&r.feet.mean_clearance_m));
}

/// The speed preset does what it says on a short bootstrap: the heading reference reaches its
/// bound of 0.12 m/s (the walking preset's stops at 0.03), and eq. 7 never takes a model's gait
/// further than its trust radius from where that model was babbled: it reaches the bound, and
/// without the radius the same schedule goes past it.
#[test]
fn the_speed_preset_asks_for_more_speed_and_keeps_each_gait_within_its_trust_radius() {
    let walk = |name: &str| {
        let mut cfg = short(2, 40, 60, 3);
        let schedule = cfg.preset.bootstrap.clone();
        cfg.preset = services::presets::load(name).unwrap();
        cfg.preset.bootstrap = schedule;
        let mut widest: f64 = 0.0;
        let mut highest_reference: f64 = 0.0;
        let (report, h) = walk(&cfg, |_| {}).unwrap();
        let c = h.aic.controller();
        for (model, state) in c.models().iter().zip(c.model_states()) {
            for (u, b) in state.u.iter().zip(model.base_gait()) {
                widest = widest.max((u - b).abs());
            }
        }
        highest_reference = highest_reference.max(h.aic.reference()[gait::sensors::HEAD]);
        (cfg.preset, report, widest, highest_reference)
    };
    let (speed, report, widest, reference) = walk("phantomx-sim-speed");
    let r = speed
        .trust_radius
        .expect("the speed preset has a trust radius");
    assert_eq!(speed.hyper.y_bound_planar, 0.12);
    assert_eq!(reference, 0.12, "the goal 20 m ahead asks for the bound");
    assert!(widest <= r + 1e-12, "within r = {r}: {widest}");
    let last = report.increments.last().unwrap();
    assert!(last.gait.excursion_max <= r + 1e-12);
    let (walking, _, unbounded, reference) = walk(services::presets::WALKING);
    assert_eq!(walking.trust_radius, None);
    assert_eq!(reference, 0.03);
    assert!(
        unbounded > r && widest > 0.99 * r,
        "the walking preset's gait went {unbounded} from its base; the speed preset's reached its bound ({widest})"
    );
}

/// Issue 28's options on a short bootstrap: the evidence preset's models carry their posteriors (into
/// the world-model file), each option changes what the robot does once a model with a posterior
/// exists and nothing before it, and `--sensing robot` changes what it senses from the start.
#[test]
fn every_bayesian_option_acts_through_the_posterior_on_a_short_bootstrap() {
    use gait::preset::{Babbling, GaitStep, Precision, Weighting};
    type Edit = dyn Fn(&mut WalkConfig);
    let run = |edit: &Edit| {
        let mut cfg = short(2, 40, 40, 4);
        let schedule = cfg.preset.bootstrap.clone();
        cfg.preset = services::presets::load("phantomx-sim-evidence").unwrap();
        cfg.preset.bootstrap = schedule;
        edit(&mut cfg);
        let (report, h) = walk(&cfg, |_| {}).unwrap();
        let c = h.aic.controller();
        assert!(
            c.models().iter().all(|m| m.posterior().is_some()),
            "evidence fits"
        );
        let wm = gait::world_model::WorldModel::from_models(c.sizes(), c.models(), None);
        assert!(
            wm.models.iter().all(|r| r.posterior.is_some()),
            "the file keeps them"
        );
        (report, c.gait().to_vec())
    };
    let (base, base_gait) = run(&|_| {});
    let fields = |r: &WalkReport| {
        r.increments
            .iter()
            .map(|i| i.distance_toward_goal_m)
            .collect::<Vec<_>>()
    };
    let options: [(&str, &Edit); 5] = [
        ("eq6", &|c| c.preset.bayes.eq6 = Precision::Predictive),
        ("eq7 expected", &|c| c.preset.bayes.eq7 = GaitStep::Expected),
        ("eq7 precision", &|c| {
            c.preset.bayes.eq7 = GaitStep::Precision
        }),
        ("ensemble", &|c| {
            c.preset.bayes.ensemble = Weighting::Precision
        }),
        ("babbling", &|c| {
            c.preset.bayes.babbling = Babbling::Information
        }),
    ];
    for (name, edit) in options {
        let (r, gait) = run(edit);
        // Increment 1 babbles before any model exists, so its fit is the same; what follows is not.
        assert_eq!(
            r.increments[0].heading_r2, base.increments[0].heading_r2,
            "{name}"
        );
        assert_ne!(gait, base_gait, "{name} changes the gait");
        assert_ne!(
            fields(&r),
            fields(&base),
            "{name} changes where the robot went"
        );
    }
    let (robot, _) = run(&|c| c.sensing = sim::sensing::Sensing::Robot);
    assert_ne!(
        robot.increments[0].heading_r2, base.increments[0].heading_r2,
        "robot sensing"
    );
}

/// docs/RESULTS.md's calibration table (issue 28): the period-mean heading prediction's error
/// over its predictive std, in-sample and on 5 contiguous held-out blocks of babbling, for four
/// bootstraps of `phantomx-sim-evidence` (`-- --ignored --nocapture`, 107 s).
#[test]
#[ignore]
fn posterior_calibration_on_held_out_babbling() {
    use gait::regression::{Dataset, fit_evidence};
    let robot = robot();
    for seed in [1u64, 5, 11, 12] {
        let preset = services::presets::load("phantomx-sim-evidence").unwrap();
        let cfg = WalkConfig::bootstrap(preset, robot.clone(), sim::Engine::Rapier, seed);
        let (_, h) = walk(&cfg, |_| {}).unwrap();
        let (n, m, c) = h.aic.controller().sizes();
        for (inc, (base, data)) in h.learner.history().iter().enumerate() {
            let mut zs = [Vec::new(), Vec::new()];
            let s = data.len();
            for f in 0..5 {
                let (lo, hi) = (f * s / 5, (f + 1) * s / 5);
                let mut train = Dataset::new(n * c, m * c);
                for j in (0..lo).chain(hi..s) {
                    let (u, y) = data.sample(j);
                    train.push(u, y);
                }
                let model = fit_evidence((n, m, c), base, &train).unwrap();
                let p = model.posterior().unwrap();
                let (mut dx, mut out, mut z) =
                    (vec![0.0; n * c], vec![0.0; m * c], vec![0.0; n * c]);
                for j in 0..s {
                    let (u, y) = data.sample(j);
                    model.predict(u, &mut dx, &mut out);
                    p.project(&dx, &mut z);
                    let obs: f64 = y[..c].iter().sum::<f64>() / c as f64;
                    let pred: f64 = out[..c].iter().sum::<f64>() / c as f64;
                    let v = p.predictive_variance(0, &z) / c as f64;
                    let held = (lo..hi).contains(&j);
                    zs[usize::from(held)].push((obs - pred) / v.sqrt());
                }
            }
            let rms = |v: &Vec<f64>| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
            println!(
                "seed {seed} increment {}: rms z in-sample {:.2}, held-out {:.2}",
                inc + 1,
                rms(&zs[0]),
                rms(&zs[1])
            );
            // In-sample the posterior is calibrated (docs/RESULTS.md: 0.84–1.12).
            assert!(
                (0.7..1.3).contains(&rms(&zs[0])),
                "seed {seed}: {}",
                rms(&zs[0])
            );
        }
    }
}
