//! A preset: the paper's hyperparameter set H plus the algorithm variant and the bootstrapping
//! schedule. Plain data with serde derives; reading it from a file is the shell's job
//! (`services::files`), checking it is [`Preset::validate`].

use serde::{Deserialize, Serialize};
use std::fmt;

/// How eq. (7) forms its reference error (shared/DESIGN.md §3, "Variants").
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// The paper as written: per-segment error y_ref[m] − x*[m,d].
    Paper,
    /// The reference compared with the period mean of the estimate, (1/C) Σ_d x*[m,d].
    Meanref,
}

/// Sizes of the sensorimotor vectors: N motors, M sensor modalities.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct Sizes {
    /// Motors (N).
    #[serde(rename = "N")]
    pub n: usize,
    /// Sensors (M).
    #[serde(rename = "M")]
    pub m: usize,
}

/// The paper's H = (C, σ_y, σ_u, σ_x, κ_x, κ_u, s_head, s_side, s_yaw, s_other, b_planar,
/// b_turn), the CPG period T and tick Δt, and the two constants the paper leaves implicit.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Hyper {
    /// Phase segments (C).
    #[serde(rename = "C")]
    pub c: usize,
    /// The CPG period, s.
    #[serde(rename = "T")]
    pub t: f64,
    /// The tick Δt, s.
    pub dt: f64,
    /// σ_y (eq. 6).
    pub sigma_y: f64,
    /// σ_u (eqs. 6, 7).
    pub sigma_u: f64,
    /// σ_x (eq. 6).
    pub sigma_x: f64,
    /// κ_x (eq. 6).
    pub kappa_x: f64,
    /// κ_u (eq. 7).
    pub kappa_u: f64,
    /// s_ref of the heading velocity.
    pub s_ref_head: f64,
    /// s_ref of the side velocity.
    pub s_ref_side: f64,
    /// s_ref of the yaw rate.
    pub s_ref_yaw: f64,
    /// s_ref of every other modality.
    pub s_ref_other: f64,
    /// b_planar: bound of the planar velocity references, m/s.
    pub y_bound_planar: f64,
    /// b_turn: bound of the yaw-rate reference, rad/s.
    pub y_bound_turn: f64,
    /// g of step 3: the embedding's gain (1.0 in the paper's Algorithm 1).
    pub embedding_gain: f64,
    /// Within this distance (m) of the goal every reference is 0.
    pub goal_tolerance: f64,
}

/// The bootstrapping schedule of Section IV-B.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Bootstrap {
    /// B: babble-then-track increments before deploying.
    pub increments: u32,
    /// Samples (whole periods) babbled per increment.
    pub babble_periods: u32,
    /// Periods tracked per increment.
    pub track_periods: u32,
    /// σ_b: standard deviation of the babbling noise in normalised command units.
    pub babble_sigma: f64,
    /// λ of the ridge regression.
    pub ridge: f64,
}

/// Which modalities' reference errors drive eq. (7).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ControlModalities {
    /// All M, as the paper writes it.
    #[default]
    All,
    /// Only the 5 pose modalities (heading, side, roll, pitch, yaw): the joint efforts still
    /// inform the estimate (eq. 6) but do not steer the gait.
    Pose,
}

/// How the models are fitted (`bayes.regression`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Regression {
    /// Ridge with `bootstrap.ridge`, no posterior (the paper).
    #[default]
    Ridge,
    /// Bayesian: α, β per modality by the evidence; each model knows its own uncertainty.
    Evidence,
}

/// The prediction's precision in eq. (6) (`bayes.eq6`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// 1/σ_u everywhere (the paper).
    #[default]
    Fixed,
    /// 1/σ_u where the model was fitted, less where its predictive variance grows: per
    /// modality 1/σ_u · v_m(x̄)/v_m(ū).
    Predictive,
}

/// What eq. (7) descends (`bayes.eq7`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum GaitStep {
    /// The reference error at the mean prediction (the paper).
    #[default]
    Mean,
    /// The expected reference error under the predictive distribution: leaving the region the
    /// model knows costs what it does not know.
    Expected,
    /// The reference error weighted by the model's predictive precision at the gait, relative
    /// to its precision where it was fitted (per modality v_m(x̄)/v_m(u)): the step shrinks as
    /// the gait leaves the data, in units of what the data spanned.
    Precision,
}

