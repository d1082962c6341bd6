//! The simulated hexapod against what issue 3 asks of it. Figures are asserted as ranges: the
//! engine is deterministic for a binary, but open-loop drift depends on solver details.

use hal::robot::RobotFile;
use sim::t265::T265Emulator;
use sim::{Sim, Terrain};
use std::path::Path;

fn robot() -> RobotFile {
    RobotFile::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/phantomx.toml"
    )))
    .unwrap()
}

/// Walks the tripod for `seconds`; returns (forward distance, heading change deg, max tilt deg).
fn tripod(sim: &mut Sim, seconds: f64) -> (f64, f64, f64) {
    tripod_scaled(sim, seconds, 1.0)
}

/// The tripod with its femur lift scaled by `lift`.
fn tripod_scaled(sim: &mut Sim, seconds: f64, lift: f64) -> (f64, f64, f64) {
    let start = sim.body_state();
    let mut v = [0.0; 18];
    let mut max_tilt: f64 = 0.0;
    for _ in 0..(seconds / sim::DT).round() as u64 {
        sim::tripod::command_scaled(sim.time(), 1.0, lift, &mut v);
        sim.step_command(&v);
        max_tilt = max_tilt.max(sim.body_state().tilt);
    }
    let end = sim.body_state();
    let (dx, dy) = (
        end.position[0] - start.position[0],
        end.position[1] - start.position[1],
    );
    let forward = dx * start.heading.cos() + dy * start.heading.sin();
    (
        forward,
        gait::reference::wrap_angle(end.heading - start.heading).to_degrees(),
        max_tilt.to_degrees(),
    )
}

