//! The controller's per-tick cost, warm, as latency percentiles, and one model fit's.
//!
//! Each tick is timed on its own (the clock read costs tens of ns and is included), and split
//! into plain ticks and segment-change ticks (the AIC update of every model). The models are
//! dense and fixed (no babbling), at the preset's sizes; the figures depend only on the sizes.

use super::BenchError;
use crate::stats::percentile;
use gait::{Ablation, Controller, ForwardModel, Preset, Start};
use nalgebra::DMatrix;
use std::time::Instant;

/// Percentiles of one kind of tick, µs.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Latency {
    /// Ticks measured.
    pub count: usize,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// The slowest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Latency {
    /// The figures of `xs` (sorted here).
    pub fn of(xs: &mut [f64]) -> Latency {
        xs.sort_by(f64::total_cmp);
        Latency {
            count: xs.len(),
            p50: percentile(xs, 50.0),
            p90: percentile(xs, 90.0),
            p99: percentile(xs, 99.0),
            max: percentile(xs, 100.0),
            mean: xs.iter().sum::<f64>() / xs.len().max(1) as f64,
        }
    }
}

/// `bench gait` for one preset.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GaitBench {
    /// Ticks that only step the CPG and estimate (eq. 6).
    pub plain: Latency,
    /// Segment-change ticks: the AIC update (eq. 7) of every model.
    pub update: Latency,
    /// The update's arithmetic, kflop (two passes over every model's weights).
    pub update_kflop: f64,
}

/// A dense, deterministic model of the given sizes (smooth bounded values; no RNG needed).
fn dense(n: usize, m: usize, c: usize, salt: f64) -> ForwardModel {
    let (nc, mc) = (n * c, m * c);
    let base = (0..nc)
        .map(|j| 0.1 * (j as f64 * 0.7 + salt).sin())
        .collect();
    let bias = (0..mc)
        .map(|i| 0.01 * (i as f64 * 0.3 + salt).cos())
        .collect();
    let w = DMatrix::from_fn(mc, nc, |i, j| {
        0.02 * ((i * 31 + j * 17) as f64 * 0.013 + salt).sin()
    });
    ForwardModel::new((n, m, c), base, bias, w).expect("sizes")
}

/// A dense posterior for a model of these sizes: the eigenbasis of a fixed positive definite
/// matrix, precisions of the magnitudes fits give (the update's cost depends only on sizes).
fn dense_posterior(n: usize, m: usize, c: usize, salt: f64) -> gait::bayes::Posterior {
    let d = n * c;
    let a = DMatrix::from_fn(2 * d, d, |i, j| {
        ((i * 13 + j * 7) as f64 * 0.011 + salt).sin()
    });
    let (q, eigvals) = gait::bayes::eigen(a.tr_mul(&a));
    let x_mean = (0..d).map(|j| 0.01 * (j as f64 + salt).cos()).collect();
    gait::bayes::Posterior::new(x_mean, q, eigvals, vec![1e4; m], vec![1e5; m], 300)
        .expect("a posterior")
}

/// `ticks` ticks (after 5 000 to warm up) of a controller of `preset`'s sizes with `models`
/// dense models.
pub fn gait(p: &Preset, models: usize, ticks: u64) -> GaitBench {
    let (n, m, c) = (p.sizes.n, p.sizes.m, p.hyper.c);
    let ensemble: Vec<ForwardModel> = (0..models)
        .map(|i| {
            let f = dense(n, m, c, i as f64);
            match p.bayes.regression {
                gait::preset::Regression::Ridge => f,
                gait::preset::Regression::Evidence => f
                    .with_posterior(dense_posterior(n, m, c, i as f64))
                    .expect("sizes"),
            }
        })
        .collect();
    let mut ctl = Controller::new(p, Ablation::default(), 1, Start::Deploy(ensemble));
    let mut gamma = vec![0.0; m];
    let mut y_ref = vec![0.0; m];
    y_ref[gait::sensors::HEAD] = 0.03;
    let (mut plain, mut update) = (Vec::with_capacity(ticks as usize), Vec::new());
    let warm = 5_000u64;
    for k in 0..warm + ticks {
        for (i, g) in gamma.iter_mut().enumerate() {
            *g = 0.05 * ((k as f64) * 0.05 + i as f64).sin();
        }
        let t0 = Instant::now();
        let (obs, v) = ctl.step(k, &gamma, &y_ref).expect("valid input");
        std::hint::black_box(v);
        let dt = t0.elapsed().as_nanos() as f64 / 1000.0;
        if k >= warm {
            if obs.segment_changed {
                update.push(dt)
            } else {
                plain.push(dt)
            }
        }
    }
    GaitBench {
        plain: Latency::of(&mut plain),
        update: Latency::of(&mut update),
        update_kflop: 2.0 * 2.0 * (m * c * n * c) as f64 * models as f64 / 1000.0,
    }
}

/// `bench fit` for one preset, ms.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct FitBench {
    /// Median.
    pub p50: f64,
    /// The fastest.
    pub min: f64,
    /// The slowest.
    pub max: f64,
}

/// One model fit (eq. 1's ridge regression, all M·C outputs at once) from `samples` babbling
/// periods at `p`'s sizes, `repeats` times; the samples are a fixed smooth function plus
/// babbling-like spread, so the figure depends only on the sizes.
pub fn fit(p: &Preset, samples: usize, repeats: usize) -> Result<FitBench, BenchError> {
    use gait::regression::{Dataset, fit_with};
    let (n, m, c) = (p.sizes.n, p.sizes.m, p.hyper.c);
    let (nc, mc) = (n * c, m * c);
    let mut data = Dataset::with_capacity(nc, mc, samples);
    let base = vec![0.0; nc];
    for j in 0..samples {
        let u: Vec<f64> = (0..nc)
            .map(|i| 0.2 * ((j * 7919 + i * 104_729) as f64 * 1e-3).sin())
            .collect();
        let y: Vec<f64> = (0..mc)
            .map(|r| {
                u.iter()
                    .enumerate()
                    .map(|(i, x)| x * ((r + i) as f64).cos())
                    .sum::<f64>()
                    * 0.01
            })
            .collect();
        data.push(&u, &y);
    }
    let mut times = Vec::new();
    for _ in 0..repeats {
        let t = Instant::now();
        fit_with((n, m, c), &base, &data, p.bayes.method(p.bootstrap.ridge))?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let l = Latency::of(&mut times);
    Ok(FitBench {
        p50: l.p50,
        min: times.first().copied().unwrap_or(0.0),
        max: l.max,
    })
}