/// How Line 15 combines the models' gaits (`bayes.ensemble`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Weighting {
    /// Equal weights inside `ensemble_window` (the paper, with the window).
    #[default]
    Equal,
    /// Every model, weighted by its predictive precision for the task at the gait being run.
    Precision,
}

/// The babbling noise's shape (`bayes.babbling`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Babbling {
    /// N(0, σ_b² I) (the paper).
    #[default]
    Gaussian,
    /// From the second increment: more along the directions the last model is least sure of,
    /// the same σ_b² per entry on average.
    Information,
}

/// Issue 28's options, each named and measured alone and together (docs/DESIGN.md §3,
/// "Models that know what they do not know"). Absent: all off, as the paper.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Bayes {
    /// ridge | evidence.
    pub regression: Regression,
    /// fixed | predictive.
    pub eq6: Precision,
    /// mean | expected.
    pub eq7: GaitStep,
    /// equal | precision.
    pub ensemble: Weighting,
    /// gaussian | information.
    pub babbling: Babbling,
}

impl Bayes {
    /// All off: the paper.
    pub fn is_off(&self) -> bool {
        *self == Bayes::default()
    }

    /// Whether an option uses the models' posteriors.
    pub fn uses_posterior(&self) -> bool {
        Bayes {
            regression: Regression::Ridge,
            ..*self
        } != Bayes::default()
    }

    /// The ridge λ a world model's provenance names: none for an evidence fit, whose λ is α/β
    /// per modality (its posterior says).
    pub fn ridge(&self, ridge: f64) -> Option<f64> {
        (self.regression == Regression::Ridge).then_some(ridge)
    }

    /// The fit the learner runs for a preset whose ridge is `ridge`.
    pub fn method(&self, ridge: f64) -> crate::regression::Method {
        match self.regression {
            Regression::Ridge => crate::regression::Method::Ridge(ridge),
            Regression::Evidence => crate::regression::Method::Evidence,
        }
    }
}

/// Lifelong learning on site (`[lifelong]`, docs/DESIGN.md §3, "Lifelong learning"): the
/// controller watches its models' prediction errors per gait period, starts an increment of its
/// own when a change is sustained, and weighs what it learned by its evidence for the situation
/// at hand. Absent: off (the models' errors are still watched, so a checkpoint carries what they
/// expect).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Lifelong {
    /// Start increments on site (`--lifelong`).
    pub enabled: bool,
    /// B_MAX: at most this many models in all; no increment starts beyond it.
    pub max_models: u32,
    /// Periods after a model joins before its errors count (the gait settles).
    pub settle_periods: u32,
    /// Periods whose errors set what the models expect.
    pub calibrate_periods: u32,
    /// The surprise is the median of the last W periods' (W ≤ 64): a change shorter than W/2
    /// periods never moves it.
    pub window_periods: u32,
    /// A surprise above this (× the calm periods' surprise) ...
    pub trigger: f64,
    /// ... for this many periods in a row starts an increment.
    pub sustain_periods: u32,
    /// "What the models expect" follows the calm periods' surprise over this many periods: the
    /// slow drift of the gait eq. 7 moves, not a change.
    pub baseline_periods: u32,
    /// After an increment starts, none starts again until the surprise has fallen below this
    /// or a model has joined.
    pub release: f64,
    /// Periods from one on-site increment's start to the next's, at least.
    pub min_gap_periods: u32,
    /// Periods of babbling an on-site increment takes.
    pub babble_periods: u32,
    /// Periods a situation learned before is given the gait for when a change is noticed
    /// (before a new model is learned): its models' evidence is then measured where its own
    /// gait runs.
    pub recall_periods: u32,
    /// How an on-site increment babbles: around the gait being run while eq. 7 goes on
    /// (`walking`), or around a frozen gait, as a bootstrap does (`still`).
    pub babble: OnSiteBabble,
    /// Each situation's weight in Line 15 is (L_best / L)^κ, L its models' recent normalised
    /// prediction error.
    pub sharpness: f64,
    /// Periods the recent prediction error of a model is averaged over (exponentially).
    pub evidence_periods: u32,
}

