//! `gaitctl bench ipc` and `gaitctl bench lockstep`: what crossing processes costs.
//!
//! - ipc: a sensor frame (`ServoFeedback`, 592 B) to another process, which answers with a motor
//!   command (`MotorCommand`, 208 B): the round trip through iceoryx2 (publish + event wake),
//!   then the same bytes through a Unix domain socket, alternating in rounds within one run.
//! - lockstep: the same short bootstrap in the in-process harness and in the whole
//!   multi-process stack, as real-time factors.

use crate::CliError;
use ipc_schema::frames::{MotorCommand, ServoFeedback};
use services::stack::bus::Bus;
use services::stack::domain::Domain;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const FEEDBACK: usize = std::mem::size_of::<ServoFeedback>();
const COMMAND: usize = std::mem::size_of::<MotorCommand>();
const ECHO: &str = "bench-echo";
const MAIN: &str = "bench-main";

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * q) as usize).min(v.len() - 1)]
}

pub fn ipc(round_trips: usize, rounds: usize, spin: bool) -> Result<(), CliError> {
    let name = format!("bench-ipc-{}", std::process::id());
    let domain = Domain::new(&name)?;
    let sock = std::env::temp_dir().join(format!("{name}.sock"));
    let _ = std::fs::remove_file(&sock);
    let listener = UnixListener::bind(&sock).map_err(CliError::other)?;
    let bus = Bus::open_named(&domain, "bench")?;
    let out = bus.outbox_waking::<ServoFeedback>(&[ECHO])?;
    let back = bus.inbox::<MotorCommand>()?;
    let wake = bus.wake(MAIN)?;
    let exe = std::env::current_exe().map_err(CliError::other)?;
    let mut child = Command::new(exe)
        .args(["bench", "ipc-echo", "--domain", &name, "--socket"])
        .arg(&sock)
        .args(spin.then_some("--spin"))
        .stdout(Stdio::null())
        .spawn()
        .map_err(CliError::other)?;
    let (mut stream, _) = listener.accept().map_err(CliError::other)?;
    let mut fb = ServoFeedback::default();
    let (mut shm, mut uds) = (Vec::new(), Vec::new());
    let (tx, mut rx) = (vec![7u8; FEEDBACK], vec![0u8; COMMAND]);
    // Let the echo connect its ports.
    let t0 = Instant::now();
    'connect: while t0.elapsed() < Duration::from_secs(10) {
        fb.tick = u64::MAX - 1;
        out.send(&fb)?;
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_millis(50) {
            if back.try_recv()?.is_some() {
                break 'connect;
            }
            wake.wait(Duration::from_millis(5));
        }
    }
    for round in 0..rounds {
        for i in 0..round_trips {
            fb.tick = (round * round_trips + i) as u64;
            let t = Instant::now();
            out.send(&fb)?;
            loop {
                if let Some(c) = back.try_recv()?
                    && c.tick == fb.tick
                {
                    break;
                }
                if spin {
                    std::hint::spin_loop();
                } else {
                    wake.wait(Duration::from_millis(100));
                }
            }
            shm.push(t.elapsed().as_secs_f64() * 1e6);
        }
        for _ in 0..round_trips {
            let t = Instant::now();
            stream.write_all(&tx).map_err(CliError::other)?;
            stream.read_exact(&mut rx).map_err(CliError::other)?;
            uds.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    fb.tick = u64::MAX;
    let _ = out.send(&fb);
    drop(stream);
    let _ = child.wait();
    let _ = std::fs::remove_file(&sock);
    drop((out, back, wake, bus));
    let _ = domain.remove_all();
    let (s50, s99) = (pct(&mut shm, 0.5), pct(&mut shm, 0.99));
    let (u50, u99) = (pct(&mut uds, 0.5), pct(&mut uds, 0.99));
    println!(
        "gaitctl bench ipc: {} round trips each ({rounds} alternating rounds), sensor frame {FEEDBACK} B out, motor command {COMMAND} B back, µs",
        round_trips * rounds
    );
    println!("{:<28} {:>9} {:>9}", "transport", "p50", "p99");
    let mode = if spin {
        "iceoryx2 (pub-sub, polling)"
    } else {
        "iceoryx2 (pub-sub + event)"
    };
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

/// The other end of `ipc`: answers every frame, both ways, until the last.
pub fn ipc_echo(domain: &str, socket: &std::path::Path, spin: bool) -> Result<(), CliError> {
    let domain = Domain::new(domain)?;
    let bus = Bus::open_named(&domain, "bench-echo")?;
    let inbox = bus.inbox::<ServoFeedback>()?;
    let out = bus.outbox_waking::<MotorCommand>(&[MAIN])?;
    let wake = bus.wake(ECHO)?;
    let mut stream = UnixStream::connect(socket).map_err(CliError::other)?;
    let uds = std::thread::spawn(move || {
        let (mut rx, tx) = (vec![0u8; FEEDBACK], vec![9u8; COMMAND]);
        while stream.read_exact(&mut rx).is_ok() {
            if stream.write_all(&tx).is_err() {
                break;
            }
        }
    });
    let mut cmd = MotorCommand::default();
    loop {
        match inbox.try_recv()? {
            Some(f) if f.tick == u64::MAX => break,
            Some(f) => {
                cmd.tick = f.tick;
                out.send(&cmd)?;
            }
            None if spin => std::hint::spin_loop(),
            None => wake.wait(Duration::from_millis(100)),
        }
    }
    let _ = uds.join();
    Ok(())
}

pub fn lockstep(ticks: u64) -> Result<(), CliError> {
    let fail = |e: String| CliError::other(e);
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT)?;
    let preset = services::presets::load(services::presets::WALKING)?;
    let t = Instant::now();
    let sim = sim::Sim::new(&robot, sim::Terrain::Flat);
    let ctl = gait::Controller::new(
        &preset,
        gait::Ablation::default(),
        1,
        gait::Start::Bootstrap,
    );
    let aic =
        services::process::aic::AicTask::new(ctl, gait::reference::Strategy::Turngo, (20.0, 0.0));
    let mut h = services::harness::Harness::new(&robot, sim, aic, 0, 1);
    for _ in 0..ticks {
        h.tick().map_err(CliError::other)?;
    }
    let harness_s = t.elapsed().as_secs_f64();
    let name = format!("bench-lockstep-{}", std::process::id());
    let dir = std::env::temp_dir().join(&name);
    let exe = std::env::current_exe().map_err(CliError::other)?;
    let t = Instant::now();
    let status = Command::new(exe)
        .args([
            "up",
            "--sim",
            "--clock",
            "lockstep",
            "--domain",
            &name,
            "--until-tick",
        ])
        .arg(ticks.to_string())
        .arg("--state-dir")
        .arg(&dir)
        .stderr(Stdio::null())
        .status()
        .map_err(CliError::other)?;
    let stack_s = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    if !status.success() {
        return Err(fail(format!("the lockstep stack failed ({status})")));
    }
    let sim_s = ticks as f64 * sim::DT;
    println!(
        "gaitctl bench lockstep: {ticks} ticks of the default bootstrap, seed 1 ({sim_s:.0} s simulated)"
    );
    println!("{:<40} {:>9} {:>14}", "", "wall s", "real-time ×");
    println!(
        "{:<40} {:>9.2} {:>14.1}",
        "in-process harness",
        harness_s,
        sim_s / harness_s
    );
    println!(
        "{:<40} {:>9.2} {:>14.1}",
        "multi-process stack (incl. start, stop)",
        stack_s,
        sim_s / stack_s
    );
    println!(
        "{:<40} {:>9.2}",
        "ratio stack / harness (wall)",
        stack_s / harness_s
    );
    Ok(())
}

/// One model fit (eq. 1's ridge regression, all M·C outputs at once) from `samples` babbling
/// periods at each preset's sizes; the samples are a fixed smooth function plus babbling-like
/// spread, so the figure depends only on the sizes.
pub fn fit(presets: &[String], samples: usize, repeats: usize) -> Result<(), CliError> {
    use gait::regression::{Dataset, fit};
    println!("gaitctl bench fit: {samples} samples, {repeats} fits per preset, ms");
    println!(
        "{:<14} {:>5} {:>5} {:>8} {:>8} {:>8}",
        "preset", "N·C", "M·C", "p50", "min", "max"
    );
    for name in presets {
        let p = services::presets::load(name)?;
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
            fit((n, m, c), &base, &data, p.bootstrap.ridge).map_err(CliError::other)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let min = times.iter().copied().fold(f64::INFINITY, f64::min);
        let max = times.iter().copied().fold(0.0, f64::max);
        println!(
            "{:<14} {:>5} {:>5} {:>8.1} {:>8.1} {:>8.1}",
            name,
            nc,
            mc,
            pct(&mut times, 0.5),
            min,
            max
        );
    }
    Ok(())
}

/// `gaitctl bench chain`: per tick, from the clock's `Tick` to the later of the HAL's and the
/// pose reader's `tick_done` for the next tick (their publish times, one clock), read off a
/// running stack by a subscriber of its own.
pub fn chain(domain: &Domain, ticks: u64) -> Result<(), CliError> {
    use ipc_schema::frames::{Tick, TickDone};
    let bus = Bus::open_named(domain, "bench-chain")?;
    let tick_in = bus.inbox::<Tick>()?;
    let done_in = bus.inbox::<TickDone>()?;
    let mut published: std::collections::BTreeMap<u64, u64> = Default::default();
    let mut done: std::collections::BTreeMap<u64, (u64, u32)> = Default::default();
    let mut chain_us = Vec::new();
    let t0 = Instant::now();
    while (chain_us.len() as u64) < ticks {
        if t0.elapsed() > Duration::from_secs(ticks / 50 + 30) {
            return Err(CliError::other(format!(
                "only {} ticks measured: is a realtime stack up in domain `{}`?",
                chain_us.len(),
                domain.name()
            )));
        }
        while let Some(t) = tick_in.try_recv()? {
            published.insert(t.k, t.publish_ns);
        }
        while let Some(d) = done_in.try_recv()? {
            let e = done.entry(d.k).or_insert((0, 0));
            (e.0, e.1) = (e.0.max(d.publish_ns), e.1 | (1 << d.source));
        }
        let both = (1 << ipc_schema::Process::Hal as u32) | (1 << ipc_schema::Process::Pose as u32);
        let complete: Vec<u64> = done
            .iter()
            .filter(|(_, (_, who))| who & both == both)
            .map(|(k, _)| *k)
            .collect();
        for k in complete {
            let (at, _) = done.remove(&k).expect("listed");
            if let Some(p) = published.remove(&(k - 1)) {
                chain_us.push(at.saturating_sub(p) as f64 / 1e3);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let n = chain_us.len();
    let (p50, p99) = (pct(&mut chain_us, 0.5), pct(&mut chain_us, 0.99));
    println!("{{\"ticks\": {n}, \"chain_us_p50\": {p50:.1}, \"chain_us_p99\": {p99:.1}}}");
    Ok(())
}
