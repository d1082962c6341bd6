//! Lifelong learning on site (docs/DESIGN.md §3, "Lifelong learning"): how surprised the
//! models are, gait period by gait period, against what they expect; the rule that turns a
//! sustained surprise into an increment; each model's recent evidence, which weighs the
//! situations in Line 15; and the shelf of the models' gaits at calm moments, which a situation
//! goes back to when the world changes under it.
//!
//! What the models expect is measured, not assumed: after a bootstrap model joins and the gait
//! settles, the squared prediction errors of `calibrate_periods` periods set, per modality, the
//! scale the later errors are read against (on the ground the models were learned on; a
//! checkpoint carries it). A period's surprise is the best model's mean normalised error over
//! the modalities, relative to the same over the calibration: 1 where nothing changed.

use crate::preset::Lifelong;
use serde::{Deserialize, Serialize};

/// The longest window the rule takes a median over.
pub const MAX_WINDOW: usize = Lifelong::MAX_WINDOW;

/// Why an on-site increment started.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Notice {
    /// The window's median surprise that started it, × the surprise of the calm periods before
    /// (its slow baseline).
    pub surprise: f64,
    /// That baseline: the calm periods' surprise, × what the models expect.
    pub baseline: f64,
    /// The modality the best model mispredicted most, relative to what it expects.
    pub modality: u32,
    /// That modality's error, × what it expects.
    pub modality_surprise: f64,
    /// What the controller does about it: recall situation `j` it learned before (0: the
    /// bootstrap's models, `j`: on-site model j) for a trial, or (None) learn a new model.
    pub recall: Option<u32>,
}

/// What the controller could do about a change now (`Rule::period`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Room {
    /// Nothing: not deployed, a model awaited, or B_MAX reached with nothing to recall.
    Nothing,
    /// Learn a new model: within `min_gap_periods` of the last increment's start, not yet.
    Learn,
    /// Recall a situation learned before (no gap: a trial costs no model).
    Recall,
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "surprise {:.2}× the calm periods' ({:.2}× what the models expect; worst: {}, {:.1}×)",
            self.surprise,
            self.baseline,
            crate::sensors::sensor_name(self.modality as usize),
            self.modality_surprise
        )?;
        match self.recall {
            Some(0) => f.write_str("; recalls the bootstrap's models for a trial"),
            Some(j) => write!(f, "; recalls on-site model {j} for a trial"),
            None => f.write_str("; learns a new model on site"),
        }
    }
}

/// The decision: one surprise per period in, whether an increment starts out. Pure; the
/// controller adds the budget and the stage.
///
/// A change counts once the median of the last W periods exceeds `trigger` × the surprise of
/// the calm periods before it for `sustain_periods` periods in a row, so a change shorter than
/// W/2 periods never counts. The calm periods' surprise is a slow average (over
/// `baseline_periods`) of the medians below `release` × it: the slow drift of a gait that eq. 7
/// moves away from where its models were fitted is followed, a change is not.
/// After it counts, nothing counts again until the surprise falls below `release` or a model
/// joins (hysteresis), nor within `min_gap_periods` of the last start.
///
/// ```
/// use gait::lifelong::Rule;
/// let p = gait::preset::Lifelong { window_periods: 4, sustain_periods: 2, min_gap_periods: 0, ..Default::default() };
/// let mut rule = Rule::new(p.window_periods as usize);
/// let starts: Vec<bool> = [1.0, 1.0, 1.0, 1.0, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0]
///     .iter()
///     .map(|&s| rule.period(s, &p, gait::lifelong::Room::Learn).is_some())
///     .collect();
/// // The median of 4 passes 2.5 at the 2nd high period; two in a row start one increment, once.
/// assert_eq!(starts.iter().filter(|&&s| s).count(), 1);
/// assert!(starts[6]);
/// ```
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Rule {
    window: Vec<f64>,
    head: usize,
    filled: usize,
    above: u32,
    armed: bool,
    since_start: Option<u64>,
    /// The calm periods' surprise (1: as over the calibration).
    #[serde(default = "as_calibrated")]
    calm: f64,
}

fn as_calibrated() -> f64 {
    1.0
}

impl Rule {
    /// A rule over the last `window` periods (1 to [`MAX_WINDOW`]).
    pub fn new(window: usize) -> Self {
        Rule {
            window: vec![0.0; window.clamp(1, MAX_WINDOW)],
            head: 0,
            filled: 0,
            above: 0,
            armed: true,
            since_start: None,
            calm: 1.0,
        }
    }

