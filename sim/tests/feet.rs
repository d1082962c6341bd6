//! The feet's figures (sim::feet) against what the tripod commands.

use hal::robot::RobotFile;
use sim::feet::{FeetSummary, FootTracker, LegPeriod};
use sim::{Engine, Sim, Terrain};

fn robot() -> RobotFile {
    RobotFile::open(hal::robot::DEFAULT).unwrap().0
}

/// The tripod with femur lift `lift` for `periods` periods after two to settle: the summary.
fn tripod_feet(engine: Engine, terrain: Terrain, lift: f64, periods: u32) -> FeetSummary {
    let mut sim = Sim::with_engine(&robot(), terrain, engine).unwrap();
    let per = (sim::tripod::PERIOD / sim::DT).round() as u32;
    let mut feet = FootTracker::new(&sim);
    let mut period = vec![LegPeriod::default(); 6];
    let mut summary = FeetSummary::default();
    let mut v = [0.0; 18];
    for k in 1..=(periods + 2) * per {
        sim::tripod::command_scaled(sim.time(), 1.0, lift, &mut v);
        sim.step_command(&v);
        feet.observe(&sim);
        if k % per == 0 {
            feet.end_period(&mut period);
            if k > 2 * per {
                summary.add(&period);
            }
        }
    }
    summary
}

/// The lift of a foot (m) when the femur turns from its standing angle by `lift` × its command
/// scale, the tibia held: the leg's plane, femur out from the joint, tibia down from the knee
/// (robots/phantomx.toml's conventions: positive femur lifts the knee, positive tibia swings the
/// foot out, so the tibia's direction turns with both).
fn commanded_lift(r: &RobotFile, lift: f64) -> f64 {
    let (lf, lt) = (r.links.femur_length, r.links.tibia_length);
    let (a0, b) = (r.joints.femur.stand, r.joints.tibia.stand);
    let foot_z = |a: f64| lf * a.sin() - lt * (a + b).cos();
    foot_z(a0 + lift * r.joints.femur.scale) - foot_z(a0)
}

/// How far the body sinks when one tripod carries the whole weight through its femur servos
/// (stiffness kp, the foot's horizontal reach r from the femur joint): r²·(W/3)/kp.
fn tripod_sag(r: &RobotFile) -> f64 {
    let l = &r.links;
    let mass = r.body.mass + 6.0 * (l.coxa_mass + l.femur_mass + l.tibia_mass);
    let a0 = r.joints.femur.stand;
    let reach = l.femur_length * a0.cos() + l.tibia_length * (a0 + r.joints.tibia.stand).sin();
    reach * reach * (9.81 * mass / 3.0) / r.servo.kp
}

#[test]
fn the_tripods_foot_clearance_on_flat_ground_is_its_commanded_lift() {
    let r = robot();
    let sag = tripod_sag(&r);
    for engine in Engine::built() {
        let mut last = None::<FeetSummary>;
        for lift in [0.5, 1.0] {
            let s = tripod_feet(engine, Terrain::Flat, lift, 8);
            let commanded = commanded_lift(&r, lift);
            // Never above the command; below it by the stance's sag and the swinging leg's own
            // lag, each at most that sag.
            assert!(
                (commanded - 2.0 * sag..=commanded).contains(&s.mean_clearance_m),
                "{engine}, lift {lift}: clearance {:.4} m against {commanded:.4} m commanded (sag {sag:.4} m)",
                s.mean_clearance_m
            );
            assert!(
                (0.3..0.6).contains(&s.mean_swing_share),
                "{engine}, lift {lift}: swings {:.2} of a period",
                s.mean_swing_share
            );
            if let Some(low) = &last {
                for leg in 0..6 {
                    assert!(
                        s.clearance_m[leg] > low.clearance_m[leg] + 0.005,
                        "{engine}: leg {leg} lifts higher at twice the lift"
                    );
                }
            }
            last = Some(s);
        }
    }
}

#[test]
fn a_stride_is_how_far_the_body_goes_in_a_period() {
    for engine in Engine::built() {
        let mut sim = Sim::with_engine(&robot(), Terrain::Flat, engine).unwrap();
        let per = (sim::tripod::PERIOD / sim::DT).round() as u32;
        let mut feet = FootTracker::new(&sim);
        let mut period = vec![LegPeriod::default(); 6];
        let mut summary = FeetSummary::default();
        let mut v = [0.0; 18];
        let mut start = 0.0;
        for k in 1..=10 * per {
            sim::tripod::command(sim.time(), &mut v);
            sim.step_command(&v);
            feet.observe(&sim);
            if k % per == 0 {
                feet.end_period(&mut period);
                if k == 2 * per {
                    start = sim.body_state().position[0];
                }
                if k > 2 * per {
                    summary.add(&period);
                }
            }
        }
        let per_period = (sim.body_state().position[0] - start) / 8.0;
        assert!(
            (summary.mean_stride_m - per_period).abs() < 0.1 * per_period,
            "{engine}: stride {:.3} m, the body {per_period:.3} m a period",
            summary.mean_stride_m
        );
    }
}

/// On rough ground the clearance is measured from the ground under the foot: the tripod's
/// lift stays near its flat figure (the terrain's ±1.5 cm does not read as lift).
#[test]
fn clearance_is_measured_from_the_ground_under_the_foot() {
    for engine in Engine::built() {
        let flat = tripod_feet(engine, Terrain::Flat, 1.0, 8).mean_clearance_m;
        let rough = tripod_feet(engine, Terrain::rough(3), 1.0, 8).mean_clearance_m;
        assert!(
            (rough - flat).abs() < 0.006,
            "{engine}: {rough:.4} m on rough ground, {flat:.4} m on flat"
        );
    }
}
