//! What crossing processes costs.
//!
//! - ipc: a sensor frame (`ServoFeedback`, 592 B) to another process, which answers with a motor
//!   command (`MotorCommand`, 208 B): the round trip through iceoryx2 (publish + event wake),
//!   then the same bytes through a Unix domain socket, alternating in rounds within one run.
//! - lockstep: the same short bootstrap in the in-process harness and in the whole
//!   multi-process stack, as real-time factors.
//! - chain: a running stack's whole chain per tick, from its frames' publish times.
//!
//! The other processes are `gaitctl` itself (`exe`): `bench ipc-echo` and `up --clock lockstep`.

use super::BenchError;
use crate::stats::percentile;
use ipc_schema::frames::{MotorCommand, ServoFeedback};
use services::stack::bus::{Bus, Inbox, Outbox, Wake};
use services::stack::domain::Domain;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A sensor frame's size, bytes.
pub const FEEDBACK_BYTES: usize = std::mem::size_of::<ServoFeedback>();
/// A motor command's size, bytes.
pub const COMMAND_BYTES: usize = std::mem::size_of::<MotorCommand>();
const ECHO: &str = "bench-echo";
const MAIN: &str = "bench-main";

/// The `q`-th percentile (0–100) of `v`, sorted here.
fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    percentile(v, q)
}

/// `bench ipc`: round trips, µs.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct IpcBench {
    /// Round trips per transport.
    pub round_trips: usize,
    /// iceoryx2: median, 99th percentile.
    pub iceoryx2_us: (f64, f64),
    /// The Unix domain socket: median, 99th percentile.
    pub socket_us: (f64, f64),
}

