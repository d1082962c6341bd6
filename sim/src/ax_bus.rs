//! A Dynamixel protocol 1.0 bus of AX servos, emulated behind a pseudo-terminal, for the
//! Dynamixel backend's tests: each servo's control table, its return delay and status return
//! level, checksums, error bits and the alarm shutdown, a servo that stops answering, a
//! corrupted answer. Its servos' present values are set from the simulator (or by a test).
//!
//! Timing is a model ([`BusModel`]): nothing sleeps (a pseudo-terminal has no baud rate); each
//! transaction's modelled time is added to its tick's (a tick begins at a SYNC_WRITE), and a
//! tick whose bus time exceeds the tick is counted as an overrun.

use hal::dynamixel::ax::address;
use hal::dynamixel::protocol::{self, BROADCAST, instruction, parse_instruction};
use hal::dynamixel::schedule::BusModel;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One emulated servo.
#[derive(Clone, Debug)]
pub struct AxServo {
    /// Its control table.
    pub table: [u8; address::TABLE_LEN],
    /// The error condition now (voltage, overheating, overload …).
    pub condition: u8,
    /// It does not answer at all.
    pub silent: bool,
    /// Its next answer has a bad checksum.
    pub corrupt_next: bool,
    /// EEPROM writes it took (the backend writes only what differs).
    pub eeprom_writes: u32,
}

impl AxServo {
    /// As shipped: id, model number 18 (AX-18A), 1 Mbps, return delay 250 (500 µs), status
    /// return level 2, alarm shutdown on overheating and overload, 12 V, 35 °C, centred.
    pub fn factory(id: u8) -> Self {
        let mut t = [0u8; address::TABLE_LEN];
        t[0] = 18;
        t[address::FIRMWARE as usize] = 24;
        t[3] = id;
        t[4] = 1;
        t[address::RETURN_DELAY as usize] = 250;
        t[8..10].copy_from_slice(&1023u16.to_le_bytes());
        t[11] = 70;
        t[12] = 60;
        t[13] = 140;
        t[address::MAX_TORQUE as usize..16].copy_from_slice(&1023u16.to_le_bytes());
        t[address::STATUS_RETURN_LEVEL as usize] = 2;
        t[address::ALARM_SHUTDOWN as usize] = 0x24;
        t[address::TORQUE_LIMIT as usize..36].copy_from_slice(&1023u16.to_le_bytes());
        t[address::PRESENT_POSITION as usize..38].copy_from_slice(&512u16.to_le_bytes());
        t[address::GOAL_POSITION as usize..32].copy_from_slice(&512u16.to_le_bytes());
        t[address::PRESENT_VOLTAGE as usize] = 120;
        t[address::PRESENT_TEMPERATURE as usize] = 35;
        AxServo {
            table: t,
            condition: 0,
            silent: false,
            corrupt_next: false,
            eeprom_writes: 0,
        }
    }

    fn word(&self, addr: u8) -> u16 {
        u16::from_le_bytes([self.table[addr as usize], self.table[addr as usize + 1]])
    }

    fn set_word(&mut self, addr: u8, v: u16) {
        self.table[addr as usize..addr as usize + 2].copy_from_slice(&v.to_le_bytes());
    }

    /// Its goal position count.
    pub fn goal(&self) -> u16 {
        self.word(address::GOAL_POSITION)
    }

    /// Whether its torque is on.
    pub fn torque_on(&self) -> bool {
        self.table[address::TORQUE_ENABLE as usize] == 1
    }

    /// Its torque limit count.
    pub fn torque_limit(&self) -> u16 {
        self.word(address::TORQUE_LIMIT)
    }

    /// Sets what it measures: position, speed and load counts.
    pub fn set_present(&mut self, position: u16, speed: u16, load: u16) {
        self.set_word(address::PRESENT_POSITION, position);
        self.set_word(address::PRESENT_SPEED, speed);
        self.set_word(address::PRESENT_LOAD, load);
    }

    /// An error condition begins (its bits in every status from now); one in the alarm
    /// shutdown mask turns the torque off and the torque limit to 0, as the AX does.
    pub fn raise(&mut self, bits: u8) {
        self.condition |= bits;
        if bits & self.table[address::ALARM_SHUTDOWN as usize] != 0 {
            self.table[address::TORQUE_ENABLE as usize] = 0;
            self.set_word(address::TORQUE_LIMIT, 0);
        }
    }

