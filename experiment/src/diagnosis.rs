//! What a navigation did, for telling a good seed from a bad one (issues 17 and 18): the shape
//! of the gait and the coupling the models found, which way eq. 7 moved the lift, and the
//! course the robot took.

use gait::Controller;
use gait::reference::Pose2;
use serde::Serialize;
use std::f64::consts::PI;

/// The shape of a gait u (N·C: joint n's weight for phase segment c), for the diagnosis of
/// issue 17: how much each joint's command swings over a period, how much of the gait sits at
/// `clip_gait`'s bound, and which way eq. 7 moves the lift when the robot is too slow.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct GaitShape {
    /// Mean over the legs of max_c u − min_c u, the femur's: its lift in command units.
    pub femur_span: f64,
    /// The same for the coxa: its sweep.
    pub coxa_span: f64,
    /// Share of u's entries at the clip's bound (|u| ≥ 0.999; none without the clip).
    pub at_clip: f64,
    /// Eq. 7's step on the femur span per unit of heading-velocity error (y_ref − x* = s_ref
    /// in every segment, no other error), by the newest model: positive, a robot that is too
    /// slow lifts its feet higher.
    pub femur_span_per_heading_error: f64,
    /// The coupling the active models found between heading velocity and each joint's phase:
    /// ∂(period-mean heading velocity)/∂u[n, c], their mean, one row of C per joint, (m/s) per
    /// command unit. Eq. 7 steps the gait along it when the robot is too slow.
    pub heading_coupling: Vec<Vec<f64>>,
    /// Its Euclidean norm: how much faster the models expect the robot to walk per unit step.
    pub heading_coupling_norm: f64,
    /// How far eq. 7 has taken the active models' gaits from where each was babbled: the mean
    /// of |uᵢ − u'ᵢ| over their entries, and its largest entry (command units; babbling spans
    /// about ±2σ_b around u'ᵢ, the region the linear fit was made in).
    pub excursion_mean: f64,
    /// See `excursion_mean`.
    pub excursion_max: f64,
}

/// Mean over legs of max_c u − min_c u for `joint` (0 coxa, 1 femur, 2 tibia) of gait `u`.
fn span(u: &[f64], (n, c): (usize, usize), joint: usize) -> f64 {
    let legs = n / 3;
    let leg_span = |leg: usize| {
        let row = &u[(3 * leg + joint) * c..(3 * leg + joint + 1) * c];
        let hi = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = row.iter().copied().fold(f64::INFINITY, f64::min);
        hi - lo
    };
    (0..legs).map(leg_span).sum::<f64>() / legs.max(1) as f64
}

/// Eq. 7's step Wᵀe of `model` for error `e` (M·C), N·C entries.
fn eq7_step(model: &gait::ForwardModel, e: &[f64]) -> Vec<f64> {
    let (n, _, c) = model.sizes();
    let mut step = vec![0.0; n * c];
    model.transpose_times(e, &mut step);
    step
}

/// How a step `g` (N·C) changes the femur span of gait `u`, per unit step.
fn femur_span_push(u: &[f64], g: &[f64], (n, c): (usize, usize)) -> f64 {
    let h = 1e-3;
    let moved: Vec<f64> = u.iter().zip(g).map(|(x, g)| x + h * g).collect();
    (span(&moved, (n, c), 1) - span(u, (n, c), 1)) / h
}

impl GaitShape {
    /// The shape of `ctl`'s current gait.
    pub fn of(ctl: &Controller) -> GaitShape {
        let (n, m, c) = ctl.sizes();
        let u = ctl.gait();
        let at_clip = if ctl.preset().clip_gait {
            u.iter().filter(|x| x.abs() >= 0.999).count() as f64 / u.len() as f64
        } else {
            0.0
        };
        let push = ctl.models().last().map_or(0.0, |model| {
            let mut e = vec![0.0; m * c];
            e[gait::sensors::HEAD * c..(gait::sensors::HEAD + 1) * c].fill(1.0);
            femur_span_push(u, &eq7_step(model, &e), (n, c))
        });
        let coupling = heading_coupling(ctl);
        let (excursion_mean, excursion_max) = excursion(ctl);
        GaitShape {
            excursion_mean,
            excursion_max,
            femur_span: span(u, (n, c), 1),
            coxa_span: span(u, (n, c), 0),
            at_clip,
            femur_span_per_heading_error: push,
            heading_coupling_norm: coupling.iter().map(|g| g * g).sum::<f64>().sqrt(),
            heading_coupling: coupling.chunks(c).map(<[f64]>::to_vec).collect(),
        }
    }
}

