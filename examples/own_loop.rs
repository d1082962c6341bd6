//! The controller in your own 100 Hz loop: no processes, no harness, just `gait::Controller`
//! against the simulated hexapod. Each tick reads the robot's sensors into γ (body velocities
//! and rates, then the joint efforts, in gait::sensors' order), makes the reference toward a
//! goal (eqs. 8–12), steps the controller (eqs. 6 and 7 at each phase segment) and sends its
//! command to the servos. The controller is a checkpoint's, as `gaitctl experiment walk` or a
//! stack's learner wrote it; without one, the test fixture's (a bootstrap too short to walk:
//! it shows the loop, not a gait).
//!
//! ```sh
//! cargo run --release --bin gaitctl -- experiment walk          # walk/checkpoint.json
//! cargo run --release -p experiment --example own_loop -- walk/checkpoint.json 60
//! ```

use gait::Controller;
use gait::reference::{Bounds, Pose2, Strategy, reference};
use gait::sensors::{HEAD, PITCH, POSE_MODALITIES, ROLL, SIDE, YAW};
use std::time::{Duration, Instant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let checkpoint = args
        .next()
        .unwrap_or_else(|| "tests/fixtures/short-walk/checkpoint.json".into());
    let seconds: f64 = args.next().map_or(Ok(20.0), |s| s.parse())?;
    let (cp, models) = services::files::read_checkpoint(checkpoint.as_ref())?;
    let preset = services::presets::load(&cp.preset)?;
    let (robot, _) = hal::robot::RobotFile::open(hal::robot::DEFAULT)?;
    let mut sim = sim::Sim::new(&robot, sim::Terrain::Flat);
    // The controller as the checkpoint left it: its models and the gait it had reached.
    let mut ctl = Controller::restore(&preset, cp.ablation, cp.seed, models, cp.state.clone())?;
    let first_tick = cp.state.last_tick.map_or(0, |k| k + 1);
    let h = &preset.hyper;
    let bounds = Bounds {
        planar: h.y_bound_planar,
        turn: h.y_bound_turn,
        goal_tolerance: h.goal_tolerance,
    };
    let goal = (5.0, 0.0);
    let m = ctl.sizes().1;
    let (mut gamma, mut y_ref) = (vec![0.0; m], vec![0.0; m]);
    let mut joints = vec![sim::JointState::default(); sim.joint_count()];
    let ticks = (seconds / preset.hyper.dt).round() as u64;
    let period = Duration::from_secs_f64(preset.hyper.dt);
    let start = Instant::now();
    for k in first_tick..first_tick + ticks {
        // Your sensors: here the simulator's ground truth stands in for the T265 and the servos.
        let body = sim.body_state();
        gamma[HEAD] = body.body_linvel[0];
        gamma[SIDE] = body.body_linvel[1];
        gamma[ROLL] = body.body_angvel[0];
        gamma[PITCH] = body.body_angvel[1];
        gamma[YAW] = body.body_angvel[2];
        sim.joint_states(&mut joints);
        for (g, j) in gamma[POSE_MODALITIES..].iter_mut().zip(&joints) {
            *g = j.effort;
        }
        let pose = Pose2 {
            x: body.position[0],
            y: body.position[1],
            heading: body.heading,
        };
        reference(Strategy::Turngo, pose, goal, bounds, &mut y_ref);
        let (observed, v) = ctl.step(k, &gamma, &y_ref)?;
        // Your servos: normalised commands in [-1, 1], mapped to joint targets by the robot file.
        sim.step_command(v);
        if observed.period_boundary && (k / u64::from(preset.period_ticks())).is_multiple_of(4) {
            println!(
                "tick {k:>5}: at ({:+.2}, {:+.2}) m, heading {:+.0}°, {:.2} m to the goal",
                pose.x,
                pose.y,
                pose.heading.to_degrees(),
                (goal.0 - pose.x).hypot(goal.1 - pose.y)
            );
        }
        // A real loop waits for its next 10 ms; the simulator runs as fast as it can unless
        // AICGAIT_EXAMPLE_REALTIME is set.
        if std::env::var_os("AICGAIT_EXAMPLE_REALTIME").is_some() {
            let due = start + period * ((k - first_tick) as u32 + 1);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
    }
    let end = sim.body_state();
    println!(
        "{seconds} s: {:+.2} m forward of the start, {:.1} s wall",
        end.position[0],
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
