//! Algorithm 1 and the stage machine, as one deterministic step per 10 ms tick.
//!
//! A tick is split in two so that a shell can hand a freshly fitted model over in between:
//! [`Controller::observe`] runs the CPG, the embedding and the stage machine (and may record a
//! babbling sample); [`Controller::act`] joins a waiting model at a period boundary, runs the
//! AIC updates at a segment change and returns the command. [`Controller::step`] does both.
//! Nothing here allocates after construction.

use crate::aic::{self, AicParams, ModelState, Scratch};
use crate::babble::{Babbler, RngState};
use crate::cpg::{Cpg, Phase};
use crate::embedding::{de_embed, embed, embed_present};
use crate::lifelong::{Notice, Room, Shelf, Watch};
use crate::model::ForwardModel;
use crate::preset::{Ablation, Babbling, Ensemble, OnSiteBabble, Preset, Weighting};
use crate::stage::Stage;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Where a controller begins.
#[derive(Clone, Debug)]
pub enum Start {
    /// Increment 1 babbling from the zero gait, at tick 0.
    Bootstrap,
    /// Deploying these models from the start: y = ū = 0, v̄ = 0, each model as it joins
    /// (x*ᵢ = bᵢ, uᵢ = u'ᵢ).
    Deploy(Vec<ForwardModel>),
}

/// What [`Controller::observe`] saw at this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observed {
    /// The CPG's phase at this tick.
    pub phase: Phase,
    /// φ in radians.
    pub angle: f64,
    /// The phase segment c* changed at this tick (the AIC updates run).
    pub segment_changed: bool,
    /// A period ended at this tick (p = 0); the run's first tick is not one.
    pub period_boundary: bool,
    /// A babbling sample (ū, y) was recorded at this tick: see [`Controller::last_sample`].
    pub sample: bool,
    /// Babbling ended at this tick: the learner should fit; a model is now awaited.
    pub babble_complete: bool,
    /// The stage after this tick's transitions.
    pub stage: Stage,
    /// An on-site increment started at this tick, and why (`lifelong.enabled`).
    pub notice: Option<Notice>,
}

/// Input a controller refuses; its state is left as it was.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// γ does not have the preset's M entries.
    SensorCount {
        /// M.
        expected: usize,
        /// Entries given.
        found: usize,
    },
    /// The reference does not have M entries.
    ReferenceCount {
        /// M.
        expected: usize,
        /// Entries given.
        found: usize,
    },
    /// A NaN or an infinity in an input.
    NotFinite {
        /// `gamma` or `y_ref`.
        what: &'static str,
        /// Its index.
        index: usize,
    },
    /// Ticks must increase; `last` was already seen.
    TickOrder {
        /// The last tick seen.
        last: u64,
        /// The tick given.
        found: u64,
    },
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::SensorCount { expected, found } => {
                write!(f, "expected {expected} sensor values, got {found}")
            }
            StepError::ReferenceCount { expected, found } => {
                write!(f, "expected {expected} reference values, got {found}")
            }
            StepError::NotFinite { what, index } => {
                write!(f, "{what}[{index}] is not a finite number")
            }
            StepError::TickOrder { last, found } => {
                write!(f, "tick {found} does not follow tick {last}")
            }
        }
    }
}

impl std::error::Error for StepError {}

/// Why a model cannot join.
#[derive(Clone, Debug, PartialEq)]
pub enum JoinError {
    /// Its sizes are not the controller's.
    Sizes {
        /// (N, M, C) of the controller.
        expected: (usize, usize, usize),
        /// (N, M, C) of the model.
        found: (usize, usize, usize),
    },
    /// No babbling stage has ended without its model.
    NotAwaiting,
}

impl fmt::Display for JoinError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            JoinError::Sizes { expected, found } => {
                write!(
                    f,
                    "model sizes (N, M, C) = {found:?} do not match the preset's {expected:?}"
                )
            }
            JoinError::NotAwaiting => f.write_str("no model is awaited: babbling has not ended"),
        }
    }
}

impl std::error::Error for JoinError {}

/// Why a checkpoint's state cannot be restored.
#[derive(Clone, Debug, PartialEq)]
pub enum RestoreError {
    /// A model does not fit the preset.
    Model(JoinError),
    /// Not one state per model.
    ModelStates {
        /// States in the checkpoint.
        states: usize,
        /// Models in the world model.
        models: usize,
    },
    /// A vector of the state has the wrong length.
    Length {
        /// `y`, `ubar`, … or `models[i].x_star`.
        field: String,
        /// Its length.
        found: usize,
        /// What the preset's sizes give.
        expected: usize,
    },
    /// More increments were asked of a controller that has not finished its bootstrap.
    StillBootstrapping(Stage),
    /// More increments were asked, but the preset's B leaves none after the models there are.
    NoIncrementLeft {
        /// The preset's B: the checkpoint's increments and the new ones.
        increments: u32,
        /// Models in the checkpoint.
        models: usize,
    },
}

impl fmt::Display for RestoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RestoreError::Model(e) => write!(f, "{e}"),
            RestoreError::ModelStates { states, models } => {
                write!(f, "{states} model states for {models} models")
            }
            RestoreError::Length {
                field,
                found,
                expected,
            } => write!(f, "state.{field} has {found} entries, expected {expected}"),
            RestoreError::StillBootstrapping(stage) => write!(
                f,
                "its bootstrap has not finished ({stage}): more increments follow a deployed controller"
            ),
            RestoreError::NoIncrementLeft { increments, models } => write!(
                f,
                "the bootstrap's {increments} increments leave none after its {models} models"
            ),
        }
    }
}

impl std::error::Error for RestoreError {}

