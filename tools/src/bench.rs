//! `gaitctl bench gait`: the controller's per-tick cost (the stack's benchmarks are in
//! `benchstack`), warm, as latency percentiles.
//!
//! Each tick is timed on its own (the clock read costs tens of ns and is included), and split
//! into plain ticks and segment-change ticks (the AIC update of every model). The models are
//! dense and fixed (no babbling), at the preset's sizes; the figures depend only on the sizes.

use crate::CliError;
use clap::Subcommand;
use gait::{Ablation, Controller, ForwardModel, Start};
use nalgebra::DMatrix;
use std::time::Instant;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Per plain tick and per segment-change update, p50/p99/max, for each preset.
    Gait {
        /// Presets to measure (names or TOML paths).
        #[arg(long, num_args = 1.., default_values_t = ["phantomx-sim".to_string(), "daisy".to_string()])]
        preset: Vec<String>,
        /// Models in the ensemble (B).
        #[arg(long, default_value_t = 3)]
        models: usize,
        /// Ticks measured after warm-up.
        #[arg(long, default_value_t = 200_000)]
        ticks: u64,
    },
    /// Sensor frame to motor command and back across processes: iceoryx2 against a Unix
    /// domain socket, p50/p99, in one run.
    Ipc {
        #[arg(long, default_value_t = 20_000)]
        round_trips: usize,
        /// Alternating rounds of each transport.
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Both ends poll iceoryx2 instead of waiting for its event (burns both cores).
        #[arg(long)]
        spin: bool,
    },
    /// The answering end of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcEcho {
        #[arg(long)]
        domain: String,
        #[arg(long)]
        socket: std::path::PathBuf,
        #[arg(long)]
        spin: bool,
    },
    /// One model fit from a babbling stage's samples, per preset (the learner's work).
    Fit {
        #[arg(long, num_args = 1.., default_values_t = ["phantomx-sim".to_string(), "daisy".to_string()])]
        preset: Vec<String>,
        #[arg(long, default_value_t = 300)]
        samples: usize,
        #[arg(long, default_value_t = 20)]
        repeats: usize,
    },
    /// Real-time factor of the whole lockstep stack against the in-process harness.
    Lockstep {
        #[arg(long, default_value_t = 30_000)]
        ticks: u64,
    },
    /// A running stack's whole chain per tick (the clock's tick to the last `tick_done` of the
    /// HAL and the pose reader), from the frames' publish times: p50/p99 as JSON.
    Chain {
        /// Ticks to measure.
        #[arg(long, default_value_t = 3000)]
        ticks: u64,
        #[command(flatten)]
        domain: crate::args::DomainArg,
    },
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

pub fn run(cmd: BenchCommand) -> Result<(), CliError> {
    let (preset, models, ticks) = match cmd {
        BenchCommand::Gait {
            preset,
            models,
            ticks,
        } => (preset, models, ticks),
        BenchCommand::Ipc {
            round_trips,
            rounds,
            spin,
        } => return crate::benchstack::ipc(round_trips, rounds, spin),
        BenchCommand::IpcEcho {
            domain,
            socket,
            spin,
        } => return crate::benchstack::ipc_echo(&domain, &socket, spin),
        BenchCommand::Lockstep { ticks } => return crate::benchstack::lockstep(ticks),
        BenchCommand::Chain { ticks, domain } => {
            return crate::benchstack::chain(&domain.domain()?, ticks);
        }
        BenchCommand::Fit {
            preset,
            samples,
            repeats,
        } => return crate::benchstack::fit(&preset, samples, repeats),
    };
    println!(
        "gaitctl bench gait: {models} models, {ticks} ticks each, warm; latency of one tick in µs"
    );
    println!(
        "{:<14} {:>4} {:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "preset", "M·C", "N·C", "kind", "count", "p50", "p90", "p99", "max", "mean"
    );
    for name in &preset {
        let p = services::presets::load(name)?;
        let (n, m, c) = (p.sizes.n, p.sizes.m, p.hyper.c);
        let ensemble: Vec<ForwardModel> = (0..models).map(|i| dense(n, m, c, i as f64)).collect();
        let mut ctl = Controller::new(&p, Ablation::default(), 1, Start::Deploy(ensemble));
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
        for (kind, xs) in [("plain", &mut plain), ("update", &mut update)] {
            xs.sort_by(f64::total_cmp);
            let q = |f: f64| xs[((xs.len() - 1) as f64 * f).round() as usize];
            let mean = xs.iter().sum::<f64>() / xs.len() as f64;
            println!(
                "{:<14} {:>4} {:>4} {:>8} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.1} {:>8.3}",
                p.name,
                m * c,
                n * c,
                kind,
                xs.len(),
                q(0.5),
                q(0.9),
                q(0.99),
                q(1.0),
                mean
            );
        }
        let flops = 2.0 * 2.0 * (m * c * n * c) as f64 * models as f64;
        println!(
            "{:<14} update arithmetic ≈ {:.0} kflop (two passes over {} weights per model)",
            "",
            flops / 1000.0,
            m * c * n * c
        );
    }
    Ok(())
}
