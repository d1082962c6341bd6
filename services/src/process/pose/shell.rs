//! The pose reader's shell: camera samples in (on a robot, the T265), odometry and `tick_done`
//! out.

use super::task::{CameraVerdict, PoseTask};
use crate::faults::pose_faults;
use crate::process::clock::shell::lockstep_clock;
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, Wait};
use crate::stack::bus::{Bus, Inbox, Outbox};
use crate::stack::config::StackConfig;
use hal::robot::RobotFile;
use ipc_schema::Process;
use ipc_schema::faults::FaultTable;
use ipc_schema::frames::{Odometry, TickDone};
use ipc_schema::sim_frames::CameraSample;

/// The `pose` process.
pub struct PoseShell {
    task: PoseTask,
    camera: Inbox<CameraSample>,
    faults_in: Inbox<FaultTable>,
    faults: Box<FaultTable>,
    /// Whether the clock's table has arrived: no sample is read before it.
    faults_seen: bool,
    odometry_out: Outbox<Odometry>,
    done_out: Outbox<TickDone>,
}

impl PoseShell {
    /// Ports and the camera's mount from the robot file.
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let (robot, _) = RobotFile::open(&cfg.robot)?;
        Ok(PoseShell {
            task: PoseTask::new(robot.t265.mount, cfg.seed),
            camera: bus.inbox()?,
            faults_in: bus.inbox()?,
            faults: Box::default(),
            faults_seen: false,
            // As the HAL's feedback: read at the aic's tick, waking nobody.
            odometry_out: bus.outbox(&[])?,
            done_out: bus.outbox(lockstep_clock(cfg))?,
        })
    }

    fn read(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        // The table a sample's tick needs was published before the sample was taken; a
        // (re)started reader waits for it (the clock hands it over at its next housekeeping).
        while self.faults_in.recv_into(&mut self.faults)? {
            self.faults_seen = true;
        }
        if !self.faults_seen {
            return Ok(Flow::Continue);
        }
        while let Some(c) = self.camera.try_recv()? {
            let t0 = monotonic_ns();
            self.task.set_faults(pose_faults(&self.faults, c.tick));
            match self.task.on_camera(&c) {
                CameraVerdict::Repeat => continue,
                CameraVerdict::Odometry(o) => self.odometry_out.send(&o)?,
                CameraVerdict::Rejected => cx.health.rejected(),
            }
            self.done_out.send(&TickDone {
                k: c.tick,
                source: Process::Pose as u32,
                _pad: 0,
                publish_ns: 0,
            })?;
            cx.handled(c.tick, monotonic_ns() - t0);
        }
        Ok(Flow::Continue)
    }
}

impl Lifecycle for PoseShell {
    const PROCESS: Process = Process::Pose;

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match event {
            Event::Wake | Event::Interval => self.read(cx),
            Event::Control(_) | Event::Due | Event::Overdue(_) => Ok(Flow::Continue),
        }
    }

    fn wait(&self) -> Wait {
        // Once the stream runs, a silent camera is a stalled simulator (the clock, in turn,
        // waits for this reader).
        if self.task.started() {
            Wait::For(Process::Sim)
        } else {
            Wait::Frames
        }
    }

    fn refresh(&self) {
        self.odometry_out.refresh();
        self.done_out.refresh();
    }
}