    /// The condition ends (the torque stays off until the host re-enables it).
    pub fn clear(&mut self) {
        self.condition = 0;
    }

    fn write(&mut self, addr: u8, data: &[u8]) -> u8 {
        let (a, n) = (addr as usize, data.len());
        if a + n > address::TABLE_LEN {
            return hal::servo::ServoErrors::RANGE;
        }
        if a < address::TORQUE_ENABLE as usize {
            self.eeprom_writes += 1;
        }
        self.table[a..a + n].copy_from_slice(data);
        let (cw, ccw) = (self.word(6), self.word(8));
        let goal = (a..a + n).contains(&(address::GOAL_POSITION as usize));
        if goal && !(cw..=ccw).contains(&self.goal()) {
            self.condition |= hal::servo::ServoErrors::ANGLE_LIMIT;
        } else if goal {
            self.condition &= !hal::servo::ServoErrors::ANGLE_LIMIT;
        }
        0
    }
}

/// What the emulator saw, over its life.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BusStats {
    /// SYNC_WRITEs taken (one per tick).
    pub ticks: u64,
    /// Instructions taken.
    pub instructions: u64,
    /// Packets dropped for a bad checksum or garbage bytes.
    pub bad_packets: u64,
    /// The longest tick's modelled bus time, µs.
    pub max_tick_us: f64,
    /// Ticks whose modelled bus time exceeded the tick.
    pub overruns: u64,
}

/// The bus: servos by id.
pub struct AxBus {
    /// The servos.
    pub servos: Vec<AxServo>,
    /// The timing model it holds the host to.
    pub model: BusModel,
    /// The tick's length, µs.
    pub tick_us: f64,
    /// What it saw.
    pub stats: BusStats,
    this_tick_us: f64,
}

impl AxBus {
    /// Factory-fresh servos with these ids.
    pub fn new(ids: &[u8], model: BusModel) -> Self {
        AxBus {
            servos: ids.iter().map(|&id| AxServo::factory(id)).collect(),
            model,
            tick_us: 10_000.0,
            stats: BusStats::default(),
            this_tick_us: 0.0,
        }
    }

    /// The servo with this id.
    pub fn servo(&mut self, id: u8) -> &mut AxServo {
        self.servos
            .iter_mut()
            .find(|s| s.table[3] == id)
            .expect("a servo of the bus")
    }

    fn end_tick(&mut self) {
        let s = &mut self.stats;
        if s.ticks > 0 {
            s.max_tick_us = s.max_tick_us.max(self.this_tick_us);
            if self.this_tick_us > self.tick_us {
                s.overruns += 1;
            }
        }
        s.ticks += 1;
        self.this_tick_us = 0.0;
    }

    /// Takes the bytes that arrived (`pending` keeps a packet's head until its tail comes);
    /// answers go to `out`.
    pub fn feed(&mut self, pending: &mut Vec<u8>, out: &mut Vec<u8>) {
        loop {
            match parse_instruction(pending) {
                Ok(None) => return,
                Err(n) => {
                    self.stats.bad_packets += 1;
                    pending.drain(..n);
                }
                Ok(Some((i, n))) => {
                    let (id, instr, params) = (i.id, i.instruction, i.params.to_vec());
                    pending.drain(..n);
                    self.take(id, instr, &params, n, out);
                }
            }
        }
    }

