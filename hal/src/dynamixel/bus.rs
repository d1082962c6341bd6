//! The Dynamixel backend: one SYNC_WRITE of goal positions per tick, then round-robin reads
//! (the AX series has no sync or bulk read) of as many servos as the tick's bus budget holds,
//! each reading carrying its age. A servo that does not answer within the reply timeout is
//! counted and skipped; a corrupted answer is rejected and counted, never used.

use super::ax::{self, AxModel, JointMap, address};
use super::port::Port;
use super::protocol::{self, BROADCAST, MAX_PACKET, instruction};
use super::schedule::{BusModel, Schedule};
use crate::servo::{
    JointReading, ProbedServo, ServoBus, ServoBusError, ServoCommand, ServoErrors, StopPolicy,
    TickReport,
};
use std::time::{Duration, Instant};

/// A Dynamixel bus's settings (the robot file's `[servo_bus]`, resolved per joint).
#[derive(Clone, Debug, PartialEq)]
pub struct DynamixelSettings {
    /// The port's path, for messages.
    pub port: String,
    /// Joint names (`L1 coxa`), in joint order.
    pub names: Vec<String>,
    /// Servo id per joint, in joint order.
    pub ids: Vec<u8>,
    /// Joint-to-servo angle map per joint.
    pub maps: Vec<JointMap>,
    /// The AX's conversions.
    pub ax: AxModel,
    /// The servo's stall torque, N·m (a torque limit's 100 %).
    pub stall_nm: f64,
    /// The bus's timing.
    pub model: BusModel,
    /// Bus time per tick, µs: the SYNC_WRITE and the reads fit within it.
    pub budget_us: f64,
    /// Servos read per tick at most (18: every servo every tick, when the budget holds it).
    pub max_reads_per_tick: usize,
    /// How long a read waits for its answer, µs of wall time.
    pub reply_timeout_us: u64,
    /// Warn at this temperature, °C (the AX shuts down at its limit, 70 °C by default).
    pub warn_temperature_c: f64,
    /// A tick's reads stop when this much wall time has gone (silent servos cost a reply
    /// timeout each); `None` where wall time is not the bus's (a pseudo-terminal's emulator).
    pub wall_budget: Option<Duration>,
    /// Warn outside this supply voltage, V.
    pub warn_voltage: [f64; 2],
}

/// Where a status packet's parameters start.
const PARAMS: usize = 5;

/// Reads off the tick's path ask a silent servo this many times at least.
pub const SETUP_ATTEMPTS: usize = 3;

/// And for this long at least: a loaded robot computer (or the tests' emulator on a busy host)
/// can stall for tens of milliseconds, where three reply timeouts are 9 ms. Once, a clean
/// clone's `hw probe` on a machine at load 5 found "no answer" from the first two servos.
pub const SETUP_PATIENCE: Duration = Duration::from_millis(300);

/// What the backend knows of one servo between its reads.
#[derive(Clone, Copy, Debug, Default)]
struct ServoSeen {
    errors: ServoErrors,
    shut_down: bool,
    temperature: f64,
    voltage: f64,
    misses: u32,
    warned: bool,
}

/// The counters of a bus, over its life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusCounters {
    /// Ticks exchanged.
    pub ticks: u64,
    /// Reads answered and used.
    pub reads: u64,
    /// Reads not answered in time.
    pub timeouts: u64,
    /// Answers rejected.
    pub corrupted: u64,
}

/// A Dynamixel protocol 1.0 bus of AX servos.
pub struct DynamixelBus<P: Port> {
    port: P,
    cfg: DynamixelSettings,
    schedule: Schedule,
    next: usize,
    seen: Vec<ServoSeen>,
    /// Bit n: joint n's torque is off as the HAL asked.
    torque_off: u32,
    torque_limit: Vec<u16>,
    counters: BusCounters,
    out: [u8; MAX_PACKET],
    params: [u8; MAX_PACKET],
    answer: [u8; MAX_PACKET],
    messages: Vec<String>,
}

