//! The pose source: one interface over the simulator's emulated T265, a real T265
//! ([`realsense`]) and an external tracker over UDP ([`udp`]). Polled once per tick, never
//! blocking; what it rejects it counts, by reason.

pub mod realsense;
pub mod udp;

use crate::t265::{BodyOdometry, PoseSample};

/// One reading: the pose in the frame its source gives it, and how old it was when polled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseReading {
    /// The body's motion and pose (velocities, angular velocities, position, heading) and the
    /// source's confidence in them.
    pub pose: Pose,
    /// From the moment the source measured it to the poll, ns; None when the source's clock
    /// is not the reader's (a T265 left on its hardware clock), so only its arrival is known.
    pub age_ns: Option<u64>,
}

/// A pose in its source's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pose {
    /// The T265's own frame (the pose reader converts it: [`crate::t265::to_body`]).
    Camera(PoseSample),
    /// Already the body's motion in the body frame and its pose in the odometry frame.
    Body(BodyOdometry),
}

impl PoseReading {
    /// The source's confidence, 0 (failed) to 3 (high).
    pub fn confidence(&self) -> u8 {
        match &self.pose {
            Pose::Camera(s) => s.tracker_confidence,
            Pose::Body(o) => o.confidence,
        }
    }

    /// Its age in whole ticks of `tick_ns` (0 when unknown: it arrived since the last poll).
    ///
    /// ```
    /// use hal::pose::{Pose, PoseReading};
    /// let r = PoseReading { pose: Pose::Body(Default::default()), age_ns: Some(25_000_000) };
    /// assert_eq!(r.age_ticks(10_000_000), 2);
    /// assert_eq!(PoseReading { age_ns: None, ..r }.age_ticks(10_000_000), 0);
    /// ```
    pub fn age_ticks(&self, tick_ns: u64) -> u64 {
        self.age_ns.map_or(0, |a| a / tick_ns.max(1))
    }
}

/// Readings a source refused, by reason, over its life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PoseCounters {
    /// Taken.
    pub accepted: u64,
    /// Not of the format (length, magic, version, a NaN, a quaternion that is not one).
    pub malformed: u64,
    /// Older than the source's maximum age on arrival (or from a clock far ahead).
    pub stale: u64,
    /// A sequence number seen already.
    pub duplicated: u64,
    /// A sequence number older than one taken.
    pub out_of_order: u64,
    /// Confidence below the minimum.
    pub low_confidence: u64,
}

impl PoseCounters {
    /// All refused.
    pub fn rejected(&self) -> u64 {
        self.malformed + self.stale + self.duplicated + self.out_of_order + self.low_confidence
    }

    /// Each count of both (a source's and its reader's own).
    pub fn plus(&self, o: &PoseCounters) -> PoseCounters {
        PoseCounters {
            accepted: self.accepted + o.accepted,
            malformed: self.malformed + o.malformed,
            stale: self.stale + o.stale,
            duplicated: self.duplicated + o.duplicated,
            out_of_order: self.out_of_order + o.out_of_order,
            low_confidence: self.low_confidence + o.low_confidence,
        }
    }

    /// The refusals by reason, as a person reads them: `"low confidence 250, malformed 6"`
    /// (`"none"` when there are none).
    ///
    /// ```
    /// use hal::pose::PoseCounters;
    /// let c = PoseCounters { malformed: 6, low_confidence: 250, ..Default::default() };
    /// assert_eq!(c.reasons(), "malformed 6, low confidence 250");
    /// assert_eq!(PoseCounters::default().reasons(), "none");
    /// ```
    pub fn reasons(&self) -> String {
        let all = [
            ("malformed", self.malformed),
            ("stale", self.stale),
            ("duplicated", self.duplicated),
            ("out of order", self.out_of_order),
            ("low confidence", self.low_confidence),
        ];
        let given: Vec<String> = all
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(why, n)| format!("{why} {n}"))
            .collect();
        if given.is_empty() {
            return "none".into();
        }
        given.join(", ")
    }
}

/// Why a pose source failed as a whole.
#[derive(Debug, thiserror::Error)]
pub enum PoseSourceError {
    /// A socket or device.
    #[error("pose source {what}: {source}")]
    Io {
        /// What was opened.
        what: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A library that is missing or refuses.
    #[error(transparent)]
    Library(#[from] crate::loader::LibraryError),
    /// The device said no.
    #[error("pose source {what}: {message}")]
    Device {
        /// The device.
        what: String,
        /// What it said.
        message: String,
    },
}

/// A source of the robot's pose.
pub trait PoseSource: Send {
    /// The newest reading that arrived since the last call, if any (never blocks). `now_ns`
    /// is the reader's clock (ns since the Unix epoch) for age checks.
    fn poll(&mut self, now_ns: u64) -> Result<Option<PoseReading>, PoseSourceError>;

    /// What it refused so far.
    fn counters(&self) -> PoseCounters;

    /// A line for `gaitctl hw probe`: what it is and its state.
    fn describe(&self) -> String;
}
