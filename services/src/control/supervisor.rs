//! `gaitctl up`: starts every process of a stack as `gaitctl service <name>`, each in a process
//! group of its own (so a terminal's Ctrl-C reaches only the supervisor, which then stops them
//! in order), restarts a process that dies within a second, and on SIGINT/SIGTERM (or when the
//! clock reaches `until_tick`) stops them all and removes the domain's shared memory.
//!
//! Restart policy ([`super::restart`]): at once, then with a 0.5 s pause once a process has
//! died 5 times within 10 s; it gives up (and stops the stack) only after 30 restarts of one
//! process within a minute.

use super::restart::{Deaths, RestartPolicy, Verdict};
pub use crate::process::health::is_alive;
use crate::stack::config::StackConfig;
use crate::stack::domain::Domain;
use crate::stack::state_dir::{ProcessState, SupervisorState};
use ipc_schema::Process;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Where `gaitctl` finds a running stack by its domain name.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Registration {
    /// The domain.
    pub domain: String,
    /// Its state directory.
    pub state_dir: PathBuf,
    /// The supervisor's pid; none when a service manager (systemd) runs the processes
    /// (`gaitctl up --prepare`): they are then found in the domain's node list.
    pub supervisor_pid: Option<u32>,
}

impl Registration {
    /// Whether it names a stack that may run: its supervisor lives, or it has none.
    pub fn is_current(&self) -> bool {
        self.supervisor_pid.is_none_or(is_alive)
    }
}

/// Where a domain's registration is.
pub fn registration_path(domain: &Domain) -> PathBuf {
    PathBuf::from(format!("/tmp/aicgait-iox2/{}.stack.json", domain.name()))
}

/// Why `gaitctl up` cannot run the stack.
#[derive(Debug, thiserror::Error)]
pub enum UpError {
    /// A supervisor already runs in the domain.
    #[error("domain `{domain}` is already up (supervisor pid {pid}, state in {state_dir})")]
    AlreadyUp {
        /// The domain.
        domain: String,
        /// Its pid.
        pid: u32,
        /// Its state directory.
        state_dir: PathBuf,
    },
    #[error(
        "domain `{domain}` still has live processes without a supervisor ({processes}): `gaitctl down --domain {domain}` stops them"
    )]
    /// Processes of the domain run without a supervisor.
    LiveProcesses {
        /// The domain.
        domain: String,
        /// What runs, with pids.
        processes: String,
    },
    /// A file or directory cannot be prepared.
    #[error("cannot prepare {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A process cannot be started.
    #[error("cannot start `{process}`: {source}")]
    Spawn {
        /// The process.
        process: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A process keeps dying.
    #[error("gave up on `{process}`: {restarts} restarts within a minute (see {log})")]
    GaveUp {
        /// The process.
        process: &'static str,
        /// Its restarts within the last minute.
        restarts: usize,
        /// Its log.
        log: PathBuf,
    },
}

struct Slot {
    process: Process,
    child: Option<Child>,
    deaths: Deaths,
    restart_at: Option<Instant>,
    state: ProcessState,
}

/// Runs the stack until it is stopped. `exe` is the `gaitctl` binary.
pub fn up(cfg: &StackConfig, exe: &Path) -> Result<(), UpError> {
    let (domain, mut kills) = prepare(cfg, Some(std::process::id()))?;
    let reg_path = registration_path(&domain);
    let mut clock = (!kills.is_empty())
        .then(|| super::drill::TickWatch::open(&domain))
        .transpose()
        .map_err(|e| UpError::Io {
            path: cfg.state_dir.clone(),
            source: std::io::Error::other(e.to_string()),
        })?;
    crate::process::runner::install_stop_handler();
    let outcome = supervise(cfg, exe, &mut kills, &mut clock);
    clean_up(&domain, &reg_path);
    outcome
}

