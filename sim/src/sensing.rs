//! What the robot senses (issue 28): `ideal` (the simulator's truth, the servos' applied torque)
//! or `robot`, what a PhantomX with AX-18A servos on a Dynamixel bus and a T265 gives
//! (docs/DESIGN.md §4, "A real robot's sensing"):
//! - the AX-18A's quantization (1024 steps over 300°, its speed and load steps: `servo.quantize`);
//! - joint feedback aged as issue 14's bus schedule says at 1 Mbps and 1 ms USB latency: 4 of 18
//!   servos read a tick, round-robin, each reading held until its servo is read again (ages
//!   0–4 ticks: p50 2, p99 4, as measured through the emulated bus);
//! - the T265's odometry late, noisy and drifting ([`CameraModel`]).

use hal::dynamixel::schedule::{BusModel, Schedule};
use hal::robot::RobotFile;
use hal::servo::JointState;
use hal::t265::PoseSample;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// What the robot senses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sensing {
    /// The simulator's truth.
    #[default]
    Ideal,
    /// A PhantomX's AX-18A servos on a Dynamixel bus and a T265.
    Robot,
}

impl std::str::FromStr for Sensing {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ideal" => Ok(Sensing::Ideal),
            "robot" => Ok(Sensing::Robot),
            _ => Err(format!("unknown sensing `{s}`: expected ideal or robot")),
        }
    }
}

impl std::fmt::Display for Sensing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Sensing::Ideal => "ideal",
            Sensing::Robot => "robot",
        })
    }
}

/// The T265's figures `robot` sensing uses (docs/DESIGN.md §4 gives their sources).
pub mod t265 {
    /// Odometry arrives this many ticks after the motion (20 ms).
    pub const LATENCY_TICKS: usize = 2;
    /// White noise on each velocity component, m/s per sample.
    pub const VELOCITY_NOISE: f64 = 0.005;
    /// White noise on each angular-velocity component, rad/s per sample.
    pub const ANGULAR_NOISE: f64 = 0.01;
    /// Drift: a random walk on the velocity's offset, m/s per √s (0.0015 m/s after 10 min,
    /// ~1 % of the distance at the tripod's speed).
    pub const VELOCITY_DRIFT: f64 = 6e-5;
    /// Drift: a random walk on the angular velocity's offset, rad/s per √s.
    pub const ANGULAR_DRIFT: f64 = 1e-4;
}

impl Sensing {
    /// The robot file as this sensing reads its servos: with `robot`, AX-18A servos reporting
    /// what an AX reports (Present Load 1023 = the stall torque).
    pub fn robot_file(&self, robot: &RobotFile) -> RobotFile {
        let mut r = robot.clone();
        if *self == Sensing::Robot {
            r.version = r.version.max(2);
            r.servo.model = Some("AX-18A".into());
            r.servo.quantize = true;
            r.servo.load_to_nm.get_or_insert(r.servo.max_torque);
        }
        r
    }

    /// Servos read per tick: all with `ideal`; with `robot` what the bus schedule fits at
    /// 1 Mbps, 1 ms USB latency and a 7 ms budget.
    pub fn reads_per_tick(&self, servos: usize) -> usize {
        match self {
            Sensing::Ideal => servos,
            Sensing::Robot => {
                let bus = BusModel {
                    baud: 1_000_000,
                    usb_latency_us: 1_000.0,
                    return_delay_us: 0.0,
                };
                Schedule::plan(&bus, servos, 7_000.0, servos).reads_per_tick
            }
        }
    }
}

/// The servos' readings as a round-robin bus delivers them: at tick k the servos
/// (k·r + i) mod n, i < r, are read; the others keep their last reading.
#[derive(Clone, Debug)]
pub struct BusReadings {
    reads: usize,
    held: Vec<JointState>,
    /// Tick each joint was last read at.
    read_at: Vec<u64>,
}

impl BusReadings {
    /// `reads` of `servos` a tick, every reading taken from `now` at tick 0.
    pub fn new(reads: usize, now: &[JointState]) -> Self {
        BusReadings {
            reads: reads.clamp(1, now.len().max(1)),
            held: now.to_vec(),
            read_at: vec![0; now.len()],
        }
    }

    /// Tick k's reads from the servos' state `now`; the readings into `out`.
    pub fn read(&mut self, k: u64, now: &[JointState], out: &mut [JointState]) {
        let n = self.held.len();
        for i in 0..self.reads {
            let j = ((k as usize).wrapping_mul(self.reads) + i) % n;
            self.held[j] = now[j];
            self.read_at[j] = k;
        }
        out.copy_from_slice(&self.held);
    }

    /// How many ticks old joint j's reading is at tick k.
    pub fn age(&self, j: usize, k: u64) -> u64 {
        k - self.read_at[j]
    }
}

/// The T265's stream as `robot` sensing gives it: each sample [`t265::LATENCY_TICKS`] late,
/// with white noise and a drifting offset on its velocities, from a generator of the run's seed.
#[derive(Clone, Debug)]
pub struct CameraModel {
    rng: ChaCha8Rng,
    late: std::collections::VecDeque<PoseSample>,
    drift: [f64; 6],
}

impl CameraModel {
    /// The camera of a run seeded `seed`.
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0x7265); // its own stream: the babbling's are the increments
        CameraModel {
            rng,
            late: std::collections::VecDeque::with_capacity(t265::LATENCY_TICKS + 1),
            drift: [0.0; 6],
        }
    }

    /// What the camera reports at a tick whose true sample is `truth`, `dt` s after the last.
    pub fn sample(&mut self, truth: PoseSample, dt: f64) -> PoseSample {
        self.late.push_back(truth);
        let mut s = if self.late.len() > t265::LATENCY_TICKS {
            self.late.pop_front().expect("not empty")
        } else {
            *self.late.front().expect("not empty")
        };
        let mut normal = || -> f64 { StandardNormal.sample(&mut self.rng) };
        for i in 0..3 {
            self.drift[i] += t265::VELOCITY_DRIFT * dt.sqrt() * normal();
            self.drift[3 + i] += t265::ANGULAR_DRIFT * dt.sqrt() * normal();
        }
        for i in 0..3 {
            s.velocity[i] += self.drift[i] + t265::VELOCITY_NOISE * normal();
            s.angular_velocity[i] += self.drift[3 + i] + t265::ANGULAR_NOISE * normal();
        }
        s
    }
}
