//! GP force models (section 3.1.1, eqs. 1-3): one GP per force dimension and per mode, fitted from
//! demonstrations, predicting mean, variance and their pose derivatives without allocation.
//!
//! Conventions: poses in the model set's frame (m, rad); forces are what the environment or human exerts ON
//! the tool (the `f` of eq. 4), so a surface under the tool gives a positive z force, `c2 > 0`, `HingeSide::Below`.

mod bench;
mod error;
mod fit;
mod lbfgs;
mod mean;
mod model;
mod nll;
mod scalar;
mod synthetic;
mod vexp;

pub use bench::{GpBenchReport, GpBenchSettings, run_gp_benchmark};
pub use error::GpError;
pub use fit::{
    Demonstration, FitSettings, MeanSpec, Priors, Subsampling, fit_dimension, fit_mode, subsample_even,
    subsample_greedy_variance,
};
pub use mean::{HingeSide, Hyperparameters, MeanFunction};
pub use model::{GpForceModel, MODEL_FILE_VERSION, ModelSet};
pub use nll::{NllData, NllValue, negative_log_likelihood, negative_log_likelihood_profiled};
pub use scalar::{MAX_TRAINING_POINTS, ScalarGp, se_ard_kernel};
pub use synthetic::{SplitMix64, SyntheticContact};
