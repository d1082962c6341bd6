//! Real time on the robot, opt-in: `AICGAIT_REALTIME=1` (set by the drop-ins of
//! deploy/systemd/realtime/, which also ask systemd for SCHED_FIFO and the CPUs) makes a process
//! lock its memory and check that it got the policy, naming the missing permission when not.
//! Only for a realtime clock: a lockstep loop runs flat out, and at FIFO it would starve
//! everything else on the machine (as nice −5 starved CI), so it drops back to SCHED_OTHER.

use crate::stack::config::{ClockMode, StackConfig};
use ipc_schema::Process;

/// The environment variable that asks for real time.
pub const REALTIME_VAR: &str = "AICGAIT_REALTIME";

/// Whether this process was asked for real time.
pub fn asked() -> bool {
    std::env::var_os(REALTIME_VAR).is_some_and(|v| v == "1")
}

/// At the start of `process`, before its ports open: what real time it was asked for.
pub fn apply(cfg: &StackConfig, process: Process) {
    if !asked() {
        return;
    }
    let me = process.name();
    if cfg.clock == ClockMode::Lockstep {
        let p = libc::sched_param { sched_priority: 0 };
        // SAFETY: changes this process's own policy; a failure leaves it as it was.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &p) };
        eprintln!("{me}: real time is for a realtime clock: a lockstep stack stays at SCHED_OTHER");
        return;
    }
    // SAFETY: mlockall locks this process's pages; it fails without changing anything.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        eprintln!(
            "{me}: cannot lock its memory ({}): give the unit LimitMEMLOCK=infinity (or the user CAP_IPC_LOCK)",
            std::io::Error::last_os_error()
        );
    }
    // SAFETY: reads this process's own policy and priority.
    let (policy, priority) = unsafe {
        let mut p = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(0, &mut p);
        (libc::sched_getscheduler(0), p.sched_priority)
    };
    let fifo_asked = matches!(
        process,
        Process::Clock | Process::Aic | Process::Hal | Process::Pose
    );
    match policy {
        libc::SCHED_FIFO => eprintln!("{me}: SCHED_FIFO at priority {priority}, memory locked"),
        _ if fifo_asked => eprintln!(
            "{me}: asked for real time but runs at SCHED_OTHER: the unit needs CPUSchedulingPolicy=fifo with LimitRTPRIO= (or the user CAP_SYS_NICE); see docs/DEPLOY.md"
        ),
        _ => {}
    }
}