/// (mean, max) of |uᵢ − u'ᵢ| over the active models' entries.
fn excursion(ctl: &Controller) -> (f64, f64) {
    let (mut sum, mut max, mut count) = (0.0, 0.0f64, 0usize);
    for i in ctl.active_models() {
        let state = &ctl.model_states()[i];
        for (u, b) in state.u.iter().zip(ctl.models()[i].base_gait()) {
            sum += (u - b).abs();
            max = max.max((u - b).abs());
            count += 1;
        }
    }
    (sum / count.max(1) as f64, max)
}

/// ∂(period-mean heading velocity)/∂u (N·C), the mean over the active models: Wᵀe with e the
/// heading rows at 1/C, since each model predicts f(u) linearly in u.
fn heading_coupling(ctl: &Controller) -> Vec<f64> {
    let (n, m, c) = ctl.sizes();
    let mut mean = vec![0.0; n * c];
    let active = ctl.active_models();
    let mut e = vec![0.0; m * c];
    e[gait::sensors::HEAD * c..(gait::sensors::HEAD + 1) * c].fill(1.0 / c as f64);
    for i in active.clone() {
        for (out, g) in mean.iter_mut().zip(eq7_step(&ctl.models()[i], &e)) {
            *out += g / active.len() as f64;
        }
    }
    mean
}

/// Which way eq. 7 moved the lift over a run, by the modalities whose errors drove it: at each
/// AIC update, the newest model's step on the femur span from the heading error alone, from
/// the other pose modalities (side velocity, roll, pitch, yaw rate) and from the 18 efforts,
/// with the errors as eq. 7 takes them (`meanref`: y_ref − the segments' mean x*, over s_ref).
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct LiftPush {
    /// AIC updates summed.
    pub updates: u64,
    /// Mean change of the femur span per update from the heading error's step alone.
    pub heading: f64,
    /// The same from side velocity, roll, pitch and yaw rate.
    pub other_pose: f64,
    /// The same from the joint efforts.
    pub efforts: f64,
}

impl LiftPush {
    /// One AIC update of `ctl` toward `y_ref`: every model of the ensemble steps its own gait
    /// by its own errors, and the gait run is their mean.
    pub fn add(&mut self, ctl: &Controller, y_ref: &[f64]) {
        let models = ctl.models();
        let active = ctl.active_models();
        if active.is_empty() {
            return;
        }
        let (n, m, c) = ctl.sizes();
        let kappa = ctl.params().kappa_u;
        let groups = [
            0..1,
            1..gait::sensors::POSE_MODALITIES,
            gait::sensors::POSE_MODALITIES..m,
        ];
        let mut pushes = [0.0; 3];
        let mut all = vec![0.0; m * c];
        for (push, group) in pushes.iter_mut().zip(groups) {
            // Each model's gait stepped by this group's errors alone, clipped as eq. 7 clips,
            // then averaged as Line 15 does: the femur span that makes against the gait run.
            let mut mean = vec![0.0; n * c];
            for i in active.clone() {
                let state = &ctl.model_states()[i];
                gait::aic::reference_error(ctl.params(), &state.x_star, y_ref, c, &mut all);
                let mut e = vec![0.0; m * c];
                e[group.start * c..group.end * c]
                    .copy_from_slice(&all[group.start * c..group.end * c]);
                let step = eq7_step(&models[i], &e);
                let base = models[i].base_gait();
                for (j, out) in mean.iter_mut().enumerate() {
                    let stepped = ctl.params().bound(state.u[j] + kappa * step[j], base[j]);
                    *out += stepped / active.len() as f64;
                }
            }
            *push = span(&mean, (n, c), 1) - span(ctl.gait(), (n, c), 1);
        }
        let p = self.updates as f64;
        let mean = |old: f64, new: f64| (old * p + new) / (p + 1.0);
        self.heading = mean(self.heading, pushes[0]);
        self.other_pose = mean(self.other_pose, pushes[1]);
        self.efforts = mean(self.efforts, pushes[2]);
        self.updates += 1;
    }
}

/// What went wrong with a course, if anything, in the order it is judged.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum CourseVerdict {
    /// Toward the goal.
    #[default]
    Forward,
    /// Half the periods or more moved the body less than [`Course::STALL_M`].
    Stalled,
    /// The heading turned a whole turn or more, net.
    Circling,
    /// Half the moving periods or more went backward: more than 135° off the body's heading,
    /// while it may well face the goal.
    Reversed,
    /// Half the moving periods or more went sideways: 45° to 135° off the body's heading.
    Sideways,
    /// It ended further from the goal than it began.
    Backward,
}

