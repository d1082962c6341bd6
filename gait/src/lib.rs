//! # gait: the paper's controller as pure, deterministic code
//!
//! "Interpretable Active Inference Gait Control Learning" (Szadkowski, Faigl), Algorithm 1 and
//! Section IV-B, pinned down in docs/DESIGN.md §3: a CPG-RBF network embeds sensors and the
//! efferent copy into phase space ([`cpg`], [`embedding`]), linear forward models ([`model`])
//! are fitted to babbling samples ([`babble`], [`regression`]), and Active Inference Control
//! ([`aic`]) estimates the state (eq. 6) and updates the gait (eq. 7) at every segment change,
//! toward a reference from the navigation strategies ([`reference`]). [`Controller`] wires
//! it all into one step per 10 ms tick and runs the stage machine ([`stage`]).
//!
//! No IO, no clocks, no threads, no allocation per tick; f64 throughout. Same seed, same
//! preset, same inputs: bit-identical outputs.
//!
//! ```
//! use gait::{Controller, Stage, Start, preset::{Ablation, Preset}, regression::{fit, Dataset}};
//! # let preset: Preset = gait::testing::small_preset(); // P = 8 ticks, C = 4, N = 2, M = 6
//! let mut ctl = Controller::new(&preset, Ablation::default(), 7, Start::Bootstrap);
//! let (n, m, c) = ctl.sizes();
//! let mut samples = Dataset::new(n * c, m * c);
//! let mut y_ref = vec![0.0; m];
//! y_ref[gait::sensors::HEAD] = 0.03; // walk forward at 3 cm/s
//! for k in 0..200 {
//!     let gamma = vec![0.001 * (k % 5) as f64; m]; // from the robot, in real life
//!     let seen = ctl.observe(k, &gamma).unwrap();
//!     if seen.sample {
//!         let (ubar, y) = ctl.last_sample();
//!         samples.push(ubar, y);
//!     }
//!     if seen.babble_complete {
//!         // The learner's job: a model from this increment's samples.
//!         let model = fit(ctl.sizes(), ctl.base_gait(), &samples, preset.bootstrap.ridge).unwrap();
//!         samples = Dataset::new(n * c, m * c);
//!         ctl.offer_model(model).unwrap();
//!     }
//!     let v = ctl.act(&y_ref).unwrap();
//!     assert!(v.iter().all(|x| x.abs() <= 1.0));
//! }
//! assert_eq!((ctl.stage(), ctl.models().len()), (Stage::Deploy, 2));
//! ```

#![warn(missing_docs)]

pub mod aic;
pub mod babble;
pub mod bayes;
pub mod controller;
pub mod cpg;
pub mod embedding;
pub mod lifelong;
pub mod model;
pub mod num;
pub mod preset;
pub mod reference;
pub mod regression;
pub mod sensors;
pub mod stage;
pub mod world_model;

#[doc(hidden)]
#[cfg(feature = "testing")]
pub mod testing;

pub use controller::{Controller, ControllerState, Observed, RestoreError, Start, StepError};
pub use model::ForwardModel;
pub use preset::{Ablation, Preset};
pub use stage::Stage;
