//! The pose reader task: T265 samples to body odometry (hal::t265::to_body); samples with no
//! tracking or a NaN are rejected and counted, never passed on.

use hal::t265::{CONFIDENCE_FAILED, PoseSample};
use ipc_schema::frames::Odometry;
use ipc_schema::sim_frames::CameraSample;

/// The pose reader's rules over one camera's stream.
///
/// ```
/// use hal::t265::PoseSample;
/// use services::process::pose::PoseTask;
/// let mut task = PoseTask::new([0.0; 3]);
/// let still = PoseSample {
///     translation: [0.0; 3],
///     rotation: [0.0, 0.0, 0.0, 1.0],
///     velocity: [0.0; 3],
///     angular_velocity: [0.0; 3],
///     tracker_confidence: 3,
/// };
/// assert_eq!(task.step(0, &still).map(|o| o.head), Some(0.0));
/// let lost = PoseSample { tracker_confidence: 0, ..still };
/// assert!(task.step(1, &lost).is_none());
/// assert_eq!(task.rejected(), 1);
/// ```
pub struct PoseTask {
    mount: [f64; 3],
    rejected: u64,
    last: Option<u64>,
}

/// What one camera frame is to the reader.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraVerdict {
    /// The odometry of this tick.
    Odometry(Odometry),
    /// Rejected (no tracking, a NaN): counted; its tick still ends.
    Rejected,
    /// A tick already read (the service's history replays the last sample to a restarted
    /// reader): ignored.
    Repeat,
}

impl PoseTask {
    /// A reader for a camera mounted at `mount` (m, body frame).
    pub fn new(mount: [f64; 3]) -> Self {
        PoseTask {
            mount,
            rejected: 0,
            last: None,
        }
    }

    /// Samples rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Whether a sample has been read yet.
    pub fn started(&self) -> bool {
        self.last.is_some()
    }

    /// One frame of the camera's stream.
    pub fn on_camera(&mut self, c: &CameraSample) -> CameraVerdict {
        if self.last.is_some_and(|l| c.tick <= l) {
            return CameraVerdict::Repeat;
        }
        self.last = Some(c.tick);
        let sample = PoseSample {
            translation: c.translation,
            rotation: c.rotation,
            velocity: c.velocity,
            angular_velocity: c.angular_velocity,
            tracker_confidence: c.tracker_confidence.min(255) as u8,
        };
        match self.step(c.tick, &sample) {
            Some(o) => CameraVerdict::Odometry(o),
            None => CameraVerdict::Rejected,
        }
    }

    /// One sample at tick `tick`: its odometry, or None (rejected and counted).
    pub fn step(&mut self, tick: u64, sample: &PoseSample) -> Option<Odometry> {
        let finite = sample
            .translation
            .iter()
            .chain(&sample.rotation)
            .chain(&sample.velocity)
            .chain(&sample.angular_velocity)
            .all(|x| x.is_finite());
        if !finite || sample.tracker_confidence == CONFIDENCE_FAILED {
            self.rejected += 1;
            return None;
        }
        let o = hal::t265::to_body(sample, self.mount);
        Some(Odometry {
            tick,
            head: o.head,
            side: o.side,
            roll_rate: o.roll_rate,
            pitch_rate: o.pitch_rate,
            yaw_rate: o.yaw_rate,
            x: o.x,
            y: o.y,
            heading: o.heading,
            confidence: u32::from(o.confidence),
            _pad: 0,
        })
    }
}
