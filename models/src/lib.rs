//! The paper's models as pure functions and plain structs (Haninger, Hegeler, Peternel 2023, sections 3-4).
//!
//! No I/O, no threads, no zenoh: every equation of the paper that comanip uses has its one home here, so the
//! planner, the estimators and the services share the same code, and each piece is tested and benchmarked alone.
//!
//! (Module overview and the errata table are filled in by the modules' authors.)
//!
//! ## GP force models (section 3.1.1, eqs. 1-3)
//! [`GpForceModel`] is one mode's force model (one GP per force dimension over the tool pose, implementing
//! [`ForceModel`]); [`ModelSet`] holds all modes and saves/loads the versioned JSON model file;
//! [`fit_mode`] fits a mode from [`Demonstration`]s with [`FitSettings`]. Errata applied: eq. 1 writes
//! sigma_n^2 for both the kernel's signal variance and the noise variance, we use a separate signal variance
//! sigma_f^2 and noise variance sigma_n^2; eq. 3's hinge `c1 + c2 x` above `c3` jumps at the kink, we use the
//! continuous `c1 + c2 max(0, s (x_k - c3))` (with a side sign `s`). The variance returned is the latent one
//! (`sigma_f^2 - k^T K_y^-1 k`, no observation noise), far from the data it reverts to sigma_f^2.
#![deny(missing_docs)]

mod force_model;
mod gp;

pub use force_model::{ForceModel, ForcePrediction, MAX_DIM};
pub use gp::{
    Demonstration, FitSettings, GpBenchReport, GpBenchSettings, GpError, GpForceModel, HingeSide, Hyperparameters,
    MAX_TRAINING_POINTS, MODEL_FILE_VERSION, MeanFunction, MeanSpec, ModelSet, NllData, NllValue, Priors,
    ScalarGp, SplitMix64, Subsampling, SyntheticContact, fit_dimension, fit_mode, negative_log_likelihood,
    negative_log_likelihood_profiled, run_gp_benchmark, se_ard_kernel, subsample_even, subsample_greedy_variance,
};
