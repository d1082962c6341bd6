//! The pose reader task: T265 samples to body odometry (hal::t265::to_body); samples with no
//! tracking or a NaN are rejected and counted, never passed on.

use hal::t265::{CONFIDENCE_FAILED, PoseSample};
use ipc_schema::frames::Odometry;

pub struct PoseTask {
    mount: [f64; 3],
    rejected: u64,
}

impl PoseTask {
    pub fn new(mount: [f64; 3]) -> Self {
        PoseTask { mount, rejected: 0 }
    }

    pub fn rejected(&self) -> u64 {
        self.rejected
    }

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
