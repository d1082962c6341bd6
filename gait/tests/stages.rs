//! The stage machine and the ensemble, at the controller's level, with the small test preset:
//! P = 8 ticks per period, C = 4, B = 2 increments of 3 babbling samples and 2 tracking periods.
//! Period boundaries (p = 0) fall at k = 7, 15, 23, …

use gait::regression::{Dataset, fit};
use gait::testing::small_preset;
use gait::{Ablation, Controller, ForwardModel, Observed, Stage, Start};
use nalgebra::DMatrix;

fn gamma(k: u64) -> Vec<f64> {
    (0..6)
        .map(|m| 0.01 * ((k as f64) * 0.3 + m as f64).sin())
        .collect()
}

fn y_ref() -> Vec<f64> {
    let mut r = vec![0.0; 6];
    r[gait::sensors::HEAD] = 0.03;
    r
}

/// A model fitted on what the controller recorded.
fn fit_on(ctl: &Controller, data: &Dataset) -> ForwardModel {
    fit(ctl.sizes(), ctl.base_gait(), data, 1e-3).unwrap()
}

/// Tick k's observation with the lockstep hand-over: the sample recorded, and when babbling
/// ends, the model fitted on the increment's samples and offered before this tick's act (so it
/// joins now).
fn observe_lockstep(ctl: &mut Controller, data: &mut Dataset, k: u64) -> Observed {
    let obs = ctl.observe(k, &gamma(k)).unwrap();
    if obs.sample {
        let (u, y) = ctl.last_sample();
        data.push(u, y);
    }
    if obs.babble_complete {
        let model = fit_on(ctl, data);
        *data = Dataset::new(8, 24);
        ctl.offer_model(model).unwrap();
    }
    obs
}

#[test]
fn bootstrap_timeline() {
    let preset = small_preset();
    let mut ctl = Controller::new(&preset, Ablation::default(), 11, Start::Bootstrap);
    let mut data = Dataset::new(8, 24);
    let mut samples_at = Vec::new();
    let mut stages = Vec::new();
    let mut noise_changes = Vec::new();
    let mut last_noise = Vec::new();
    let mut frozen: Option<(Vec<f64>, Vec<gait::aic::ModelState>)> = None;
    for k in 0..100u64 {
        let obs = observe_lockstep(&mut ctl, &mut data, k);
        if obs.sample {
            samples_at.push(k);
        }
        if ctl.noise() != last_noise.as_slice() {
            noise_changes.push(k);
            last_noise = ctl.noise().to_vec();
        }
        let v = ctl.act(&y_ref()).unwrap().to_vec();
        stages.push(obs.stage);
        // While babbling, the output is exactly the de-embedded base gait + ε.
        if obs.stage.is_babbling() {
            let drive: Vec<f64> = ctl
                .base_gait()
                .iter()
                .zip(ctl.noise())
                .map(|(b, e)| b + e)
                .collect();
            let mut expected = vec![0.0; 2];
            gait::embedding::de_embed(&drive, ctl.activations(), &mut expected);
            assert_eq!(v, expected, "babbling output at k = {k}");
            // Models and gait are frozen for the whole stage.
            let now = (ctl.gait().to_vec(), ctl.model_states().to_vec());
            match &frozen {
                Some(f) => assert_eq!(f, &now, "models frozen while babbling (k = {k})"),
                None => frozen = Some(now),
            }
        } else {
            frozen = None;
        }
    }
    // The first, partial period (k = 0..6) gives no sample; then one per whole period.
    assert_eq!(samples_at, [15, 23, 31, 55, 63, 71]);
    // Noise drawn once per period while babbling: at the stage's first tick and at each
    // boundary that does not end it.
    assert_eq!(noise_changes, [0, 7, 15, 23, 47, 55, 63]);
    let at = |k: usize| stages[k];
    assert_eq!(
        at(0),
        Stage::Babble {
            increment: 1,
            samples: 0
        }
    );
    assert_eq!(
        at(30),
        Stage::Babble {
            increment: 1,
            samples: 2
        }
    );
    assert_eq!(
        at(31),
        Stage::Track {
            increment: 1,
            periods: 0
        }
    );
    assert_eq!(
        at(39),
        Stage::Track {
            increment: 1,
            periods: 1
        }
    );
    assert_eq!(
        at(46),
        Stage::Track {
            increment: 1,
            periods: 1
        }
    );
    assert_eq!(
        at(47),
        Stage::Babble {
            increment: 2,
            samples: 0
        }
    );
    assert_eq!(
        at(71),
        Stage::Track {
            increment: 2,
            periods: 0
        }
    );
    assert_eq!(
        at(86),
        Stage::Track {
            increment: 2,
            periods: 1
        }
    );
    assert_eq!(at(87), Stage::Deploy);
    assert_eq!(at(99), Stage::Deploy);
    assert_eq!(ctl.models().len(), 2);
}

