//! The external pose source: fixed-format UDP datagrams from motion capture or another
//! tracker (docs/FORMATS.md, "External pose datagram"), for robots without a T265 (it is out
//! of production).
//!
//! Every datagram is judged on arrival: the format, then its sequence number (a repeat is a
//! duplicate, an older one is out of order), its age (our clock against the source's
//! timestamp: the two clocks must agree, docs/FORMATS.md says how) and its confidence. What
//! passes becomes body-frame odometry; the odometry frame is the body's pose at the first
//! datagram taken, z up, x along its heading, as with the T265.

use super::{Pose, PoseCounters, PoseReading, PoseSource, PoseSourceError};
use crate::robot::backends::UdpPoseConfig;
use crate::t265::BodyOdometry;
use glam::{DQuat, DVec3};
use std::net::UdpSocket;

/// Every datagram's length, bytes.
pub const DATAGRAM_LEN: usize = 128;
/// Its first four bytes.
pub const MAGIC: [u8; 4] = *b"AICP";
/// The format's version.
pub const VERSION: u16 = 1;

/// One datagram (little-endian on the wire). Position and orientation are the tracked point's
/// in the tracker's world frame, which must be z up; velocities in that frame too.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Datagram {
    /// Counts up by one per datagram (gaps are fine: lost datagrams).
    pub sequence: u64,
    /// When the pose was measured, ns since the Unix epoch on the source's clock.
    pub source_ns: u64,
    /// 0 failed, 1 low, 2 medium, 3 high.
    pub confidence: u8,
    /// m.
    pub position: [f64; 3],
    /// Quaternion x, y, z, w (body to world).
    pub orientation: [f64; 4],
    /// m/s.
    pub velocity: [f64; 3],
    /// rad/s.
    pub angular_velocity: [f64; 3],
}

/// Why bytes are not a datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Malformed {
    /// Not 128 bytes.
    #[error("{0} bytes, expected 128")]
    Length(usize),
    /// Not `AICP`, version 1.
    #[error("not an aicgait pose datagram of version 1")]
    Header,
    /// A NaN or infinity.
    #[error("a value that is not finite")]
    NotFinite,
    /// The orientation's norm is not 1 (within 1e-3).
    #[error("an orientation that is not a unit quaternion")]
    NotUnit,
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