impl Default for Lifelong {
    fn default() -> Self {
        Lifelong {
            enabled: false,
            max_models: 6,
            settle_periods: 10,
            calibrate_periods: 40,
            window_periods: 20,
            trigger: 2.0,
            sustain_periods: 10,
            baseline_periods: 480,
            release: 1.5,
            min_gap_periods: 400,
            babble_periods: 300,
            recall_periods: 16,
            babble: OnSiteBabble::Walking,
            sharpness: 4.0,
            evidence_periods: 8,
        }
    }
}

impl Lifelong {
    /// The longest window the rule takes a median over.
    pub const MAX_WINDOW: usize = 64;

    /// As it ships.
    pub fn is_default(&self) -> bool {
        *self == Lifelong::default()
    }

    /// The models' room a controller needs: B_MAX when on, else the bootstrap's B.
    pub fn capacity(&self, increments: u32) -> usize {
        if self.enabled {
            self.max_models.max(increments) as usize
        } else {
            increments as usize
        }
    }

    fn validate(&self, increments: u32) -> Result<(), InvalidParam> {
        let at_least_one = [
            ("lifelong.calibrate_periods", self.calibrate_periods),
            ("lifelong.window_periods", self.window_periods),
            ("lifelong.sustain_periods", self.sustain_periods),
            ("lifelong.babble_periods", self.babble_periods),
            ("lifelong.evidence_periods", self.evidence_periods),
            ("lifelong.baseline_periods", self.baseline_periods),
            ("lifelong.recall_periods", self.recall_periods),
        ];
        for (key, value) in at_least_one {
            if value == 0 {
                return Err(bad(key, "at least 1", value));
            }
        }
        if self.window_periods > Self::MAX_WINDOW as u32 {
            return Err(bad(
                "lifelong.window_periods",
                "at most 64",
                self.window_periods,
            ));
        }
        if self.enabled && self.max_models < increments {
            return Err(bad(
                "lifelong.max_models",
                "at least bootstrap.increments (B_MAX counts the bootstrap's models)",
                self.max_models,
            ));
        }
        if !(self.release.is_finite() && self.release > 0.0 && self.release <= self.trigger) {
            return Err(bad(
                "lifelong.release",
                "a finite number > 0 and <= lifelong.trigger",
                self.release,
            ));
        }
        if !(self.sharpness.is_finite() && self.sharpness >= 0.0) {
            return Err(bad(
                "lifelong.sharpness",
                "a finite number >= 0",
                self.sharpness,
            ));
        }
        Ok(())
    }
}

/// How an on-site increment babbles (`lifelong.babble`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OnSiteBabble {
    /// ε around the gait being run; eq. 7 keeps tracking the reference.
    #[default]
    Walking,
    /// ε around the gait at the start, eq. 7 paused: a bootstrap's increment.
    Still,
}

/// A preset: the paper's hyperparameters H, the algorithm variant and the bootstrap schedule.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    /// Its name (a shipped name, or the file's).
    pub name: String,
    /// Free text: what it is for.
    #[serde(default)]
    pub description: String,
    /// The algorithm variant.
    pub variant: Variant,
    /// Clamp each model's gait uᵢ to [−1, 1] after its update.
    pub clip_gait: bool,
    /// Absent in a preset: `all`, as the paper.
    #[serde(default)]
    pub control_modalities: ControlModalities,
    /// Line 15 averages the gaits of the newest W models only, once there are more than W
    /// (absent: all of them, as the paper). The first model was babbled around the zero gait,
    /// where the robot barely moves; a window of 2 retires it at the third join.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ensemble_window: Option<u32>,
    /// Eq. 7 keeps each model's gait uᵢ within this distance (command units, per entry) of
    /// the gait it was babbled around, u'ᵢ: the region its linear fit was made in (absent:
    /// unbounded, as the paper). Applied before `clip_gait`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trust_radius: Option<f64>,
    /// What the models' own uncertainty is used for (absent: nothing, as the paper).
    #[serde(default, skip_serializing_if = "Bayes::is_off")]
    pub bayes: Bayes,
    /// Lifelong learning on site (absent: off).
    #[serde(default, skip_serializing_if = "Lifelong::is_default")]
    pub lifelong: Lifelong,
    /// Sizes.
    pub sizes: Sizes,
    /// The hyperparameters.
    pub hyper: Hyper,
    /// The bootstrap's schedule.
    pub bootstrap: Bootstrap,
}

/// A preset value outside what the algorithm can run with.
#[derive(Clone, Debug, PartialEq)]
pub struct InvalidParam {
    /// Dotted key as in the preset file, e.g. `hyper.sigma_y`.
    pub key: &'static str,
    /// What it must be.
    pub expected: &'static str,
    /// Its value.
    pub found: String,
}

