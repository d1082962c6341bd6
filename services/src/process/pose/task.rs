//! The pose reader task: T265 samples to body odometry (hal::t265::to_body); samples with no
//! tracking or a NaN are rejected and counted, never passed on. The pose faults act here, on
//! the camera's stream as it arrives ([`PoseFaults`]), so the same drill works on a robot.

use crate::faults::{MAX_LATENCY_TICKS, PoseFaults, pose_noise};
use hal::pose::{Pose, PoseCounters, PoseReading};
use hal::t265::{BodyOdometry, CONFIDENCE_FAILED, PoseSample};
use ipc_schema::frames::Odometry;
use ipc_schema::sim_frames::CameraSample;

/// The pose reader's rules over one camera's stream.
///
/// ```
/// use hal::t265::PoseSample;
/// use services::process::pose::PoseTask;
/// let mut task = PoseTask::new([0.0; 3], 1);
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
    seed: u64,
    refused: PoseCounters,
    last: Option<u64>,
    faults: PoseFaults,
    /// The odometry of the last ticks, by tick modulo its length (pose latency).
    recent: Vec<(u64, Option<Odometry>)>,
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
    /// A reader for a camera mounted at `mount` (m, body frame); a pose-noise fault draws
    /// from `seed`.
    pub fn new(mount: [f64; 3], seed: u64) -> Self {
        PoseTask {
            mount,
            seed,
            refused: PoseCounters::default(),
            last: None,
            faults: PoseFaults::default(),
            recent: vec![(u64::MAX, None); MAX_LATENCY_TICKS as usize + 1],
        }
    }

    /// The faults of the samples to come.
    pub fn set_faults(&mut self, faults: PoseFaults) {
        self.faults = faults;
    }

    /// The sample as the faults make it.
    fn corrupt(&self, tick: u64, sample: &PoseSample) -> PoseSample {
        let f = &self.faults;
        let mut s = *sample;
        if f.dropout {
            s.tracker_confidence = CONFIDENCE_FAILED;
        }
        let noise = if f.noise != (0.0, 0.0) {
            pose_noise(self.seed, tick)
        } else {
            [0.0; 6]
        };
        for i in 0..3 {
            s.velocity[i] += f.bias.0[i] + f.noise.0 * noise[i];
            s.angular_velocity[i] += f.bias.1[i] + f.noise.1 * noise[3 + i];
        }
        s
    }

    /// Samples rejected so far.
    pub fn rejected(&self) -> u64 {
        self.refused.rejected()
    }

    /// Samples taken and refused so far, by reason (a NaN is malformed, no tracking low
    /// confidence).
    pub fn refused(&self) -> PoseCounters {
        self.refused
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

    /// One sample at tick `tick`: the odometry to send (this tick's, or under a pose-latency
    /// fault an older tick's), or None (rejected and counted, or nothing that old yet).
    pub fn step(&mut self, tick: u64, sample: &PoseSample) -> Option<Odometry> {
        let fresh = self.convert(tick, &self.corrupt(tick, sample));
        self.delayed(tick, fresh)
    }

    /// A robot's pose source read at tick `tick` (ticks of `tick_ns`): as [`PoseTask::step`],
    /// the faults acting on its velocities, but stamped with the tick the source measured it
    /// at, so the aic judges its age as it judges the simulator's (`odometry_max_age_ms`).
    ///
    /// ```
    /// use hal::pose::{Pose, PoseReading};
    /// use hal::t265::BodyOdometry;
    /// use services::process::pose::PoseTask;
    /// let mut task = PoseTask::new([0.0; 3], 1);
    /// let pose = Pose::Body(BodyOdometry { head: 0.1, confidence: 3, ..Default::default() });
    /// let late = PoseReading { pose, age_ns: Some(32_000_000) };
    /// assert_eq!(task.read(100, &late, 10_000_000).map(|o| o.tick), Some(97));
    /// ```
    pub fn read(&mut self, tick: u64, reading: &PoseReading, tick_ns: u64) -> Option<Odometry> {
        let measured = tick.saturating_sub(reading.age_ticks(tick_ns));
        let fresh = match &reading.pose {
            Pose::Camera(sample) => self.convert(measured, &self.corrupt(tick, sample)),
            Pose::Body(o) => self.body(measured, &self.corrupt_body(tick, o)),
        };
        self.last = Some(tick);
        self.delayed(tick, fresh)
    }

    /// A body-frame reading as the faults make it (as [`PoseTask::corrupt`]).
    fn corrupt_body(&self, tick: u64, o: &BodyOdometry) -> BodyOdometry {
        let f = &self.faults;
        let noise = if f.noise != (0.0, 0.0) {
            pose_noise(self.seed, tick)
        } else {
            [0.0; 6]
        };
        let mut v = [o.head, o.side, o.up, o.roll_rate, o.pitch_rate, o.yaw_rate];
        for i in 0..3 {
            v[i] += f.bias.0[i] + f.noise.0 * noise[i];
            v[3 + i] += f.bias.1[i] + f.noise.1 * noise[3 + i];
        }
        let [head, side, up, roll_rate, pitch_rate, yaw_rate] = v;
        BodyOdometry {
            head,
            side,
            up,
            roll_rate,
            pitch_rate,
            yaw_rate,
            confidence: if f.dropout {
                CONFIDENCE_FAILED
            } else {
                o.confidence
            },
            ..*o
        }
    }

    /// A body-frame reading's odometry, or None (rejected and counted).
    fn body(&mut self, tick: u64, o: &BodyOdometry) -> Option<Odometry> {
        let finite = [o.head, o.side, o.up, o.roll_rate, o.pitch_rate, o.yaw_rate]
            .iter()
            .chain(&[o.x, o.y, o.heading])
            .all(|x| x.is_finite());
        if !self.judged(finite, o.confidence) {
            return None;
        }
        Some(odometry(tick, o))
    }

    /// This tick's odometry, or under a pose-latency fault an older tick's.
    fn delayed(&mut self, tick: u64, fresh: Option<Odometry>) -> Option<Odometry> {
        let ring = self.recent.len() as u64;
        self.recent[(tick % ring) as usize] = (tick, fresh);
        let back = tick.saturating_sub(u64::from(self.faults.latency.min(MAX_LATENCY_TICKS)));
        match self.recent[(back % ring) as usize] {
            (t, odometry) if t == back => odometry,
            _ => None,
        }
    }

    fn convert(&mut self, tick: u64, sample: &PoseSample) -> Option<Odometry> {
        let finite = sample
            .translation
            .iter()
            .chain(&sample.rotation)
            .chain(&sample.velocity)
            .chain(&sample.angular_velocity)
            .all(|x| x.is_finite());
        if !self.judged(finite, sample.tracker_confidence) {
            return None;
        }
        Some(odometry(tick, &hal::t265::to_body(sample, self.mount)))
    }

    /// Whether a reading is taken, counted by reason.
    fn judged(&mut self, finite: bool, confidence: u8) -> bool {
        let c = &mut self.refused;
        match (finite, confidence == CONFIDENCE_FAILED) {
            (false, _) => c.malformed += 1,
            (true, true) => c.low_confidence += 1,
            (true, false) => {
                c.accepted += 1;
                return true;
            }
        }
        false
    }
}

/// The odometry frame of tick `tick`.
fn odometry(tick: u64, o: &BodyOdometry) -> Odometry {
    Odometry {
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
        publish_ns: 0,
    }
}
