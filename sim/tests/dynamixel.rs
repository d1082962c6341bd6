//! The Dynamixel backend against the emulated AX bus behind a pseudo-terminal: start-up
//! settings, error bits, a silent servo, a corrupted answer, the alarm shutdown and its
//! recovery, and the per-tick schedule under the bus model.

use hal::dynamixel::schedule::BusModel;
use hal::dynamixel::{DynamixelBus, DynamixelSettings};
use hal::robot::RobotFile;
use hal::servo::{JointReading, ServoBus, ServoCommand, ServoErrors, TickReport};
use serialport::TTYPort;
use sim::ax_bus::{AxBus, Served};

fn robot() -> RobotFile {
    RobotFile::open("phantomx-ax18").unwrap().0
}

fn settings(usb_latency_us: f64) -> DynamixelSettings {
    let mut s = robot().dynamixel_settings().unwrap();
    s.model.usb_latency_us = usb_latency_us;
    // Wall time on a pseudo-terminal is the host's scheduling, not the bus: a loaded test
    // machine answers late, which a robot's 3 ms would count as silence.
    s.reply_timeout_us = 50_000;
    s.wall_budget = None;
    s
}

/// An emulated bus with the robot's servos, and a backend on the other end.
fn bus(usb_latency_us: f64) -> (Served, DynamixelBus<TTYPort>) {
    let s = settings(usb_latency_us);
    let (master, slave) = TTYPort::pair().unwrap();
    let model = BusModel {
        return_delay_us: 0.0,
        ..s.model
    };
    let served = Served::start(master, AxBus::new(&s.ids, model));
    let backend = DynamixelBus::start(slave, s).unwrap();
    (served, backend)
}

fn tick(bus: &mut DynamixelBus<TTYPort>, readings: &mut [JointReading]) -> TickReport {
    let stand = robot().standing_pose();
    let limits = [f64::INFINITY; 18];
    let command = ServoCommand {
        targets: &stand,
        torque_off: 0,
        torque_limit: &limits,
    };
    bus.exchange(&command, readings).unwrap()
}

#[test]
fn start_up_writes_eeprom_only_where_it_differs_and_turns_the_torque_on() {
    let (served, mut backend) = bus(100.0);
    let warnings = backend.warnings();
    assert_eq!(
        warnings.len(),
        36,
        "level and return delay of 18 servos: {warnings:?}"
    );
    assert!(
        warnings[0].contains("status return level 2 → 1"),
        "{}",
        warnings[0]
    );
    // 18 × (2 reads, 2 EEPROM writes, torque on): the last writes have no answer to wait for.
    served.wait_until(|b| b.stats.instructions == 90);
    served.with(|b| {
        for s in &b.servos {
            assert_eq!((s.eeprom_writes, s.torque_on()), (2, true));
            assert_eq!(s.table[5], 0, "return delay 0");
        }
    });
    // A second start on servos already set writes nothing to EEPROM.
    let s = settings(100.0);
    drop(backend);
    let (master, slave) = TTYPort::pair().unwrap();
    let bus_state = served.with(|b| std::mem::replace(b, AxBus::new(&[], s.model)));
    let again = Served::start(master, bus_state);
    let mut backend = DynamixelBus::start(slave, s).unwrap();
    assert!(backend.warnings().is_empty());
    again.wait_until(|b| b.stats.instructions == 90 + 54);
    again.with(|b| assert!(b.servos.iter().all(|s| s.eeprom_writes == 2)));
}

#[test]
fn error_bits_a_silent_servo_a_corrupted_answer_and_an_alarm_shutdown() {
    let (served, mut backend) = bus(100.0);
    let mut readings = [JointReading {
        age_ticks: u32::MAX,
        ..Default::default()
    }; 18];
    let r = tick(&mut backend, &mut readings);
    assert_eq!(
        (r.read, r.timeouts, r.corrupted),
        (18, 0, 0),
        "every servo every tick"
    );
    assert!(readings.iter().all(|r| r.age_ticks == 0));
    // The goal positions arrived as counts of the standing pose.
    served.with(|b| {
        assert_eq!(
            b.servo(4).goal(),
            512 + (0.2 / hal::dynamixel::ax::RAD_PER_COUNT).round() as u16
        )
    });

    // Joint 1 (L1 femur) is servo 4: it overheats.
    served.with(|b| b.servo(4).raise(ServoErrors::OVERHEATING));
    let r = tick(&mut backend, &mut readings);
    assert_eq!(r.new_errors & 0b10, 0b10);
    assert_eq!(r.new_shutdowns, 0b10, "an alarm shutdown, reported once");
    assert!(readings[1].errors.has(ServoErrors::OVERHEATING) && readings[1].shut_down);
    assert!(
        backend
            .warning(1)
            .unwrap()
            .contains("servo id 4 (L1 femur): alarm shutdown")
    );
    // Shut down: torque limit 0 until the host rewrites it.
    served.with(|b| assert_eq!(b.servo(4).torque_limit(), 0));
    // Recovery: the condition clears, the HAL (or `gaitctl hw`) re-enables it.
    served.with(|b| b.servo(4).clear());
    backend.enable(0b10).unwrap();
    let r = tick(&mut backend, &mut readings);
    served.wait_for_tick(3);
    assert_eq!((r.new_shutdowns, readings[1].shut_down), (0, false));
    served.with(|b| assert!(b.servo(4).torque_on() && b.servo(4).torque_limit() == 1023));

    // Servo 16 (L2 femur, joint 4) stops answering: reported by id, its reading ages, the
    // others are read, and the tick is not held up beyond the reply timeout.
    served.with(|b| b.servo(16).silent = true);
    let t0 = std::time::Instant::now();
    let r = tick(&mut backend, &mut readings);
    let took = t0.elapsed();
    assert_eq!((r.read, r.timeouts), (17, 1));
    assert_eq!(readings[4].age_ticks, 1);
    assert!(
        backend
            .warning(4)
            .unwrap()
            .contains("servo id 16 (L2 femur): 1 reads unanswered")
    );
    assert!(took < std::time::Duration::from_millis(200), "{took:?}");
    served.with(|b| b.servo(16).silent = false);

    // A corrupted answer from servo 6 (joint 2) is rejected and counted, never used.
    let before = readings[2];
    served.with(|b| {
        b.servo(6).set_present(900, 5, 5);
        b.servo(6).corrupt_next = true;
    });
    let r = tick(&mut backend, &mut readings);
    assert_eq!((r.read, r.corrupted), (17, 1));
    assert_eq!(
        readings[2].state, before.state,
        "the corrupted values were not taken"
    );
    assert_eq!(backend.counters().corrupted, 1);
    let r = tick(&mut backend, &mut readings);
    assert_eq!(r.read, 18);
    assert!(
        readings[2].state.position > 1.9,
        "the next good answer is taken"
    );

    // A goal beyond a servo's angle limits: ANGLE_LIMIT reaches the reading.
    served.with(|b| b.servo(2).table[8..10].copy_from_slice(&300u16.to_le_bytes()));
    tick(&mut backend, &mut readings);
    tick(&mut backend, &mut readings);
    assert!(
        readings[0].errors.has(ServoErrors::ANGLE_LIMIT),
        "{:?}",
        readings[0].errors
    );
}