/// One minute of a course.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct MinuteOfCourse {
    /// Distance made toward the goal in this minute, m.
    pub toward_goal_m: f64,
    /// The newest model's free energy (eq. 4 without constants), mean over this minute's AIC
    /// updates.
    pub free_energy: f64,
    /// |heading error toward the goal| at the minute's end, degrees.
    pub heading_error_deg: f64,
    /// The models' surprise at the minute's end: the median over the lifelong window of the
    /// best model's prediction error, × what the models expect (None: not yet measured).
    pub surprise: Option<f64>,
}

/// The course a navigation took, ground truth sampled once per gait period: for telling a
/// seed that walks from one that stalls, circles or walks sideways, and when it went wrong.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct Course {
    /// Gait periods sampled.
    pub periods: u64,
    /// Share of periods in which the body moved less than [`Course::STALL_M`].
    pub stalled_share: f64,
    /// Share of the moving periods whose travel was 45° to 135° off the body's heading.
    pub sideways_share: f64,
    /// Share of the moving periods whose travel was more than 135° off it: walking backward.
    pub reversed_share: f64,
    /// Share of the moving periods that ended further from the goal than they began.
    pub away_share: f64,
    /// Net turn of the heading, whole turns, counter-clockwise positive.
    pub net_turns: f64,
    /// Mean |heading error toward the goal| over the periods, degrees.
    pub heading_error_deg: f64,
    /// What went wrong, if anything.
    pub verdict: CourseVerdict,
    /// Minute by minute.
    pub minutes: Vec<MinuteOfCourse>,
}

impl Course {
    /// A period in which the body moves less than this (m) is stalled: 4 mm/s at T = 1.25 s,
    /// a fifth of the paper's walking speed.
    pub const STALL_M: f64 = 0.005;
}

/// Builds a [`Course`] tick by tick.
#[derive(Clone, Debug)]
pub struct CourseLog {
    goal: (f64, f64),
    period_ticks: u64,
    minute_ticks: u64,
    last: Pose2,
    minute_start: Pose2,
    moving: u64,
    stalled: u64,
    sideways: u64,
    reversed: u64,
    away: u64,
    turned: f64,
    heading_error_sum: f64,
    free_energy: (f64, u64),
    course: Course,
}

/// The angle from the heading to the goal, rad.
pub(super) fn heading_error(p: Pose2, g: (f64, f64)) -> f64 {
    gait::reference::wrap_angle((g.1 - p.y).atan2(g.0 - p.x) - p.heading)
}

/// Distance from the pose to `g`, m.
pub(super) fn distance(a: Pose2, g: (f64, f64)) -> f64 {
    (g.0 - a.x).hypot(g.1 - a.y)
}

impl CourseLog {
    /// From the start pose toward `goal` (both in the world frame).
    pub fn new(start: Pose2, goal: (f64, f64), period_ticks: u64, minute_ticks: u64) -> Self {
        CourseLog {
            goal,
            period_ticks,
            minute_ticks,
            last: start,
            minute_start: start,
            moving: 0,
            stalled: 0,
            sideways: 0,
            reversed: 0,
            away: 0,
            turned: 0.0,
            heading_error_sum: 0.0,
            free_energy: (0.0, 0),
            course: Course::default(),
        }
    }

    /// An AIC update's free energy.
    pub fn update(&mut self, free_energy: f64) {
        self.free_energy.0 += free_energy;
        self.free_energy.1 += 1;
    }

    /// Tick `i` (from 1) of the navigation ended at `pose`, the models' surprise then.
    pub fn tick(&mut self, i: u64, pose: Pose2, surprise: Option<f64>) {
        if i.is_multiple_of(self.period_ticks) {
            self.period(pose);
        }
        if i.is_multiple_of(self.minute_ticks) {
            let (sum, count) = std::mem::take(&mut self.free_energy);
            self.course.minutes.push(MinuteOfCourse {
                toward_goal_m: distance(self.minute_start, self.goal) - distance(pose, self.goal),
                free_energy: if count == 0 {
                    f64::NAN
                } else {
                    sum / count as f64
                },
                heading_error_deg: heading_error(pose, self.goal).abs().to_degrees(),
                surprise,
            });
            self.minute_start = pose;
        }
    }