/// Everything a stack needs before its first process starts, for `up`'s supervisor or a
/// service manager's units (`supervisor` None, `gaitctl up --prepare`): the domain checked
/// free, dead nodes removed, `stack.json`, the scenario's fault book, the run's replay logs
/// cleared, the registration. Returns the domain and the scenario's kills (latest first).
pub fn prepare(
    cfg: &StackConfig,
    supervisor: Option<u32>,
) -> Result<(Domain, Vec<(u64, Process)>), UpError> {
    let domain = Domain::new(&cfg.domain).map_err(|e| UpError::Io {
        path: cfg.state_dir.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()),
    })?;
    let reg_path = registration_path(&domain);
    if let Ok(text) = std::fs::read(&reg_path)
        && let Ok(reg) = serde_json::from_slice::<Registration>(&text)
        && let Some(pid) = reg.supervisor_pid.filter(|p| is_alive(*p))
    {
        return Err(UpError::AlreadyUp {
            domain: reg.domain,
            pid,
            state_dir: reg.state_dir,
        });
    }
    let live = domain.live_processes();
    if !live.is_empty() {
        return Err(UpError::LiveProcesses {
            domain: cfg.domain.clone(),
            processes: describe(&live),
        });
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| UpError::Io { path, source }
    };
    std::fs::create_dir_all(cfg.log_dir()).map_err(io(&cfg.log_dir()))?;
    // What a previous stack of this domain left behind (a SIGKILLed supervisor).
    let cleaned = domain.cleanup_dead_nodes();
    if cleaned > 0 {
        eprintln!(
            "up: removed {cleaned} dead node(s) of domain `{}`",
            domain.name()
        );
    }
    cfg.save().map_err(io(&StackConfig::path(&cfg.state_dir)))?;
    // A new stack starts with the scenario's faults and none of a previous run's.
    let scenario = cfg.scenario().map_err(|e| UpError::Io {
        path: cfg.scenario.clone().unwrap_or_default(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()),
    })?;
    let book_path = cfg.state().faults();
    match &scenario {
        Some(s) => s
            .fault_book(cfg.scenario_origin)
            .save(&book_path)
            .map_err(io(&book_path))?,
        None => {
            let _ = std::fs::remove_file(&book_path);
        }
    }
    // The aic's replay logs and the recorder's status belong to one run.
    let _ = std::fs::remove_dir_all(crate::process::recorder::shell::replay_dir(cfg));
    let _ = std::fs::remove_file(cfg.state().recorder());
    let mut kills = scenario.map_or(Vec::new(), |s| s.kills(cfg.scenario_origin));
    kills.sort_by_key(|k| std::cmp::Reverse(k.0));
    std::fs::create_dir_all(reg_path.parent().expect("has a parent")).map_err(io(&reg_path))?;
    let reg = Registration {
        domain: cfg.domain.clone(),
        state_dir: cfg.state_dir.clone(),
        supervisor_pid: supervisor,
    };
    crate::atomic::write(
        &reg_path,
        &serde_json::to_vec_pretty(&reg).expect("serialises"),
    )
    .map_err(io(&reg_path))?;
    Ok((domain, kills))
}

/// The processes a stack of `cfg` runs: the recorder only when it records, the simulator only
/// for a simulated robot.
pub fn processes_of(cfg: &StackConfig) -> impl Iterator<Item = Process> + '_ {
    Process::ALL
        .into_iter()
        .filter(|p| *p != Process::Recorder || cfg.record.is_some())
        .filter(|p| *p != Process::Sim || !cfg.hardware)
}

