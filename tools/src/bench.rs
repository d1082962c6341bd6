//! `gaitctl bench …`: the benchmarks of `experiment::bench`, printed as tables (the figures
//! docs/RESULTS.md cites).

use crate::CliError;
use clap::Subcommand;
use experiment::bench::{self, COMMAND_BYTES, FEEDBACK_BYTES};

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

/// Runs a `gaitctl bench` command.
pub fn run(cmd: BenchCommand) -> Result<(), CliError> {
    let exe = || std::env::current_exe().map_err(CliError::other);
    match cmd {
        BenchCommand::Gait {
            preset,
            models,
            ticks,
        } => gait(&preset, models, ticks),
        BenchCommand::Ipc {
            round_trips,
            rounds,
            spin,
        } => ipc(
            &bench::ipc(&exe()?, round_trips, rounds, spin)?,
            rounds,
            spin,
        ),
        BenchCommand::IpcEcho {
            domain,
            socket,
            spin,
        } => Ok(bench::ipc_echo(&domain, &socket, spin)?),
        BenchCommand::Lockstep { ticks } => lockstep(&bench::lockstep(&exe()?, ticks)?, ticks),
        BenchCommand::Chain { ticks, domain } => {
            let b = bench::chain(&domain.domain()?, ticks)?;
            println!("{}", serde_json::to_string(&b).expect("serialises"));
            Ok(())
        }
        BenchCommand::Fit {
            preset,
            samples,
            repeats,
        } => fit(&preset, samples, repeats),
    }
}

fn gait(presets: &[String], models: usize, ticks: u64) -> Result<(), CliError> {
    println!(
        "gaitctl bench gait: {models} models, {ticks} ticks each, warm; latency of one tick in µs"
    );
    println!(
        "{:<14} {:>4} {:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "preset", "M·C", "N·C", "kind", "count", "p50", "p90", "p99", "max", "mean"
    );
    for name in presets {
        let p = services::presets::load(name)?;
        let (nc, mc) = (p.sizes.n * p.hyper.c, p.sizes.m * p.hyper.c);
        let b = bench::gait(&p, models, ticks);
        for (kind, l) in [("plain", b.plain), ("update", b.update)] {
            println!(
                "{:<14} {:>4} {:>4} {:>8} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.1} {:>8.3}",
                p.name, mc, nc, kind, l.count, l.p50, l.p90, l.p99, l.max, l.mean
            );
        }
        println!(
            "{:<14} update arithmetic ≈ {:.0} kflop (two passes over {} weights per model)",
            "",
            b.update_kflop,
            mc * nc
        );
    }
    Ok(())
}

fn ipc(b: &bench::IpcBench, rounds: usize, spin: bool) -> Result<(), CliError> {
    println!(
        "gaitctl bench ipc: {} round trips each ({rounds} alternating rounds), sensor frame {FEEDBACK_BYTES} B out, motor command {COMMAND_BYTES} B back, µs",
        b.round_trips
    );
    println!("{:<28} {:>9} {:>9}", "transport", "p50", "p99");
    let mode = if spin {
        "iceoryx2 (pub-sub, polling)"
    } else {
        "iceoryx2 (pub-sub + event)"
    };
    let ((s50, s99), (u50, u99)) = (b.iceoryx2_us, b.socket_us);
    println!("{:<28} {:>9.1} {:>9.1}", mode, s50, s99);
    println!("{:<28} {:>9.1} {:>9.1}", "Unix domain socket", u50, u99);
    println!(
        "{:<28} {:>9.2} {:>9.2}",
        "ratio iceoryx2 / socket",
        s50 / u50,
        s99 / u99
    );
    Ok(())
}

fn lockstep(b: &bench::LockstepBench, ticks: u64) -> Result<(), CliError> {
    let sim_s = b.sim_s;
    println!(
        "gaitctl bench lockstep: {ticks} ticks of the default bootstrap, seed 1 ({sim_s:.0} s simulated)"
    );
    println!("{:<40} {:>9} {:>14}", "", "wall s", "real-time ×");
    println!(
        "{:<40} {:>9.2} {:>14.1}",
        "in-process harness",
        b.harness_s,
        sim_s / b.harness_s
    );
    println!(
        "{:<40} {:>9.2} {:>14.1}",
        "multi-process stack (incl. start, stop)",
        b.stack_s,
        sim_s / b.stack_s
    );
    println!(
        "{:<40} {:>9.2}",
        "ratio stack / harness (wall)",
        b.stack_s / b.harness_s
    );
    Ok(())
}

fn fit(presets: &[String], samples: usize, repeats: usize) -> Result<(), CliError> {
    println!("gaitctl bench fit: {samples} samples, {repeats} fits per preset, ms");
    println!(
        "{:<14} {:>5} {:>5} {:>8} {:>8} {:>8}",
        "preset", "N·C", "M·C", "p50", "min", "max"
    );
    for name in presets {
        let p = services::presets::load(name)?;
        let b = bench::fit(&p, samples, repeats)?;
        println!(
            "{:<14} {:>5} {:>5} {:>8.1} {:>8.1} {:>8.1}",
            name,
            p.sizes.n * p.hyper.c,
            p.sizes.m * p.hyper.c,
            b.p50,
            b.min,
            b.max
        );
    }
    Ok(())
}