/// The schedule of each tick under the bus model, at 1 Mbps: everything fits the tick.
#[test]
fn the_schedule_fits_the_tick_at_1_mbps_with_1_ms_and_with_0_1_ms_usb_latency() {
    // FTDI's default latency timer: one read a tick, and the tick's bus time beyond it.
    let ftdi = BusModel {
        baud: 1_000_000,
        usb_latency_us: 16_000.0,
        return_delay_us: 0.0,
    };
    let s = hal::dynamixel::schedule::Schedule::plan(&ftdi, 18, 7_000.0, 18);
    println!(
        "usb latency 16000 µs: sync write {:.0} µs, read {:.0} µs, {} reads/tick, plan {:.0} µs",
        s.sync_write.1, s.read.1, s.reads_per_tick, s.busy_us
    );
    assert!(s.reads_per_tick == 1 && s.busy_us > 10_000.0);
    for (latency_us, reads) in [(1000.0, 4), (100.0, 18)] {
        let (served, mut backend) = bus(latency_us);
        let s = *backend.schedule();
        assert_eq!(s.reads_per_tick, reads, "{latency_us} µs");
        let mut readings = [JointReading {
            age_ticks: u32::MAX,
            ..Default::default()
        }; 18];
        let mut worst_age = [0u32; 18];
        for k in 0..60 {
            tick(&mut backend, &mut readings);
            if k >= 18 {
                for (w, r) in worst_age.iter_mut().zip(&readings) {
                    *w = (*w).max(r.age_ticks);
                }
            }
        }
        // The emulator closes a tick at the next SYNC_WRITE.
        served.wait_for_tick(60);
        let stats = served.with(|b| b.stats);
        println!(
            "usb latency {latency_us} µs: sync write {} B {:.0} µs, read {} B {:.0} µs, {} reads/tick, plan {:.0} µs, emulator's worst tick {:.0} µs, oldest reading {} ticks",
            s.sync_write.0,
            s.sync_write.1,
            s.read.0,
            s.read.1,
            s.reads_per_tick,
            s.busy_us,
            stats.max_tick_us,
            worst_age.iter().max().unwrap()
        );
        assert_eq!(stats.overruns, 0);
        assert!(stats.max_tick_us <= 10_000.0 && s.busy_us <= s.budget_us);
        assert!(
            (stats.max_tick_us - s.busy_us).abs() < 1.0,
            "the plan is what the bus sees"
        );
        assert_eq!(
            *worst_age.iter().max().unwrap() as usize,
            s.read_every_ticks() - 1
        );
    }
}

/// On a robot a tick's reads stop at the bus budget in wall time: a silent servo costs its
/// reply timeout once, and the round-robin goes on from there next tick.
#[test]
fn a_silent_servo_never_holds_a_tick_beyond_its_wall_budget() {
    let mut s = settings(100.0);
    s.reply_timeout_us = 20_000;
    s.wall_budget = Some(std::time::Duration::from_millis(7));
    let (master, slave) = TTYPort::pair().unwrap();
    let served = Served::start(
        master,
        AxBus::new(
            &s.ids,
            BusModel {
                return_delay_us: 0.0,
                ..s.model
            },
        ),
    );
    let mut backend = DynamixelBus::start(slave, s).unwrap();
    served.with(|b| b.servo(2).silent = true); // joint 0, read first
    let mut readings = [JointReading {
        age_ticks: u32::MAX,
        ..Default::default()
    }; 18];
    let t0 = std::time::Instant::now();
    let r = tick(&mut backend, &mut readings);
    let took = t0.elapsed();
    assert_eq!(
        (r.timeouts, r.read),
        (1, 0),
        "the timeout used the tick's budget"
    );
    assert!(took < std::time::Duration::from_millis(100), "{took:?}");
    served.with(|b| b.servo(2).silent = false);
    let r = tick(&mut backend, &mut readings);
    assert!(r.read >= 1, "the next tick reads on, from joint 1");
    assert_eq!(readings[1].age_ticks, 0, "joint 1 was next in turn");
}