impl<P: Port> DynamixelBus<P> {
    /// Takes the bus at start: every servo's status return level set to 1 and its return
    /// delay to 0 (EEPROM: written only when they differ), torque on.
    pub fn start(port: P, cfg: DynamixelSettings) -> Result<Self, ServoBusError> {
        let mut bus = Self::attach(port, cfg);
        for j in 0..bus.cfg.ids.len() {
            bus.configure(j)?;
        }
        Ok(bus)
    }

    /// Takes the bus as it is, writing nothing (`gaitctl hw probe`).
    pub fn attach(port: P, cfg: DynamixelSettings) -> Self {
        let n = cfg.ids.len();
        let schedule = Schedule::plan(&cfg.model, n, cfg.budget_us, cfg.max_reads_per_tick);
        DynamixelBus {
            port,
            schedule,
            next: 0,
            seen: vec![ServoSeen::default(); n],
            torque_off: 0,
            torque_limit: vec![ax::FULL_SCALE; n],
            counters: BusCounters::default(),
            out: [0; MAX_PACKET],
            params: [0; MAX_PACKET],
            answer: [0; MAX_PACKET],
            messages: Vec::new(),
            cfg,
        }
    }

    /// The plan of each tick.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Counters over the bus's life.
    pub fn counters(&self) -> BusCounters {
        self.counters
    }

    fn io(&self, source: std::io::Error) -> ServoBusError {
        ServoBusError::Io {
            port: self.cfg.port.clone(),
            source,
        }
    }

    fn send(&mut self, id: u8, instr: u8, params_len: usize) -> Result<(), ServoBusError> {
        let n = protocol::write_instruction(&mut self.out, id, instr, &self.params[..params_len]);
        self.port.discard_input().map_err(|e| self.io(e))?;
        let out = self.out;
        self.port.write_all(&out[..n]).map_err(|e| self.io(e))
    }

    fn write_byte(&mut self, id: u8, addr: u8, value: u8) -> Result<(), ServoBusError> {
        self.params[..2].copy_from_slice(&[addr, value]);
        self.send(id, instruction::WRITE, 2)
    }

    fn write_word(&mut self, id: u8, addr: u8, value: u16) -> Result<(), ServoBusError> {
        let [lo, hi] = value.to_le_bytes();
        self.params[..3].copy_from_slice(&[addr, lo, hi]);
        self.send(id, instruction::WRITE, 3)
    }

    /// READ of `len` bytes at `addr`: the status's error byte, its parameters in
    /// `self.answer[PARAMS..]`; or `None` (no answer in time, or a corrupted one: counted).
    fn read(&mut self, id: u8, addr: u8, len: u8) -> Result<Option<u8>, ServoBusError> {
        self.params[..2].copy_from_slice(&[addr, len]);
        self.send(id, instruction::READ, 2)?;
        let want = protocol::status_len(len as usize);
        let deadline = Instant::now() + Duration::from_micros(self.cfg.reply_timeout_us);
        let got = self
            .port
            .read_until(&mut self.answer[..want], deadline)
            .map_err(|e| self.io(e))?;
        if got == 0 {
            self.counters.timeouts += 1;
            return Ok(None);
        }
        match protocol::read_status(&self.answer[..got], id, len as usize) {
            Ok((error, _)) => Ok(Some(error)),
            Err(_) => {
                self.counters.corrupted += 1;
                Ok(None)
            }
        }
    }

    /// [`Self::read`] off the tick's path (start, probe, stop): a reply lost or late once (a
    /// noisy bus, a host stalled past the reply timeout) is asked again, at least
    /// [`SETUP_ATTEMPTS`] times and for [`SETUP_PATIENCE`], before the servo counts as silent.
    fn read_patiently(&mut self, id: u8, addr: u8, len: u8) -> Result<Option<u8>, ServoBusError> {
        let until = Instant::now() + SETUP_PATIENCE;
        for attempt in 1.. {
            if let Some(error) = self.read(id, addr, len)? {
                return Ok(Some(error));
            }
            if attempt >= SETUP_ATTEMPTS && Instant::now() >= until {
                return Ok(None);
            }
        }
        unreachable!("the loop returns")
    }