impl fmt::Display for InvalidParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "key `{}`: expected {}, found {}",
            self.key, self.expected, self.found
        )
    }
}

impl std::error::Error for InvalidParam {}

impl Preset {
    /// P = round(T/Δt): ticks per gait period.
    pub fn period_ticks(&self) -> u32 {
        (self.hyper.t / self.hyper.dt).round() as u32
    }

    /// Checks every value against what the algorithm needs, naming the first bad key.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        let h = &self.hyper;
        let positive = [
            ("hyper.T", h.t),
            ("hyper.dt", h.dt),
            ("hyper.sigma_y", h.sigma_y),
            ("hyper.sigma_u", h.sigma_u),
            ("hyper.sigma_x", h.sigma_x),
            ("hyper.s_ref_head", h.s_ref_head),
            ("hyper.s_ref_side", h.s_ref_side),
            ("hyper.s_ref_yaw", h.s_ref_yaw),
            ("hyper.s_ref_other", h.s_ref_other),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(key, "a finite number > 0", value));
            }
        }
        let non_negative = [
            ("hyper.kappa_x", h.kappa_x),
            ("hyper.kappa_u", h.kappa_u),
            ("hyper.y_bound_planar", h.y_bound_planar),
            ("hyper.y_bound_turn", h.y_bound_turn),
            ("hyper.embedding_gain", h.embedding_gain),
            ("hyper.goal_tolerance", h.goal_tolerance),
            ("bootstrap.babble_sigma", self.bootstrap.babble_sigma),
            ("bootstrap.ridge", self.bootstrap.ridge),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(key, "a finite number >= 0", value));
            }
        }
        // Eq. 6 as written is an explicit step: it diverges unless
        // κ_x · (1/σ_y + 1/σ_u + 1/σ_x) < 2 (the ablations only drop terms).
        let estimator_step = h.kappa_x * (1.0 / h.sigma_y + 1.0 / h.sigma_u + 1.0 / h.sigma_x);
        if estimator_step >= 2.0 {
            return Err(bad(
                "hyper.kappa_x",
                "kappa_x * (1/sigma_y + 1/sigma_u + 1/sigma_x) < 2 (eq. 6's step must not diverge)",
                h.kappa_x,
            ));
        }
        // Eq. 7 moves the gait by κ_u · wᵀe: with κ_u ≥ 1 one segment's update can cross the whole
        // command range (|u| ≤ 1) for a reference error of one s_ref (the shipped presets use
        // 0.01 and 0.02), and 1e308 overflows it.
        if h.kappa_u >= 1.0 {
            return Err(bad(
                "hyper.kappa_u",
                "kappa_u < 1 (eq. 7's step must stay within the command range)",
                h.kappa_u,
            ));
        }
        if h.embedding_gain * h.dt > 1.0 {
            return Err(bad(
                "hyper.embedding_gain",
                "g·dt <= 1 (the embedding must not overshoot)",
                h.embedding_gain,
            ));
        }
        if self.sizes.n == 0 {
            return Err(bad("sizes.N", "at least 1 motor", self.sizes.n));
        }
        if self.sizes.m < crate::sensors::POSE_MODALITIES {
            return Err(bad(
                "sizes.M",
                "at least the 5 pose modalities",
                self.sizes.m,
            ));
        }
        if h.c < 2 {
            return Err(bad("hyper.C", "at least 2 phase segments", h.c));
        }
        let p = self.period_ticks();
        if (p as usize) < h.c || ((h.t / h.dt) - p as f64).abs() > 1e-9 {
            return Err(bad(
                "hyper.T",
                "a whole number of ticks dt per period, at least C",
                h.t,
            ));
        }
        if let Some(r) = self.trust_radius
            && !(r.is_finite() && r > 0.0)
        {
            return Err(bad("trust_radius", "a finite number > 0", r));
        }
        if self.bayes.uses_posterior() && self.bayes.regression != Regression::Evidence {
            return Err(bad(
                "bayes.regression",
                "\"evidence\" (bayes.eq6, eq7, ensemble and babbling use the models' posteriors)",
                "\"ridge\"",
            ));
        }
        self.lifelong.validate(self.bootstrap.increments)?;
        if self.lifelong.enabled && self.bayes.ensemble == Weighting::Precision {
            return Err(bad(
                "bayes.ensemble",
                "\"equal\" with lifelong.enabled (lifelong weighs the situations by evidence)",
                "\"precision\"",
            ));
        }
        if self.ensemble_window == Some(0) {
            return Err(bad("ensemble_window", "at least 1 model", 0));
        }
        if self.bootstrap.increments == 0 {
            return Err(bad(
                "bootstrap.increments",
                "at least 1",
                self.bootstrap.increments,
            ));
        }
        if self.bootstrap.babble_periods == 0 {
            return Err(bad(
                "bootstrap.babble_periods",
                "at least 1",
                self.bootstrap.babble_periods,
            ));
        }
        Ok(())
    }

    /// s_ref[m] per sensor modality: head, side and yaw have their own, every other s_other.
    pub fn s_ref(&self, m: usize) -> f64 {
        let h = &self.hyper;
        match m {
            crate::sensors::HEAD => h.s_ref_head,
            crate::sensors::SIDE => h.s_ref_side,
            crate::sensors::YAW => h.s_ref_yaw,
            _ => h.s_ref_other,
        }
    }
}

