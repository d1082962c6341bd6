//! The learner task: collects an increment's period samples and, when the last one arrives,
//! fits the model. It only fits; the stage machine is the aic's.

use gait::regression::{Dataset, cross_validated_r2, fit, r_squared};
use gait::sensors::HEAD;
use ipc_schema::frames::{ModelFrame, PeriodSample};
use std::time::Instant;

/// How a fit went.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    pub increment: u32,
    pub samples: usize,
    pub fit_ms: f64,
    /// Heading velocity (period mean): in-sample and 5-fold cross-validated over periods.
    pub heading_r2_in_sample: f64,
    pub heading_r2: f64,
}

pub struct LearnerTask {
    sizes: (usize, usize, usize),
    ridge: f64,
    increment: u32,
    data: Dataset,
    base_gait: Vec<f64>,
    frame: Box<ModelFrame>,
    /// Every increment's data, kept for analysis (a few hundred kB per increment).
    history: Vec<(Vec<f64>, Dataset)>,
    /// Every model fitted so far, in increment order.
    models: Vec<gait::ForwardModel>,
}

impl LearnerTask {
    pub fn new(sizes: (usize, usize, usize), ridge: f64) -> Self {
        let (n, m, c) = sizes;
        LearnerTask {
            sizes,
            ridge,
            increment: 0,
            data: Dataset::new(n * c, m * c),
            base_gait: vec![0.0; n * c],
            frame: ModelFrame::boxed_zero(),
            history: Vec::new(),
            models: Vec::new(),
        }
    }

    /// Takes one sample; returns the fitted model when it was the increment's last.
    pub fn on_sample(
        &mut self,
        s: &PeriodSample,
    ) -> Result<Option<(&ModelFrame, FitReport)>, String> {
        let (n, m, c) = self.sizes;
        if (s.n as usize, s.m as usize, s.c as usize) != self.sizes {
            return Err(format!(
                "period sample sizes ({}, {}, {}) are not the learner's {:?}",
                s.n, s.m, s.c, self.sizes
            ));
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
        let model =
            fit(self.sizes, &self.base_gait, &self.data, self.ridge).map_err(|e| e.to_string())?;
        let fit_ms = t0.elapsed().as_secs_f64() * 1e3;
        let heading_r2_in_sample = r_squared(&model, &self.data, HEAD);
        let heading_r2 =
            cross_validated_r2(self.sizes, &self.base_gait, &self.data, self.ridge, 5, HEAD)
                .unwrap_or(f64::NAN);
        crate::tasks::aic::model_to_frame(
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

    /// The last model fitted, in frame form.
    pub fn last_frame(&self) -> Option<&ModelFrame> {
        (!self.models.is_empty()).then_some(&*self.frame)
    }

    /// (base gait, samples) of every increment fitted so far.
    pub fn history(&self) -> &[(Vec<f64>, Dataset)] {
        &self.history
    }
}