impl Datagram {
    /// Its bytes on the wire.
    ///
    /// ```
    /// use hal::pose::udp::{Datagram, DATAGRAM_LEN};
    /// let d = Datagram { sequence: 7, source_ns: 1, confidence: 3, position: [1.0, 2.0, 0.1],
    ///     orientation: [0.0, 0.0, 0.0, 1.0], velocity: [0.1, 0.0, 0.0], angular_velocity: [0.0; 3] };
    /// let bytes = d.encode();
    /// assert_eq!((bytes.len(), &bytes[..4]), (DATAGRAM_LEN, &b"AICP"[..]));
    /// assert_eq!(Datagram::decode(&bytes), Ok(d));
    /// ```
    pub fn encode(&self) -> [u8; DATAGRAM_LEN] {
        let mut b = [0u8; DATAGRAM_LEN];
        b[..4].copy_from_slice(&MAGIC);
        b[4..6].copy_from_slice(&VERSION.to_le_bytes());
        b[6] = self.confidence;
        b[8..16].copy_from_slice(&self.sequence.to_le_bytes());
        b[16..24].copy_from_slice(&self.source_ns.to_le_bytes());
        let values = self
            .position
            .iter()
            .chain(&self.orientation)
            .chain(&self.velocity)
            .chain(&self.angular_velocity);
        for (i, v) in values.enumerate() {
            b[24 + 8 * i..32 + 8 * i].copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// A datagram from its bytes, checked.
    pub fn decode(b: &[u8]) -> Result<Datagram, Malformed> {
        if b.len() != DATAGRAM_LEN {
            return Err(Malformed::Length(b.len()));
        }
        if b[..4] != MAGIC || u16::from_le_bytes([b[4], b[5]]) != VERSION {
            return Err(Malformed::Header);
        }
        let v: Vec<f64> = (0..13).map(|i| f64_at(b, 24 + 8 * i)).collect();
        if !v.iter().all(|x| x.is_finite()) {
            return Err(Malformed::NotFinite);
        }
        let d = Datagram {
            sequence: u64_at(b, 8),
            source_ns: u64_at(b, 16),
            confidence: b[6],
            position: [v[0], v[1], v[2]],
            orientation: [v[3], v[4], v[5], v[6]],
            velocity: [v[7], v[8], v[9]],
            angular_velocity: [v[10], v[11], v[12]],
        };
        let norm = d.orientation.iter().map(|q| q * q).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(Malformed::NotUnit);
        }
        Ok(d)
    }
}

/// The rules over one stream of datagrams (pure: the socket is [`UdpPoseSource`]'s).
#[derive(Clone, Debug)]
pub struct DatagramJudge {
    cfg: UdpPoseConfig,
    last_sequence: Option<u64>,
    /// The body's origin and heading at the first datagram taken.
    start: Option<(DVec3, f64)>,
    counters: PoseCounters,
}

fn yaw(q: DQuat) -> f64 {
    let x = q * DVec3::X;
    x.y.atan2(x.x)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl DatagramJudge {
    /// Judges datagrams by these settings.
    pub fn new(cfg: &UdpPoseConfig) -> Self {
        DatagramJudge {
            cfg: cfg.clone(),
            last_sequence: None,
            start: None,
            counters: PoseCounters::default(),
        }
    }

    /// What it refused so far.
    pub fn counters(&self) -> PoseCounters {
        self.counters
    }

    /// One datagram arriving at `now_ns` (our clock): its odometry and age, or None (refused
    /// and counted).
    pub fn take(&mut self, bytes: &[u8], now_ns: u64) -> Option<PoseReading> {
        let c = &mut self.counters;
        let Ok(d) = Datagram::decode(bytes) else {
            c.malformed += 1;
            return None;
        };
        match self.last_sequence {
            Some(last) if d.sequence == last => {
                c.duplicated += 1;
                return None;
            }
            Some(last) if d.sequence < last => {
                c.out_of_order += 1;
                return None;
            }
            _ => {}
        }
        let age_ms = (now_ns as f64 - d.source_ns as f64) / 1e6;
        if age_ms.abs() > self.cfg.max_age_ms {
            c.stale += 1;
            return None;
        }
        if d.confidence < self.cfg.min_confidence.max(1) {
            c.low_confidence += 1;
            return None;
        }
        self.last_sequence = Some(d.sequence);
        c.accepted += 1;
        Some(PoseReading {
            pose: Pose::Body(self.odometry(&d)),
            // A source clock slightly ahead of ours (within the maximum age) is no age.
            age_ns: Some(now_ns.saturating_sub(d.source_ns)),
        })
    }

    fn odometry(&mut self, d: &Datagram) -> BodyOdometry {
        let [x, y, z, w] = d.orientation;
        let q = DQuat::from_xyzw(x, y, z, w).normalize();
        let marker = q * DVec3::from_array(self.cfg.marker);
        let omega = DVec3::from_array(d.angular_velocity);
        // The body's origin, and its velocity: the marker moves with the body.
        let origin = DVec3::from_array(d.position) - marker;
        let v_origin = DVec3::from_array(d.velocity) - omega.cross(marker);
        let v_body = q.inverse() * v_origin;
        let w_body = q.inverse() * omega;
        let (p0, h0) = *self.start.get_or_insert((origin, yaw(q)));
        let rel = DQuat::from_rotation_z(-h0) * (origin - p0);
        BodyOdometry {
            head: v_body.x,
            side: v_body.y,
            up: v_body.z,
            roll_rate: w_body.x,
            pitch_rate: w_body.y,
            yaw_rate: w_body.z,
            x: rel.x,
            y: rel.y,
            z: origin.z,
            heading: wrap(yaw(q) - h0),
            confidence: d.confidence.min(3),
        }
    }
}

/// The UDP socket and its judge.
pub struct UdpPoseSource {
    socket: UdpSocket,
    judge: DatagramJudge,
    bind: String,
    buf: [u8; 2048],
}

impl UdpPoseSource {
    /// Listens at the robot file's `pose_source.bind`.
    pub fn bind(cfg: &UdpPoseConfig) -> Result<Self, PoseSourceError> {
        let io = |source| PoseSourceError::Io {
            what: format!("udp {}", cfg.bind),
            source,
        };
        let socket = UdpSocket::bind(&cfg.bind).map_err(io)?;
        socket.set_nonblocking(true).map_err(io)?;
        Ok(UdpPoseSource {
            bind: socket
                .local_addr()
                .map_or(cfg.bind.clone(), |a| a.to_string()),
            socket,
            judge: DatagramJudge::new(cfg),
            buf: [0; 2048],
        })
    }

    /// The address it listens at (the port filled in when the file said 0).
    pub fn local_addr(&self) -> &str {
        &self.bind
    }
}

impl PoseSource for UdpPoseSource {
    fn poll(&mut self, now_ns: u64) -> Result<Option<PoseReading>, PoseSourceError> {
        let mut newest = None;
        loop {
            match self.socket.recv(&mut self.buf) {
                Ok(n) => {
                    if let Some(r) = self.judge.take(&self.buf[..n], now_ns) {
                        newest = Some(r);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(newest),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(PoseSourceError::Io {
                        what: format!("udp {}", self.bind),
                        source,
                    });
                }
            }
        }
    }

    fn counters(&self) -> PoseCounters {
        self.judge.counters()
    }

    fn describe(&self) -> String {
        let c = self.judge.counters();
        format!(
            "external pose over UDP at {}: {} datagrams taken, {} refused",
            self.bind,
            c.accepted,
            c.rejected()
        )
    }
}