    /// One servo at start: found, its EEPROM settings as needed, torque on.
    fn configure(&mut self, j: usize) -> Result<(), ServoBusError> {
        let id = self.cfg.ids[j];
        // A servo at status return level 0 answers pings only: set level 1 blindly first
        // when a read goes unanswered.
        let level = match self.read_patiently(id, address::STATUS_RETURN_LEVEL, 1)? {
            Some(_) => Some(self.answer[PARAMS]),
            None => None,
        };
        if level != Some(1) {
            self.write_byte(id, address::STATUS_RETURN_LEVEL, 1)?;
            self.messages.push(format!(
                "servo {id}: status return level {} → 1 (EEPROM)",
                level.map_or("unknown".into(), |l| l.to_string())
            ));
        }
        match self.read_patiently(id, address::RETURN_DELAY, 1)? {
            Some(_) if self.answer[PARAMS] == 0 => {}
            Some(_) => {
                let was = self.answer[PARAMS];
                self.write_byte(id, address::RETURN_DELAY, 0)?;
                self.messages.push(format!(
                    "servo {id}: return delay {} µs → 0 (EEPROM)",
                    2 * u32::from(was)
                ));
            }
            None => {
                return Err(ServoBusError::Backend {
                    port: self.cfg.port.clone(),
                    message: format!(
                        "servo id {id} ({}) does not answer: check its id, the baud rate and the wiring (`gaitctl hw probe`)",
                        self.joint_label(j)
                    ),
                });
            }
        }
        self.write_byte(id, address::TORQUE_ENABLE, 1)
    }

    fn joint_label(&self, j: usize) -> &str {
        &self.cfg.names[j]
    }

    /// The SYNC_WRITE of this tick's goal positions (joints limp or shut down left out), and
    /// the torque settings that changed.
    pub fn write_targets(&mut self, command: &ServoCommand<'_>) -> Result<(), ServoBusError> {
        self.counters.ticks += 1;
        for j in 0..self.cfg.ids.len() {
            let id = self.cfg.ids[j];
            let off = command.torque_off & (1 << j) != 0;
            if off != (self.torque_off & (1 << j) != 0) {
                self.write_byte(id, address::TORQUE_ENABLE, u8::from(!off))?;
                self.torque_off ^= 1 << j;
            }
            let limit = command
                .torque_limit
                .get(j)
                .copied()
                .unwrap_or(f64::INFINITY);
            let count = self.cfg.ax.torque_limit_count(limit, self.cfg.stall_nm);
            if count != self.torque_limit[j] && !self.seen[j].shut_down {
                self.write_word(id, address::TORQUE_LIMIT, count)?;
                self.torque_limit[j] = count;
            }
        }
        self.params[0] = address::GOAL_POSITION;
        self.params[1] = 2;
        let mut len = 2;
        for (j, &target) in command.targets.iter().enumerate() {
            if self.torque_off & (1 << j) != 0 || self.seen[j].shut_down {
                continue;
            }
            let [lo, hi] = self
                .cfg
                .ax
                .position_count(target, self.cfg.maps[j])
                .to_le_bytes();
            self.params[len..len + 3].copy_from_slice(&[self.cfg.ids[j], lo, hi]);
            len += 3;
        }
        self.send(BROADCAST, instruction::SYNC_WRITE, len)
    }