/// Runs `prepare`d processes under `up`'s supervisor until the stack stops.
fn supervise(
    cfg: &StackConfig,
    exe: &Path,
    kills: &mut Vec<(u64, Process)>,
    clock: &mut Option<super::drill::TickWatch>,
) -> Result<(), UpError> {
    let mut slots: Vec<Slot> = processes_of(cfg).map(Slot::new).collect();
    let policy = RestartPolicy::default();
    let state_path = cfg.state().supervisor();
    let mut drills = Drills::default();
    let mut written = None;
    let mut outcome = Ok(());
    'run: while !crate::process::runner::stopping() {
        for slot in &mut slots {
            match slot.reap(cfg, &policy) {
                Reaped::Running => {}
                Reaped::Finished => break 'run,
                Reaped::GaveUp(e) => {
                    outcome = Err(e);
                    break 'run;
                }
            }
            slot.start_if_due(cfg, exe)?;
        }
        drills.pass(cfg, &slots);
        if let Some(watch) = clock.as_mut() {
            scenario_kills(watch, kills, &slots);
        }
        let state = drills.state(state_of(&slots));
        if written.as_ref() != Some(&state) {
            write_state(&state_path, &state);
            written = Some(state);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    drills.thaw_all();
    *clock = None;
    stop_all(&mut slots);
    write_state(&state_path, &drills.state(state_of(&slots)));
    outcome
}

/// What became of a slot's process since the last look.
enum Reaped {
    /// It runs, or it died and is due for a restart.
    Running,
    /// The clock reached `until_tick`: the stack is done.
    Finished,
    /// It keeps dying.
    GaveUp(UpError),
}

impl Slot {
    fn new(p: Process) -> Slot {
        Slot {
            process: p,
            child: None,
            deaths: Deaths::default(),
            restart_at: Some(Instant::now()),
            state: ProcessState {
                name: p.name().into(),
                pid: 0,
                alive: false,
                restarts: 0,
                last_exit: None,
            },
        }
    }

    /// Notes its process's death, if it died, and when to restart it under `policy`.
    fn reap(&mut self, cfg: &StackConfig, policy: &RestartPolicy) -> Reaped {
        let Some(status) = self
            .child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
        else {
            return Reaped::Running;
        };
        self.child = None;
        self.state.alive = false;
        self.state.last_exit = Some(match (status.code(), status.signal()) {
            (Some(c), _) => format!("exit {c}"),
            (_, Some(s)) => format!("signal {s}"),
            _ => "unknown".into(),
        });
        if self.process == Process::Clock && status.success() && cfg.until_tick.is_some() {
            eprintln!("up: the clock reached tick {}", cfg.until_tick.unwrap_or(0));
            return Reaped::Finished;
        }
        let now = Instant::now();
        match policy.on_death(&mut self.deaths, now) {
            Verdict::GiveUp(restarts) => Reaped::GaveUp(UpError::GaveUp {
                process: self.process.name(),
                restarts,
                log: cfg.log_dir().join(format!("{}.log", self.process.name())),
            }),
            Verdict::RestartAfter(pause) => {
                eprintln!(
                    "up: `{}` ended ({}); restarting",
                    self.process.name(),
                    self.state.last_exit.as_deref().unwrap_or("?")
                );
                self.restart_at = Some(now + pause);
                Reaped::Running
            }
        }
    }

    /// Starts its process if it is due.
    fn start_if_due(&mut self, cfg: &StackConfig, exe: &Path) -> Result<(), UpError> {
        if self.child.is_some() || self.restart_at.is_none_or(|at| Instant::now() < at) {
            return Ok(());
        }
        let child = spawn(cfg, exe, self.process)?;
        if self.state.pid != 0 {
            self.state.restarts += 1;
        }
        self.state.pid = child.id();
        self.state.alive = true;
        self.child = Some(child);
        self.restart_at = None;
        Ok(())
    }
}

/// The scenario's kills whose tick the clock has reached: SIGKILL to their process.
fn scenario_kills(
    watch: &mut super::drill::TickWatch,
    kills: &mut Vec<(u64, Process)>,
    slots: &[Slot],
) {
    let now = watch.newest();
    while kills.last().is_some_and(|k| now.is_some_and(|t| t >= k.0)) {
        let (k, p) = kills.pop().expect("checked");
        if let Some(pid) = slots
            .iter()
            .find(|s| s.process == p)
            .and_then(|s| s.child.as_ref().map(Child::id))
        {
            eprintln!("up: the scenario kills `{}` at tick {k}", p.name());
            // SAFETY: signalling our own child (a drill; it is restarted).
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
    }
}

/// After the supervisor stopped every process: what the domain leaves is removed.
fn clean_up(domain: &Domain, reg_path: &Path) {
    domain.cleanup_dead_nodes();
    if let Err(e) = domain.remove_all() {
        eprintln!(
            "up: cannot remove the shared memory of domain `{}`: {e}",
            domain.name()
        );
    }
    let _ = std::fs::remove_file(reg_path);
}

/// "aic (pid 12), sim (pid 14)".
pub fn describe(live: &[(Process, u32)]) -> String {
    live.iter()
        .map(|(p, pid)| format!("{} (pid {pid})", p.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn state_of(slots: &[Slot]) -> SupervisorState {
    SupervisorState {
        processes: slots.iter().map(|s| s.state.clone()).collect(),
        ..SupervisorState::default()
    }
}

/// The freeze drills the supervisor carries out: SIGSTOP now, SIGCONT when the time is up,
/// whatever happens to the tool that asked.
#[derive(Default)]
struct Drills {
    frozen: Vec<(crate::stack::state_dir::Frozen, Instant)>,
    refused: Option<(u64, String)>,
    thawed: VecDeque<crate::stack::state_dir::Frozen>,
}

impl Drills {
    /// Takes a new request, continues what is due.
    fn pass(&mut self, cfg: &StackConfig, slots: &[Slot]) {
        let path = cfg.state().freeze_request();
        if let Ok(text) = std::fs::read(&path) {
            let _ = std::fs::remove_file(&path);
            match serde_json::from_slice::<crate::stack::state_dir::FreezeRequest>(&text) {
                Ok(r) => self.freeze(cfg, slots, &r),
                Err(e) => eprintln!("up: {}: {e}", path.display()),
            }
        }
        let now = Instant::now();
        let (due, kept): (Vec<_>, Vec<_>) =
            self.frozen.drain(..).partition(|(_, until)| now >= *until);
        self.frozen = kept;
        for (f, _) in due {
            self.thaw(f);
        }
    }

    fn freeze(
        &mut self,
        cfg: &StackConfig,
        slots: &[Slot],
        r: &crate::stack::state_dir::FreezeRequest,
    ) {
        let refuse = |why: String| Some((r.nonce, why));
        let Some(process) = Process::from_name(&r.process) else {
            self.refused = refuse(format!("unknown process `{}`", r.process));
            return;
        };
        if let Some(why) = super::drill::freeze_refusal(process, cfg.clock) {
            self.refused = refuse(why);
            return;
        }
        if !(r.seconds.is_finite() && r.seconds > 0.0 && r.seconds <= 600.0) {
            self.refused = refuse(format!(
                "a freeze of {} s: expected 0 < seconds <= 600",
                r.seconds
            ));
            return;
        }
        let pid = slots
            .iter()
            .find(|s| s.process == process)
            .and_then(|s| s.child.as_ref().map(Child::id));
        let Some(pid) = pid else {
            self.refused = refuse(format!("`{}` is not running", process.name()));
            return;
        };
        if self.frozen.iter().any(|(f, _)| f.pid == pid) {
            self.refused = refuse(format!("`{}` is frozen already", process.name()));
            return;
        }
        // SAFETY: stopping our own child; `thaw` continues it.
        unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
        let now = crate::stack::bus::unix_ms();
        let until = Duration::from_secs_f64(r.seconds);
        eprintln!("up: `{}` frozen for {:.1} s", process.name(), r.seconds);
        self.frozen.push((
            crate::stack::state_dir::Frozen {
                process: process.name().into(),
                pid,
                from_unix_ms: now,
                until_unix_ms: now + until.as_millis() as u64,
                nonce: r.nonce,
            },
            Instant::now() + until,
        ));
    }

    fn thaw(&mut self, mut f: crate::stack::state_dir::Frozen) {
        // SAFETY: continuing our own child (or a pid that has ended: harmless).
        unsafe { libc::kill(f.pid as i32, libc::SIGCONT) };
        f.until_unix_ms = crate::stack::bus::unix_ms();
        eprintln!("up: `{}` continued", f.process);
        if self.thawed.len() >= 16 {
            self.thawed.pop_front();
        }
        self.thawed.push_back(f);
    }

    /// Before the stack stops: a stopped process would never see its SIGTERM.
    fn thaw_all(&mut self) {
        for (f, _) in std::mem::take(&mut self.frozen) {
            self.thaw(f);
        }
    }

    fn state(&self, mut s: SupervisorState) -> SupervisorState {
        s.frozen = self.frozen.iter().map(|(f, _)| f.clone()).collect();
        s.freeze_refused = self.refused.clone();
        s.thawed = self.thawed.iter().cloned().collect();
        s
    }
}

/// Under FIFO, the loop's processes on the last CPU and best-effort work on the others (one
/// CPU: no split); None otherwise.
fn cpu_split(fifo: bool, loop_process: bool) -> Option<libc::cpu_set_t> {
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    if !fifo || n < 2 {
        return None;
    }
    // SAFETY: a zeroed cpu_set_t is an empty set; CPU_SET writes within it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let cpus = if loop_process { n - 1..n } else { 0..n - 1 };
    for c in cpus {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    Some(set)
}

/// Best effort: `status` reads it; the stack runs on without it.
fn write_state(path: &Path, state: &SupervisorState) {
    let _ = crate::atomic::write(path, &serde_json::to_vec_pretty(state).expect("serialises"));
}

fn spawn(cfg: &StackConfig, exe: &Path, p: Process) -> Result<Child, UpError> {
    let log_path = cfg.log_dir().join(format!("{}.log", p.name()));
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|source| UpError::Io {
            path: log_path.clone(),
            source,
        })?;
    let err = log.try_clone().map_err(|source| UpError::Io {
        path: log_path.clone(),
        source,
    })?;
    // The 10 ms loop before best-effort work: the learner and the recorder run at nice 10 from their first
    // instruction (its start and journal replay included), the loop's processes (realtime) at -5
    // where the user may raise priority (root, or CAP_SYS_NICE; elsewhere they stay at 0).
    // In lockstep there is no deadline to protect, and a loop that runs flat out at −5 would
    // starve the supervisor and the operator's tools.
    let realtime = cfg.clock == crate::stack::config::ClockMode::Realtime;
    let nice = match (p, realtime, cfg.sched) {
        (Process::Learner | Process::Recorder, _, _) => 10,
        (_, true, crate::stack::config::Sched::Nice) => -5,
        _ => 0,
    };
    // Real time, opt-in and only for a realtime clock (the drop-ins' equivalent).
    let fifo = realtime.then(|| cfg.sched.fifo_priority(p)).flatten();
    let cpus = cpu_split(
        cfg.sched == crate::stack::config::Sched::Fifo && realtime,
        fifo.is_some(),
    );
    let mut cmd = Command::new(exe);
    cmd.args(["process", p.name(), "--state-dir"])
        .arg(&cfg.state_dir)
        .env(
            crate::process::runner::SUPERVISOR_PID_VAR,
            std::process::id().to_string(),
        )
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .process_group(0);
    if fifo.is_some() {
        cmd.env(crate::process::sched::REALTIME_VAR, "1");
    }
    // SAFETY: setpriority, sched_setscheduler and sched_setaffinity are async-signal-safe and
    // change only the child's own scheduling; a failure (no permission) leaves it as it was,
    // and the process names what it lacks (process::sched).
    unsafe {
        cmd.pre_exec(move || {
            libc::setpriority(libc::PRIO_PROCESS, 0, nice);
            if let Some(prio) = fifo {
                let param = libc::sched_param {
                    sched_priority: prio,
                };
                libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
            }
            if let Some(set) = &cpus {
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set);
            }
            Ok(())
        });
    }
    cmd.spawn().map_err(|source| UpError::Spawn {
        process: p.name(),
        source,
    })
}

/// The clock first (no new ticks), then the aic (it writes its checkpoint), then the rest;
/// SIGTERM, and SIGKILL for what has not ended after 5 s (20 s for the aic, whose last
/// checkpoint may wait for a slow disk).
fn stop_all(slots: &mut [Slot]) {
    let order = [
        Process::Clock,
        Process::Aic,
        Process::Learner,
        Process::Pose,
        Process::Hal,
        Process::Sim,
        // Last: it takes the frames the others sent as they stopped.
        Process::Recorder,
    ];
    for p in order {
        let Some(slot) = slots.iter_mut().find(|s| s.process == p) else {
            continue;
        };
        let Some(mut child) = slot.child.take() else {
            continue;
        };
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let grace = if matches!(p, Process::Aic | Process::Recorder) {
            20
        } else {
            5
        };
        let t0 = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(_)) | Err(_) => break,
                Ok(None) if t0.elapsed() > Duration::from_secs(grace) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            }
        }
        slot.state.alive = false;
    }
}