    fn period(&mut self, pose: Pose2) {
        let (dx, dy) = (pose.x - self.last.x, pose.y - self.last.y);
        self.course.periods += 1;
        self.turned += gait::reference::wrap_angle(pose.heading - self.last.heading);
        self.heading_error_sum += heading_error(pose, self.goal).abs().to_degrees();
        if dx.hypot(dy) < Course::STALL_M {
            self.stalled += 1;
        } else {
            self.moving += 1;
            let off = gait::reference::wrap_angle(dy.atan2(dx) - pose.heading).abs();
            let (quarter, three) = (PI / 4.0, 3.0 * PI / 4.0);
            self.sideways += u64::from(off > quarter && off <= three);
            self.reversed += u64::from(off > three);
            self.away += u64::from(distance(pose, self.goal) > distance(self.last, self.goal));
        }
        self.last = pose;
    }

    /// The course, judged; `toward_goal_m` is the run's distance made toward the goal.
    pub fn finish(mut self, toward_goal_m: f64) -> Course {
        let share = |k: u64, of: u64| if of == 0 { 0.0 } else { k as f64 / of as f64 };
        let c = &mut self.course;
        c.stalled_share = share(self.stalled, c.periods);
        c.sideways_share = share(self.sideways, self.moving);
        c.reversed_share = share(self.reversed, self.moving);
        c.away_share = share(self.away, self.moving);
        c.net_turns = self.turned / (2.0 * PI);
        c.heading_error_deg = self.heading_error_sum / c.periods.max(1) as f64;
        c.verdict = if c.stalled_share >= 0.5 {
            CourseVerdict::Stalled
        } else if c.net_turns.abs() >= 1.0 {
            CourseVerdict::Circling
        } else if c.reversed_share >= 0.5 {
            CourseVerdict::Reversed
        } else if c.sideways_share >= 0.5 {
            CourseVerdict::Sideways
        } else if toward_goal_m < 0.0 {
            CourseVerdict::Backward
        } else {
            CourseVerdict::Forward
        };
        self.course
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ten minutes of a course from the origin toward (50, 0): a pose per tick from `at(t)`
    /// (t in seconds), 100 ticks a second, 125 a period.
    fn course(at: impl Fn(f64) -> Pose2) -> Course {
        let mut log = CourseLog::new(at(0.0), (50.0, 0.0), 125, 6000);
        for i in 1..=60_000u64 {
            log.tick(i, at(i as f64 / 100.0), None);
        }
        let end = at(600.0);
        log.finish(50.0 - distance(end, (50.0, 0.0)))
    }

    fn pose(x: f64, y: f64, heading: f64) -> Pose2 {
        Pose2 { x, y, heading }
    }

    #[test]
    fn each_way_of_going_wrong_gets_its_verdict() {
        let forward = course(|t| pose(0.05 * t, 0.0, 0.0));
        assert_eq!(forward.verdict, CourseVerdict::Forward);
        assert_eq!((forward.periods, forward.minutes.len()), (480, 10));
        let made: f64 = forward.minutes.iter().map(|m| m.toward_goal_m).sum();
        assert!((made - 30.0).abs() < 1e-9, "the minutes add up: {made}");
        // Facing the goal while walking away from it.
        let reversed = course(|t| pose(-0.02 * t, 0.0, 0.0));
        assert_eq!(reversed.verdict, CourseVerdict::Reversed);
        assert!(reversed.away_share > 0.99 && reversed.heading_error_deg < 1e-9);
        // Crab-walking toward the goal: sideways, though it gets there.
        let sideways = course(|t| pose(0.05 * t, 0.0, std::f64::consts::FRAC_PI_2));
        assert_eq!(sideways.verdict, CourseVerdict::Sideways);
        // A circle of 1 m radius every 100 s, heading along it: six turns in ten minutes.
        let w = 2.0 * PI / 100.0;
        let circling = course(|t| pose((w * t).sin(), 1.0 - (w * t).cos(), w * t));
        assert_eq!(circling.verdict, CourseVerdict::Circling);
        assert!(
            (circling.net_turns - 6.0).abs() < 1e-6,
            "{}",
            circling.net_turns
        );
        let stalled = course(|t| pose(0.001 * t, 0.0, 0.0));
        assert_eq!(stalled.verdict, CourseVerdict::Stalled);
        assert!(stalled.stalled_share > 0.99);
        let backward = course(|t| pose(-0.02 * t, 0.0, PI));
        assert_eq!(backward.verdict, CourseVerdict::Backward);
    }
}