    /// One period's surprise; the window's median (× the calm periods') when the change counts
    /// now. `room`: what the controller could do about it (stage, budget, what it learned).
    pub fn period(&mut self, surprise: f64, p: &Lifelong, room: Room) -> Option<f64> {
        let w = self.window.len();
        self.window[self.head] = surprise;
        self.head = (self.head + 1) % w;
        self.filled = (self.filled + 1).min(w);
        self.since_start = self.since_start.map(|n| n + 1);
        let ratio = self.median()? / self.calm;
        if ratio < p.release {
            self.calm += (ratio - 1.0) * self.calm / f64::from(p.baseline_periods);
        }
        if !self.armed {
            self.armed = ratio < p.release;
            return None;
        }
        self.above = if ratio > p.trigger { self.above + 1 } else { 0 };
        let gap = self
            .since_start
            .is_none_or(|n| n >= u64::from(p.min_gap_periods));
        let may = match room {
            Room::Nothing => false,
            Room::Learn => gap,
            Room::Recall => true,
        };
        if self.above >= p.sustain_periods && may {
            self.armed = false;
            self.above = 0;
            if room == Room::Learn {
                self.since_start = Some(0);
            }
            return Some(ratio);
        }
        None
    }

    /// The calm periods' surprise, × what the models expect.
    pub fn calm(&self) -> f64 {
        self.calm
    }

    /// The median of the window, once it is full.
    pub fn median(&self) -> Option<f64> {
        let w = self.window.len();
        if self.filled < w {
            return None;
        }
        let mut sorted = [0.0; MAX_WINDOW];
        sorted[..w].copy_from_slice(&self.window);
        sorted[..w].sort_unstable_by(f64::total_cmp);
        Some(if w % 2 == 1 {
            sorted[w / 2]
        } else {
            0.5 * (sorted[w / 2 - 1] + sorted[w / 2])
        })
    }

    /// A model joined: the count starts again, armed, from an empty window.
    pub fn rearm(&mut self) {
        self.armed = true;
        self.above = 0;
        self.filled = 0;
    }
}

/// The models' prediction errors, watched: per period, per model and modality, calibrated
/// against what they expect; the rule; each model's recent misfit (its evidence, inverted).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Watch {
    m: usize,
    /// This period, per model × modality: Σ over updates of the mean over segments of
    /// (y − f(ū))², and how many updates sensed it.
    sum: Vec<f64>,
    count: Vec<u32>,
    /// Per modality, the squared error the models expect; empty until calibrated.
    expected: Vec<f64>,
    /// The calibration so far, per model × modality: the sum of period means.
    calibration: Vec<f64>,
    calibrated_periods: u32,
    settle_left: u32,
    /// The best model's normalised error over the calibration: what a period's is read against.
    baseline: f64,
    /// Per model, its recent normalised error (exponential average over `evidence_periods`).
    misfit: Vec<f64>,
    /// The last period's surprise.
    surprise: f64,
    rule: Rule,
}

impl Watch {
    /// Room for `models` models of `m` modalities, the rule over `window` periods.
    pub fn new(m: usize, models: usize, window: usize) -> Self {
        let mut w = Watch {
            m,
            sum: Vec::new(),
            count: Vec::new(),
            expected: Vec::new(),
            calibration: Vec::new(),
            calibrated_periods: 0,
            settle_left: 0,
            baseline: 1.0,
            misfit: Vec::new(),
            surprise: 0.0,
            rule: Rule::new(window),
        };
        w.make_room(models);
        w.expected.reserve(m);
        w
    }

    /// Room for `models` models (a restored watch under a larger budget); allocates.
    pub fn make_room(&mut self, models: usize) {
        let cells = models * self.m;
        if self.sum.len() < cells {
            self.sum.resize(cells, 0.0);
            self.count.resize(cells, 0);
            self.calibration.resize(cells, 0.0);
            self.misfit.resize(models, 0.0);
        }
    }

    /// The rule over `window` periods (a restored watch under a preset with another window: the
    /// window starts empty, the calm periods' surprise is kept).
    pub fn set_window(&mut self, window: usize) {
        if self.rule.window.len() != window.clamp(1, MAX_WINDOW) {
            let calm = self.rule.calm;
            self.rule = Rule::new(window);
            self.rule.calm = calm;
        }
    }

