//! The harness in lockstep through the Dynamixel backend: the AX bus emulator behind a
//! pseudo-terminal, its servos' state driven by the rapier simulator. With every servo read
//! every tick the command stream is bit-identical to the simulator backend's (both quantized
//! as an AX quantizes); read round-robin under a 1 ms USB latency, the bootstrap still learns,
//! and each joint's feedback age is what the schedule says.

use experiment::harness::{Harness, SimServos};
use gait::reference::Strategy;
use gait::{Ablation, Controller, Start};
use hal::dynamixel::DynamixelBus;
use hal::dynamixel::ax::{AxModel, JointMap};
use hal::dynamixel::schedule::BusModel;
use hal::robot::RobotFile;
use hal::servo::{JointReading, JointState, ServoCommand};
use serialport::TTYPort;
use services::process::aic::AicTask;
use sim::Sim;
use sim::ax_bus::{AxBus, Served};
use std::path::Path;

/// The PhantomX with AX-18A servos, its simulator reporting AX counts.
fn robot() -> RobotFile {
    let (_, text) = RobotFile::open("phantomx-ax18").unwrap();
    let text = text.replace("load_to_nm = 1.8", "load_to_nm = 1.8\nquantize = true");
    RobotFile::parse(Path::new("phantomx-ax18 (quantized)"), &text).unwrap()
}

fn preset() -> gait::Preset {
    let mut p = services::presets::load(services::presets::WALKING).unwrap();
    p.bootstrap.increments = 1;
    p.bootstrap.babble_periods = 12;
    p.bootstrap.track_periods = 2;
    p
}

/// The Dynamixel backend on the emulated bus, the emulator's servos moved by the simulator.
struct EmulatedServos {
    bus: DynamixelBus<TTYPort>,
    served: Served,
    ax: AxModel,
    maps: Vec<JointMap>,
    ids: Vec<u8>,
    readings: Vec<JointReading>,
    ticks: u64,
    /// Every tick's age of every joint's reading.
    ages: Vec<Vec<u32>>,
}

impl EmulatedServos {
    fn new(robot: &RobotFile, usb_latency_us: f64) -> Self {
        let mut s = robot.dynamixel_settings().unwrap();
        s.model.usb_latency_us = usb_latency_us;
        s.reply_timeout_us = 200_000; // the host's scheduling, not the bus (sim/tests/dynamixel.rs)
        s.wall_budget = None;
        let (master, slave) = TTYPort::pair().unwrap();
        let model = BusModel {
            return_delay_us: 0.0,
            ..s.model
        };
        let served = Served::start(master, AxBus::new(&s.ids, model));
        let (ax, maps, ids) = (s.ax, s.maps.clone(), s.ids.clone());
        let bus = DynamixelBus::start(slave, s).unwrap();
        EmulatedServos {
            bus,
            served,
            ax,
            maps,
            ids,
            readings: vec![JointReading::default(); 18],
            ticks: 0,
            ages: vec![Vec::new(); 18],
        }
    }
}

impl SimServos for EmulatedServos {
    fn step(&mut self, sim: &mut Sim, targets: &[f64], joints: &mut [JointState]) {
        let limits = [f64::INFINITY; 18];
        let command = ServoCommand {
            targets,
            torque_off: 0,
            torque_limit: &limits,
        };
        self.bus.write_targets(&command).unwrap();
        self.ticks += 1;
        self.served.wait_for_tick(self.ticks);
        // The servos move to their goal counts; they then report the robot's state in counts.
        let goals: Vec<f64> = self.served.with(|b| {
            self.ids
                .iter()
                .zip(&self.maps)
                .map(|(&id, &m)| self.ax.joint_angle(b.servo(id).goal(), m))
                .collect()
        });
        sim.step(&goals);
        self.served.with(|b| {
            for (n, (&id, &m)) in self.ids.iter().zip(&self.maps).enumerate() {
                let (p, v, l) = self.ax.counts(&sim.true_joint_state(n), m);
                b.servo(id).set_present(p, v, l);
            }
        });
        self.bus.read_due(&mut self.readings).unwrap();
        for (n, (j, r)) in joints.iter_mut().zip(&self.readings).enumerate() {
            *j = r.state;
            self.ages[n].push(r.age_ticks);
        }
    }
}

fn harness(robot: &RobotFile) -> Harness {
    let ctl = Controller::new(&preset(), Ablation::default(), 3, Start::Bootstrap);
    let aic = AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0));
    Harness::new(robot, Sim::new(robot, sim::Terrain::Flat), aic, 0, 3)
}

/// Runs `ticks` ticks: every command's bits, and the heading R² of the fit.
fn run(mut h: Harness, ticks: usize) -> (Vec<u64>, Option<f64>) {
    let mut bits = Vec::new();
    let mut r2 = None;
    for _ in 0..ticks {
        let out = h.tick().unwrap();
        if let Some(f) = out.fit {
            r2 = Some(f.heading_r2);
        }
        bits.extend(h.last_command().v[..18].iter().map(|v| v.to_bits()));
    }
    (bits, r2)
}