/// The controller's whole dynamic state, for a checkpoint. Vectors are flat in the order of
/// [`crate::embedding`]: y and x* are M·C (m·C + c), ū, u and gaits N·C (n·C + c), v̄ N.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// Where the stage machine is.
    pub stage: Stage,
    /// The last tick observed.
    pub last_tick: Option<u64>,
    /// The sensor embedding y (M·C).
    pub y: Vec<f64>,
    /// The motor embedding ū (N·C).
    pub ubar: Vec<f64>,
    /// The efferent copy v̄ (N).
    pub vbar: Vec<f64>,
    /// The ensemble's gait u (N·C).
    pub u: Vec<f64>,
    /// The base gait babbled around (N·C).
    pub base_gait: Vec<f64>,
    /// This period's babbling noise ε (N·C).
    pub eps: Vec<f64>,
    /// The tick ε was drawn at.
    pub eps_tick: Option<u64>,
    /// The babbling generator.
    pub rng: RngState,
    /// A babbling stage ended without its model.
    pub awaiting_model: bool,
    /// One per model of the world model, in its order.
    pub models: Vec<ModelState>,
    /// The models' prediction errors as watched for lifelong learning, with what they expect
    /// (absent in an older checkpoint: measured again).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub watch: Option<Box<Watch>>,
    /// The increment under way started on site.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub on_site: bool,
    /// The last this many models were learned on site (the ones before, by the bootstrap).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub on_site_models: u32,
    /// A situation recalled for a trial: (situation, periods left).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recall: Option<(u32, u32)>,
    /// Bit j: situation j was recalled since the world was last explained.
    #[serde(default, skip_serializing_if = "is_zero_u64")]
    pub tried: u64,
    /// The gaits of every model at two calm moments, the older first (lifelong: what a
    /// situation's models return to), and the calm periods since the newer.
    #[serde(default, skip_serializing_if = "Shelf::is_empty")]
    pub shelf: Shelf,
}

