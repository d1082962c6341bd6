//! Makes the files under `examples/` that the README's first command runs on:
//! `world_model.json` (3 models), `trace.csv` (sensors + references per tick) and
//! `commands.csv` (what the controller sent while the trace was recorded).
//!
//! There is no robot here, and the simulated hexapod is a later piece of work, so the plant is a
//! small synthetic one: linear in the command history, with noise. Everything else is the real
//! pipeline: the controller babbles through three increments, the regression fits each model,
//! and the deployed controller then drives the plant in closed loop while the trace is recorded.
//! `gaitctl offline` replays the trace and must reproduce `commands.csv` bit for bit.
//!
//! cargo run --release -p tools --example make_offline_example -- [OUT_DIR] [TICKS]

use gait::regression::{Dataset, fit};
use gait::sensors::{HEAD, PITCH, ROLL, SIDE, YAW};
use gait::world_model::{Provenance, WorldModel};
use gait::{Ablation, Controller, Start};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::io::Write;
use std::path::PathBuf;

/// γ from the command history: efforts follow each joint's command and its recent past, the
/// body moves with coxa sweeps (tripods in antiphase) and left/right differences.
struct ToyPlant {
    history: Vec<Vec<f64>>, // last 32 commands, newest last
    rng: ChaCha8Rng,
}

impl ToyPlant {
    fn new(seed: u64) -> Self {
        ToyPlant {
            history: vec![vec![0.0; 18]; 32],
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn noise(&mut self, sigma: f64) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        sigma * z
    }

    fn step(&mut self, v: &[f64]) -> Vec<f64> {
        self.history.remove(0);
        self.history.push(v.to_vec());
        let now = &self.history[31];
        let past = &self.history[0];
        let mid = &self.history[21];
        let coxa = |h: &Vec<f64>, leg: usize| h[3 * leg];
        let femur = |h: &Vec<f64>, leg: usize| h[3 * leg + 1];
        let tripod = |leg: usize| if matches!(leg, 0 | 2 | 4) { 1.0 } else { -1.0 };
        let mut g = vec![0.0; 23];
        g[HEAD] = (0..6)
            .map(|l| 0.02 * tripod(l) * (coxa(now, l) - coxa(past, l)) * (1.0 + femur(mid, l)))
            .sum::<f64>();
        g[SIDE] = 0.01
            * (0..3)
                .map(|l| femur(now, l) - femur(now, l + 3))
                .sum::<f64>();
        g[ROLL] = 0.05
            * (0..3)
                .map(|l| now[3 * l + 2] - now[3 * (l + 3) + 2])
                .sum::<f64>();
        g[PITCH] = 0.05 * (femur(now, 0) + femur(now, 3) - femur(now, 2) - femur(now, 5));
        g[YAW] = 0.08 * (0..3).map(|l| coxa(now, l) - coxa(now, l + 3)).sum::<f64>();
        for j in 0..18 {
            g[5 + j] = 0.5 * now[j] + 0.2 * mid[j] - 0.1 * past[j];
        }
        for (i, x) in g.iter_mut().enumerate() {
            *x += self.noise(if i < 5 { 0.004 } else { 0.01 });
        }
        g
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "examples".into()));
    let ticks: u64 = args
        .next()
        .map_or(1500, |t| t.parse().expect("TICKS is a number"));
    std::fs::create_dir_all(&out).expect("create the output directory");
    let mut preset = services::presets::load("phantomx-sim").expect("shipped preset");
    preset.bootstrap.babble_periods = 120;
    preset.bootstrap.track_periods = 20;
    let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);

    // Bootstrap three models on the toy plant.
    let mut plant = ToyPlant::new(1);
    let mut ctl = Controller::new(&preset, Ablation::default(), 2024, Start::Bootstrap);
    let mut data = Dataset::new(n * c, m * c);
    let mut y_ref = vec![0.0; m];
    y_ref[HEAD] = 0.03;
    let mut gamma = vec![0.0; m];
    let mut samples = Vec::new();
    let mut k = 0;
    while ctl.stage() != gait::Stage::Deploy {
        let obs = ctl.observe(k, &gamma).expect("finite plant output");
        if obs.sample {
            let (u, y) = ctl.last_sample();
            data.push(u, y);
        }
        if obs.babble_complete {
            samples.push(data.len());
            let model =
                fit(ctl.sizes(), ctl.base_gait(), &data, preset.bootstrap.ridge).expect("fit");
            data = Dataset::new(n * c, m * c);
            ctl.offer_model(model).expect("awaited");
        }
        let v = ctl.act(&y_ref).expect("finite reference").to_vec();
        gamma = plant.step(&v);
        k += 1;
    }
    let provenance = Provenance {
        preset: Some(preset.name.clone()),
        robot: Some(
            "synthetic toy plant (tools/examples/make_offline_example.rs), not a robot".into(),
        ),
        joint_names: (0..n).map(gait::sensors::joint_name).collect(),
        sensor_names: (0..m).map(gait::sensors::sensor_name).collect(),
        sensor_units: (0..m)
            .map(|i| gait::sensors::sensor_unit(i).to_string())
            .collect(),
        ridge: Some(preset.bootstrap.ridge),
        seed: Some(2024),
        samples_per_model: samples,
        note: Some(format!(
            "bootstrapped in {k} ticks: 3 × ({} babbling + {} tracking periods) on the toy plant; an example for `gaitctl offline`",
            preset.bootstrap.babble_periods, preset.bootstrap.track_periods
        )),
        ..Provenance::default()
    };
    let wm = WorldModel::from_models(ctl.sizes(), ctl.models(), Some(provenance));
    services::files::write_world_model(&out.join("world_model.json"), &wm)
        .expect("write world model");

    // Deploy the world model as `gaitctl offline` will, and record what the controller sees.
    let (_, models) =
        services::files::read_world_model(&out.join("world_model.json")).expect("read back");
    let mut ctl = Controller::new(&preset, Ablation::default(), 0, Start::Deploy(models));
    let mut plant = ToyPlant::new(2);
    let mut gamma = vec![0.0; m];
    let mut trace = std::io::BufWriter::new(std::fs::File::create(out.join("trace.csv")).unwrap());
    let mut commands =
        std::io::BufWriter::new(std::fs::File::create(out.join("commands.csv")).unwrap());
    let header: Vec<String> = (0..m)
        .map(|i| format!("gamma_{i}"))
        .chain((0..m).map(|i| format!("yref_{i}")))
        .collect();
    writeln!(trace, "{}", header.join(",")).unwrap();
    writeln!(
        commands,
        "{}",
        (0..n)
            .map(|i| format!("v_{i}"))
            .collect::<Vec<_>>()
            .join(",")
    )
    .unwrap();
    for k in 0..ticks {
        // Turn left for the second half: the reference changes, the trace shows it.
        y_ref[YAW] = if k >= ticks / 2 { 0.06 } else { 0.0 };
        let row: Vec<String> = gamma.iter().chain(&y_ref).map(|x| x.to_string()).collect();
        writeln!(trace, "{}", row.join(",")).unwrap();
        let (_, v) = ctl.step(k, &gamma, &y_ref).expect("valid");
        writeln!(
            commands,
            "{}",
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(",")
        )
        .unwrap();
        gamma = plant.step(v);
    }
    println!(
        "wrote {}/world_model.json, trace.csv ({ticks} ticks), commands.csv",
        out.display()
    );
}