    fn take(&mut self, id: u8, instr: u8, params: &[u8], len: usize, out: &mut Vec<u8>) {
        self.stats.instructions += 1;
        if instr == instruction::SYNC_WRITE && id == BROADCAST {
            self.end_tick();
            self.this_tick_us += self.model.send_us(len);
            self.sync_write(params);
            return;
        }
        let targets: Vec<usize> = (0..self.servos.len())
            .filter(|&s| id == BROADCAST || self.servos[s].table[3] == id)
            .collect();
        let mut answer = None;
        for s in targets {
            let servo = &mut self.servos[s];
            let (error, data): (u8, Vec<u8>) = match instr {
                instruction::PING => (0, vec![]),
                instruction::READ if params.len() == 2 => {
                    let (a, n) = (params[0] as usize, params[1] as usize);
                    if a + n > address::TABLE_LEN {
                        (hal::servo::ServoErrors::RANGE, vec![])
                    } else {
                        (0, servo.table[a..a + n].to_vec())
                    }
                }
                instruction::WRITE if !params.is_empty() => {
                    (servo.write(params[0], &params[1..]), vec![])
                }
                _ => (hal::servo::ServoErrors::INSTRUCTION, vec![]),
            };
            let level = servo.table[address::STATUS_RETURN_LEVEL as usize];
            let answers = id != BROADCAST
                && !servo.silent
                && match instr {
                    instruction::PING => true,
                    instruction::READ => level >= 1,
                    _ => level >= 2,
                };
            if answers {
                let delay = 2.0 * f64::from(servo.table[address::RETURN_DELAY as usize]);
                answer = Some((servo.table[3], error | servo.condition, data, delay, s));
            }
        }
        match answer {
            Some((sid, error, data, delay, s)) => {
                let mut buf = [0u8; protocol::MAX_PACKET];
                let n = protocol::write_status(&mut buf, sid, error, &data);
                if std::mem::take(&mut self.servos[s].corrupt_next) {
                    buf[n - 1] ^= 0x5A;
                }
                out.extend_from_slice(&buf[..n]);
                let m = BusModel {
                    return_delay_us: delay,
                    ..self.model
                };
                self.this_tick_us += m.transaction_us(len, n);
            }
            None if id != BROADCAST && instr != instruction::WRITE => {
                // The host waits for an answer that never comes: the model counts its timeout
                // as the transaction it would have been.
                self.this_tick_us += self.model.transaction_us(len, 0);
            }
            None => self.this_tick_us += self.model.send_us(len),
        }
    }

    fn sync_write(&mut self, params: &[u8]) {
        if params.len() < 2 {
            return;
        }
        let (addr, n) = (params[0], params[1] as usize);
        for chunk in params[2..].chunks_exact(n + 1) {
            if let Some(s) = self.servos.iter_mut().find(|s| s.table[3] == chunk[0]) {
                s.write(addr, &chunk[1..]);
            }
        }
    }
}

/// Servos are microcontrollers of their own: no process of the host delays their answers. The
/// emulator's thread runs above the loop's processes (nice −5 where permitted, see
/// `services::control::supervisor`) where it may, else at the nice it has: a starved emulator
/// answers late, and the late answer reads as a lost reply and a corrupted one (CI saw 11 and
/// 11 in 1 497 reads, docs/RESULTS.md, "Real backends").
fn hardware_priority() {
    // SAFETY: setpriority on this thread (a Linux thread is a task of its own to it).
    unsafe {
        let tid = libc::gettid() as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, -10);
    }
}

/// The emulator serving one end of a pseudo-terminal until dropped.
pub struct Served {
    /// The bus, shared with the test (and the simulator's driver).
    pub bus: Arc<Mutex<AxBus>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Served {
    /// Serves `bus` on `port` (the pair's other end is the backend's).
    pub fn start(mut port: serialport::TTYPort, bus: AxBus) -> Self {
        let bus = Arc::new(Mutex::new(bus));
        let stop = Arc::new(AtomicBool::new(false));
        let (b, s) = (bus.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            hardware_priority();
            serialport::SerialPort::set_timeout(&mut port, Duration::from_millis(5)).ok();
            let (mut pending, mut out, mut buf) = (Vec::new(), Vec::new(), [0u8; 512]);
            while !s.load(Ordering::Relaxed) {
                match port.read(&mut buf) {
                    Ok(n) if n > 0 => pending.extend_from_slice(&buf[..n]),
                    _ => continue,
                }
                b.lock().unwrap().feed(&mut pending, &mut out);
                if !out.is_empty() {
                    let _ = port.write_all(&out);
                    out.clear();
                }
            }
        });
        Served {
            bus,
            stop,
            thread: Some(thread),
        }
    }

    /// Runs `f` on the bus.
    pub fn with<R>(&self, f: impl FnOnce(&mut AxBus) -> R) -> R {
        f(&mut self.bus.lock().unwrap())
    }

    /// Waits (up to 5 s) until `done` holds of the bus: what the host sent without an answer
    /// has arrived.
    pub fn wait_until(&self, done: impl Fn(&AxBus) -> bool) {
        let t0 = std::time::Instant::now();
        while !self.with(|b| done(b)) {
            assert!(
                t0.elapsed() < Duration::from_secs(5),
                "the emulator did not get there"
            );
            std::thread::sleep(Duration::from_micros(100));
        }
    }

    /// Waits until the bus has taken `ticks` SYNC_WRITEs (a SYNC_WRITE has no answer, so the
    /// host cannot know when it arrived).
    pub fn wait_for_tick(&self, ticks: u64) {
        self.wait_until(|b| b.stats.ticks >= ticks);
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