    /// The sizes (modalities, models) it has room for.
    pub fn room(&self) -> (usize, usize) {
        (self.m, self.misfit.len())
    }

    /// Model `i`'s update: sensor embedding `y` and its prediction `f(ū)` (M·C, C a modality);
    /// modalities whose bit is set in `absent` were not sensed.
    pub fn add_update(&mut self, i: usize, y: &[f64], prediction: &[f64], c: usize, absent: u64) {
        for m in (0..self.m).filter(|&m| absent & (1 << m) == 0) {
            let sq: f64 = (m * c..(m + 1) * c)
                .map(|j| (y[j] - prediction[j]).powi(2))
                .sum();
            self.sum[i * self.m + m] += sq / c as f64;
            self.count[i * self.m + m] += 1;
        }
    }

    /// A period ended, with models `first..models` updated in it. The surprise counts toward
    /// an increment only when `room`; the notice when one starts.
    pub fn end_period(
        &mut self,
        first: usize,
        models: usize,
        p: &Lifelong,
        room: Room,
    ) -> Option<Notice> {
        let m = self.m;
        // Period means in place; a period with no update (babbling still) does not count.
        let mut any = false;
        for (s, n) in self.sum.iter_mut().zip(&mut self.count).take(models * m) {
            if *n > 0 {
                *s /= f64::from(*n);
                any = true;
            }
        }
        let notice = if !any || first >= models {
            None
        } else if self.settle_left > 0 {
            self.settle_left -= 1;
            None
        } else if self.expected.is_empty() {
            self.calibrate(first, models, p.calibrate_periods);
            None
        } else {
            self.judge(first, models, p, room)
        };
        self.sum.fill(0.0);
        self.count.fill(0);
        notice
    }

    fn calibrate(&mut self, first: usize, models: usize, periods: u32) {
        let m = self.m;
        for j in first * m..models * m {
            self.calibration[j] += self.sum[j];
        }
        self.calibrated_periods += 1;
        if self.calibrated_periods < periods {
            return;
        }
        let n = f64::from(self.calibrated_periods);
        for k in 0..m {
            let best = (first..models)
                .map(|i| self.calibration[i * m + k] / n)
                .fold(f64::INFINITY, f64::min);
            self.expected.push(best.max(1e-12));
        }
        self.baseline = 1.0;
        let mut best = f64::INFINITY;
        for i in first..models {
            let q = (0..m)
                .map(|k| self.calibration[i * m + k] / n / self.expected[k])
                .sum::<f64>()
                / m as f64;
            self.misfit[i] = q;
            best = best.min(q);
        }
        self.baseline = best;
        for q in &mut self.misfit[first..models] {
            *q /= best;
        }
    }

    fn judge(&mut self, first: usize, models: usize, p: &Lifelong, room: Room) -> Option<Notice> {
        let m = self.m;
        let a = 2.0 / (f64::from(p.evidence_periods) + 1.0);
        let (mut best, mut best_i) = (f64::INFINITY, first);
        for i in first..models {
            let cells = &self.sum[i * m..(i + 1) * m];
            let q = cells
                .iter()
                .zip(&self.expected)
                .map(|(s, e)| s / e)
                .sum::<f64>()
                / m as f64
                / self.baseline;
            let old = self.misfit[i];
            self.misfit[i] = if old > 0.0 { old + a * (q - old) } else { q };
            if q < best {
                (best, best_i) = (q, i);
            }
        }
        self.surprise = best;
        let median = self.rule.period(best, p, room)?;
        // The modality the best model mispredicted most, said only when the change counts.
        let cells = &self.sum[best_i * m..(best_i + 1) * m];
        let worst = cells
            .iter()
            .zip(&self.expected)
            .enumerate()
            .map(|(k, (s, e))| (k as u32, s / e / self.baseline))
            .fold((0, f64::NEG_INFINITY), |w, v| if v.1 > w.1 { v } else { w });
        Some(Notice {
            surprise: median,
            baseline: self.rule.calm(),
            modality: worst.0,
            modality_surprise: worst.1,
            recall: None,
        })
    }

