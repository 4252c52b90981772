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
//! continuous `c1 + c2 max(0, s (x_k - c3))` (with a side sign `s`), optionally with the kink smoothed by a
//! softplus of width `w` ([`ModelSet::with_hinge_smoothing`]; the planner plans on such a copy). The variance
//! returned is the latent one (`sigma_f^2 - k^T K_y^-1 k`, no observation noise), far from the data it reverts
//! to sigma_f^2.
//!
//! ## Dynamics, arm, belief, disturbance, chance constraint (sections 3.2-3.4, 4.2-4.3)
//! [`dynamics`]: the stochastic admittance step (eqs. 4-9) per axis, [`StochasticState`] (mean pose/velocity
//! and a per-axis 2x2 covariance), [`step`] with its [`StepJacobian`]. [`HumanArm`]: eqs. 10-11, 15 (FK, closed-
//! form IK with `q3 = 0`, Jacobian, torques, manipulability, ergonomic cost). [`Belief`]: eq. 12 in log space.
//! [`h2_norm_squared`] / [`h2_free_closed_form`]: eqs. 16-17. [`ChanceQuantile`], [`chance_margin`],
//! [`contact_stiffness`]: eqs. 18-19. Errata and choices applied:
//! - eq. 5: the position is updated with the new velocity; the default [`Integrator::Implicit`] uses
//!   `dt/(M + dt D)` as force gain (backward Euler, steady velocity exactly `f/D`); the printed and authors'
//!   `dt/M` is [`Integrator::Authors`].
//! - eq. 9: `vec(A S A^T) = (A kron A) vec(S)`; with diagonal M, D and GP variance the covariance is
//!   block-diagonal per axis, three numbers per axis.
//! - eq. 12: likelihood `det(2 pi S)^(-1/2) exp(-1/2 r^T S^-1 r)` (the print drops -1/2 and the sign), with a
//!   3 N gate and a log floor of -8 below the best mode.
//! - eq. 18: the Gaussian quantile is `Phi^-1(1 - eps) = sqrt(2) erfinv(1 - 2 eps)`; the printed
//!   `erfinv(1 - eps)` is not it; the authors' `erfinv(p)` is offered as [`ChanceQuantile::AuthorsErfinv`].
//! - eq. 19: the stiffness is the magnitude of the GP mean's slope (sensor sign conventions differ).
#![deny(missing_docs)]

mod arm;
mod belief;
mod chance;
mod disturbance;
pub mod dynamics;
mod force_model;
mod gp;

pub use arm::{ArmError, Ellipsoid, ErgonomicCost, HumanArm, TorqueJacobians};
pub use belief::{Belief, BeliefError, BeliefSettings, log_likelihood};
pub use chance::{
    ChanceQuantile, chance_margin, contact_stiffness, contact_stiffness_gradient, erfinv, normal_quantile,
};
pub use disturbance::{
    DisturbanceError, DisturbanceModel, H2Cost, H2Free, h2_free_closed_form, h2_norm_squared, solve_lyapunov,
};
pub use dynamics::{
    Admittance, AxisCovariance, Discretisation, Integrator, StepJacobian, StochasticState, step,
};
pub use force_model::{ForceModel, ForcePrediction, MAX_DIM};
pub use gp::{
    Demonstration, FitSettings, GpBenchReport, GpBenchSettings, GpError, GpForceModel, HingeSide,
    Hyperparameters, MAX_TRAINING_POINTS, MODEL_FILE_VERSION, MeanFunction, MeanSpec, ModelSet, NllData,
    NllValue, Priors, ScalarGp, SplitMix64, Subsampling, SyntheticContact, fit_dimension, fit_mode,
    negative_log_likelihood, negative_log_likelihood_profiled, run_gp_benchmark, se_ard_kernel,
    subsample_even, subsample_greedy_variance,
};