#[test]
fn models_join_at_a_period_boundary_and_the_gait_is_continuous() {
    let preset = small_preset();
    let mut ctl = Controller::new(&preset, Ablation::default(), 3, Start::Bootstrap);
    let mut data = Dataset::new(8, 24);
    let mut model = None;
    let mut gait_before_babble2 = Vec::new();
    for k in 0..100u64 {
        let obs = ctl.observe(k, &gamma(k)).unwrap();
        if obs.sample {
            let (u, y) = ctl.last_sample();
            data.push(u, y);
        }
        if obs.babble_complete {
            model = Some(fit_on(&ctl, &data));
            data = Dataset::new(8, 24);
            assert!(ctl.awaiting_model());
        }
        // Realtime hand-over: the model arrives mid-period (k = 35 and k = 75) and joins at the
        // next boundary (k = 39 and k = 79); until then the robot holds what it has.
        if k == 35 || k == 75 {
            ctl.offer_model(model.take().unwrap()).unwrap();
        }
        let joined_before = ctl.models().len();
        let gait_before = ctl.gait().to_vec();
        ctl.act(&y_ref()).unwrap();
        let joined_now = ctl.models().len() > joined_before;
        assert_eq!(joined_now, k == 39 || k == 79, "join tick (k = {k})");
        if (32..39).contains(&k) {
            assert!(
                ctl.gait().iter().all(|&u| u == 0.0),
                "no model yet: the zero base gait holds"
            );
        }
        if k == 46 {
            gait_before_babble2 = ctl.gait().to_vec();
        }
        if k == 47 {
            // Tracking periods count from the end of babbling (k = 31), not from the late join:
            // babble 2 starts at k = 47, with u' = the gait at that moment.
            assert_eq!(
                obs.stage,
                Stage::Babble {
                    increment: 2,
                    samples: 0
                }
            );
            assert_eq!(ctl.base_gait(), gait_before_babble2.as_slice());
        }
        if k == 79 {
            // The joining model starts at u' = the current gait; the mean is unchanged by the
            // join itself, so the only change is this tick's one AIC step.
            let step: f64 = ctl
                .gait()
                .iter()
                .zip(&gait_before)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                step < 0.05,
                "gait continuous across the join (max change {step})"
            );
        }
    }
    assert!(
        ctl.offer_model(fit_on(&ctl, &{
            let mut d = Dataset::new(8, 24);
            d.push(&[0.0; 8], &[0.0; 24]);
            d
        }))
        .is_err(),
        "no model is awaited in deploy"
    );
}