    /// A model joined. A bootstrap's (`recalibrate`): what the models expect is measured again
    /// once the gait has settled. An on-site one: the expectation stays the first ground's,
    /// the gait settles, the rule is armed again.
    pub fn joined(&mut self, recalibrate: bool, p: &Lifelong) {
        self.settle_left = p.settle_periods;
        self.rule.rearm();
        if recalibrate {
            self.expected.clear();
            self.calibration.fill(0.0);
            self.calibrated_periods = 0;
            self.misfit.fill(0.0);
        }
    }

    /// Whether the window's median is below `release` × the calm periods': what the robot meets
    /// is explained again.
    pub fn is_calm(&self, p: &Lifelong) -> bool {
        self.rule
            .median()
            .is_some_and(|m| m < p.release * self.rule.calm())
    }

    /// A trial of a recalled situation ended: the rule is armed again on a fresh window.
    pub fn rearm(&mut self) {
        self.rule.rearm();
    }

    /// Whether what the models expect has been measured.
    pub fn calibrated(&self) -> bool {
        !self.expected.is_empty()
    }

    /// The last period's surprise (× what the models expect; 0 before calibration).
    pub fn surprise(&self) -> f64 {
        self.surprise
    }

    /// The window's median surprise, once full.
    pub fn median_surprise(&self) -> Option<f64> {
        self.rule.median()
    }

    /// The calm periods' surprise the rule reads the median against.
    pub fn calm_surprise(&self) -> f64 {
        self.rule.calm()
    }

    /// Per model, its recent normalised prediction error (1: as expected; 0: not yet judged).
    pub fn misfit(&self) -> &[f64] {
        &self.misfit
    }
}

/// Every model's gait uᵢ at two calm moments a window or two apart: when a change is noticed,
/// the models carrying the gait go back to the older, the gait they walked with before it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Shelf {
    /// Older, then newer: N·C per model, room for B_MAX.
    pub gaits: [Vec<f64>; 2],
    /// Models each holds.
    pub models: [usize; 2],
    /// Calm periods since the newer was taken.
    pub age: u32,
}

impl Shelf {
    /// Nothing shelved yet.
    pub fn is_empty(&self) -> bool {
        self.models == [0, 0]
    }

    /// Room for `room` models of N·C = `nc` entries.
    pub fn with_room(nc: usize, room: usize) -> Self {
        let g = vec![0.0; nc * room];
        Shelf {
            gaits: [g.clone(), g],
            models: [0, 0],
            age: 0,
        }
    }

    /// A calm period: every `window` of them the newer becomes the older and `states` the
    /// newer.
    pub fn calm_period(&mut self, states: &[crate::aic::ModelState], window: u32) {
        self.age += 1;
        if self.age < window && self.models[1] > 0 {
            return;
        }
        self.age = 0;
        self.gaits.swap(0, 1);
        self.models[0] = self.models[1];
        let nc = states.first().map_or(0, |s| s.u.len());
        for (i, s) in states.iter().enumerate() {
            self.gaits[1][i * nc..(i + 1) * nc].copy_from_slice(&s.u);
        }
        self.models[1] = states.len();
    }

