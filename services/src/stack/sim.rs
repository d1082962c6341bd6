//! The `sim` process (simulator only): the physics world and the emulated T265. It answers each
//! of the HAL's joint-target requests with what the servos and the camera would report after
//! the step.

use super::bus::Bus;
use super::config::StackConfig;
use super::runtime::{Health, ServiceError, monotonic_ns, stopping};
use hal::robot::RobotFile;
use ipc_schema::Process;
use ipc_schema::sim_frames::{CameraSample, JointTargets, SimJoints, TargetsKind};
use sim::t265::T265Emulator;
use sim::{JointState, Sim};
use std::time::Duration;

pub fn run(cfg: &StackConfig) -> Result<(), ServiceError> {
    let (robot, _) = RobotFile::open(&cfg.robot).map_err(|e| ServiceError::Setup(e.to_string()))?;
    let mut world = Sim::new(&robot, cfg.terrain);
    let bus = Bus::open(&cfg.domain()?, Process::Sim)?;
    let requests = bus.inbox::<JointTargets>()?;
    let joints_out = bus.outbox::<SimJoints>(&[Process::Hal])?;
    let camera_out = bus.outbox::<CameraSample>(&[Process::Pose])?;
    let wake = bus.wake(Process::Sim.name())?;
    let mut health = Health::new(&bus, Process::Sim)?;
    let n = world.joint_count();
    let mut joints = vec![JointState::default(); n];
    let mut frame = SimJoints::default();
    let mut camera: Option<T265Emulator> = None;
    let mut answer = |world: &Sim, tick: u64, seq: u64, frame: &mut SimJoints| {
        world.joint_states(&mut joints);
        frame.tick = tick;
        frame.seq = seq;
        frame.n = n as u32;
        frame.tilt = world.body_state().tilt;
        for (i, j) in joints.iter().enumerate() {
            frame.position[i] = j.position;
            frame.velocity[i] = j.velocity;
            frame.effort[i] = j.effort;
        }
        joints_out.send(frame)
    };
    // The state at power-up, for the HAL's soft start (kept in the service's history).
    answer(&world, 0, 0, &mut frame)?;
    let mut targets = vec![0.0; n];
    let mut last_seq: Option<u64> = None;
    while !stopping() {
        let Some(req) = requests.try_recv()? else {
            joints_out.refresh();
            camera_out.refresh();
            health.publish_due();
            wake.wait(Duration::from_millis(50));
            continue;
        };
        // A request the HAL sent again (it saw this simulator start) is answered once.
        if last_seq.is_some_and(|l| req.seq <= l) {
            continue;
        }
        last_seq = Some(req.seq);
        let t0 = monotonic_ns();
        let valid = req.n as usize == n && req.targets[..n].iter().all(|t| t.is_finite());
        if !valid {
            health.rejected();
            continue;
        }
        targets.copy_from_slice(&req.targets[..n]);
        match req.kind {
            k if k == TargetsKind::SoftStart as u32 => {
                world.step(&targets);
                answer(&world, req.tick, req.seq, &mut frame)?;
            }
            k if k == TargetsKind::Start as u32 => {
                // A HAL that restarts starts again; the pose stream's origin stays.
                let cam = camera.get_or_insert_with(|| T265Emulator::new(&world, cfg.seed));
                send_camera(&camera_out, req.tick, &cam.sample(&world))?;
                answer(&world, req.tick, req.seq, &mut frame)?;
            }
            _ => {
                world.step(&targets);
                let next = req.tick + 1;
                // The camera first: once the HAL has its answer, the pose reader has its sample
                // too, even if this process dies between the two.
                let cam = camera.get_or_insert_with(|| T265Emulator::new(&world, cfg.seed));
                send_camera(&camera_out, next, &cam.sample(&world))?;
                answer(&world, next, req.seq, &mut frame)?;
                health.handled(req.tick, monotonic_ns() - t0);
            }
        }
        health.publish_due();
    }
    Ok(())
}

fn send_camera(
    out: &super::bus::Outbox<CameraSample>,
    tick: u64,
    s: &hal::t265::PoseSample,
) -> Result<(), ServiceError> {
    out.send(&CameraSample {
        tick,
        translation: s.translation,
        rotation: s.rotation,
        velocity: s.velocity,
        angular_velocity: s.angular_velocity,
        tracker_confidence: u32::from(s.tracker_confidence),
        _pad: 0,
    })?;
    Ok(())
}
