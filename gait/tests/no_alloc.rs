//! The per-tick path performs no heap allocation: a counting global allocator watches every
//! `observe` and `act`, through babbling, the model hand-over, tracking and deployment.
//! (One test in this binary, so nothing else allocates on the counted thread meanwhile.)

use gait::preset::{Babbling, Bayes, GaitStep, Precision, Regression, Variant, Weighting};
use gait::regression::{Dataset, fit_with};
use gait::testing::small_preset;
use gait::testing::{CountingAlloc, counted};
use gait::{Ablation, Controller, Start};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn no_allocation_per_tick() {
    // The Daisy's sizes (N = 18, M = 23, C = 6, P = 125), short stages, 3 increments.
    let mut preset = small_preset();
    preset.sizes.n = 18;
    preset.sizes.m = 23;
    preset.hyper.c = 6;
    preset.hyper.t = 1.25;
    preset.bootstrap.increments = 3;
    preset.bootstrap.babble_periods = 4;
    preset.bootstrap.track_periods = 3;
    let every = |eq7| Bayes {
        regression: Regression::Evidence,
        eq6: Precision::Predictive,
        eq7,
        ensemble: Weighting::Precision,
        babbling: Babbling::Information,
    };
    // Lifelong learning, short: after deployment the efforts change for good, so the watch
    // notices, an on-site increment babbles while walking, its model joins, situations are
    // weighed, recalled and shelved.
    let lifelong = gait::preset::Lifelong {
        enabled: true,
        settle_periods: 0,
        calibrate_periods: 2,
        window_periods: 4,
        sustain_periods: 2,
        min_gap_periods: 0,
        babble_periods: 4,
        recall_periods: 2,
        ..Default::default()
    };
    for (variant, clip, bayes, on_site) in [
        (Variant::Paper, false, Bayes::default(), false),
        (Variant::Meanref, true, Bayes::default(), false),
        (Variant::Meanref, true, every(GaitStep::Expected), false),
        (Variant::Paper, true, every(GaitStep::Precision), false),
        (Variant::Meanref, true, Bayes::default(), true),
    ] {
        preset.variant = variant;
        preset.clip_gait = clip;
        preset.bayes = bayes;
        preset.lifelong.enabled = false;
        if on_site {
            preset.lifelong = lifelong;
        }
        let mut ctl = Controller::new(&preset, Ablation::default(), 1, Start::Bootstrap);
        let mut data = Dataset::new(18 * 6, 23 * 6);
        let (mut gamma, y_ref) = (vec![0.0; 23], vec![0.01; 23]);
        let mut total = 0;
        for k in 0..125 * 80 {
            // From period 36 (deployed by then) the efforts are five times what they were.
            let gain = if on_site && k >= 125 * 36 { 5.0 } else { 1.0 };
            for (i, g) in gamma.iter_mut().enumerate() {
                let scale = if i >= 5 { gain } else { 1.0 };
                *g = 0.1 * scale * ((k as f64) * 0.01 + i as f64).sin();
            }
            let (obs, n) = counted(|| ctl.observe(k, &gamma).unwrap());
            total += n;
            if obs.sample {
                let (u, y) = ctl.last_sample();
                data.push(u, y); // the learner's side: allowed to allocate
            }
            if obs.babble_complete {
                let method = preset.bayes.method(1e-3);
                let model = fit_with(ctl.sizes(), ctl.base_gait(), &data, method).unwrap();
                data = Dataset::new(18 * 6, 23 * 6);
                ctl.offer_model(model).unwrap();
            }
            let (_, n) = counted(|| {
                ctl.act(&y_ref).unwrap();
            });
            total += n;
        }
        if on_site {
            assert!(ctl.models().len() > 3, "models learned on site");
        } else {
            assert_eq!(
                ctl.stage(),
                gait::Stage::Deploy,
                "the run reached deployment"
            );
            assert_eq!(ctl.models().len(), 3);
        }
        assert_eq!(
            total, 0,
            "allocations on the tick path ({variant:?}, {bayes:?})"
        );
    }
    // The counter works: a Vec allocates.
    let (_, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert_eq!(n, 1);
}