    /// This tick's reads, round-robin from where the last tick stopped.
    pub fn read_due(&mut self, readings: &mut [JointReading]) -> Result<TickReport, ServoBusError> {
        for r in readings.iter_mut() {
            r.age_ticks = r.age_ticks.saturating_add(1);
        }
        let mut report = TickReport::default();
        let n = self.cfg.ids.len();
        // Silent servos cost a reply timeout each: the tick's reads stop at its bus budget in
        // wall time too, and go on from there next tick.
        let started = Instant::now();
        for _ in 0..self.schedule.reads_per_tick {
            if self.cfg.wall_budget.is_some_and(|b| started.elapsed() >= b) {
                break;
            }
            let j = self.next;
            self.next = (self.next + 1) % n;
            let (timeouts, corrupted) = (self.counters.timeouts, self.counters.corrupted);
            match self.read(self.cfg.ids[j], ax::READ_START, ax::READ_LEN)? {
                Some(error) => {
                    self.take_reading(j, error, &mut readings[j], &mut report);
                    report.read += 1;
                }
                None => {
                    self.seen[j].misses += 1;
                    report.timeouts += (self.counters.timeouts - timeouts) as u32;
                    report.corrupted += (self.counters.corrupted - corrupted) as u32;
                }
            }
        }
        Ok(report)
    }

    fn take_reading(
        &mut self,
        j: usize,
        error: u8,
        reading: &mut JointReading,
        report: &mut TickReport,
    ) {
        self.counters.reads += 1;
        let a = &self.answer[PARAMS..PARAMS + ax::READ_LEN as usize];
        let word = |i: usize| u16::from_le_bytes([a[i], a[i + 1]]);
        let (limit, position, speed, load) = (word(0), word(2), word(4), word(6));
        let seen = &mut self.seen[j];
        seen.misses = 0;
        seen.voltage = f64::from(a[8]) / 10.0;
        seen.temperature = f64::from(a[9]);
        let errors = ServoErrors(error);
        if errors != seen.errors && !errors.is_empty() {
            report.new_errors |= 1 << j;
        }
        seen.errors = errors;
        // An alarm shutdown turns the torque off and the torque limit to 0.
        let shut_down = limit == 0 && self.torque_limit[j] != 0;
        if shut_down && !seen.shut_down {
            report.new_shutdowns |= 1 << j;
        }
        seen.shut_down = shut_down;
        *reading = JointReading {
            state: self
                .cfg
                .ax
                .joint_state(position, speed, load, self.cfg.maps[j]),
            age_ticks: 0,
            errors,
            shut_down,
        };
        let hot = seen.temperature >= self.cfg.warn_temperature_c;
        let [lo, hi] = self.cfg.warn_voltage;
        let low = !(lo..=hi).contains(&seen.voltage);
        if (hot || low) && !seen.warned {
            seen.warned = true;
            report.new_errors |= 1 << j;
        }
    }

    /// A warning for joint `j`'s servo, if its temperature or voltage is out of the robot
    /// file's range or it reports errors.
    pub fn warning(&self, j: usize) -> Option<String> {
        let s = &self.seen[j];
        let (id, name) = (self.cfg.ids[j], &self.cfg.names[j]);
        let [lo, hi] = self.cfg.warn_voltage;
        let mut why = Vec::new();
        if s.shut_down {
            why.push("alarm shutdown (torque off)".to_string());
        }
        if !s.errors.is_empty() {
            why.push(format!("errors: {}", s.errors));
        }
        if s.temperature >= self.cfg.warn_temperature_c {
            why.push(format!("{} °C", s.temperature));
        }
        if s.voltage > 0.0 && !(lo..=hi).contains(&s.voltage) {
            why.push(format!("{:.1} V", s.voltage));
        }
        if s.misses > 0 {
            why.push(format!("{} reads unanswered", s.misses));
        }
        (!why.is_empty()).then(|| format!("servo id {id} ({name}): {}", why.join("; ")))
    }
}

impl<P: Port> ServoBus for DynamixelBus<P> {
    fn exchange(
        &mut self,
        command: &ServoCommand<'_>,
        readings: &mut [JointReading],
    ) -> Result<TickReport, ServoBusError> {
        self.write_targets(command)?;
        self.read_due(readings)
    }

