//! The serial port under the bus: a U2D2 or USB2AX through `serialport` (its libudev feature
//! off: no system library), and the FTDI latency timer that decides how long each
//! transaction takes.

use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What the bus needs of a port.
pub trait Port: Send {
    /// Writes every byte.
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;
    /// Reads until `buf` is full or `deadline` passes, taking what has arrived by then even
    /// when called late; the bytes read.
    fn read_until(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize>;
    /// Drops bytes that arrived late for an earlier transaction.
    fn discard_input(&mut self) -> io::Result<()>;
}

impl Port for serialport::TTYPort {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        Write::write_all(self, bytes)?;
        Ok(())
    }

    fn read_until(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        let mut got = 0;
        while got < buf.len() {
            // Past the deadline, what has already arrived is still taken: a host that stalled
            // this process after the request must not count the answer waiting for it as lost.
            let left = deadline.saturating_duration_since(Instant::now());
            serialport::SerialPort::set_timeout(self, left).map_err(io::Error::from)?;
            match self.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == io::ErrorKind::TimedOut => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(got)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        serialport::SerialPort::clear(self, serialport::ClearBuffer::Input).map_err(io::Error::from)
    }
}

/// Why a port cannot be opened.
#[derive(Debug, thiserror::Error)]
#[error(
    "cannot open serial port {path} at {baud} baud: {source} (is the adapter plugged in, and may this user use it? docs/DEPLOY.md, \"udev rules\")"
)]
pub struct OpenError {
    /// The port.
    pub path: PathBuf,
    /// The baud asked for.
    pub baud: u32,
    /// What serialport said.
    pub source: serialport::Error,
}

/// Opens a port raw, 8N1, at `baud`.
pub fn open(path: &Path, baud: u32) -> Result<serialport::TTYPort, OpenError> {
    serialport::new(path.to_string_lossy(), baud)
        .timeout(Duration::from_millis(1))
        .open_native()
        .map_err(|source| OpenError {
            path: path.into(),
            baud,
            source,
        })
}

/// The FTDI adapter's latency timer for `port` (`/sys/bus/usb-serial/devices/<tty>/latency_timer`),
/// ms; `None` for an adapter without one (a USB2AX, a pseudo-terminal).
pub fn latency_timer_ms(port: &Path) -> Option<u32> {
    let real = std::fs::canonicalize(port).ok()?;
    let tty = real.file_name()?.to_str()?;
    let path = format!("/sys/bus/usb-serial/devices/{tty}/latency_timer");
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// The warning for a latency timer above 2 ms, with the fix.
pub fn latency_warning(port: &Path, ms: u32) -> Option<String> {
    (ms > 2).then(|| {
        format!(
            "{}: the adapter's latency timer is {ms} ms (FTDI's default is 16): every read waits that long; set it to 1 (docs/DEPLOY.md, \"latency timer\")",
            port.display()
        )
    })
}