fn is_zero_u64(n: &u64) -> bool {
    *n == 0
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// Algorithm 1 with the stage machine: observe γ_k, then act on the reference; one per robot.
#[derive(Clone, Debug)]
pub struct Controller {
    preset: Preset,
    ablation: Ablation,
    seed: u64,
    params: AicParams,
    cpg: Cpg,
    gain_dt: f64,
    n: usize,
    m: usize,
    c: usize,

    stage: Stage,
    last_tick: Option<u64>,
    /// Set by observe, consumed by act.
    pending_act: Option<Observed>,
    activations: Vec<f64>,
    y: Vec<f64>,
    ubar: Vec<f64>,
    vbar: Vec<f64>,
    v: Vec<f64>,
    u: Vec<f64>,
    drive: Vec<f64>,
    base_gait: Vec<f64>,
    eps: Vec<f64>,
    eps_tick: Option<u64>,
    babbler: Babbler,
    models: Vec<ForwardModel>,
    states: Vec<ModelState>,
    /// Room for the states of models still to join, allocated up front: a join happens
    /// inside a tick, and the tick path never allocates.
    spare_states: Vec<ModelState>,
    offered: Option<ForwardModel>,
    awaiting_model: bool,
    sample_ubar: Vec<f64>,
    sample_y: Vec<f64>,
    scratch: Scratch,
    /// Bit m: modality m has no good reading this tick (eq. 6 leans on the prediction).
    absent: u64,
    /// Times a model's state became non-finite and was reset to the prior.
    resets: u32,
    /// Per modality, RMS over the segments of y − f(ū) at the last update (newest model).
    prediction_error: Vec<f64>,
    /// The newest model's free energy at the last update.
    free_energy: f64,
    /// Line 15's weight of each model (precision weighting), room for B.
    ensemble_weights: Vec<f64>,
    /// Room for shaping the babbling noise, and for a gait in a posterior's eigenbasis (N·C).
    noise_shape: Vec<f64>,
    /// The models' prediction errors, watched (lifelong learning).
    watch: Watch,
    /// The increment under way started on site (it babbles while walking, by `lifelong.babble`).
    on_site: bool,
    /// The last this many models were learned on site.
    on_site_models: usize,
    /// A situation recalled for a trial: (situation, periods left).
    recall: Option<(u32, u32)>,
    /// Bit j: situation j was recalled since the world was last explained.
    tried: u64,
    /// The models' gaits at two calm moments (lifelong).
    shelf: Shelf,
    /// Line 15's weight of each situation once on-site models exist: [0] the bootstrap's
    /// models, [1 + j] on-site model j (normalised).
    situation_weights: Vec<f64>,
}

impl Controller {
    /// A controller for a validated preset. Panics if the preset does not validate or a
    /// deployed model's sizes differ from it: check with [`Preset::validate`] and
    /// [`Controller::check_model`] first when the input comes from outside.
    pub fn new(preset: &Preset, ablation: Ablation, seed: u64, start: Start) -> Self {
        preset.validate().expect("a validated preset");
        let (n, m, c) = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
        let (nc, mc) = (n * c, m * c);
        let (sigma_y, sigma_u) = ablation.sigmas(&preset.hyper);
        let room = preset.lifelong.capacity(preset.bootstrap.increments);
        let params = AicParams {
            sigma_y,
            sigma_u,
            sigma_x: preset.hyper.sigma_x,
            kappa_x: preset.hyper.kappa_x,
            kappa_u: preset.hyper.kappa_u,
            variant: preset.variant,
            clip_gait: preset.clip_gait,
            trust_radius: preset.trust_radius,
            bayes: preset.bayes,
            // An infinite s_ref makes a modality's error, and so its pull on the gait, zero.
            s_ref: (0..m)
                .map(|k| match preset.control_modalities {
                    crate::preset::ControlModalities::Pose
                        if k >= crate::sensors::POSE_MODALITIES =>
                    {
                        f64::INFINITY
                    }
                    _ => preset.s_ref(k),
                })
                .collect(),
        };
        let mut ctl = Controller {
            preset: preset.clone(),
            ablation,
            seed,
            params,
            cpg: Cpg::new(preset.period_ticks(), c),
            gain_dt: preset.hyper.embedding_gain * preset.hyper.dt,
            n,
            m,
            c,
            stage: Stage::Babble {
                increment: 1,
                samples: 0,
            },
            last_tick: None,
            pending_act: None,
            activations: vec![0.0; c],
            y: vec![0.0; mc],
            ubar: vec![0.0; nc],
            vbar: vec![0.0; n],
            v: vec![0.0; n],
            u: vec![0.0; nc],
            drive: vec![0.0; nc],
            base_gait: vec![0.0; nc],
            eps: vec![0.0; nc],
            eps_tick: None,
            babbler: Babbler::new(seed, 1),
            models: Vec::with_capacity(room),
            states: Vec::with_capacity(room),
            spare_states: (0..room)
                .map(|_| ModelState {
                    x_star: vec![0.0; mc],
                    u: vec![0.0; nc],
                })
                .collect(),
            offered: None,
            awaiting_model: false,
            sample_ubar: vec![0.0; nc],
            sample_y: vec![0.0; mc],
            scratch: Scratch::new(nc, mc),
            absent: 0,
            resets: 0,
            prediction_error: vec![0.0; m],
            free_energy: 0.0,
            ensemble_weights: vec![0.0; room],
            noise_shape: vec![0.0; nc],
            watch: Watch::new(m, room, preset.lifelong.window_periods as usize),
            on_site: false,
            on_site_models: 0,
            recall: None,
            tried: 0,
            shelf: if preset.lifelong.enabled {
                Shelf::with_room(nc, room)
            } else {
                Shelf::default()
            },
            situation_weights: vec![0.0; room + 1],
        };
        if let Start::Deploy(models) = start {
            ctl.stage = Stage::Deploy;
            for model in models {
                ctl.check_model(&model)
                    .expect("deployed model sizes match the preset");
                ctl.join(model);
            }
            ctl.average_gaits();
        } else {
            assert!(
                preset.bootstrap.increments >= 1,
                "bootstrapping needs at least one increment"
            );
        }
        ctl
    }

    /// Continues exactly where a checkpoint stopped.
    pub fn restore(
        preset: &Preset,
        ablation: Ablation,
        seed: u64,
        models: Vec<ForwardModel>,
        state: ControllerState,
    ) -> Result<Self, RestoreError> {
        let mut ctl = Controller::new(preset, ablation, seed, Start::Bootstrap);
        let (nc, mc, n) = (ctl.n * ctl.c, ctl.m * ctl.c, ctl.n);
        for model in &models {
            ctl.check_model(model).map_err(RestoreError::Model)?;
        }
        if models.len() != state.models.len() {
            return Err(RestoreError::ModelStates {
                states: state.models.len(),
                models: models.len(),
            });
        }
        let lengths = [
            ("y", state.y.len(), mc),
            ("ubar", state.ubar.len(), nc),
            ("vbar", state.vbar.len(), n),
            ("u", state.u.len(), nc),
            ("base_gait", state.base_gait.len(), nc),
            ("eps", state.eps.len(), nc),
        ];
        let per_model = state
            .models
            .iter()
            .enumerate()
            .flat_map(|(i, s)| [(i, "x_star", s.x_star.len(), mc), (i, "u", s.u.len(), nc)]);
        for (field, found, expected) in lengths {
            if found != expected {
                return Err(RestoreError::Length {
                    field: field.into(),
                    found,
                    expected,
                });
            }
        }
        for (i, field, found, expected) in per_model {
            if found != expected {
                return Err(RestoreError::Length {
                    field: format!("models[{i}].{field}"),
                    found,
                    expected,
                });
            }
        }
        ctl.stage = state.stage;
        ctl.last_tick = state.last_tick;
        ctl.y = state.y;
        ctl.ubar = state.ubar;
        ctl.vbar = state.vbar;
        ctl.u = state.u;
        ctl.base_gait = state.base_gait;
        ctl.eps = state.eps;
        ctl.eps_tick = state.eps_tick;
        ctl.babbler = Babbler::restore(state.rng);
        ctl.awaiting_model = state.awaiting_model;
        ctl.on_site = state.on_site;
        ctl.on_site_models = (state.on_site_models as usize).min(models.len());
        (ctl.recall, ctl.tried) = (state.recall, state.tried);
        if !state.shelf.is_empty() && state.shelf.gaits[0].len() == ctl.shelf.gaits[0].len() {
            ctl.shelf = state.shelf;
        }
        if let Some(mut watch) = state.watch.filter(|w| w.room().0 == ctl.m) {
            watch.make_room(ctl.watch.room().1);
            watch.set_window(preset.lifelong.window_periods as usize);
            ctl.watch = *watch;
        }
        let spare = ctl.spare_states.len().saturating_sub(models.len());
        ctl.spare_states.truncate(spare);
        ctl.models = models;
        ctl.states = state.models;
        Ok(ctl)
    }

    /// Continues a deployed checkpoint with more increments: the preset's B counts the
    /// checkpoint's models and the new increments. Increment `models + 1` babbles around the
    /// gait being run from the next period boundary (ε = 0 until then, so no sample is a mixed
    /// period); its model joins the ensemble as in a bootstrap.
    ///
    /// ```
    /// use gait::{Ablation, Controller, ForwardModel, Stage, Start};
    /// let mut preset = gait::testing::small_preset(); // B = 2
    /// let zero = ForwardModel::new((2, 6, 4), vec![0.1; 8], vec![0.0; 24], nalgebra::DMatrix::zeros(24, 8)).unwrap();
    /// let deployed = Controller::new(&preset, Ablation::default(), 7, Start::Deploy(vec![zero]));
    /// let resume = |p: &gait::Preset| {
    ///     Controller::resume(p, Ablation::default(), 7, deployed.models().to_vec(), deployed.state())
    /// };
    /// let more = resume(&preset).unwrap();
    /// assert_eq!(more.stage(), Stage::Babble { increment: 2, samples: 0 });
    /// assert_eq!(more.base_gait(), deployed.gait());
    /// preset.bootstrap.increments = 1;
    /// assert!(resume(&preset).is_err(), "B = 1 leaves no increment after one model");
    /// ```
    pub fn resume(
        preset: &Preset,
        ablation: Ablation,
        seed: u64,
        models: Vec<ForwardModel>,
        state: ControllerState,
    ) -> Result<Self, RestoreError> {
        if state.stage != Stage::Deploy {
            return Err(RestoreError::StillBootstrapping(state.stage));
        }
        let increments = preset.bootstrap.increments;
        if increments as usize <= models.len() {
            return Err(RestoreError::NoIncrementLeft {
                increments,
                models: models.len(),
            });
        }
        let mut ctl = Controller::restore(preset, ablation, seed, models, state)?;
        let more = increments as usize - ctl.models.len();
        // Room for the new models up front: a join happens inside a tick.
        ctl.models.reserve(more);
        ctl.states.reserve(more);
        let (nc, mc) = (ctl.n * ctl.c, ctl.m * ctl.c);
        ctl.spare_states.clear();
        ctl.spare_states.extend((0..more).map(|_| ModelState {
            x_star: vec![0.0; mc],
            u: vec![0.0; nc],
        }));
        let next = ctl.models.len() as u32 + 1;
        ctl.stage = Stage::Babble {
            increment: next,
            samples: 0,
        };
        ctl.base_gait.copy_from_slice(&ctl.u);
        ctl.babbler = Babbler::new(seed, next);
        ctl.eps.fill(0.0);
        ctl.eps_tick = None;
        Ok(ctl)
    }

    /// The whole dynamic state, for a checkpoint.
    pub fn state(&self) -> ControllerState {
        ControllerState {
            stage: self.stage,
            last_tick: self.last_tick,
            y: self.y.clone(),
            ubar: self.ubar.clone(),
            vbar: self.vbar.clone(),
            u: self.u.clone(),
            base_gait: self.base_gait.clone(),
            eps: self.eps.clone(),
            eps_tick: self.eps_tick,
            rng: self.babbler.state(),
            awaiting_model: self.awaiting_model,
            models: self.states.clone(),
            watch: Some(Box::new(self.watch.clone())),
            on_site: self.on_site,
            on_site_models: self.on_site_models as u32,
            recall: self.recall,
            tried: self.tried,
            shelf: self.shelf.clone(),
        }
    }

    /// Whether `model` could join (its sizes).
    pub fn check_model(&self, model: &ForwardModel) -> Result<(), JoinError> {
        let expected = (self.n, self.m, self.c);
        if model.sizes() != expected {
            return Err(JoinError::Sizes {
                expected,
                found: model.sizes(),
            });
        }
        Ok(())
    }

    /// Hands over the model fitted on the last babbling stage. It joins at the first period
    /// boundary at or after now, before that tick's AIC updates (so, offered between
    /// `observe` and `act` of the tick that ended babbling, it joins at that very tick).
    pub fn offer_model(&mut self, model: ForwardModel) -> Result<(), JoinError> {
        self.check_model(&model)?;
        if !self.awaiting_model {
            return Err(JoinError::NotAwaiting);
        }
        self.offered = Some(model);
        Ok(())
    }

    /// Babbling has ended and its model has not been handed over yet.
    pub fn awaiting_model(&self) -> bool {
        self.awaiting_model && self.offered.is_none()
    }

    /// CPG, embedding, stage machine. Refused input leaves the state untouched.
    pub fn observe(&mut self, k: u64, gamma: &[f64]) -> Result<Observed, StepError> {
        if gamma.len() != self.m {
            return Err(StepError::SensorCount {
                expected: self.m,
                found: gamma.len(),
            });
        }
        if let Some(index) = gamma.iter().position(|g| !g.is_finite()) {
            return Err(StepError::NotFinite {
                what: "gamma",
                index,
            });
        }
        if let Some(last) = self.last_tick.filter(|&last| k <= last) {
            return Err(StepError::TickOrder { last, found: k });
        }
        let phase = self.cpg.phase(k);
        let last = self.last_tick.map(|l| self.cpg.phase(l));
        self.cpg.activations(&phase, &mut self.activations);
        if self.absent == 0 {
            embed(&mut self.y, gamma, &self.activations, self.gain_dt);
        } else {
            embed_present(
                &mut self.y,
                gamma,
                &self.activations,
                self.gain_dt,
                self.absent,
            );
        }
        embed(&mut self.ubar, &self.vbar, &self.activations, self.gain_dt);

        let first = last.is_none();
        let period_boundary = last.is_some_and(|l| l.period != phase.period);
        let segment_changed = last.is_none_or(|l| l.segment != phase.segment);
        let (mut sample, mut babble_complete, mut notice) = (false, false, None);
        if first || period_boundary {
            notice = self.watch_period(period_boundary);
            (sample, babble_complete) = self.stage_transitions(k, period_boundary);
        }
        self.last_tick = Some(k);
        let observed = Observed {
            phase,
            angle: self.cpg.angle(&phase),
            segment_changed,
            period_boundary,
            sample,
            babble_complete,
            stage: self.stage,
            notice,
        };
        self.pending_act = Some(observed);
        Ok(observed)
    }

    /// At the run's first tick or a period boundary, after the embedding step.
    fn stage_transitions(&mut self, k: u64, period_boundary: bool) -> (bool, bool) {
        let b = &self.preset.bootstrap;
        let (babble_periods, on_site) = (self.babble_periods(), self.on_site);
        let big_p = u64::from(self.cpg.period_ticks());
        let (mut sample, mut complete) = (false, false);
        match &mut self.stage {
            Stage::Babble { increment, samples } => {
                // A sample only when one ε drove a whole period.
                if k >= big_p && self.eps_tick == Some(k - big_p) {
                    self.sample_ubar.copy_from_slice(&self.ubar);
                    self.sample_y.copy_from_slice(&self.y);
                    *samples += 1;
                    sample = true;
                }
                if *samples >= babble_periods {
                    self.stage = Stage::Track {
                        increment: *increment,
                        periods: 0,
                    };
                    self.awaiting_model = true;
                    self.eps_tick = None;
                    complete = true;
                } else {
                    self.draw_noise();
                    self.eps_tick = Some(k);
                }
            }
            Stage::Track { increment, periods } => {
                if period_boundary {
                    *periods += 1;
                }
                // An on-site increment goes back to deploying after a period, whatever B says.
                let track = if on_site { 1 } else { b.track_periods };
                if *periods >= track {
                    if *increment < b.increments && !on_site {
                        let next = *increment + 1;
                        self.stage = Stage::Babble {
                            increment: next,
                            samples: 0,
                        };
                        self.base_gait.copy_from_slice(&self.u);
                        self.babbler = Babbler::new(self.seed, next);
                        self.draw_noise();
                        self.eps_tick = Some(k);
                    } else {
                        self.stage = Stage::Deploy;
                        // Until its model joins, the increment is still on site's.
                        self.on_site &= self.awaiting_model;
                    }
                }
            }
            Stage::Deploy => {}
        }
        (sample, complete)
    }

    /// At a period boundary: the period's prediction errors to the watch; with
    /// `lifelong.enabled`, a sustained surprise starts an on-site increment from this tick
    /// (deployed, within B_MAX, no model awaited).
    fn watch_period(&mut self, period_boundary: bool) -> Option<Notice> {
        if !period_boundary {
            return None;
        }
        let lifelong = self.preset.lifelong;
        if let Some((j, left)) = self.recall {
            self.recall = (left > 1).then_some((j, left - 1));
            if self.recall.is_none() {
                self.watch.rearm();
            }
        }
        if self.watch.is_calm(&lifelong) {
            self.tried = 0;
            if lifelong.enabled {
                self.shelf
                    .calm_period(&self.states, lifelong.window_periods);
            }
        }
        let deployed = lifelong.enabled && self.stage == Stage::Deploy && !self.awaiting_model;
        let candidate = self.recall_candidate();
        let room = match candidate {
            _ if !deployed || self.recall.is_some() => Room::Nothing,
            Some(_) => Room::Recall,
            None if self.models.len() < lifelong.max_models as usize => Room::Learn,
            None => Room::Nothing,
        };
        let first = self.first_active();
        let mut notice = self
            .watch
            .end_period(first, self.models.len(), &lifelong, room)?;
        if let Some(j) = candidate {
            notice.recall = Some(j as u32);
            self.recall = Some((j as u32, lifelong.recall_periods));
            self.tried |= 1 << j;
            self.average_gaits();
            return Some(notice);
        }
        // The situation that carried the gait keeps the gait it walked with before the change.
        let carrying = self.carrying_models();
        self.shelf.restore(&mut self.states, carrying);
        let next = self.models.len() as u32 + 1;
        self.stage = Stage::Babble {
            increment: next,
            samples: 0,
        };
        self.on_site = true;
        self.base_gait.copy_from_slice(&self.u);
        self.babbler = Babbler::new(self.seed, next);
        // The stage machine draws this period's ε at this very tick.
        self.eps_tick = None;
        Some(notice)
    }

    /// The situation to recall when a change is noticed: of those learned (the bootstrap's
    /// models, each on-site model) and not recalled since the world was last explained, other
    /// than the one carrying the gait, the one whose models erred least of late.
    fn recall_candidate(&self) -> Option<usize> {
        let groups = self.on_site_models + 1;
        if groups < 2 || !self.watch.calibrated() {
            return None;
        }
        let w = &self.situation_weights[..groups];
        let carrying = (0..groups).max_by(|&a, &b| w[a].total_cmp(&w[b]))?;
        (0..groups)
            .filter(|&g| g != carrying && self.tried & (1 << g) == 0)
            .min_by(|&a, &b| {
                self.situation_misfit(a)
                    .total_cmp(&self.situation_misfit(b))
            })
    }

    /// The models of the situation carrying the gait: the bootstrap's active ones, or the
    /// on-site model with the largest weight.
    fn carrying_models(&self) -> std::ops::Range<usize> {
        let nb = self.bootstrap_models();
        let w = self.situation_weights();
        match (1..w.len()).max_by(|&a, &b| w[a].total_cmp(&w[b])) {
            Some(g) if w[g] > w[0] => nb + g - 1..nb + g,
            _ => self.first_active()..nb,
        }
    }

    /// Whether model `i` belongs to a situation that does not carry the gait (weight under
    /// 10⁻³): its gait is kept as it was (eq. 7 pauses), its estimate goes on, for its evidence.
    fn dormant(&self, i: usize) -> bool {
        let w = self.situation_weights();
        let nb = self.bootstrap_models();
        let g = if i < nb { 0 } else { i - nb + 1 };
        w.get(g).is_some_and(|&w| w < 1e-3)
    }

    /// Situation `g`'s recent misfit: the bootstrap's best active model's (g = 0), or on-site
    /// model g's (infinite where not judged yet).
    fn situation_misfit(&self, g: usize) -> f64 {
        let nb = self.bootstrap_models();
        let misfit = self.watch.misfit();
        let judged = |l: f64| if l > 0.0 { l } else { f64::INFINITY };
        if g == 0 {
            misfit[self.first_active()..nb]
                .iter()
                .map(|&l| judged(l))
                .fold(f64::INFINITY, f64::min)
        } else {
            judged(misfit[nb + g - 1])
        }
    }

    /// Whether the stage babbles while eq. 7 goes on: an on-site increment with
    /// `lifelong.babble = walking`.
    fn babbles_walking(&self) -> bool {
        self.on_site && self.preset.lifelong.babble == OnSiteBabble::Walking
    }

    /// Periods the babbling stage under way takes: an on-site increment's own length, else
    /// the bootstrap's.
    pub fn babble_periods(&self) -> u32 {
        if self.on_site {
            self.preset.lifelong.babble_periods
        } else {
            self.preset.bootstrap.babble_periods
        }
    }

    /// This period's babbling noise: N(0, σ_b² I), or with `bayes.babbling = information`
    /// (once a model with a posterior exists) the same draws as coordinates in the last model's
    /// eigenbasis, each scaled by how unsure the model is along it for the task, with the same
    /// σ_b² per entry on average.
    fn draw_noise(&mut self) {
        let sigma = self.preset.bootstrap.babble_sigma;
        self.babbler.draw(sigma, &mut self.eps);
        let post = match (self.params.bayes.babbling, self.models.last()) {
            (Babbling::Information, Some(model)) => match model.posterior() {
                Some(p) => p,
                None => return,
            },
            _ => return,
        };
        let scale = &mut self.noise_shape;
        for (i, h) in scale.iter_mut().enumerate() {
            *h = (0..self.m)
                .filter(|&m| self.params.s_ref[m].is_finite())
                .map(|m| post.variance_along(m, i) / self.params.s_ref[m])
                .sum();
        }
        normalise_noise_shape(scale);
        for (e, h) in self.eps.iter_mut().zip(scale.iter()) {
            *e *= h.sqrt();
        }
        post.unproject(&self.eps, scale);
        self.eps.copy_from_slice(scale);
    }

    /// Model hand-over, AIC updates (eqs. 6, 7, Line 15) and de-embedding (Line 17).
    /// Panics unless `observe` succeeded since the last `act`.
    pub fn act(&mut self, y_ref: &[f64]) -> Result<&[f64], StepError> {
        self.check_reference(y_ref)?;
        let observed = self.pending_act.take().expect("observe before act");
        if observed.period_boundary && self.offered.is_some() {
            let model = self.offered.take().expect("checked");
            self.join(model);
            self.awaiting_model = false;
            self.average_gaits();
        }
        let updating = !self.stage.is_babbling() || self.babbles_walking();
        if observed.segment_changed && updating && !self.models.is_empty() {
            let first = self.first_active();
            for i in first..self.models.len() {
                aic::estimate(
                    &self.params,
                    &self.models[i],
                    &mut self.states[i],
                    &self.y,
                    &self.ubar,
                    self.absent,
                    &mut self.scratch,
                );
                let pred = self.scratch.prediction();
                self.watch.add_update(i, &self.y, pred, self.c, self.absent);
                if self.dormant(i) {
                    continue;
                }
                aic::control(
                    &self.params,
                    &self.models[i],
                    &mut self.states[i],
                    y_ref,
                    &mut self.scratch,
                );
            }
            self.note_prediction_error();
            self.reset_non_finite_states(first);
            self.average_gaits();
        }
        let drive: &[f64] = if self.stage.is_babbling() {
            let around = if self.babbles_walking() {
                &self.u
            } else {
                &self.base_gait
            };
            for ((d, &b), &e) in self.drive.iter_mut().zip(around).zip(&self.eps) {
                *d = b + e;
            }
            &self.drive
        } else {
            &self.u
        };
        de_embed(drive, &self.activations, &mut self.v);
        self.vbar.copy_from_slice(&self.v);
        Ok(&self.v)
    }

    /// One whole tick: `observe` then `act`.
    pub fn step(
        &mut self,
        k: u64,
        gamma: &[f64],
        y_ref: &[f64],
    ) -> Result<(Observed, &[f64]), StepError> {
        self.check_reference(y_ref)?;
        let observed = self.observe(k, gamma)?;
        Ok((observed, self.act(y_ref)?))
    }

    fn check_reference(&self, y_ref: &[f64]) -> Result<(), StepError> {
        if y_ref.len() != self.m {
            return Err(StepError::ReferenceCount {
                expected: self.m,
                found: y_ref.len(),
            });
        }
        match y_ref.iter().position(|g| !g.is_finite()) {
            Some(index) => Err(StepError::NotFinite {
                what: "y_ref",
                index,
            }),
            None => Ok(()),
        }
    }

    fn join(&mut self, model: ForwardModel) {
        let state = match self.spare_states.pop() {
            Some(mut s) => {
                s.x_star.copy_from_slice(model.bias());
                s.u.copy_from_slice(model.base_gait());
                s
            }
            None => ModelState::joining(&model),
        };
        self.states.push(state);
        self.models.push(model);
        let on_site = self.on_site;
        self.on_site_models += usize::from(on_site);
        self.on_site &= self.stage != Stage::Deploy;
        self.watch.joined(!on_site, &self.preset.lifelong);
        if on_site {
            // The earlier models keep their own gaits (forgetting nothing); the new one starts
            // from the gait being run.
            let s = self.states.last_mut().expect("just pushed");
            s.u.copy_from_slice(&self.u);
            return;
        }
        let first = self.first_active();
        if self.ablation.ensemble == Ensemble::Multi && first > 0 {
            // The window slides: the models left in it restart from the gait being run, so
            // the gait stays continuous across the join (as it does without a window, where
            // the joining model's base gait is the running average).
            for s in &mut self.states[first..] {
                s.u.copy_from_slice(&self.u);
            }
        }
    }

    /// The modalities with no good reading from this tick on (bit m: modality m), until
    /// changed: their readings stay out of the embedding and their sensory precision in eq. 6
    /// is zero, so the estimate leans on the prediction (docs/DESIGN.md §3, "Missing readings").
    pub fn set_absent(&mut self, absent: u64) {
        self.absent = absent;
    }

    /// The modalities set absent.
    pub fn absent(&self) -> u64 {
        self.absent
    }

    /// Times a model's estimate or gait became non-finite and was reset.
    pub fn resets(&self) -> u32 {
        self.resets
    }

    /// Per modality, the RMS over the segments of y − f(ū) at the last update, for the
    /// newest model (zeros before the first update).
    pub fn prediction_error(&self) -> &[f64] {
        &self.prediction_error
    }

    /// The newest model's free energy at the last update: eq. (4) without its constant terms,
    /// ½ Σ [(y − x*)²/σ_y + (f(ū) − x*)²/σ_u + (x* − b)²/σ_x], absent modalities' sensory
    /// term left out as eq. (6) leaves it out (0 before the first update).
    pub fn free_energy(&self) -> f64 {
        self.free_energy
    }

    fn note_prediction_error(&mut self) {
        let c = self.c;
        let pred = self.scratch.prediction();
        for (m, e) in self.prediction_error.iter_mut().enumerate() {
            let sq: f64 = (0..c)
                .map(|d| (self.y[m * c + d] - pred[m * c + d]).powi(2))
                .sum();
            *e = (sq / c as f64).sqrt();
        }
        let (Some(model), Some(state)) = (self.models.last(), self.states.last()) else {
            return;
        };
        let p = &self.params;
        let mut f = 0.0;
        for (i, &x) in state.x_star.iter().enumerate() {
            let sensed = self.absent & (1 << (i / c)) == 0;
            if sensed {
                f += (self.y[i] - x).powi(2) / p.sigma_y;
            }
            f += (pred[i] - x).powi(2) / p.sigma_u + (x - model.bias()[i]).powi(2) / p.sigma_x;
        }
        self.free_energy = 0.5 * f;
    }

    /// A model whose estimate or gait became non-finite (a model that passed validation but
    /// overflows on this input) starts again from the prior: x* = b, and the gait being run
    /// (its base gait if that is not finite either). It never commands a NaN.
    fn reset_non_finite_states(&mut self, first: usize) {
        for i in first..self.models.len() {
            let s = &self.states[i];
            if s.x_star.iter().chain(&s.u).all(|v| v.is_finite()) {
                continue;
            }
            let model = &self.models[i];
            let s = &mut self.states[i];
            s.x_star.copy_from_slice(model.bias());
            if self.u.iter().all(|v| v.is_finite()) {
                s.u.copy_from_slice(&self.u);
            } else {
                s.u.copy_from_slice(model.base_gait());
            }
            self.resets += 1;
        }
    }

    /// The models whose gaits enter Line 15's average (the newest, within the ensemble's
    /// window), as indices into [`Controller::models`].
    pub fn active_models(&self) -> std::ops::Range<usize> {
        self.first_active()..self.models.len()
    }

    /// The constants of eqs. (6) and (7) it runs with.
    pub fn params(&self) -> &AicParams {
        &self.params
    }

    /// The oldest model whose gait enters Line 15's average.
    fn first_active(&self) -> usize {
        let window = match self.ablation.ensemble {
            Ensemble::Multi if self.params.bayes.ensemble == Weighting::Precision => usize::MAX,
            Ensemble::Multi => self
                .preset
                .ensemble_window
                .map_or(usize::MAX, |w| w as usize),
            Ensemble::Single => 1,
        };
        self.bootstrap_models().saturating_sub(window)
    }

    /// The models of the bootstrap (and of `--more-increments`), first in the world model;
    /// those after them were learned on site, each for its own situation.
    fn bootstrap_models(&self) -> usize {
        self.models.len() - self.on_site_models
    }

    /// Line 15: u = (1/B) Σᵢ uᵢ over the active models, or with `bayes.ensemble = precision`
    /// u = Σᵢ πᵢ uᵢ / Σᵢ πᵢ over every model, πᵢ model i's predictive precision for the task at
    /// the gait being run.
    fn average_gaits(&mut self) {
        let first = self.first_active();
        if self.states.len() <= first {
            return;
        }
        if self.models.len() > self.bootstrap_models() && self.watch.calibrated() {
            self.average_situations(first);
            return;
        }
        let weighted =
            self.params.bayes.ensemble == Weighting::Precision && self.task_precisions(first);
        let active = &self.states[first..];
        if weighted {
            let w = &self.ensemble_weights[first..self.models.len()];
            let total: f64 = w.iter().sum();
            for (j, u) in self.u.iter_mut().enumerate() {
                *u = active.iter().zip(w).map(|(s, w)| w * s.u[j]).sum::<f64>() / total;
            }
            return;
        }
        let inv = 1.0 / active.len() as f64;
        for (j, u) in self.u.iter_mut().enumerate() {
            *u = active.iter().map(|s| s.u[j]).sum::<f64>() * inv;
        }
    }

    /// Line 15 once models were learned on site: each situation (the bootstrap's models as
    /// Line 15 averages them, and each on-site model) weighted by its evidence for what the
    /// robot meets now, (L_best / L)^κ with L its recent normalised prediction error (the
    /// bootstrap's: its best model's).
    fn average_situations(&mut self, first: usize) {
        let nb = self.bootstrap_models();
        let groups = self.models.len() - nb + 1;
        let kappa = self.preset.lifelong.sharpness;
        let best = (0..groups)
            .map(|g| self.situation_misfit(g))
            .fold(f64::INFINITY, f64::min);
        for g in 0..groups {
            let l = self.situation_misfit(g);
            self.situation_weights[g] = match self.recall {
                // A trial: the recalled situation carries the gait alone.
                Some((j, _)) => f64::from(u8::from(j as usize == g)),
                // Not judged yet (just joined): as good as the best.
                None if !l.is_finite() || !best.is_finite() => 1.0,
                None => (best / l).powf(kappa),
            };
        }
        let w = &mut self.situation_weights[..groups];
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|v| *v /= total);
        let inv = 1.0 / (nb - first) as f64;
        for j in 0..self.u.len() {
            let flat: f64 = self.states[first..nb].iter().map(|s| s.u[j]).sum::<f64>() * inv;
            let on_site: f64 = self.states[nb..]
                .iter()
                .zip(&w[1..])
                .map(|(s, w)| w * s.u[j])
                .sum();
            self.u[j] = w[0] * flat + on_site;
        }
    }

    /// Line 15's weight of each situation (the bootstrap's models first, then each on-site
    /// model), once models were learned on site; empty before.
    pub fn situation_weights(&self) -> &[f64] {
        let nb = self.bootstrap_models();
        if self.models.len() > nb && self.watch.calibrated() {
            &self.situation_weights[..self.models.len() - nb + 1]
        } else {
            &[]
        }
    }

    /// How many of the models (the last ones) were learned on site.
    pub fn on_site_models(&self) -> usize {
        self.on_site_models
    }

    /// The models' prediction errors as watched for lifelong learning.
    pub fn watch(&self) -> &Watch {
        &self.watch
    }

    /// πᵢ = 1 / Σ_m v̄ᵢ,m / s_ref[m] into `ensemble_weights` for the models from `first`, with
    /// v̄ᵢ,m model i's predictive variance of modality m at the gait being run (eq. 7's task: the
    /// modalities with a finite s_ref). False if a model has no posterior.
    fn task_precisions(&mut self, first: usize) -> bool {
        let z = &mut self.noise_shape;
        for (i, model) in self.models.iter().enumerate().skip(first) {
            let Some(post) = model.posterior() else {
                return false;
            };
            post.project_gait(&self.u, model.base_gait(), z);
            let tau: f64 = (0..self.m)
                .filter(|&m| self.params.s_ref[m].is_finite())
                .map(|m| post.predictive_variance(m, z) / self.params.s_ref[m])
                .sum();
            self.ensemble_weights[i] = 1.0 / tau;
        }
        true
    }

    /// The (ū, y) recorded at the last tick whose [`Observed::sample`] was true.
    pub fn last_sample(&self) -> (&[f64], &[f64]) {
        (&self.sample_ubar, &self.sample_y)
    }

    /// The stage.
    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// The preset it runs.
    pub fn preset(&self) -> &Preset {
        &self.preset
    }

    /// The ablation it runs.
    pub fn ablation(&self) -> Ablation {
        self.ablation
    }

    /// The run's seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// (N, M, C).
    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.n, self.m, self.c)
    }

    /// The world model's models, in increment order.
    pub fn models(&self) -> &[ForwardModel] {
        &self.models
    }

    /// Each model's state, in the same order.
    pub fn model_states(&self) -> &[ModelState] {
        &self.states
    }

    /// The ensemble gait u (N·C).
    pub fn gait(&self) -> &[f64] {
        &self.u
    }

    /// The base gait u' of the current (or last) babbling stage.
    pub fn base_gait(&self) -> &[f64] {
        &self.base_gait
    }

    /// The babbling noise ε of the current period.
    pub fn noise(&self) -> &[f64] {
        &self.eps
    }

    /// The sensor embedding y (M·C).
    pub fn sensor_embedding(&self) -> &[f64] {
        &self.y
    }

    /// The motor embedding ū (N·C).
    pub fn motor_embedding(&self) -> &[f64] {
        &self.ubar
    }

    /// The activations a_c of the last observed tick.
    pub fn activations(&self) -> &[f64] {
        &self.activations
    }

    /// The last command v (N).
    pub fn command(&self) -> &[f64] {
        &self.v
    }
}

/// Per-direction variances h → variance scales s_i = min(k·h_i, 4) with mean 1 (k found by
/// bisection): the noise goes where the model is unsure, no direction gets more than 4× its
/// share, and the total stays the σ_b² budget.
fn normalise_noise_shape(h: &mut [f64]) {
    let mean_at =
        |k: f64, h: &[f64]| h.iter().map(|v| (k * v).min(4.0)).sum::<f64>() / h.len() as f64;
    let mean = h.iter().sum::<f64>() / h.len() as f64;
    if !(mean.is_finite() && mean > 0.0) {
        h.fill(1.0);
        return;
    }
    let (mut lo, mut hi) = (0.0, 1.0 / mean);
    while mean_at(hi, h) < 1.0 && hi < 1e300 {
        hi *= 2.0;
    }
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if mean_at(mid, h) < 1.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    for v in h.iter_mut() {
        *v = (hi * *v).min(4.0);
    }
}