    fn read_all(&mut self, readings: &mut [JointReading]) -> Result<(), ServoBusError> {
        let mut report = TickReport::default();
        for (j, reading) in readings.iter_mut().enumerate() {
            let Some(error) = self.read_patiently(self.cfg.ids[j], ax::READ_START, ax::READ_LEN)?
            else {
                return Err(ServoBusError::Backend {
                    port: self.cfg.port.clone(),
                    message: format!(
                        "servo id {} ({}) does not answer",
                        self.cfg.ids[j], self.cfg.names[j]
                    ),
                });
            };
            self.take_reading(j, error, reading, &mut report);
        }
        Ok(())
    }

    fn enable(&mut self, joints: u32) -> Result<(), ServoBusError> {
        for j in 0..self.cfg.ids.len() {
            if joints & (1 << j) == 0 {
                continue;
            }
            let id = self.cfg.ids[j];
            // Recovery from an alarm shutdown: the torque limit back, then the torque.
            self.write_word(id, address::TORQUE_LIMIT, ax::FULL_SCALE)?;
            self.torque_limit[j] = ax::FULL_SCALE;
            self.write_byte(id, address::TORQUE_ENABLE, 1)?;
            self.torque_off &= !(1 << j);
            self.seen[j].shut_down = false;
            self.seen[j].warned = false;
        }
        Ok(())
    }

    fn stop(&mut self, policy: StopPolicy) -> Result<(), ServoBusError> {
        if policy == StopPolicy::TorqueOff {
            self.write_byte(BROADCAST, address::TORQUE_ENABLE, 0)?;
            // A broadcast has no answer: one read behind it shows it went out and was taken
            // (bytes still queued when the port closes may be lost).
            let id = self.cfg.ids[0];
            if self
                .read_patiently(id, address::TORQUE_ENABLE, 1)?
                .is_some()
                && self.answer[PARAMS] != 0
            {
                return Err(ServoBusError::Backend {
                    port: self.cfg.port.clone(),
                    message: format!(
                        "servo id {id} kept its torque on after the torque-off broadcast"
                    ),
                });
            }
        }
        Ok(())
    }

    fn probe(&mut self) -> Result<Vec<ProbedServo>, ServoBusError> {
        let mut found = Vec::new();
        for j in 0..self.cfg.ids.len() {
            let id = self.cfg.ids[j];
            let Some(error) = self.read_patiently(id, address::MODEL_NUMBER, 3)? else {
                found.push(ProbedServo {
                    joint: self.cfg.names[j].clone(),
                    id: id.to_string(),
                    model: "no answer".into(),
                    firmware: String::new(),
                    voltage: f64::NAN,
                    temperature: f64::NAN,
                    errors: ServoErrors::default(),
                });
                continue;
            };
            let a = &self.answer[PARAMS..];
            let (number, firmware) = (u16::from_le_bytes([a[0], a[1]]), a[2]);
            let (voltage, temperature) =
                match self.read_patiently(id, address::PRESENT_VOLTAGE, 2)? {
                    Some(_) => (
                        f64::from(self.answer[PARAMS]) / 10.0,
                        f64::from(self.answer[PARAMS + 1]),
                    ),
                    None => (f64::NAN, f64::NAN),
                };
            found.push(ProbedServo {
                joint: self.cfg.names[j].clone(),
                id: id.to_string(),
                model: ax::model_name(number).map_or(format!("model {number}"), str::to_string),
                firmware: firmware.to_string(),
                voltage,
                temperature,
                errors: ServoErrors(error),
            });
        }
        Ok(found)
    }

    fn joint_warning(&self, j: usize) -> Option<String> {
        self.warning(j)
    }

    fn warnings(&mut self) -> Vec<String> {
        let mut w = std::mem::take(&mut self.messages);
        let s = self.schedule;
        if s.busy_us > s.budget_us {
            w.push(format!(
                "the bus's tick takes {:.0} µs of a {:.0} µs budget: lower the latency timer or raise the baud",
                s.busy_us, s.budget_us
            ));
        }
        w
    }
}