fn bad(key: &'static str, expected: &'static str, found: impl fmt::Display) -> InvalidParam {
    InvalidParam {
        key,
        expected,
        found: crate::num::humane(&found.to_string()),
    }
}

/// Table I's ablations: how the estimate weighs observation against prediction.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LoopMode {
    /// Eq. (6) with the preset's σ_y, σ_u.
    #[default]
    Closed,
    /// Observation trusted little, prediction much: σ_y = 1000, σ_u = 1.
    Open,
    /// The paper's sentence read literally (σ_u = 1000, σ_y = 1): still closed loop, slower.
    OpenLiteral,
}

/// Which models drive the gait (Table I's rows).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Ensemble {
    /// All models, their gaits averaged (Line 15).
    #[default]
    Multi,
    /// Only the last model f_B.
    Single,
}

/// Table I's ablation: loop mode × ensemble.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Ablation {
    /// Closed, open, or the literal open loop.
    pub loop_mode: LoopMode,
    /// Multi or single.
    pub ensemble: Ensemble,
}

impl Ablation {
    /// Every ablation's name, as the CLI spells it.
    pub const NAMES: [&'static str; 6] = [
        "closed-multi",
        "closed-single",
        "open-multi",
        "open-single",
        "open-loop-literal-multi",
        "open-loop-literal-single",
    ];

    /// (σ_y, σ_u) that eq. (6) uses under this ablation.
    pub fn sigmas(&self, hyper: &Hyper) -> (f64, f64) {
        match self.loop_mode {
            LoopMode::Closed => (hyper.sigma_y, hyper.sigma_u),
            LoopMode::Open => (1000.0, 1.0),
            LoopMode::OpenLiteral => (1.0, 1000.0),
        }
    }
}

impl fmt::Display for Ablation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let l = match self.loop_mode {
            LoopMode::Closed => "closed",
            LoopMode::Open => "open",
            LoopMode::OpenLiteral => "open-loop-literal",
        };
        let e = match self.ensemble {
            Ensemble::Multi => "multi",
            Ensemble::Single => "single",
        };
        write!(f, "{l}-{e}")
    }
}

/// A name that is not one of [`Ablation::NAMES`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownAblation(pub String);

impl fmt::Display for UnknownAblation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown ablation `{}`: expected one of {}",
            self.0,
            Ablation::NAMES.join(", ")
        )
    }
}

impl std::error::Error for UnknownAblation {}

impl std::str::FromStr for Ablation {
    type Err = UnknownAblation;
    fn from_str(s: &str) -> Result<Self, UnknownAblation> {
        let unknown = || UnknownAblation(s.to_string());
        let (l, e) = s.rsplit_once('-').ok_or_else(unknown)?;
        let loop_mode = match l {
            "closed" => LoopMode::Closed,
            "open" => LoopMode::Open,
            "open-loop-literal" => LoopMode::OpenLiteral,
            _ => return Err(unknown()),
        };
        let ensemble = match e {
            "multi" => Ensemble::Multi,
            "single" => Ensemble::Single,
            _ => return Err(unknown()),
        };
        Ok(Ablation {
            loop_mode,
            ensemble,
        })
    }
}
