//! One suite of conventions run against every engine this build has (rapier always, MuJoCo
//! with `--features mujoco`), and, with both, the two engines against each other: joint signs
//! and axes, the emulated T265's frames and units, the servo feedback's positions and
//! velocities, standing efforts against the statics, the open-loop tripod, determinism.

use hal::robot::RobotFile;
use sim::t265::T265Emulator;
use sim::{Engine, Sim, Terrain};
use std::path::Path;

fn robot() -> RobotFile {
    RobotFile::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../robots/phantomx.toml"
    )))
    .unwrap()
}

fn sim_on(engine: Engine, terrain: Terrain) -> Sim {
    Sim::with_engine(&robot(), terrain, engine).unwrap()
}

/// The tripod for `seconds`, its femur lift scaled by `lift`, with the legs in `held` at
/// their standing pose (bit per leg); returns (forward distance m, heading change deg, max
/// tilt deg).
fn tripod(sim: &mut Sim, seconds: f64, lift: f64, held: u32) -> (f64, f64, f64) {
    let start = sim.body_state();
    let stand = sim.robot().standing_pose();
    let mut v = [0.0; 18];
    let mut targets = [0.0; 18];
    let mut max_tilt: f64 = 0.0;
    for _ in 0..(seconds / sim::DT).round() as u64 {
        sim::tripod::command_scaled(sim.time(), 1.0, lift, &mut v);
        sim.robot().joint_targets(&v, &mut targets);
        for leg in (0..6).filter(|l| held & (1 << l) != 0) {
            targets[3 * leg..3 * leg + 3].copy_from_slice(&stand[3 * leg..3 * leg + 3]);
        }
        sim.step(&targets);
        max_tilt = max_tilt.max(sim.body_state().tilt);
    }
    let end = sim.body_state();
    let (dx, dy) = (
        end.position[0] - start.position[0],
        end.position[1] - start.position[1],
    );
    (
        dx * start.heading.cos() + dy * start.heading.sin(),
        gait::reference::wrap_angle(end.heading - start.heading).to_degrees(),
        max_tilt.to_degrees(),
    )
}

/// τ that the foot's contact force and the links' weights impose on joint n, which the servo
/// must cancel in (quasi-)static balance: −Σ ((r − p) × F)·axis over the distal links.
fn static_torque(sim: &Sim, n: usize) -> f64 {
    statics(sim, n, false)
}

/// [`static_torque`] from the weights and the foot's contact force, or (`normal_only`) only
/// that force's vertical part: the statics of a stand without friction, which a six-legged
/// stand leaves open (its tangential forces are statically indeterminate).
fn statics(sim: &Sim, n: usize, normal_only: bool) -> f64 {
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
        let force = if normal_only {
            [0.0, 0.0, c.force[2]]
        } else {
            c.force
        };
        total += moment(c.point, force);
    }
    -total
}

/// Every joint's effort against its statics (10 %, or 0.02 N·m near zero); how many of the
/// checked joints carry load.
fn check_efforts(sim: &Sim, when: &str) -> usize {
    let mut loaded = 0;
    for n in 0..18 {
        let reported = sim.joint_state(n).effort;
        let expected = static_torque(sim, n);
        let tolerance = (0.1 * expected.abs()).max(0.02);
        assert!(
            (reported - expected).abs() <= tolerance,
            "{} {when}: joint {n} effort {reported:.4} vs {expected:.4} N·m",
            sim.engine()
        );
        loaded += usize::from(expected.abs() > 0.02);
    }
    loaded
}

fn standing(engine: Engine) -> Sim {
    standing_on(engine, Terrain::Flat)
}

fn standing_on(engine: Engine, terrain: Terrain) -> Sim {
    let mut sim = sim_on(engine, terrain);
    let stand = sim.robot().standing_pose();
    for _ in 0..100 {
        sim.step(&stand);
    }
    sim
}

