//! `--sensing robot` really senses as the robot does: AX-18A counts, readings aged by the
//! round-robin bus, the T265's stream late and noisy. Each read back from the simulator.

use hal::robot::{DEFAULT, RobotFile};
use sim::sensing::{Sensing, t265};
use sim::t265::T265Emulator;
use sim::{JointState, Sim, Terrain};

/// A sim walking a sine on every joint, sensing as a robot, with an ideal camera beside the
/// robot's on the same body.
fn moving_sim() -> (Sim, RobotFile) {
    let (robot, _) = RobotFile::open(DEFAULT).unwrap();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    sim.set_sensing(Sensing::Robot, 7);
    (sim, robot)
}

fn command(k: u64) -> Vec<f64> {
    (0..18)
        .map(|j| 0.6 * ((k as f64) * 0.05 + j as f64).sin())
        .collect()
}

#[test]
fn feedback_is_quantized_and_aged_by_the_round_robin_bus() {
    let (mut sim, _) = moving_sim();
    let quantized = sim.robot().clone();
    assert!(quantized.servo.quantize, "robot sensing reads AX counts");
    let reads = Sensing::Robot.reads_per_tick(18);
    assert_eq!(reads, 4, "1 Mbps, 1 ms USB latency, 7 ms: 4 reads a tick");
    // Every servo's reading per tick, as the AX would report it now.
    let mut truth: Vec<Vec<JointState>> = Vec::new();
    let mut ages = vec![0u64; 5];
    let mut out = vec![JointState::default(); 18];
    for k in 0..400 {
        sim.step_command(&command(k));
        truth.push(
            (0..18)
                .map(|j| quantized.servo_reading(j, &sim.true_joint_state(j)))
                .collect(),
        );
        sim.joint_states(&mut out);
        let tick = truth.len() - 1;
        for (j, reading) in out.iter().enumerate() {
            let age = sim.reading_age(j) as usize;
            assert!(
                age <= 4,
                "joint {j} is {age} ticks old: the bus reads each every ≤ 5"
            );
            if tick >= age {
                assert_eq!(*reading, truth[tick - age][j], "joint {j} at tick {tick}");
            }
            ages[age] += 1;
            // The AX's steps: quantizing a reading again changes nothing.
            assert_eq!(quantized.servo_reading(j, reading), *reading);
        }
    }
    // Ages 0 … 4 in near-equal shares (4 of 18 a tick): median 2, as the emulated bus measured.
    let total: u64 = ages.iter().sum();
    let below_two: u64 = ages[..2].iter().sum();
    assert!(
        below_two * 2 < total && (below_two + ages[2]) * 2 >= total,
        "{ages:?}"
    );
    assert!(ages.iter().all(|&a| a > 0), "{ages:?}");
}

#[test]
fn ideal_sensing_reads_every_servo_now() {
    let (robot, _) = RobotFile::open(DEFAULT).unwrap();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    let mut out = vec![JointState::default(); 18];
    for k in 0..20 {
        sim.step_command(&command(k));
        sim.joint_states(&mut out);
        for (j, r) in out.iter().enumerate() {
            assert_eq!(*r, sim.true_joint_state(j));
            assert_eq!(sim.reading_age(j), 0);
        }
    }
}

#[test]
fn the_camera_is_late_noisy_and_drifts() {
    let (robot, _) = RobotFile::open(DEFAULT).unwrap();
    let mut sim = Sim::new(&robot, Terrain::Flat);
    let mut ideal = T265Emulator::new(&sim);
    sim.set_sensing(Sensing::Robot, 7);
    let mut real = T265Emulator::new(&sim);
    let (mut truth, mut noise) = (Vec::new(), Vec::new());
    for k in 0..600 {
        sim.step_command(&command(k));
        let (t, r) = (ideal.sample(&sim), real.sample(&sim));
        truth.push(t);
        if truth.len() > t265::LATENCY_TICKS {
            let late = truth[truth.len() - 1 - t265::LATENCY_TICKS];
            assert_eq!(r.translation, late.translation, "the pose is 2 ticks late");
            noise.push(r.velocity[0] - late.velocity[0]);
        }
    }
    let n = noise.len() as f64;
    let mean = noise.iter().sum::<f64>() / n;
    let std = (noise.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    // White noise of 5 mm/s plus a drift far below it over 6 s.
    assert!(
        (std / t265::VELOCITY_NOISE - 1.0).abs() < 0.15,
        "velocity noise std {std}"
    );
    assert!(mean.abs() < 0.002, "offset {mean}");
    // Same seed, same stream: the camera's noise replays.
    let mut sim2 = Sim::new(&robot, Terrain::Flat);
    sim2.set_sensing(Sensing::Robot, 7);
    let mut again = T265Emulator::new(&sim2);
    let mut sim3 = Sim::new(&robot, Terrain::Flat);
    sim3.set_sensing(Sensing::Robot, 7);
    let mut third = T265Emulator::new(&sim3);
    for k in 0..50 {
        sim2.step_command(&command(k));
        sim3.step_command(&command(k));
        assert_eq!(again.sample(&sim2), third.sample(&sim3));
    }
}
