//! The pose reader's shell: camera samples in (from the simulator), or on a robot the pose
//! source the robot file names (a T265, an external tracker), polled at each tick; odometry and
//! `tick_done` out.

use super::task::{CameraVerdict, PoseTask};
use crate::atomic::StatusFile;
use crate::faults::pose_faults;
use crate::process::clock::shell::{lockstep_clock, newest_tick};
use crate::process::health::monotonic_ns;
use crate::process::runner::Context;
use crate::process::{Event, Flow, Lifecycle, ProcessError, Wait};
use crate::stack::bus::{Bus, Inbox, Outbox};
use crate::stack::config::StackConfig;
use crate::stack::state_dir::PoseStatus;
use hal::pose::{PoseCounters, PoseSource};
use hal::robot::RobotFile;
use ipc_schema::Process;
use ipc_schema::faults::FaultTable;
use ipc_schema::frames::{Odometry, Tick, TickDone};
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
    /// On a robot: its pose source, read at each tick.
    source: Option<Source>,
    /// `pose.json`.
    status: StatusFile<PoseStatus>,
}

/// A robot's pose source and the ticks it is read at.
struct Source {
    source: Box<dyn PoseSource>,
    ticks: Inbox<Tick>,
    handled: Option<u64>,
    rejected: u64,
    /// The stack's first tick (a checkpoint's next).
    first: u64,
    /// A tick, ns: a reading's age in ticks.
    tick_ns: u64,
    said_up: bool,
}

impl PoseShell {
    /// Ports and the camera's mount from the robot file.
    pub fn new(cfg: &StackConfig, bus: &Bus) -> Result<Self, ProcessError> {
        let (robot, _) = RobotFile::open(&cfg.robot)?;
        let source = match cfg.hardware {
            true => match hal::connect::pose_source(&robot)? {
                Some(source) => Some(Source {
                    source,
                    ticks: bus.inbox()?,
                    handled: None,
                    rejected: 0,
                    first: crate::process::aic::checkpoint::first_tick(cfg)?,
                    tick_ns: (cfg.preset()?.hyper.dt * 1e9).round() as u64,
                    said_up: false,
                }),
                None => None,
            },
            false => None,
        };
        Ok(PoseShell {
            task: PoseTask::new(robot.t265.mount, cfg.seed),
            camera: bus.inbox()?,
            faults_in: bus.inbox()?,
            faults: Box::default(),
            faults_seen: false,
            // As the HAL's feedback: read at the aic's tick, waking nobody.
            odometry_out: bus.outbox(&[])?,
            done_out: bus.outbox(lockstep_clock(cfg))?,
            source,
            status: StatusFile::new(cfg.state().pose(), "pose"),
        })
    }

    /// Readings taken and refused, by reason: the reader's own (no tracking, a NaN) and a
    /// robot's source's (malformed, stale, replayed datagrams).
    fn counts(&self) -> PoseCounters {
        let own = self.task.refused();
        match &self.source {
            Some(s) => own.plus(&s.source.counters()),
            None => own,
        }
    }

    fn done(&mut self, k: u64) -> Result<(), ProcessError> {
        self.done_out.send(&TickDone {
            k,
            source: Process::Pose as u32,
            _pad: 0,
            publish_ns: 0,
        })?;
        Ok(())
    }

    /// A robot: at each new tick, the newest reading the source has, as that tick's odometry.
    fn read_source(&mut self, cx: &mut Context) -> Result<Flow, ProcessError> {
        let s = self.source.as_mut().expect("a robot's source");
        if !s.said_up {
            // The realtime clock starts once the HAL and the pose reader are up.
            s.said_up = true;
            let first = match s.ticks.latest()? {
                Some(t) => t.k + 1,
                None => s.first,
            };
            return self.done(first).map(|()| Flow::Continue);
        }
        let Some(tick) = newest_tick(&s.ticks, s.handled)? else {
            return Ok(Flow::Continue);
        };
        let t0 = monotonic_ns();
        s.handled = Some(tick.k);
        self.task.set_faults(pose_faults(&self.faults, tick.k));
        let odometry = match s.source.poll(crate::stack::bus::unix_ns())? {
            Some(reading) => self.task.read(tick.k, &reading, s.tick_ns),
            None => None,
        };
        let refused = s.source.counters().rejected();
        if refused > s.rejected {
            cx.health.rejected_n(refused - s.rejected);
            s.rejected = refused;
        }
        if let Some(o) = odometry {
            self.odometry_out.send(&o)?;
        }
        self.done(tick.k + 1)?;
        cx.handled(tick.k, monotonic_ns() - t0);
        Ok(Flow::Continue)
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
        if self.source.is_some() {
            return self.read_source(cx);
        }
        while let Some(c) = self.camera.try_recv()? {
            let t0 = monotonic_ns();
            // A table sent while this loop ran (before the clock sent the tick this sample
            // follows) must be in force for the sample: drained again for each one.
            while self.faults_in.recv_into(&mut self.faults)? {}
            self.task.set_faults(pose_faults(&self.faults, c.tick));
            match self.task.on_camera(&c) {
                CameraVerdict::Repeat => continue,
                CameraVerdict::Odometry(o) => self.odometry_out.send(&o)?,
                CameraVerdict::Rejected => cx.health.rejected(),
            }
            self.done(c.tick)?;
            cx.handled(c.tick, monotonic_ns() - t0);
        }
        Ok(Flow::Continue)
    }
}

impl Lifecycle for PoseShell {
    const IDENTITY: crate::process::Identity = crate::process::Identity::Stack(Process::Pose);

    fn on(&mut self, event: Event, cx: &mut Context) -> Result<Flow, ProcessError> {
        match event {
            Event::Wake | Event::Interval => self.read(cx),
            Event::Control(_) | Event::Due | Event::Overdue(_) => Ok(Flow::Continue),
        }
    }

    fn wait(&self) -> Wait {
        // Once the stream runs, a silent camera is a stalled simulator (the clock, in turn,
        // waits for this reader).
        if self.task.started() && self.source.is_none() {
            Wait::For(Process::Sim)
        } else {
            Wait::Frames
        }
    }

    fn postprocess(&mut self, _cx: &mut Context) -> Result<(), ProcessError> {
        let counts = self.counts();
        self.status.offer(&PoseStatus { counts });
        Ok(())
    }

    fn refresh(&self) {
        self.odometry_out.refresh();
        self.done_out.refresh();
    }
}