#[test]
fn standing_still_for_ten_seconds() {
    let robot = robot();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    let start = sim.body_state();
    let stand = robot.standing_pose();
    for _ in 0..1000 {
        sim.step(&stand);
    }
    let end = sim.body_state();
    let drift = (0..3)
        .map(|k| (end.position[k] - start.position[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    let turn = gait::reference::wrap_angle(end.heading - start.heading)
        .abs()
        .to_degrees();
    assert!(drift < 0.01, "drift {drift} m");
    assert!(
        turn < 1.0 && (end.tilt - start.tilt).abs().to_degrees() < 1.0,
        "turned {turn}°"
    );
}

#[test]
fn tripod_walks_on_flat_and_rough_ground() {
    for terrain in [Terrain::Flat, Terrain::rough(1)] {
        let mut sim = Sim::new(&robot(), terrain);
        let patch = sim.ground_patch_centre();
        let (forward, _, tilt) = tripod(&mut sim, 30.0);
        assert!(forward > 2.0, "{terrain:?}: {forward} m in 30 s");
        assert!(tilt < 25.0, "{terrain:?}: did not tip (max tilt {tilt}°)");
        if terrain != Terrain::Flat {
            assert_ne!(
                sim.ground_patch_centre(),
                patch,
                "the rough patch followed the robot"
            );
            assert!(
                sim.body_state().position[2] > 0.08,
                "still standing on the ground after re-centring"
            );
        }
    }
}

#[test]
fn same_seed_same_state_other_seed_other_state() {
    let run = |terrain| {
        let mut sim = Sim::new(&robot(), terrain);
        tripod(&mut sim, 60.0);
        sim.state_hash()
    };
    assert_eq!(run(Terrain::rough(7)), run(Terrain::rough(7)));
    assert_ne!(run(Terrain::rough(7)), run(Terrain::rough(8)));
    assert_eq!(run(Terrain::Flat), run(Terrain::Flat));
}

/// τ that the foot's contact force and the links' weights impose on joint n, which the servo
/// must cancel in (quasi-)static balance: −Σ ((r − p) × F)·axis over the distal links.
fn static_torque(sim: &Sim, n: usize) -> f64 {
    let (p, axis) = sim.joint_axis(n);
    let moment = |r: [f64; 3], f: [f64; 3]| {
        let d = [r[0] - p[0], r[1] - p[1], r[2] - p[2]];
        let c = [
            d[1] * f[2] - d[2] * f[1],
            d[2] * f[0] - d[0] * f[2],
            d[0] * f[1] - d[1] * f[0],
        ];
        c[0] * axis[0] + c[1] * axis[1] + c[2] * axis[2]
    };
    let leg = n / 3;
    let mut total = 0.0;
    for link in n..3 * leg + 3 {
        let (mass, com) = sim.link_mass(link);
        total += moment(com, [0.0, 0.0, -9.81 * mass]);
    }
    if let Some(c) = sim.foot_contact(leg) {
        total += moment(c.point, c.force);
    }
    -total
}

fn check_efforts(sim: &Sim, when: &str) -> usize {
    let mut checked = 0;
    for n in 0..18 {
        let reported = sim.joint_state(n).effort;
        let expected = static_torque(sim, n);
        let tolerance = (0.1 * expected.abs()).max(0.02);
        assert!(
            (reported - expected).abs() <= tolerance,
            "{when}: joint {n} effort {reported:.4} vs {expected:.4} N·m"
        );
        checked += usize::from(expected.abs() > 0.02);
    }
    checked
}

#[test]
fn efforts_agree_with_contact_forces_and_weights() {
    let robot = robot();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    let stand = robot.standing_pose();
    for _ in 0..50 {
        sim.step(&stand);
    }
    assert!(
        check_efforts(&sim, "standing") >= 12,
        "femur and tibia of every leg carry load"
    );
    // Independently of the contact solver: standing still, the servo's spring law
    // kp(q* − q) − kd q̇ is the torque it holds, and the reported effort must be it.
    for (n, &q_star) in stand.iter().enumerate() {
        let s = sim.joint_state(n);
        let law = robot.servo.kp * (q_star - s.position) - robot.servo.kd * s.velocity;
        let tolerance = (0.1 * law.abs()).max(0.02);
        assert!(
            (s.effort - law).abs() <= tolerance,
            "joint {n}: effort {:.4} vs servo law {law:.4}",
            s.effort
        );
        assert!(
            n % 3 == 0 || law.abs() > 0.02,
            "joint {n} is loaded standing ({law})"
        );
    }
    // Mid-stride: the tripod at a quarter and three quarters of its 5th period.
    let mut v = [0.0; 18];
    let mut checked = 0;
    while sim.time() < 5.0 * sim::tripod::PERIOD + 0.75 * sim::tripod::PERIOD {
        sim::tripod::command(sim.time(), &mut v);
        sim.step_command(&v);
        let phase = (sim.time() / sim::tripod::PERIOD).fract();
        if sim.time() > 5.0 && ((phase - 0.25).abs() < 0.004 || (phase - 0.75).abs() < 0.004) {
            checked += check_efforts(&sim, &format!("mid-stride t = {:.2} s", sim.time()));
        }
    }
    assert!(
        checked >= 12,
        "mid-stride checks covered loaded joints ({checked})"
    );
}

/// What the rough ground asks of a gait (docs/RESULTS.md, learning on rough ground): on flat
/// ground the tripod walks with a quarter of its lift, on the default rough ground it does not.
#[test]
fn rough_ground_needs_most_of_the_lift_of_the_tripod() {
    let robot = robot();
    let (flat, _, _) = tripod_scaled(&mut Sim::new(&robot, Terrain::Flat), 20.0, 0.25);
    let (rough_full, _, _) = tripod_scaled(&mut Sim::new(&robot, Terrain::rough(1)), 20.0, 1.0);
    let (rough, _, _) = tripod_scaled(&mut Sim::new(&robot, Terrain::rough(1)), 20.0, 0.25);
    assert!(flat > 1.0, "flat, a quarter of the lift: {flat} m");
    assert!(rough_full > 1.2, "rough, full lift: {rough_full} m");
    assert!(rough < 0.1, "rough, a quarter of the lift: {rough} m");
}

/// The robot is built above the highest ground in its reach: on rough seed 3 a foot used to
/// start under the heightfield's surface and the robot never moved.
#[test]
fn the_tripod_walks_on_every_rough_seed_it_is_tried_on() {
    let robot = robot();
    for seed in 1..=6 {
        let (forward, _, _) = tripod(&mut Sim::new(&robot, Terrain::rough(seed)), 20.0);
        assert!(forward > 1.0, "rough seed {seed}: {forward} m in 20 s");
    }
}

#[test]
fn t265_stream_converts_back_to_the_simulators_body_velocities() {
    let robot = robot();
    let mut sim = Sim::new(&robot, Terrain::rough(3));
    let mut camera = T265Emulator::new(&sim);
    let start = sim.body_state();
    let mut v = [0.0; 18];
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        sim::tripod::command(sim.time(), &mut v);
        sim.step_command(&v);
        let odo = hal::t265::to_body(&camera.sample(&sim), robot.t265.mount);
        let truth = sim.body_state();
        let ours = [
            odo.head,
            odo.side,
            odo.up,
            odo.roll_rate,
            odo.pitch_rate,
            odo.yaw_rate,
        ];
        let theirs = [truth.body_linvel, truth.body_angvel].concat();
        for (a, b) in ours.iter().zip(&theirs) {
            worst = worst.max((a - b).abs());
        }
        let turned = gait::reference::wrap_angle(truth.heading - start.heading);
        assert!(
            (gait::reference::wrap_angle(odo.heading - turned)).abs() < 1e-4,
            "heading"
        );
        assert_eq!(odo.confidence, hal::t265::CONFIDENCE_HIGH);
    }
    assert!(worst < 1e-4, "worst velocity or rate difference {worst}");
}

#[test]
fn a_limp_middle_leg_changes_the_tripods_progress() {
    let (healthy, ..) = tripod(&mut Sim::new(&robot(), Terrain::Flat), 30.0);
    let mut sim = Sim::new(&robot(), Terrain::Flat);
    sim.set_servo_faults(0b111 << 3, &[f64::INFINITY; 18]);
    let (lame, turn, _) = tripod(&mut sim, 30.0);
    assert!(
        healthy - lame > 1.0 || turn.abs() > 30.0,
        "limp L2: {lame} m, {turn}° vs healthy {healthy} m"
    );
}

#[test]
fn a_torque_limit_unloads_the_leg_while_it_holds() {
    let robot = robot();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    let mut limits = [f64::INFINITY; 18];
    (limits[1], limits[2]) = (0.01, 0.01);
    let stand = robot.standing_pose();
    let mut load_in_window = f64::INFINITY;
    for k in 0..300 {
        let limited = k < 100;
        sim.set_servo_faults(
            0,
            if limited {
                &limits
            } else {
                &[f64::INFINITY; 18]
            },
        );
        sim.step(&stand);
        if (50..100).contains(&k) {
            load_in_window = load_in_window.min(sim.foot_contact(0).map_or(0.0, |c| c.force[2]));
        }
    }
    // With femur and tibia limited to 0.01 N·m, L1 cannot carry its share of the weight (~0.1
    // N·m at the femur; limiting the femur alone, friction turns the foot force through the hip):
    // the foot unloads while the limit holds and takes its share again afterwards.
    let load_after = sim.foot_contact(0).map_or(0.0, |c| c.force[2]);
    assert!(
        load_in_window < 0.5 * load_after && load_after > 1.5,
        "L1 foot load {load_in_window} N limited, {load_after} N after"
    );
    assert!(
        sim.joint_state(1).effort.abs() > 0.05,
        "the femur carries its load again"
    );
}

#[test]
fn a_turn_by_hand_turns_the_standing_robot_and_the_camera_sees_it() {
    let robot = robot();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    let mut camera = T265Emulator::new(&sim);
    let stand = robot.standing_pose();
    let before = sim.body_state();
    sim.displace(0.8, (0.1, -0.05));
    for _ in 0..100 {
        sim.step(&stand);
    }
    let after = sim.body_state();
    let turned = gait::reference::wrap_angle(after.heading - before.heading);
    assert!((turned - 0.8).abs() < 0.02, "turned {turned} rad");
    let moved = (
        after.position[0] - before.position[0],
        after.position[1] - before.position[1],
    );
    assert!(
        (moved.0 - 0.1).abs() < 0.01 && (moved.1 + 0.05).abs() < 0.01,
        "{moved:?}"
    );
    assert!(after.tilt < 0.05, "still standing: tilt {}", after.tilt);
    let odo = hal::t265::to_body(&camera.sample(&sim), robot.t265.mount);
    assert!(
        (gait::reference::wrap_angle(odo.heading - 0.8)).abs() < 0.02,
        "{}",
        odo.heading
    );
}

#[test]
fn a_bad_robot_file_names_the_field() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/phantomx.toml"
    ))
    .unwrap();
    let cases = [
        (text.replace("mass = 0.84\n", ""), "mass"),
        (
            text.replace("mass = 0.84", "mass = -0.84"),
            "`body.mass` is -0.84",
        ),
        (
            text.replace("femur_mass = 0.040", "femur_mass = 0.0"),
            "links.femur_mass",
        ),
        (
            text.replace(
                "limits = [-1.7, 1.7]\nstand = 0.2",
                "limits = [1.7, -1.7]\nstand = 0.2",
            ),
            "joints.femur.limits",
        ),
        (text.replace("kp = 8.0", "kp = \"stiff\""), "kp"),
    ];
    for (bad, needle) in cases {
        let err = RobotFile::parse(Path::new("robots/bad.toml"), &bad)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("robots/bad.toml") && err.contains(needle),
            "{needle}: {err}"
        );
    }
}