#[test]
fn ensemble_averages_the_model_gaits() {
    let preset = small_preset();
    // Two models with zero weights (eq. 7 moves nothing) and base gaits 0.2 and −0.4.
    let model = |u: f64| {
        ForwardModel::new((2, 6, 4), vec![u; 8], vec![0.0; 24], DMatrix::zeros(24, 8)).unwrap()
    };
    let mut ctl = Controller::new(
        &preset,
        Ablation::default(),
        0,
        Start::Deploy(vec![model(0.2), model(-0.4)]),
    );
    assert!(
        ctl.gait().iter().all(|&u| (u - (-0.1)).abs() < 1e-15),
        "(0.2 − 0.4)/2 = −0.1"
    );
    let v = ctl.step(0, &[0.0; 6], &y_ref()).unwrap().1.to_vec();
    assert!(
        v.iter().all(|&x| (x - (-0.1)).abs() < 1e-15),
        "Σ_c a_c·(−0.1) = −0.1"
    );
    // Single-model ablation: only the last model's gait.
    let single: Ablation = "closed-single".parse().unwrap();
    let ctl = Controller::new(
        &preset,
        single,
        0,
        Start::Deploy(vec![model(0.2), model(-0.4)]),
    );
    assert!(ctl.gait().iter().all(|&u| u == -0.4));
    // With real weights, u is the mean of the model states after every update.
    let mut w = DMatrix::zeros(24, 8);
    w[(0, 0)] = 1.0;
    w[(1, 5)] = -0.5;
    let m1 = ForwardModel::new((2, 6, 4), vec![0.1; 8], vec![0.0; 24], w.clone()).unwrap();
    let m2 = ForwardModel::new((2, 6, 4), vec![-0.1; 8], vec![0.01; 24], w * 2.0).unwrap();
    let mut ctl = Controller::new(&preset, Ablation::default(), 0, Start::Deploy(vec![m1, m2]));
    for k in 0..40 {
        ctl.step(k, &gamma(k), &y_ref()).unwrap();
        let s = ctl.model_states();
        for (j, u) in ctl.gait().iter().enumerate() {
            assert_eq!(*u, (s[0].u[j] + s[1].u[j]) * 0.5);
        }
    }
    assert!(ctl.model_states()[0].u[0] != 0.1, "eq. 7 moved the gait");
}

#[test]
fn refused_input_leaves_the_state_alone() {
    let preset = small_preset();
    let mut ctl = Controller::new(&preset, Ablation::default(), 0, Start::Bootstrap);
    ctl.step(0, &gamma(0), &y_ref()).unwrap();
    let before = ctl.state();
    let mut bad = gamma(1);
    bad[3] = f64::NAN;
    assert_eq!(
        ctl.step(1, &bad, &y_ref()).unwrap_err().to_string(),
        "gamma[3] is not a finite number"
    );
    assert!(ctl.step(1, &gamma(1)[..5], &y_ref()).is_err());
    assert!(ctl.step(0, &gamma(0), &y_ref()).is_err(), "tick 0 again");
    let mut bad_ref = y_ref();
    bad_ref[0] = f64::INFINITY;
    assert!(ctl.step(1, &gamma(1), &bad_ref).is_err());
    assert_eq!(ctl.state(), before);
}

#[test]
fn an_ensemble_window_retires_the_oldest_model_without_a_jump_in_the_gait() {
    let mut preset = small_preset();
    preset.bootstrap.increments = 3;
    preset.ensemble_window = Some(2);
    // Long enough tracking for the first two models' gaits to drift apart.
    preset.bootstrap.track_periods = 20;
    let mut ctl = Controller::new(&preset, Ablation::default(), 5, Start::Bootstrap);
    let mut data = Dataset::new(8, 24);
    let mut slid = false;
    let mut first_state_at_slide = Vec::new();
    for k in 0..800u64 {
        observe_lockstep(&mut ctl, &mut data, k);
        let before = ctl.models().len();
        let gait_before = ctl.gait().to_vec();
        let spread_before = match ctl.model_states() {
            [a, b] => {
                a.u.iter()
                    .zip(&b.u)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max)
            }
            _ => 0.0,
        };
        ctl.act(&y_ref()).unwrap();
        if before == 2 && ctl.models().len() == 3 {
            slid = true;
            // Models 2 and 3 restart from the running gait: only this tick's AIC step moves it.
            let step = ctl
                .gait()
                .iter()
                .zip(&gait_before)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            // Without the restart the gait would jump by about a quarter of how far the
            // first two models' gaits had drifted apart.
            assert!(
                step < spread_before / 20.0,
                "gait continuous as the window slides ({step}; models 1, 2 were {spread_before} apart)"
            );
            first_state_at_slide = ctl.model_states()[0].u.clone();
        }
        if slid {
            let s = ctl.model_states();
            assert_eq!(
                s[0].u, first_state_at_slide,
                "the retired model is not updated"
            );
            let mean: Vec<f64> = (0..8).map(|j| (s[1].u[j] + s[2].u[j]) / 2.0).collect();
            assert_eq!(ctl.gait(), mean.as_slice(), "Line 15 over the newest two");
        }
    }
    assert!(slid, "the third model joined");
    assert_eq!(ctl.stage(), Stage::Deploy);
}

