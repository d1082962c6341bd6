//! The `pose` process: the T265 reader. Each camera sample becomes body-frame odometry; samples
//! with no tracking or a NaN are rejected and counted, and the aic keeps the last good one.
//! Every sample, good or not, ends the reader's part of its tick (`tick_done`).

use super::bus::Bus;
use super::config::StackConfig;
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use crate::tasks::pose::PoseTask;
use hal::robot::RobotFile;
use hal::t265::PoseSample;
use ipc_schema::Process;
use ipc_schema::frames::{Odometry, TickDone};
use ipc_schema::sim_frames::CameraSample;
use std::time::Duration;

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    let (robot, _) = RobotFile::open(&cfg.robot).map_err(|e| ServiceError::Setup(e.to_string()))?;
    let bus = Bus::open(&cfg.domain()?, Process::Pose)?;
    let camera = bus.inbox::<CameraSample>()?;
    let odometry_out = bus.outbox::<Odometry>(&[Process::Aic])?;
    let done_out = bus.outbox::<TickDone>(&[Process::Cpg])?;
    let wake = bus.wake(Process::Pose.name())?;
    let mut health = Health::new(&bus, Process::Pose)?;
    let mut task = PoseTask::new(robot.t265.mount);
    let mut last: Option<u64> = None;
    let patience = Duration::from_millis(cfg.patience_ms);
    let mut since = std::time::Instant::now();
    while !stopping() {
        let Some(c) = camera.try_recv()? else {
            // A stalled simulator: say so (the clock, in turn, waits for us).
            if last.is_some() && since.elapsed() > patience {
                health.waiting_for(Some(Process::Sim));
            }
            odometry_out.refresh();
            done_out.refresh();
            health.publish_due();
            wake.wait(Duration::from_millis(50));
            continue;
        };
        // The history replays the last sample to a restarted reader: once is enough.
        if last.is_some_and(|l| c.tick <= l) {
            continue;
        }
        since = std::time::Instant::now();
        health.waiting_for(None);
        let t0 = monotonic_ns();
        let sample = PoseSample {
            translation: c.translation,
            rotation: c.rotation,
            velocity: c.velocity,
            angular_velocity: c.angular_velocity,
            tracker_confidence: c.tracker_confidence.min(255) as u8,
        };
        match task.step(c.tick, &sample) {
            Some(o) => odometry_out.send(&o)?,
            None => health.rejected(),
        }
        done_out.send(&TickDone {
            k: c.tick,
            source: Process::Pose as u32,
            _pad: 0,
        })?;
        last = Some(c.tick);
        health.handled(c.tick, monotonic_ns() - t0);
        health.publish_due();
    }
    Ok(())
}