#[test]
fn every_engine_stands_still_at_the_standing_pose_with_the_robot_files_signs() {
    for engine in Engine::built() {
        let mut sim = sim_on(engine, Terrain::Flat);
        let robot = sim.robot().clone();
        let start = sim.body_state();
        for _ in 0..1000 {
            sim.step(&robot.standing_pose());
        }
        let body = sim.body_state();
        let drift = (0..3)
            .map(|k| (body.position[k] - start.position[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let turn = gait::reference::wrap_angle(body.heading - start.heading).abs();
        assert!(
            drift < 0.01 && turn.to_degrees() < 1.0 && body.tilt.to_degrees() < 1.0,
            "{engine}: 10 s standing: drifted {drift:.4} m, turned {:.2}° ({body:?})",
            turn.to_degrees()
        );
        // Femur +0.2 lifts the knee, tibia −0.2 swings the foot in: the body stands lower than
        // the build pose's tibia length plus foot radius, but above the femur's drop.
        let z = body.position[2];
        assert!(
            (0.09..0.14).contains(&z),
            "{engine}: body at {z:.3} m standing"
        );
        for (n, &q) in robot.standing_pose().iter().enumerate() {
            let s = sim.joint_state(n);
            assert!(
                (s.position - q).abs() < 0.06 && s.velocity.abs() < 0.05,
                "{engine}: joint {n} at {:.3} rad ({:.3} rad/s), holding {q}",
                s.position,
                s.velocity
            );
        }
        for (leg, l) in robot.legs.iter().enumerate() {
            let (_, coxa) = sim.joint_axis(3 * leg);
            assert!(coxa[2] > 0.99, "{engine}: {} coxa about +z", l.name);
            let (_, femur) = sim.joint_axis(3 * leg + 1);
            // About −(the leg's left), which is (sin yaw, −cos yaw) at coxa 0.
            let along = femur[0] * l.yaw.sin() - femur[1] * l.yaw.cos();
            assert!(along > 0.99, "{engine}: {} femur axis {femur:?}", l.name);
        }
    }
}

#[test]
fn every_engines_standing_efforts_match_its_statics_and_the_servo_law() {
    for engine in Engine::built() {
        check_standing(standing(engine), "flat");
    }
}

/// On a heightfield the ground's force must reach the efforts as on flat ground: rapier's
/// solver once kept its impulses in contact clusters the efforts did not read, and MuJoCo's
/// robot once bounced on the heightfield's several contacts a foot (docs/DESIGN.md §4).
#[test]
fn every_engines_standing_efforts_match_its_statics_on_heightfields_too() {
    for engine in Engine::built() {
        for spec in ["rough:0.1mm", "rough:1.5cm"] {
            let terrain = Terrain::named(spec, 1).unwrap();
            check_standing(standing_on(engine, terrain), spec);
        }
    }
}

/// The feet carry the weight, the efforts match the statics, and standing still, the servo law.
fn check_standing(sim: Sim, ground: &str) {
    let engine = sim.engine();
    let robot = sim.robot().clone();
    assert!(
        check_efforts(&sim, ground) >= 6,
        "{engine} on {ground}: every leg's femur carries load"
    );
    let weight: f64 = (0..6)
        .filter_map(|leg| sim.foot_contact(leg))
        .map(|c| c.force[2])
        .sum();
    let l = &robot.links;
    let mass = robot.body.mass + 6.0 * (l.coxa_mass + l.femur_mass + l.tibia_mass);
    assert!(
        (weight - 9.81 * mass).abs() < 0.05 * 9.81 * mass,
        "{engine} on {ground}: the feet carry {weight:.2} N of {:.2} N",
        9.81 * mass
    );
    // Independently of the contact solver: standing still, the servo's spring law
    // kp(q* − q) − kd q̇ is the torque it holds, and the reported effort must be it.
    for (n, &q_star) in robot.standing_pose().iter().enumerate() {
        let s = sim.joint_state(n);
        let law = robot.servo.kp * (q_star - s.position) - robot.servo.kd * s.velocity;
        let tolerance = (0.1 * law.abs()).max(0.02);
        assert!(
            (s.effort - law).abs() <= tolerance,
            "{engine} on {ground}: joint {n}: effort {:.4} vs servo law {law:.4}",
            s.effort
        );
    }
}

/// rapier's efforts are reconstructed (Newton–Euler, docs/DESIGN.md §4), so they are checked
/// mid-stride too; MuJoCo's are its actuators' own forces, whose stance legs see the impacts of
/// its soft contacts at the checked phases, not a static balance.
#[test]
fn rapiers_reconstructed_efforts_match_the_statics_mid_stride() {
    let mut sim = standing(Engine::Rapier);
    let mut v = [0.0; 18];
    let mut loaded = 0;
    // The tripod at a quarter and three quarters of its 5th period on.
    while sim.time() < 5.75 * sim::tripod::PERIOD {
        sim::tripod::command(sim.time(), &mut v);
        sim.step_command(&v);
        let phase = (sim.time() / sim::tripod::PERIOD).fract();
        if sim.time() > 5.0 && ((phase - 0.25).abs() < 0.004 || (phase - 0.75).abs() < 0.004) {
            loaded += check_efforts(&sim, &format!("mid-stride t = {:.2} s", sim.time()));
        }
    }
    assert!(loaded >= 12, "mid-stride checks covered loaded joints");
}

#[test]
fn every_engines_servo_feedback_is_angle_and_its_rate_and_the_t265_keeps_its_frames() {
    for engine in Engine::built() {
        let mut sim = sim_on(engine, Terrain::rough(3));
        let mount = sim.robot().t265.mount;
        let mut camera = T265Emulator::new(&sim);
        let start = sim.body_state();
        let mut v = [0.0; 18];
        let mut last: Vec<f64> = (0..18).map(|n| sim.joint_state(n).position).collect();
        // Σ v·d, Σ d², Σ v² of the reported rate v and the angle's difference quotient d.
        let (mut vd, mut dd, mut vv) = (0.0, 0.0, 0.0);
        let mut forward_in_camera_z = 0.0;
        for _ in 0..500 {
            sim::tripod::command(sim.time(), &mut v);
            sim.step_command(&v);
            for (n, q0) in last.iter_mut().enumerate() {
                let s = sim.joint_state(n);
                let difference = (s.position - *q0) / sim::DT;
                vd += s.velocity * difference;
                dd += difference * difference;
                vv += s.velocity * s.velocity;
                *q0 = s.position;
            }
            let sample = camera.sample(&sim);
            let o = hal::t265::to_body(&sample, mount);
            let b = sim.body_state();
            for (got, want) in [
                (o.head, b.body_linvel[0]),
                (o.side, b.body_linvel[1]),
                (o.up, b.body_linvel[2]),
                (o.roll_rate, b.body_angvel[0]),
                (o.pitch_rate, b.body_angvel[1]),
                (o.yaw_rate, b.body_angvel[2]),
            ] {
                assert!((got - want).abs() < 1e-4, "{engine}: {o:?} vs {b:?}");
            }
            let turned = gait::reference::wrap_angle(b.heading - start.heading);
            assert!(
                gait::reference::wrap_angle(o.heading - turned).abs() < 1e-4,
                "{engine}: heading in the odometry frame"
            );
            assert_eq!(o.confidence, hal::t265::CONFIDENCE_HIGH);
            forward_in_camera_z += sample.velocity[2];
        }
        // The reported rate is the end of the step's, the difference quotient the step's
        // mean: they differ by the acceleration's share, so the check is of sign and unit (a
        // slope near 1, a high correlation), not of equality.
        let (slope, correlation) = (vd / dd, vd / (dd * vv).sqrt());
        assert!(
            (0.8..1.25).contains(&slope) && correlation > 0.8,
            "{engine}: joint velocity is the angle's rate in rad/s (slope {slope:.3}, correlation {correlation:.3})"
        );
        assert!(
            forward_in_camera_z < 0.0,
            "{engine}: walking forward is the T265's −z"
        );
    }
}

#[test]
fn every_engine_is_deterministic_for_a_seed() {
    for engine in Engine::built() {
        let run = |terrain| {
            let mut sim = sim_on(engine, terrain);
            tripod(&mut sim, 20.0, 1.0, 0);
            sim.state_hash()
        };
        assert_eq!(run(Terrain::rough(7)), run(Terrain::rough(7)), "{engine}");
        assert_ne!(run(Terrain::rough(7)), run(Terrain::rough(8)), "{engine}");
    }
}

#[test]
fn every_engine_walks_the_tripod_on_every_terrain() {
    for engine in Engine::built() {
        for terrain in [Terrain::Flat, Terrain::rough(1), Terrain::steps()] {
            let mut sim = sim_on(engine, terrain);
            let patch = sim.ground_patch_centre();
            let (forward, _, tilt) = tripod(&mut sim, 30.0, 1.0, 0);
            assert!(
                forward > 2.0,
                "{engine} {terrain:?}: {forward:.2} m in 30 s"
            );
            assert!(tilt < 25.0, "{engine} {terrain:?}: max tilt {tilt:.1}°");
            if terrain != Terrain::Flat {
                assert_ne!(
                    sim.ground_patch_centre(),
                    patch,
                    "{engine}: the patch followed"
                );
                assert!(
                    sim.body_state().position[2] > 0.08,
                    "{engine} {terrain:?}: still on the ground after re-centring"
                );
            }
        }
    }
}

/// What the rough ground asks of a gait (docs/RESULTS.md, learning on rough ground): on flat
/// ground the tripod walks with a quarter of its lift, on the default rough ground it does not.
#[test]
fn rough_ground_needs_most_of_the_lift_of_the_tripod() {
    for engine in Engine::built() {
        let walk = |terrain, lift| tripod(&mut sim_on(engine, terrain), 20.0, lift, 0).0;
        let flat = walk(Terrain::Flat, 0.25);
        let rough_full = walk(Terrain::rough(1), 1.0);
        let rough = walk(Terrain::rough(1), 0.25);
        assert!(
            flat > 1.0,
            "{engine}: flat, a quarter of the lift: {flat} m"
        );
        assert!(
            rough_full > 1.2,
            "{engine}: rough, full lift: {rough_full} m"
        );
        assert!(
            rough < 0.1,
            "{engine}: rough, a quarter of the lift: {rough} m"
        );
    }
}

/// The robot is built above the highest ground in its reach: on rough seed 3 a foot used to
/// start under the heightfield's surface and the robot never moved.
#[test]
fn the_tripod_walks_on_every_rough_seed_it_is_tried_on() {
    for engine in Engine::built() {
        for seed in 1..=6 {
            let (forward, _, _) = tripod(&mut sim_on(engine, Terrain::rough(seed)), 20.0, 1.0, 0);
            assert!(
                forward > 1.0,
                "{engine}: rough seed {seed}: {forward} m in 20 s"
            );
        }
    }
}

#[test]
fn a_limp_middle_leg_changes_the_tripods_progress() {
    for engine in Engine::built() {
        let (healthy, ..) = tripod(&mut sim_on(engine, Terrain::Flat), 30.0, 1.0, 0);
        let mut sim = sim_on(engine, Terrain::Flat);
        sim.set_servo_faults(0b111 << 3, &[f64::INFINITY; 18]);
        let (lame, turn, _) = tripod(&mut sim, 30.0, 1.0, 0);
        assert!(
            healthy - lame > 1.0 || turn.abs() > 30.0,
            "{engine}: limp L2: {lame} m, {turn}° vs healthy {healthy} m"
        );
    }
}

#[test]
fn a_torque_limit_unloads_the_leg_while_it_holds() {
    for engine in Engine::built() {
        let mut sim = sim_on(engine, Terrain::Flat);
        let stand = sim.robot().standing_pose();
        let mut limits = [f64::INFINITY; 18];
        (limits[1], limits[2]) = (0.01, 0.01);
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
                load_in_window =
                    load_in_window.min(sim.foot_contact(0).map_or(0.0, |c| c.force[2]));
            }
        }
        // With femur and tibia limited to 0.01 N·m, L1 cannot carry its share of the weight
        // (~0.1 N·m at the femur): the foot unloads while the limit holds and takes its share
        // again afterwards.
        let load_after = sim.foot_contact(0).map_or(0.0, |c| c.force[2]);
        assert!(
            load_in_window < 0.5 * load_after && load_after > 1.5,
            "{engine}: L1 foot load {load_in_window} N limited, {load_after} N after"
        );
        assert!(
            sim.joint_state(1).effort.abs() > 0.05,
            "{engine}: the femur carries its load again"
        );
    }
}

#[test]
fn a_turn_by_hand_turns_the_standing_robot_and_the_camera_sees_it() {
    for engine in Engine::built() {
        let mut sim = sim_on(engine, Terrain::Flat);
        let mut camera = T265Emulator::new(&sim);
        let stand = sim.robot().standing_pose();
        let before = sim.body_state();
        sim.displace(0.8, (0.1, -0.05));
        for _ in 0..100 {
            sim.step(&stand);
        }
        let after = sim.body_state();
        let turned = gait::reference::wrap_angle(after.heading - before.heading);
        assert!((turned - 0.8).abs() < 0.02, "{engine}: turned {turned} rad");
        let moved = (
            after.position[0] - before.position[0],
            after.position[1] - before.position[1],
        );
        assert!(
            (moved.0 - 0.1).abs() < 0.01 && (moved.1 + 0.05).abs() < 0.01,
            "{engine}: {moved:?}"
        );
        assert!(
            after.tilt < 0.05,
            "{engine}: still standing: tilt {}",
            after.tilt
        );
        let odo = hal::t265::to_body(&camera.sample(&sim), sim.robot().t265.mount);
        assert!(
            gait::reference::wrap_angle(odo.heading - 0.8).abs() < 0.02,
            "{engine}: {}",
            odo.heading
        );
    }
}

/// The two engines against each other.
#[cfg(feature = "mujoco")]
mod rapier_against_mujoco {
    use super::*;

    #[test]
    fn the_tripod_walks_as_far_on_both_and_drifts_the_same_way_with_l1_held() {
        let [(rapier, _, _), (mujoco, _, _)] =
            Engine::ALL.map(|e| tripod(&mut sim_on(e, Terrain::Flat), 30.0, 1.0, 0));
        assert!(
            (rapier - mujoco).abs() <= 0.1 * rapier,
            "30 s of tripod: rapier {rapier:.3} m, MuJoCo {mujoco:.3} m"
        );
        let [(_, rapier, _), (_, mujoco, _)] =
            Engine::ALL.map(|e| tripod(&mut sim_on(e, Terrain::Flat), 30.0, 1.0, 1));
        assert!(
            rapier * mujoco > 0.0 && rapier.abs() > 2.0,
            "with L1 held: rapier turned {rapier:+.1}°, MuJoCo {mujoco:+.1}°"
        );
    }

    /// Standing, both engines carry the same weight on each foot at the same height, and
    /// their frictionless statics agree. Their efforts do not, by the friction rapier locks
    /// in: its feet hold an inward tangential force from the settle (~0.21 N of 2.45 N per
    /// foot, its static friction), which MuJoCo's soft contacts let creep away to nothing; that
    /// force's moment is the whole difference (docs/RESULTS.md, "Standing efforts").
    #[test]
    fn standing_loads_and_statics_agree_between_the_engines() {
        let [rapier, mujoco] = Engine::ALL.map(standing);
        for leg in 0..6 {
            let load = |s: &Sim| s.foot_contact(leg).map_or(0.0, |c| c.force[2]);
            let (a, b) = (load(&rapier), load(&mujoco));
            assert!(
                (a - b).abs() <= 0.1 * a,
                "foot {leg}: rapier {a:.3} N, MuJoCo {b:.3} N"
            );
        }
        for n in 0..18 {
            let (a, b) = (statics(&rapier, n, true), statics(&mujoco, n, true));
            assert!(
                (a - b).abs() <= (0.1 * a.abs()).max(0.02),
                "joint {n}: frictionless statics rapier {a:.4}, MuJoCo {b:.4} N·m"
            );
            let (effort, friction) = (mujoco.joint_state(n).effort, rapier.joint_state(n).effort);
            assert!(
                (effort - b).abs() <= (0.1 * b.abs()).max(0.02),
                "joint {n}: MuJoCo's effort {effort:.4} is its frictionless statics {b:.4} N·m"
            );
            let locked = static_torque(&rapier, n) - a;
            assert!(
                (friction - effort - locked).abs() <= 0.02,
                "joint {n}: rapier {friction:.4} − MuJoCo {effort:.4} N·m is the locked friction's moment {locked:.4}"
            );
        }
        let (za, zb) = (
            rapier.body_state().position[2],
            mujoco.body_state().position[2],
        );
        assert!(
            (za - zb).abs() < 0.005,
            "standing height {za:.4} vs {zb:.4} m"
        );
    }
}
