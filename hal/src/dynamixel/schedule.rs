//! The bus's timing, as a model (a pseudo-terminal has no baud rate, so nothing here is a
//! measurement): 10 bits per byte at the configured baud, each servo's return delay, and a
//! fixed USB latency per transaction (the adapter's latency timer: FTDI's default is 16 ms,
//! 1 ms once set; a USB2AX has none to speak of). The backend plans each tick with it, and the
//! emulator holds the backend to it.

use super::ax::READ_LEN;
use super::protocol::status_len;

/// The bus's timing parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BusModel {
    /// Bits per second.
    pub baud: u32,
    /// Per transaction, µs: from the host's write to the adapter's delivery of the answer.
    pub usb_latency_us: f64,
    /// The servos' return delay time, µs (the backend sets 0).
    pub return_delay_us: f64,
}

/// Bytes of a SYNC_WRITE of goal positions to `servos` servos.
pub const fn sync_write_bytes(servos: usize) -> usize {
    // header 2, id, length, instruction, start, data length, (id + 2 bytes) per servo, checksum
    8 + 3 * servos
}

/// Bytes of one round-robin READ instruction and of its answer.
pub const READ_BYTES: (usize, usize) = (8, status_len(READ_LEN as usize));

impl BusModel {
    /// One byte on the wire, µs.
    pub fn byte_us(&self) -> f64 {
        10.0e6 / f64::from(self.baud)
    }

    /// A packet out with no answer, µs.
    pub fn send_us(&self, bytes: usize) -> f64 {
        self.usb_latency_us + bytes as f64 * self.byte_us()
    }

    /// A packet out and its answer back, µs.
    pub fn transaction_us(&self, out: usize, back: usize) -> f64 {
        self.usb_latency_us + (out + back) as f64 * self.byte_us() + self.return_delay_us
    }
}

/// One tick's plan on the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// Servos on the bus.
    pub servos: usize,
    /// The SYNC_WRITE's bytes and time, µs.
    pub sync_write: (usize, f64),
    /// One read's bytes (out + back) and time, µs.
    pub read: (usize, f64),
    /// Servos read per tick.
    pub reads_per_tick: usize,
    /// The tick's bus time with that many reads, µs.
    pub busy_us: f64,
    /// The budget it had, µs.
    pub budget_us: f64,
}

impl Schedule {
    /// The most reads that fit `budget_us` after the SYNC_WRITE, at least one (a servo must
    /// be read now and then, or its reading ages without end), at most `max_reads`.
    ///
    /// ```
    /// use hal::dynamixel::schedule::{BusModel, Schedule};
    /// let fast = BusModel { baud: 1_000_000, usb_latency_us: 100.0, return_delay_us: 0.0 };
    /// assert_eq!(Schedule::plan(&fast, 18, 7_000.0, 18).reads_per_tick, 18);
    /// let ftdi = BusModel { usb_latency_us: 1_000.0, ..fast };
    /// assert_eq!(Schedule::plan(&ftdi, 18, 7_000.0, 18).reads_per_tick, 4);
    /// ```
    pub fn plan(model: &BusModel, servos: usize, budget_us: f64, max_reads: usize) -> Schedule {
        let w = sync_write_bytes(servos);
        let w_us = model.send_us(w);
        let r = READ_BYTES.0 + READ_BYTES.1;
        let r_us = model.transaction_us(READ_BYTES.0, READ_BYTES.1);
        let fit = ((budget_us - w_us) / r_us).floor().max(1.0) as usize;
        let reads = fit.min(max_reads).min(servos).max(1);
        Schedule {
            servos,
            sync_write: (w, w_us),
            read: (r, r_us),
            reads_per_tick: reads,
            busy_us: w_us + reads as f64 * r_us,
            budget_us,
        }
    }

    /// Ticks between two reads of one servo.
    pub fn read_every_ticks(&self) -> usize {
        self.servos.div_ceil(self.reads_per_tick)
    }
}
