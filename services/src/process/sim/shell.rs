//! The simulator's shell: the HAL's joint-target requests in; joints and camera samples out.

use super::task::{SimReply, SimTask};
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, StopReason, Wait};
use crate::stack::bus::{Bus, Inbox, Outbox};
use crate::stack::config::StackConfig;
use hal::robot::RobotFile;
use ipc_schema::Process;
use ipc_schema::faults::FaultTable;
use ipc_schema::sim_frames::{CameraSample, JointTargets, SimJoints};
use sim::Sim;
use std::time::{Duration, Instant};

/// The `sim` process.
pub struct SimShell {
    task: SimTask,
    requests: Inbox<JointTargets>,
    faults_in: Inbox<FaultTable>,
    faults: Box<FaultTable>,
    /// Whether the clock's table has arrived: no request is served before it.
    faults_seen: bool,
    joints_out: Outbox<SimJoints>,
    camera_out: Outbox<CameraSample>,
}

impl SimShell {
    /// The world from the robot file and the stack's terrain.
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let (robot, _) = RobotFile::open(&cfg.robot)?;
        let mut sim = Sim::with_engine(&robot, cfg.terrain, cfg.engine)?;
        sim.set_sensing(cfg.sensing, cfg.seed);
        Ok(SimShell {
            task: SimTask::new(sim),
            requests: bus.inbox()?,
            faults_in: bus.inbox()?,
            faults: Box::default(),
            faults_seen: false,
            joints_out: bus.outbox(&[Process::Hal])?,
            camera_out: bus.outbox(&[Process::Pose])?,
        })
    }

    /// Answers every pending request; whether there was one.
    fn serve(&mut self, cx: &mut Context) -> Result<bool, ProcessError> {
        // The table a request's tick needs was published before that tick; a (re)started
        // simulator waits for it (the clock hands it over at its next housekeeping).
        while self.faults_in.recv_into(&mut self.faults)? {
            self.faults_seen = true;
        }
        if !self.faults_seen {
            return Ok(false);
        }
        let mut served = false;
        while let Some(req) = self.requests.try_recv()? {
            served = true;
            let t0 = monotonic_ns();
            // A table sent while this loop ran must be in force for the requests after it.
            while self.faults_in.recv_into(&mut self.faults)? {}
            match self.task.on_request(&req, &self.faults) {
                SimReply::Repeat => {}
                SimReply::Invalid => cx.health.rejected(),
                SimReply::Answer { camera } => {
                    // The camera first: once the HAL has its answer, the pose reader has its
                    // sample too, even if this process dies between the two.
                    if let Some(c) = camera {
                        self.camera_out.send(&c)?;
                    }
                    self.joints_out.send(self.task.joints())?;
                    if camera.is_some_and(|c| c.tick > req.tick) {
                        cx.handled(req.tick, monotonic_ns() - t0);
                    }
                }
            }
        }
        Ok(served)
    }
}

impl Lifecycle for SimShell {
    const IDENTITY: crate::process::Identity = crate::process::Identity::Stack(Process::Sim);

    fn start(&mut self, _cx: &mut Context) -> Result<Flow, ProcessError> {
        // The state at power-up, for the HAL's soft start (kept in the service's history).
        self.joints_out.send(self.task.power_up())?;
        Ok(Flow::Continue)
    }

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match event {
            Event::Wake | Event::Interval => {
                self.serve(cx)?;
                Ok(Flow::Continue)
            }
            Event::Control(_) | Event::Due | Event::Overdue(_) => Ok(Flow::Continue),
        }
    }

    fn wait(&self) -> Wait {
        Wait::Frames
    }

    fn refresh(&self) {
        self.joints_out.refresh();
        self.camera_out.refresh();
    }

    fn stop(&mut self, cx: &mut Context, why: StopReason) -> Result<(), ProcessError> {
        // Orphaned with the rest of the stack: the HAL walks the robot to its standing pose
        // first; serve it until it falls silent.
        if why == StopReason::Orphaned {
            let mut quiet = Instant::now();
            while quiet.elapsed() < Duration::from_millis(300) {
                if self.serve(cx)? {
                    quiet = Instant::now();
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(())
    }
}