    /// Models `range` go back to their gaits in the older (those it holds).
    pub fn restore(&self, states: &mut [crate::aic::ModelState], range: std::ops::Range<usize>) {
        for i in range.filter(|&i| i < self.models[0]) {
            let nc = states[i].u.len();
            states[i]
                .u
                .copy_from_slice(&self.gaits[0][i * nc..(i + 1) * nc]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> Lifelong {
        Lifelong {
            window_periods: 20,
            sustain_periods: 10,
            min_gap_periods: 100,
            ..Lifelong::default()
        }
    }

    fn starts(rule: &mut Rule, p: &Lifelong, surprises: impl Iterator<Item = f64>) -> Vec<usize> {
        surprises
            .enumerate()
            .filter_map(|(k, s)| rule.period(s, p, Room::Learn).map(|_| k))
            .collect()
    }

    #[test]
    fn a_sustained_change_starts_exactly_one_increment() {
        let p = params();
        let mut rule = Rule::new(20);
        let calm = std::iter::repeat_n(1.0, 50);
        let changed = (0..500).map(|k| 5.0 + (k % 3) as f64);
        let got = starts(&mut rule, &p, calm.chain(changed));
        // The median of 20 passes the trigger at the 10th changed period, 10 in a row from there.
        assert_eq!(got, vec![50 + 9 + 9]);
    }

    #[test]
    fn a_transient_change_starts_none() {
        let p = params();
        let mut rule = Rule::new(20);
        // Nine periods of a huge surprise (under W/2), calm before and after, three times.
        let once = || std::iter::repeat_n(1.0, 40).chain(std::iter::repeat_n(50.0, 9));
        let got = starts(
            &mut rule,
            &p,
            once().chain(once()).chain(once()).chain(once()),
        );
        assert!(got.is_empty(), "{got:?}");
        // Noise around what the models expect: none either.
        let noise = (0..2000).map(|k| 1.0 + ((k * 7919) % 13) as f64 / 8.0);
        assert!(starts(&mut rule, &p, noise).is_empty());
    }

    #[test]
    fn after_a_start_none_until_released_and_past_the_gap() {
        let p = params();
        let mut rule = Rule::new(20);
        let high = |n| std::iter::repeat_n(4.0, n);
        let low = |n| std::iter::repeat_n(1.0, n);
        // High, low long enough to release, high again: the second start waits for the gap.
        let got = starts(&mut rule, &p, high(40).chain(low(30)).chain(high(200)));
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!(got[0], 19 + 9);
        assert!(got[1] - got[0] >= 100, "{got:?}");
        // Without room nothing starts, and the count goes on: it starts once room comes.
        let mut rule = Rule::new(20);
        for s in high(60) {
            assert!(rule.period(s, &p, Room::Nothing).is_none());
        }
        assert!(rule.period(4.0, &p, Room::Learn).is_some());
    }

    #[test]
    fn a_recall_needs_no_gap_and_leaves_the_gap_of_the_last_increment() {
        let p = params();
        let mut rule = Rule::new(20);
        assert_eq!(starts(&mut rule, &p, std::iter::repeat_n(4.0, 40)).len(), 1);
        rule.rearm();
        // Within the gap a recall counts, a new model does not.
        let mut recall = (0..30).filter_map(|_| rule.period(4.0, &p, Room::Recall));
        assert!(recall.next().is_some());
        rule.rearm();
        let learned = (0..30)
            .filter_map(|_| rule.period(4.0, &p, Room::Learn))
            .count();
        assert_eq!(learned, 0, "still within min_gap_periods of the increment");
    }

    #[test]
    fn rearming_empties_the_window() {
        let p = params();
        let mut rule = Rule::new(20);
        assert_eq!(starts(&mut rule, &p, std::iter::repeat_n(4.0, 40)).len(), 1);
        rule.rearm();
        assert_eq!(rule.median(), None);
        // Still surprised after the join: it may start again, once past the gap.
        let got = starts(&mut rule, &p, std::iter::repeat_n(4.0, 200));
        assert_eq!(got.len(), 1, "{got:?}");
    }

    #[test]
    fn the_watch_calibrates_then_reads_errors_against_it() {
        let p = Lifelong {
            settle_periods: 2,
            calibrate_periods: 5,
            window_periods: 4,
            sustain_periods: 2,
            min_gap_periods: 0,
            ..Lifelong::default()
        };
        let (m, c) = (2, 2);
        let mut w = Watch::new(m, 2, p.window_periods as usize);
        let y = [0.0; 4];
        // Model 0 errs by 0.1 per entry on modality 0 and 1.0 on modality 1; model 1 by twice that.
        let period = |w: &mut Watch, scale: f64, room: bool| {
            for _ in 0..4 {
                w.add_update(0, &y, &[0.1 * scale, 0.1 * scale, scale, scale], c, 0);
                w.add_update(1, &y, &[0.2, 0.2, 2.0, 2.0], c, 0);
            }
            w.end_period(0, 2, &p, if room { Room::Learn } else { Room::Nothing })
        };
        w.joined(true, &p);
        for _ in 0..7 {
            assert_eq!(period(&mut w, 1.0, true), None);
        }
        assert!(w.calibrated());
        assert_eq!(period(&mut w, 1.0, true), None);
        assert!((w.surprise() - 1.0).abs() < 1e-12);
        assert!((w.misfit()[1] / w.misfit()[0] - 4.0).abs() < 1e-9);
        // Model 0 now errs 3× (9× squared): model 1 explains it better, at 4×.
        let notices: Vec<_> = (0..8).filter_map(|_| period(&mut w, 3.0, true)).collect();
        assert_eq!(notices.len(), 1);
        assert!((notices[0].surprise - 4.0).abs() < 1e-9, "{notices:?}");
    }
}