#[test]
fn through_the_dynamixel_backend_the_commands_are_bit_identical_and_round_robin_still_learns() {
    let robot = robot();
    // Babbling, the fit, and a period of tracking with the model.
    let p = preset();
    let ticks = (p.bootstrap.babble_periods as usize + 2) * p.period_ticks() as usize;
    let (direct, direct_r2) = run(harness(&robot), ticks);
    let every = EmulatedServos::new(&robot, 100.0);
    assert_eq!(every.bus.schedule().reads_per_tick, 18);
    let (bus, bus_r2) = run(harness(&robot).with_servos(Box::new(every)), ticks);
    assert!(direct_r2.is_some(), "a model was fitted within the run");
    let first = direct.iter().zip(&bus).position(|(a, b)| a != b);
    assert_eq!(
        first.map(|i| (i / 18, i % 18)),
        None,
        "first differing (tick, joint)"
    );
    assert_eq!(direct_r2.map(f64::to_bits), bus_r2.map(f64::to_bits));

    // Round-robin at 1 ms USB latency: 4 servos a tick. The servos' ages, and the bootstrap's R².
    let rr = EmulatedServos::new(&robot, 1000.0);
    let every_ticks = rr.bus.schedule().read_every_ticks();
    assert_eq!((rr.bus.schedule().reads_per_tick, every_ticks), (4, 5));
    let shared = std::rc::Rc::new(std::cell::RefCell::new(rr));
    struct Shared(std::rc::Rc<std::cell::RefCell<EmulatedServos>>);
    impl SimServos for Shared {
        fn step(&mut self, sim: &mut Sim, targets: &[f64], joints: &mut [JointState]) {
            self.0.borrow_mut().step(sim, targets, joints)
        }
    }
    let (_, rr_r2) = run(
        harness(&robot).with_servos(Box::new(Shared(shared.clone()))),
        ticks,
    );
    let rr = shared.borrow();
    let mut line = String::new();
    for (n, ages) in rr.ages.iter().enumerate() {
        let mut a = ages[every_ticks..].to_vec();
        a.sort_unstable();
        let (p50, p99) = (a[a.len() / 2], a[a.len() * 99 / 100]);
        assert!((p99 as usize) < every_ticks, "joint {n}: p99 age {p99}");
        line += &format!(" {}:{p50}/{p99}", robot.joint_names()[n].replace(' ', "."));
    }
    println!(
        "heading R² (cross-validated): simulator backend {:.3}, Dynamixel every tick {:.3}, Dynamixel round-robin 4/tick {:.3}",
        direct_r2.unwrap(),
        bus_r2.unwrap(),
        rr_r2.unwrap_or(f64::NAN)
    );
    println!("feedback age p50/p99, ticks, round-robin:{line}");
    assert!(
        rr_r2.is_some_and(f64::is_finite),
        "the round-robin bootstrap fits a model"
    );
}

/// The figure for docs/RESULTS.md (a model, like the bus's timing): the walking preset's whole
/// bootstrap, through the simulator backend and through the Dynamixel backend read
/// round-robin at 1 ms USB latency; each increment's heading R². Slow (minutes):
/// `cargo test --release -p services --test dynamixel_lockstep -- --ignored --nocapture`.
#[test]
#[ignore]
fn round_robin_bootstrap_figures() {
    let robot = robot();
    let p = services::presets::load(services::presets::WALKING).unwrap();
    let b = &p.bootstrap;
    let ticks =
        (b.increments * (b.babble_periods + b.track_periods)) as usize * p.period_ticks() as usize;
    let make = || {
        let ctl = Controller::new(&p, Ablation::default(), 3, Start::Bootstrap);
        Harness::new(
            &robot,
            Sim::new(&robot, sim::Terrain::Flat),
            AicTask::new(ctl, Strategy::Turngo, (20.0, 0.0)),
            0,
            3,
        )
    };
    let r2s = |mut h: Harness| {
        let mut r2 = Vec::new();
        for _ in 0..ticks {
            if let Some(f) = h.tick().unwrap().fit {
                r2.push(f.heading_r2);
            }
        }
        (r2, h.sim.body_state().position[0])
    };
    let t0 = std::time::Instant::now();
    let (direct, dx) = r2s(make());
    let (rr, rx) = r2s(make().with_servos(Box::new(EmulatedServos::new(&robot, 1000.0))));
    assert_eq!((direct.len(), rr.len()), (3, 3), "every increment fitted");
    assert_eq!(
        direct[0].to_bits(),
        rr[0].to_bits(),
        "babbling around the zero gait reads no feedback"
    );
    println!(
        "{ticks} ticks ({:.0} s): heading R² per increment, simulator backend {direct:.3?} (walked {dx:.2} m), Dynamixel round-robin 4/tick {rr:.3?} (walked {rx:.2} m)",
        t0.elapsed().as_secs_f64()
    );
}
