//! What the feet do, from the simulator's ground truth (issue 17: "the legs are lifted higher"
//! as a number): per gait period and per leg, the foot's clearance (how high the lowest point of
//! its sphere rose above the ground under it), the share of the period it swung (no contact
//! force), and its stride (how far it moved horizontally over the period: one step's length in
//! a periodic gait, whatever the contacts chattered while it landed).
//!
//! ```no_run
//! let robot = hal::robot::RobotFile::load(std::path::Path::new("robots/phantomx.toml")).unwrap();
//! let mut sim = sim::Sim::new(&robot, sim::Terrain::Flat);
//! let mut feet = sim::feet::FootTracker::new(&sim);
//! let mut period = vec![sim::feet::LegPeriod::default(); 6];
//! let mut v = [0.0; 18];
//! for k in 1..=1250 {
//!     sim::tripod::command(sim.time(), &mut v);
//!     sim.step_command(&v);
//!     feet.observe(&sim);
//!     if k % 125 == 0 {
//!         feet.end_period(&mut period);
//!     }
//! }
//! println!("L1 lifted {:.1} cm", 100.0 * period[0].clearance_m);
//! ```

use crate::Sim;
use serde::Serialize;

/// One leg over one gait period.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LegPeriod {
    /// The highest the foot's lowest point rose above the ground under it, m.
    pub clearance_m: f64,
    /// Share of the period's ticks without a contact force on the foot.
    pub swing_share: f64,
    /// Horizontal distance from the foot's place at the period's start to its place at the
    /// end, m.
    pub stride_m: f64,
}

/// Per leg, what the feet did since the last period's end.
#[derive(Clone, Debug)]
pub struct FootTracker {
    radius: f64,
    legs: Vec<LegTrack>,
}

#[derive(Clone, Copy, Debug, Default)]
struct LegTrack {
    highest: f64,
    ticks: u32,
    swing_ticks: u32,
    /// Where the foot was when the period began (None before the first observation).
    start: Option<[f64; 2]>,
    last: [f64; 2],
}

impl FootTracker {
    /// A tracker for `sim`'s robot; nothing observed yet.
    pub fn new(sim: &Sim) -> Self {
        let legs = sim.robot().legs.len();
        FootTracker {
            radius: sim.robot().links.foot_radius,
            legs: vec![LegTrack::reset(); legs],
        }
    }

    /// The feet after one step.
    pub fn observe(&mut self, sim: &Sim) {
        let terrain = sim.terrain();
        for (leg, t) in self.legs.iter_mut().enumerate() {
            let [x, y, z] = sim.foot_position(leg);
            let lift = z - self.radius - terrain.height_at(x, y);
            t.highest = t.highest.max(lift);
            t.ticks += 1;
            let loaded = sim.foot_contact(leg).is_some_and(|c| c.force[2] > 0.0);
            t.swing_ticks += u32::from(!loaded);
            t.start.get_or_insert([x, y]);
            t.last = [x, y];
        }
    }

    /// Ends a period: each leg's figures into `out` (one per leg), and a new period begins.
    pub fn end_period(&mut self, out: &mut [LegPeriod]) {
        for (t, o) in self.legs.iter_mut().zip(out.iter_mut()) {
            let [x0, y0] = t.start.unwrap_or(t.last);
            *o = LegPeriod {
                clearance_m: if t.ticks > 0 { t.highest } else { 0.0 },
                swing_share: f64::from(t.swing_ticks) / f64::from(t.ticks.max(1)),
                stride_m: (t.last[0] - x0).hypot(t.last[1] - y0),
            };
            *t = LegTrack {
                start: Some(t.last),
                last: t.last,
                ..LegTrack::reset()
            };
        }
    }
}

impl LegTrack {
    fn reset() -> Self {
        LegTrack {
            highest: f64::NEG_INFINITY,
            ..LegTrack::default()
        }
    }
}

/// Per leg, the mean over the periods summed into it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FeetSummary {
    /// Periods summed.
    pub periods: u32,
    /// Per leg, the mean clearance per period, m.
    pub clearance_m: Vec<f64>,
    /// Per leg, the mean swing share.
    pub swing_share: Vec<f64>,
    /// Per leg, the mean stride per period, m.
    pub stride_m: Vec<f64>,
    /// The mean over the legs of `clearance_m`.
    pub mean_clearance_m: f64,
    /// The mean over the legs of `swing_share`.
    pub mean_swing_share: f64,
    /// The mean over the legs of `stride_m`.
    pub mean_stride_m: f64,
}

impl FeetSummary {
    /// This summary and `later`'s periods together, as if summed into one.
    pub fn merged(&self, later: &FeetSummary) -> FeetSummary {
        if self.periods == 0 {
            return later.clone();
        }
        if later.periods == 0 {
            return self.clone();
        }
        let (a, b) = (f64::from(self.periods), f64::from(later.periods));
        let mix = |x: &[f64], y: &[f64]| -> Vec<f64> {
            x.iter()
                .zip(y)
                .map(|(x, y)| (x * a + y * b) / (a + b))
                .collect()
        };
        let mut out = FeetSummary {
            periods: self.periods + later.periods,
            clearance_m: mix(&self.clearance_m, &later.clearance_m),
            swing_share: mix(&self.swing_share, &later.swing_share),
            stride_m: mix(&self.stride_m, &later.stride_m),
            ..FeetSummary::default()
        };
        out.means();
        out
    }

    fn means(&mut self) {
        let n = self.clearance_m.len().max(1) as f64;
        self.mean_clearance_m = self.clearance_m.iter().sum::<f64>() / n;
        self.mean_swing_share = self.swing_share.iter().sum::<f64>() / n;
        self.mean_stride_m = self.stride_m.iter().sum::<f64>() / n;
    }

    /// Adds one period.
    pub fn add(&mut self, period: &[LegPeriod]) {
        let n = period.len();
        if self.clearance_m.len() != n {
            *self = FeetSummary {
                clearance_m: vec![0.0; n],
                swing_share: vec![0.0; n],
                stride_m: vec![0.0; n],
                ..FeetSummary::default()
            };
        }
        let p = f64::from(self.periods);
        let mean = |old: f64, new: f64| (old * p + new) / (p + 1.0);
        for (leg, l) in period.iter().enumerate() {
            self.clearance_m[leg] = mean(self.clearance_m[leg], l.clearance_m);
            self.swing_share[leg] = mean(self.swing_share[leg], l.swing_share);
            self.stride_m[leg] = mean(self.stride_m[leg], l.stride_m);
        }
        self.periods += 1;
        self.means();
    }
}
