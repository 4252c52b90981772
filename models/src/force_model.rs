//! The interface between a force model (the GPs of eqs. 1-3, or an analytic test double) and its users
//! (the stochastic dynamics of eqs. 6-9, the planner's costs and constraints, the belief of eq. 12).

/// Largest input (pose) or output (force) dimension: 6 for a full pose / wrench.
pub const MAX_DIM: usize = 6;

/// A force model's prediction at one pose, for every force dimension, with the derivatives the planner needs.
///
/// Fixed-size storage so a prediction never allocates; only the first `output_dim` rows and `input_dim`
/// columns are meaningful.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForcePrediction {
    /// Number of pose dimensions the model takes (3 or 6).
    pub input_dim: usize,
    /// Number of force dimensions the model predicts (3 or 6).
    pub output_dim: usize,
    /// Posterior mean of each force dimension, in N (or N m), eq. 2.
    pub mean: [f64; MAX_DIM],
    /// Posterior variance of each force dimension, in N^2, eq. 2: the latent variance (no observation noise),
    /// or the predictive variance of a measurement for a GP built with `with_predictive_variance(true)`.
    pub variance: [f64; MAX_DIM],
    /// `mean_grad[i][j]` = d mean_i / d x_j.
    pub mean_grad: [[f64; MAX_DIM]; MAX_DIM],
    /// `variance_grad[i][j]` = d variance_i / d x_j.
    pub variance_grad: [[f64; MAX_DIM]; MAX_DIM],
    /// `mean_hessian[i][j][k]` = d^2 mean_i / (d x_j d x_k); the well-damped constraint's Jacobian needs it.
    pub mean_hessian: [[[f64; MAX_DIM]; MAX_DIM]; MAX_DIM],
}

impl ForcePrediction {
    /// A zeroed prediction for a model with the given dimensions.
    pub fn zeros(input_dim: usize, output_dim: usize) -> Self {
        Self {
            input_dim,
            output_dim,
            mean: [0.0; MAX_DIM],
            variance: [0.0; MAX_DIM],
            mean_grad: [[0.0; MAX_DIM]; MAX_DIM],
            variance_grad: [[0.0; MAX_DIM]; MAX_DIM],
            mean_hessian: [[[0.0; MAX_DIM]; MAX_DIM]; MAX_DIM],
        }
    }
}

/// A model of the external force over the tool pose, for one mode (human goal).
///
/// Implemented by the GP model of one mode, and by analytic models in tests.
pub trait ForceModel {
    /// Number of pose dimensions the model takes (3 or 6).
    fn input_dim(&self) -> usize;
    /// Number of force dimensions the model predicts.
    fn output_dim(&self) -> usize;
    /// Predicts mean, variance and their derivatives at pose `x` (length `input_dim`) into `out`.
    /// Must not allocate: it runs inside the planner's iteration.
    fn predict_into(&self, x: &[f64], out: &mut ForcePrediction);
}
