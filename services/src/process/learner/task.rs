//! The learner task: collects an increment's period samples and, when the last one arrives,
//! fits the model. It only fits; the stage machine is the aic's.

use crate::journal::Record;
use gait::regression::{Dataset, FitError, Method, cross_validated_r2, fit_with, r_squared};
use gait::sensors::HEAD;
use ipc_schema::frames::{ModelFrame, PeriodSample};
use std::time::Instant;

/// Why the learner could not take a sample.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SampleError {
    /// The sample's sizes are not the preset's.
    #[error("period sample sizes {found:?} are not the learner's {expected:?}")]
    Sizes {
        /// (N, M, C) of the learner.
        expected: (usize, usize, usize),
        /// What the sample says.
        found: (u32, u32, u32),
    },
    /// A NaN, an infinity, or a number no embedding holds (beyond ±1e6).
    #[error("period sample ({increment}, {index}): a non-finite or implausible value")]
    Implausible {
        /// The sample's increment.
        increment: u32,
        /// Its index.
        index: u32,
    },
    /// The regression failed.
    #[error("{0}")]
    Fit(#[from] FitError),
}

/// How a fit went.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    /// The increment fitted.
    pub increment: u32,
    /// Babbling periods it was fitted on.
    pub samples: usize,
    /// How long the fit took.
    pub fit_ms: f64,
    /// Heading velocity (period mean), R² in-sample.
    pub heading_r2_in_sample: f64,
    /// The same, 5-fold cross-validated over periods.
    pub heading_r2: f64,
    /// Every modality's period mean, 5-fold cross-validated (M entries, the sensors' order).
    pub r2_by_modality: Vec<f64>,
}

/// Collects the samples of an increment and fits its model.
///
/// ```
/// use ipc_schema::frames::PeriodSample;
/// use services::process::learner::LearnerTask;
/// let mut task = LearnerTask::new((18, 23, 4), gait::regression::Method::Ridge(1e-3));
/// let wrong = PeriodSample { n: 12, m: 23, c: 4, ..PeriodSample::default() };
/// assert!(task.on_sample(&wrong).is_err(), "sizes not the preset's");
/// // An increment of 10 babbling periods: the last one fits its model.
/// let mut s = PeriodSample { n: 18, m: 23, c: 4, increment: 1, ..PeriodSample::default() };
/// for i in 0..10 {
///     s.index = i;
///     s.last = u32::from(i == 9);
///     s.ubar[i as usize] = 0.1;
///     s.y[0] = 0.02 * f64::from(i);
///     let fitted = task.on_sample(&s).unwrap().map(|(frame, report)| (frame.increment, report.samples));
///     assert_eq!(fitted, (i == 9).then_some((1, 10)));
/// }
/// assert_eq!(task.models().len(), 1);
/// ```
pub struct LearnerTask {
    sizes: (usize, usize, usize),
    method: Method,
    increment: u32,
    data: Dataset,
    base_gait: Vec<f64>,
    frame: Box<ModelFrame>,
    /// Every increment's data, kept for analysis (a few hundred kB per increment).
    history: Vec<(Vec<f64>, Dataset)>,
    /// Every model so far, in increment order: those it was seeded with, then those it fitted.
    models: Vec<gait::ForwardModel>,
    /// Babbling periods of each model it was seeded with (0 where the file does not say).
    seeded_samples: Vec<usize>,
}

impl LearnerTask {
    /// A learner for sizes (N, M, C) fitting by `method` (a preset's:
    /// `preset.bayes.method(preset.bootstrap.ridge)`).
    pub fn new(sizes: (usize, usize, usize), method: Method) -> Self {
        let (n, m, c) = sizes;
        LearnerTask {
            sizes,
            method,
            increment: 0,
            data: Dataset::new(n * c, m * c),
            base_gait: vec![0.0; n * c],
            frame: ModelFrame::boxed_zero(),
            history: Vec::new(),
            models: Vec::new(),
            seeded_samples: Vec::new(),
        }
    }

    /// The learner that continues `resume`'s world model under `preset`: its next fit is
    /// increment B + 1.
    pub fn resuming(resume: &crate::resume::Resume, preset: &gait::Preset) -> LearnerTask {
        let sizes = (preset.sizes.n, preset.sizes.m, preset.hyper.c);
        let samples = resume
            .checkpoint
            .world_model
            .provenance
            .as_ref()
            .map_or(&[][..], |p| &p.samples_per_model[..]);
        LearnerTask::seeded(
            sizes,
            preset.bayes.method(preset.bootstrap.ridge),
            resume.models.clone(),
            samples,
        )
    }

    /// A learner that continues a world model (`gaitctl up --checkpoint --more-increments`):
    /// `models` are increments 1 … B, fitted elsewhere on `samples_per_model` periods each
    /// (their data is not here), and its next increment is B + 1.
    pub fn seeded(
        sizes: (usize, usize, usize),
        method: Method,
        models: Vec<gait::ForwardModel>,
        samples_per_model: &[usize],
    ) -> Self {
        let mut task = LearnerTask::new(sizes, method);
        task.increment = models.len() as u32;
        task.seeded_samples = (0..models.len())
            .map(|i| samples_per_model.get(i).copied().unwrap_or(0))
            .collect();
        task.models = models;
        task
    }

