//! The operator's dead-man switch (`gaitctl up --deadman SECONDS`): a robot that babbles on its
//! own for half an hour holds the standing pose when the operator's heartbeat stops, as an
//! e-stop does, and goes on only through `gaitctl resume` (the soft start) once it is back.
//! The heartbeat is a small UDP datagram ([`Heartbeat`]) from `gaitctl deadman`, on the robot
//! or a second machine, or from a handheld that sends the same bytes.

use crate::stack::state_dir::DeadmanStatus;
use std::net::UdpSocket;

/// One operator heartbeat: `AICD`, version 1, a sequence number (16 bytes, little-endian).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Heartbeat {
    /// Counts up from 0 per sender.
    pub sequence: u64,
}

impl Heartbeat {
    /// Its length on the wire.
    pub const LEN: usize = 16;

    /// The datagram.
    ///
    /// ```
    /// use services::process::hal::deadman::Heartbeat;
    /// let h = Heartbeat { sequence: 7 };
    /// assert_eq!(Heartbeat::decode(&h.encode()), Some(h));
    /// assert_eq!(Heartbeat::decode(b"AICD"), None);
    /// ```
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut b = [0u8; Self::LEN];
        b[..4].copy_from_slice(b"AICD");
        b[4..8].copy_from_slice(&1u32.to_le_bytes());
        b[8..].copy_from_slice(&self.sequence.to_le_bytes());
        b
    }

    /// A datagram that is one, or None.
    pub fn decode(bytes: &[u8]) -> Option<Heartbeat> {
        let ok =
            bytes.len() == Self::LEN && &bytes[..4] == b"AICD" && bytes[4..8] == 1u32.to_le_bytes();
        ok.then(|| Heartbeat {
            sequence: u64::from_le_bytes(bytes[8..].try_into().expect("8 bytes")),
        })
    }
}

/// The rule, over times the shell gives it (ns, CLOCK_MONOTONIC).
///
/// ```
/// use services::process::hal::deadman::Deadman;
/// let s = 1_000_000_000;
/// let mut d = Deadman::new(s / 2, 0); // armed at start: the operator has 0.5 s
/// d.heard(s / 4);
/// assert_eq!(d.check(s / 2), None);
/// assert_eq!(d.check(s), Some(s * 3 / 4), "silent for 0.75 s: it trips, once");
/// assert_eq!(d.check(2 * s), None);
/// assert!(!d.may_resume(2 * s));
/// d.heard(2 * s);
/// assert!(d.may_resume(2 * s) && d.check(2 * s).is_none());
/// ```
#[derive(Clone, Copy, Debug)]
pub struct Deadman {
    timeout_ns: u64,
    last_ns: u64,
    tripped: bool,
}

impl Deadman {
    /// Armed at `now_ns`: the first heartbeat is due within `timeout_ns`.
    pub fn new(timeout_ns: u64, now_ns: u64) -> Self {
        Deadman {
            timeout_ns,
            last_ns: now_ns,
            tripped: false,
        }
    }

    /// A heartbeat arrived.
    pub fn heard(&mut self, now_ns: u64) {
        self.last_ns = now_ns;
    }

    /// At a tick: the silence it trips on (once per silence), or None.
    pub fn check(&mut self, now_ns: u64) -> Option<u64> {
        let silence = now_ns.saturating_sub(self.last_ns);
        if self.tripped || silence <= self.timeout_ns {
            return None;
        }
        self.tripped = true;
        Some(silence)
    }

    /// Whether `gaitctl resume` may lift its hold: the heartbeat is back. Lifting re-arms it.
    pub fn may_resume(&mut self, now_ns: u64) -> bool {
        let fresh = now_ns.saturating_sub(self.last_ns) <= self.timeout_ns;
        if fresh {
            self.tripped = false;
        }
        fresh
    }
}

/// Senders whose last sequence number is kept (a replay is judged per sender); the oldest is
/// forgotten past this many.
const SENDERS: usize = 16;

/// What the switch makes of each datagram: a heartbeat, or refused by reason. A sequence that
/// does not go forward from its sender (address and port) is a replay: an old heartbeat sent
/// again must not keep a robot going whose operator is gone. A restarted `gaitctl deadman`
/// sends from a new port, so it is a new sender.
///
/// ```
/// use services::process::hal::deadman::{Heartbeat, HeartbeatJudge};
/// let mut j = HeartbeatJudge::default();
/// let a = "127.0.0.1:4000".parse().unwrap();
/// assert!(j.take(&Heartbeat { sequence: 1 }.encode(), a));
/// assert!(!j.take(&Heartbeat { sequence: 1 }.encode(), a), "replayed");
/// assert!(!j.take(b"AICD", a), "malformed");
/// assert!(j.take(&Heartbeat { sequence: 1 }.encode(), "127.0.0.1:4001".parse().unwrap()));
/// assert_eq!((j.counts.heartbeats, j.counts.malformed, j.counts.replayed), (2, 1, 1));
/// ```
#[derive(Clone, Debug)]
pub struct HeartbeatJudge {
    last: std::collections::VecDeque<(std::net::SocketAddr, u64)>,
    /// Taken and refused, by reason.
    pub counts: DeadmanStatus,
}

impl Default for HeartbeatJudge {
    fn default() -> Self {
        // Room for every sender kept: a new one costs the tick no allocation.
        HeartbeatJudge {
            last: std::collections::VecDeque::with_capacity(SENDERS),
            counts: DeadmanStatus::default(),
        }
    }
}

impl HeartbeatJudge {
    /// Whether the datagram `bytes` from `from` is a heartbeat (counted either way).
    pub fn take(&mut self, bytes: &[u8], from: std::net::SocketAddr) -> bool {
        let Some(h) = Heartbeat::decode(bytes) else {
            self.counts.malformed += 1;
            return false;
        };
        match self.last.iter_mut().find(|(a, _)| *a == from) {
            Some((_, last)) if h.sequence <= *last => {
                self.counts.replayed += 1;
                return false;
            }
            Some((_, last)) => *last = h.sequence,
            None => {
                if self.last.len() == SENDERS {
                    self.last.pop_front();
                }
                self.last.push_back((from, h.sequence));
            }
        }
        self.counts.heartbeats += 1;
        true
    }
}

/// The HAL's socket and the rule.
pub struct DeadmanSwitch {
    socket: UdpSocket,
    /// The rule.
    pub rule: Deadman,
    /// What each datagram was.
    pub judge: HeartbeatJudge,
    /// `deadman.json`.
    status: crate::atomic::StatusFile<DeadmanStatus>,
}

impl DeadmanSwitch {
    /// Listens at `bind`, armed now; its counts go to `status` (`deadman.json`).
    pub fn bind(
        bind: &str,
        timeout_s: f64,
        now_ns: u64,
        status: std::path::PathBuf,
    ) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(DeadmanSwitch {
            socket,
            rule: Deadman::new((timeout_s * 1e9) as u64, now_ns),
            judge: HeartbeatJudge::default(),
            status: crate::atomic::StatusFile::new(status, "hal"),
        })
    }

    /// Hands the counts to the file's writer if they changed, at most once a second (off the
    /// tick: the HAL's postprocess).
    pub fn save(&mut self) {
        self.status.offer(&self.judge.counts);
    }

    /// Takes every datagram that arrived (never blocks).
    pub fn listen(&mut self, now_ns: u64) {
        // Longer than a heartbeat: an oversized datagram arrives cut to this, still too long.
        let mut buf = [0u8; 64];
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            if self.judge.take(&buf[..n], from) {
                self.rule.heard(now_ns);
            }
        }
    }
}