/// Every gait entry of every model, at its greatest distance from that model's base gait over
/// a short bootstrap and deployment, with `trust_radius` = `r`.
fn widest_excursion(r: Option<f64>) -> f64 {
    let mut preset = small_preset();
    preset.trust_radius = r;
    preset.bootstrap.track_periods = 20;
    let mut ctl = Controller::new(&preset, Ablation::default(), 5, Start::Bootstrap);
    let mut data = Dataset::new(8, 24);
    let mut widest: f64 = 0.0;
    for k in 0..600u64 {
        observe_lockstep(&mut ctl, &mut data, k);
        ctl.act(&y_ref()).unwrap();
        for (model, state) in ctl.models().iter().zip(ctl.model_states()) {
            for (u, b) in state.u.iter().zip(model.base_gait()) {
                widest = widest.max((u - b).abs());
            }
        }
    }
    assert_eq!(ctl.stage(), Stage::Deploy);
    widest
}

#[test]
fn a_trust_radius_keeps_each_models_gait_near_where_it_was_babbled() {
    let free = widest_excursion(None);
    assert!(free > 1e-3, "unbounded, eq. 7 moves the gait by {free}");
    let r = free / 4.0;
    let held = widest_excursion(Some(r));
    assert!(
        held <= r + 1e-12 && held > 0.9 * r,
        "within r = {r}, and up against it: {held}"
    );
    let mut preset = small_preset();
    preset.trust_radius = Some(0.0);
    assert_eq!(preset.validate().unwrap_err().key, "trust_radius");
}

#[test]
fn an_ensemble_window_of_zero_is_refused() {
    let mut preset = small_preset();
    preset.ensemble_window = Some(0);
    let err = preset.validate().unwrap_err();
    assert_eq!(err.key, "ensemble_window");
}

#[test]
fn a_preset_whose_estimator_step_diverges_is_refused() {
    let mut preset = small_preset();
    let h = &preset.hyper;
    let step = h.kappa_x * (1.0 / h.sigma_y + 1.0 / h.sigma_u + 1.0 / h.sigma_x);
    assert!(
        step < 2.0 && preset.validate().is_ok(),
        "the shipped values are stable"
    );
    preset.hyper.kappa_x = 5.0;
    let err = preset.validate().unwrap_err();
    assert_eq!(err.key, "hyper.kappa_x");
    assert!(err.expected.contains("< 2"), "{err:?}");
    // Just inside the bound is accepted.
    let h = &preset.hyper;
    preset.hyper.kappa_x = 1.99 / (1.0 / h.sigma_y + 1.0 / h.sigma_u + 1.0 / h.sigma_x);
    assert!(preset.validate().is_ok());
    // And eq. 7's: κ_u = 1e308 is finite, and overflows the gait.
    preset.hyper.kappa_u = 1e308;
    let err = preset.validate().unwrap_err();
    assert_eq!(err.key, "hyper.kappa_u");
    preset.hyper.kappa_u = 0.99;
    assert!(preset.validate().is_ok());
}