/// `round_trips` × `rounds` frames to `exe bench ipc-echo` and back over each transport,
/// alternating; `spin`: both ends poll iceoryx2 instead of waiting for its event.
pub fn ipc(
    exe: &Path,
    round_trips: usize,
    rounds: usize,
    spin: bool,
) -> Result<IpcBench, BenchError> {
    let name = format!("bench-ipc-{}", std::process::id());
    let domain = Domain::new(&name)?;
    let sock = std::env::temp_dir().join(format!("{name}.sock"));
    let _ = std::fs::remove_file(&sock);
    let listener = UnixListener::bind(&sock).map_err(BenchError::io("cannot bind the socket"))?;
    let bus = Bus::open_named(&domain, "bench")?;
    let out = bus.outbox_waking::<ServoFeedback>(&[ECHO])?;
    let back = bus.inbox::<MotorCommand>()?;
    let wake = bus.wake(MAIN)?;
    let mut child = Command::new(exe)
        .args(["bench", "ipc-echo", "--domain", &name, "--socket"])
        .arg(&sock)
        .args(spin.then_some("--spin"))
        .stdout(Stdio::null())
        .spawn()
        .map_err(BenchError::io("cannot start the echo"))?;
    let (mut stream, _) = listener
        .accept()
        .map_err(BenchError::io("the echo did not connect"))?;
    let mut fb = ServoFeedback::default();
    let (mut shm, mut uds) = (Vec::new(), Vec::new());
    let (tx, mut rx) = (vec![7u8; FEEDBACK_BYTES], vec![0u8; COMMAND_BYTES]);
    await_echo(&out, &back, &wake)?;
    for round in 0..rounds {
        for i in 0..round_trips {
            fb.tick = (round * round_trips + i) as u64;
            shm.push(round_trip(&out, &back, &wake, &fb, spin)?);
        }
        for _ in 0..round_trips {
            let t = Instant::now();
            stream
                .write_all(&tx)
                .map_err(BenchError::io("the socket"))?;
            stream
                .read_exact(&mut rx)
                .map_err(BenchError::io("the socket"))?;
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
    Ok(IpcBench {
        round_trips: round_trips * rounds,
        iceoryx2_us: (pct(&mut shm, 50.0), pct(&mut shm, 99.0)),
        socket_us: (pct(&mut uds, 50.0), pct(&mut uds, 99.0)),
    })
}

/// Waits (10 s at most) until the echo has connected its ports and answers.
fn await_echo(
    out: &Outbox<ServoFeedback>,
    back: &Inbox<MotorCommand>,
    wake: &Wake,
) -> Result<(), BenchError> {
    let fb = ServoFeedback {
        tick: u64::MAX - 1,
        ..ServoFeedback::default()
    };
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) {
        out.send(&fb)?;
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_millis(50) {
            if back.try_recv()?.is_some() {
                return Ok(());
            }
            wake.wait(Duration::from_millis(5));
        }
    }
    Ok(())
}

/// One frame `fb` to the echo and its answer back through iceoryx2, µs.
fn round_trip(
    out: &Outbox<ServoFeedback>,
    back: &Inbox<MotorCommand>,
    wake: &Wake,
    fb: &ServoFeedback,
    spin: bool,
) -> Result<f64, BenchError> {
    let t = Instant::now();
    out.send(fb)?;
    loop {
        if let Some(c) = back.try_recv()?
            && c.tick == fb.tick
        {
            return Ok(t.elapsed().as_secs_f64() * 1e6);
        }
        if spin {
            std::hint::spin_loop();
        } else {
            wake.wait(Duration::from_millis(100));
        }
    }
}

/// The other end of `ipc`: answers every frame, both ways, until the last.
pub fn ipc_echo(domain: &str, socket: &std::path::Path, spin: bool) -> Result<(), BenchError> {
    let domain = Domain::new(domain)?;
    let bus = Bus::open_named(&domain, "bench-echo")?;
    let inbox = bus.inbox::<ServoFeedback>()?;
    let out = bus.outbox_waking::<MotorCommand>(&[MAIN])?;
    let wake = bus.wake(ECHO)?;
    let mut stream =
        UnixStream::connect(socket).map_err(BenchError::io("cannot connect to the socket"))?;
    let uds = std::thread::spawn(move || {
        let (mut rx, tx) = (vec![0u8; FEEDBACK_BYTES], vec![9u8; COMMAND_BYTES]);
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

/// `bench lockstep`: wall seconds of the same bootstrap, in the harness and in the stack.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct LockstepBench {
    /// Simulated seconds.
    pub sim_s: f64,
    /// The in-process harness.
    pub harness_s: f64,
    /// The multi-process stack, with its start and stop.
    pub stack_s: f64,
}

/// `ticks` ticks of the default bootstrap (seed 1) in the harness, then in `exe up --sim
/// --clock lockstep`.
pub fn lockstep(exe: &Path, ticks: u64) -> Result<LockstepBench, BenchError> {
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
    let mut h = crate::harness::Harness::new(&robot, sim, aic, 0, 1);
    for _ in 0..ticks {
        h.tick()?;
    }
    let harness_s = t.elapsed().as_secs_f64();
    let name = format!("bench-lockstep-{}", std::process::id());
    let dir = std::env::temp_dir().join(&name);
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
        .map_err(BenchError::io("cannot start the stack"))?;
    let stack_s = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    if !status.success() {
        return Err(BenchError::Stack(format!(
            "the lockstep stack failed ({status})"
        )));
    }
    Ok(LockstepBench {
        sim_s: ticks as f64 * sim::DT,
        harness_s,
        stack_s,
    })
}

/// `bench chain`: a running stack's tick chain, µs.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct ChainBench {
    /// Ticks measured.
    pub ticks: usize,
    /// Median.
    pub chain_us_p50: f64,
    /// 99th percentile.
    pub chain_us_p99: f64,
}

/// `gaitctl bench chain`: per tick, from the clock's `Tick` to the later of the HAL's and the
/// pose reader's `tick_done` for the next tick (their publish times, one clock), read off a
/// running stack by a subscriber of its own.
pub fn chain(domain: &Domain, ticks: u64) -> Result<ChainBench, BenchError> {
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
            return Err(BenchError::Stack(format!(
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
    Ok(ChainBench {
        ticks: chain_us.len(),
        chain_us_p50: pct(&mut chain_us, 50.0),
        chain_us_p99: pct(&mut chain_us, 99.0),
    })
}