    /// Babbling periods each model was fitted on, the seeded ones first.
    pub fn samples_per_model(&self) -> Vec<usize> {
        let fitted = self.history.iter().map(|(_, d)| d.len());
        self.seeded_samples.iter().copied().chain(fitted).collect()
    }

    /// Takes one sample; returns the fitted model when it was the increment's last.
    pub fn on_sample(
        &mut self,
        s: &PeriodSample,
    ) -> Result<Option<(&ModelFrame, FitReport)>, SampleError> {
        let (n, m, c) = self.sizes;
        if (s.n as usize, s.m as usize, s.c as usize) != self.sizes {
            return Err(SampleError::Sizes {
                expected: self.sizes,
                found: (s.n, s.m, s.c),
            });
        }
        let plausible = |v: &[f64]| v.iter().all(|x| x.abs() <= gait::model::PLAUSIBLE);
        if !(plausible(&s.ubar[..n * c])
            && plausible(&s.y[..m * c])
            && plausible(&s.base_gait[..n * c]))
        {
            return Err(SampleError::Implausible {
                increment: s.increment,
                index: s.index,
            });
        }
        if s.increment != self.increment {
            self.increment = s.increment;
            self.data = Dataset::with_capacity(n * c, m * c, 300);
        }
        self.base_gait.copy_from_slice(&s.base_gait[..n * c]);
        self.data.push(&s.ubar[..n * c], &s.y[..m * c]);
        if s.last == 0 {
            return Ok(None);
        }
        let t0 = Instant::now();
        let model = fit_with(self.sizes, &self.base_gait, &self.data, self.method)?;
        let fit_ms = t0.elapsed().as_secs_f64() * 1e3;
        let heading_r2_in_sample = r_squared(&model, &self.data, HEAD);
        let r2_by_modality =
            cross_validated_r2(self.sizes, &self.base_gait, &self.data, self.method, 5)
                .unwrap_or_else(|_| vec![f64::NAN; self.sizes.1]);
        let heading_r2 = r2_by_modality[HEAD];
        crate::process::aic::model_to_frame(
            &model,
            self.increment,
            self.data.len() as u32,
            &mut self.frame,
        );
        let report = FitReport {
            increment: self.increment,
            samples: self.data.len(),
            fit_ms,
            heading_r2_in_sample,
            heading_r2,
            r2_by_modality,
        };
        self.history
            .push((self.base_gait.clone(), self.data.clone()));
        self.models.push(model);
        Ok(Some((&self.frame, report)))
    }

    /// Every model fitted so far, in increment order.
    pub fn models(&self) -> &[gait::ForwardModel] {
        &self.models
    }

    /// The last model fitted, in frame form (none before its first fit: a seeded model was
    /// never this learner's to hand over).
    pub fn last_frame(&self) -> Option<&ModelFrame> {
        (!self.history.is_empty()).then_some(&*self.frame)
    }

    /// (base gait, samples) of every increment fitted so far.
    pub fn history(&self) -> &[(Vec<f64>, Dataset)] {
        &self.history
    }
}

/// The journal's record of a sample.
pub fn record_of(s: &PeriodSample) -> Record {
    let (n, m, c) = (s.n as usize, s.m as usize, s.c as usize);
    Record {
        increment: s.increment,
        index: s.index,
        last: s.last == 1,
        tick: s.tick,
        base_gait: s.base_gait[..n * c].to_vec(),
        ubar: s.ubar[..n * c].to_vec(),
        y: s.y[..m * c].to_vec(),
    }
}

/// The sample a journal record holds, if it has sizes (N, M, C).
pub fn sample_of(r: &Record, (n, m, c): (usize, usize, usize), out: &mut PeriodSample) -> bool {
    if r.ubar.len() != n * c || r.base_gait.len() != n * c || r.y.len() != m * c {
        return false;
    }
    out.tick = r.tick;
    out.increment = r.increment;
    out.index = r.index;
    out.last = u32::from(r.last);
    (out.n, out.m, out.c) = (n as u32, m as u32, c as u32);
    out.ubar[..n * c].copy_from_slice(&r.ubar);
    out.base_gait[..n * c].copy_from_slice(&r.base_gait);
    out.y[..m * c].copy_from_slice(&r.y);
    true
}

/// Whether sample `key` = (increment, index) is the one after `last` in a bootstrap: the next
/// index, or index 0 of the next increment.
///
/// ```
/// use services::process::learner::task::follows;
/// assert!(follows((1, 0), None));
/// assert!(follows((1, 5), Some(((1, 4), false))));
/// assert!(follows((2, 0), Some(((1, 299), true))));
/// assert!(!follows((1, 7), Some(((1, 4), false))), "5 and 6 were lost");
/// ```
pub fn follows(key: (u32, u32), last: Option<((u32, u32), bool)>) -> bool {
    match last {
        None => key.1 == 0,
        Some(((inc, idx), was_last)) => {
            if was_last {
                key == (inc + 1, 0)
            } else {
                key == (inc, idx + 1)
            }
        }
    }
}