/// A model at the edge of plausibility (weights of 1e6) and finite but absurd readings overflow
/// eq. 7: the model's state restarts from the prior, the reset is counted, and the command is
/// never a NaN.
#[test]
fn an_estimate_that_overflows_is_reset_to_the_prior_and_the_command_stays_finite() {
    let preset = small_preset();
    let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
    let model = ForwardModel::new(
        (n, m, c),
        vec![0.0; n * c],
        vec![0.5; m * c],
        DMatrix::from_element(m * c, n * c, 1e6),
    )
    .unwrap();
    let mut ctl = Controller::new(&preset, Ablation::default(), 1, Start::Deploy(vec![model]));
    let absurd = vec![1e305; m];
    for k in 0..40 {
        let (_, v) = ctl.step(k, &absurd, &y_ref()).unwrap();
        assert!(v.iter().all(|x| x.is_finite()), "tick {k}: {v:?}");
        let s = &ctl.model_states()[0];
        assert!(
            s.x_star.iter().chain(&s.u).all(|x| x.is_finite()),
            "tick {k}: state"
        );
    }
    assert!(ctl.resets() > 0, "the overflow was caught and counted");
}

#[test]
fn more_increments_babble_around_the_deployed_gait_and_join_the_ensemble() {
    let mut preset = small_preset();
    let mut ctl = Controller::new(&preset, Ablation::default(), 11, Start::Bootstrap);
    let mut data = Dataset::new(8, 24);
    let mut k = 0;
    while ctl.stage() != Stage::Deploy {
        observe_lockstep(&mut ctl, &mut data, k);
        ctl.act(&y_ref()).unwrap();
        k += 1;
    }
    // Deployed a few ticks, stopped mid-period: two more increments from here.
    for _ in 0..13 {
        ctl.step(k, &gamma(k), &y_ref()).unwrap();
        k += 1;
    }
    let gait = ctl.gait().to_vec();
    preset.bootstrap.increments = 4;
    let models = ctl.models().to_vec();
    let mut more = Controller::resume(
        &preset,
        Ablation::default(),
        11,
        models.clone(),
        ctl.state(),
    )
    .unwrap();
    assert_eq!(more.base_gait(), gait.as_slice());
    // No noise until the next period boundary, then one ε per period, a sample per whole one.
    let mut stages = Vec::new();
    let mut samples_at = Vec::new();
    let first = k;
    let boundary = (first..).find(|t| (t + 1) % 8 == 0).unwrap();
    while more.stage() != Stage::Deploy && k < first + 200 {
        let obs = observe_lockstep(&mut more, &mut data, k);
        if obs.sample {
            samples_at.push(k);
        }
        if k < boundary {
            assert!(more.noise().iter().all(|&e| e == 0.0), "tick {k}");
        }
        more.act(&y_ref()).unwrap();
        if stages.last() != Some(&more.stage().name()) {
            stages.push(more.stage().name());
        }
        k += 1;
    }
    assert_eq!(more.models().len(), 4, "two models joined");
    assert_eq!(
        &more.models()[..2],
        models.as_slice(),
        "the deployed ones kept"
    );
    assert_eq!(
        stages,
        ["babble", "track", "babble", "track", "deploy"],
        "{stages:?}"
    );
    // The boundary after the resume tick draws ε; samples end the periods after it.
    assert_eq!(
        samples_at[..3],
        [boundary + 8, boundary + 16, boundary + 24]
    );
    // Refused: a controller still bootstrapping, and a B that leaves no increment.
    let boot = Controller::new(&preset, Ablation::default(), 11, Start::Bootstrap);
    let e = Controller::resume(&preset, Ablation::default(), 11, vec![], boot.state());
    assert!(e.unwrap_err().to_string().contains("has not finished"));
    preset.bootstrap.increments = 2;
    let e = Controller::resume(&preset, Ablation::default(), 11, models, ctl.state());
    assert!(e.unwrap_err().to_string().contains("leave none"));
}
