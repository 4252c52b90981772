//! Force chance constraint margin (eq. 18) and the contact stiffness estimate (eq. 19).
//!
//! For a Gaussian force `f ~ N(mu, sigma^2)`, `P(f < fbar) >= 1 - eps` holds iff
//! `mu <= fbar - Phi^-1(1 - eps) sigma` with the standard normal quantile `Phi^-1(p) = sqrt(2) erfinv(2p - 1)`,
//! so `Phi^-1(1 - eps) = sqrt(2) erfinv(1 - 2 eps)`. The printed eq. 18 uses `erfinv(1 - eps)`, which is not that
//! quantile; the authors' code multiplies sigma by `erfinv(p)` for a "probability parameter" `p` (0.2 in their
//! contact config, i.e. a margin of 0.18 sigma). Both are offered by [`ChanceQuantile`].
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]
use crate::force_model::ForcePrediction;

/// Inverse error function on (-1, 1); `+-inf` at `+-1` and NaN outside `[-1, 1]`.
///
/// Giles' single-precision approximation refined by three Newton steps on `erf` (on `erfc` in the tails).
pub fn erfinv(y: f64) -> f64 {
    if y.is_nan() || !(-1.0..=1.0).contains(&y) {
        return f64::NAN;
    }
    if y == 1.0 {
        return f64::INFINITY;
    }
    if y == -1.0 {
        return f64::NEG_INFINITY;
    }
    let w = -((1.0 - y) * (1.0 + y)).ln();
    let mut x = if w < 5.0 {
        let w = w - 2.5;
        let mut p = 2.810_226_36e-08;
        p = 3.432_739_39e-07 + p * w;
        p = -3.523_387_7e-06 + p * w;
        p = -4.391_506_54e-06 + p * w;
        p = 0.000_218_580_87 + p * w;
        p = -0.001_253_725_03 + p * w;
        p = -0.004_177_681_64 + p * w;
        p = 0.246_640_727 + p * w;
        p = 1.501_409_41 + p * w;
        p * y
    } else {
        let w = w.sqrt() - 3.0;
        let mut p = -0.000_200_214_257;
        p = 0.000_100_950_558 + p * w;
        p = 0.001_349_343_22 + p * w;
        p = -0.003_673_428_44 + p * w;
        p = 0.005_739_507_73 + p * w;
        p = -0.007_622_461_3 + p * w;
        p = 0.009_438_870_47 + p * w;
        p = 1.001_674_06 + p * w;
        p = 2.832_976_82 + p * w;
        p * y
    };
    let two_over_sqrt_pi = std::f64::consts::FRAC_2_SQRT_PI;
    for _ in 0..3 {
        // In the tails erf(x) - y cancels: use erfc, which keeps its relative precision (1 - |y| is exact).
        let err = if y > 0.5 {
            (1.0 - y) - libm::erfc(x)
        } else if y < -0.5 {
            libm::erfc(-x) - (1.0 + y)
        } else {
            libm::erf(x) - y
        };
        let deriv = two_over_sqrt_pi * (-x * x).exp();
        if deriv > 0.0 {
            x -= err / deriv;
        }
    }
    x
}

/// Standard normal quantile `Phi^-1(p) = sqrt(2) erfinv(2p - 1)`.
pub fn normal_quantile(p: f64) -> f64 {
    std::f64::consts::SQRT_2 * erfinv(2.0 * p - 1.0)
}

/// How the chance constraint's margin factor `kappa` (margin = `kappa` sigma) is computed (eq. 18).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ChanceQuantile {
    /// The exact Gaussian condition: `kappa = Phi^-1(1 - epsilon) = sqrt(2) erfinv(1 - 2 epsilon)`, for a
    /// violation probability `epsilon` in (0, 1).
    Gaussian {
        /// Allowed probability of exceeding the bound.
        epsilon: f64,
    },
    /// The authors' code: `kappa = erfinv(p)` for a probability parameter `p` in (-1, 1).
    AuthorsErfinv {
        /// The probability parameter (0.2 in the authors' contact config).
        p: f64,
    },
}

impl ChanceQuantile {
    /// The margin factor `kappa` of eq. 18 (`mu <= fbar - kappa sigma`).
    pub fn kappa(&self) -> f64 {
        match *self {
            ChanceQuantile::Gaussian { epsilon } => normal_quantile(1.0 - epsilon),
            ChanceQuantile::AuthorsErfinv { p } => erfinv(p),
        }
    }
}

/// The chance-constraint residual `fbar - kappa sqrt(variance) - mean` (eq. 18): non-negative when satisfied.
pub fn chance_margin(mean: f64, variance: f64, bound: f64, kappa: f64) -> f64 {
    bound - kappa * variance.max(0.0).sqrt() - mean
}

/// The estimated environment stiffness along axis `i` at the prediction's pose (eq. 19), in N/m:
/// `K_e,i = |d mu_i / d x_i|`.
///
/// The magnitude is used because the sign of the slope depends on the force sensor's convention (the authors'
/// hinge fits have a positive slope, a restoring force on the tool has a negative one); the well-damped
/// condition of eq. 20 needs the stiffness magnitude either way.
pub fn contact_stiffness(prediction: &ForcePrediction, axis: usize) -> f64 {
    prediction.mean_grad[axis][axis].abs()
}

/// Gradient of [`contact_stiffness`] with respect to the pose:
/// `d K_e,i / d x_j = sign(d mu_i/d x_i) d^2 mu_i / (d x_i d x_j)` (zero where the slope is exactly zero).
pub fn contact_stiffness_gradient(prediction: &ForcePrediction, axis: usize, out: &mut [f64]) {
    let slope = prediction.mean_grad[axis][axis];
    let sign = if slope > 0.0 {
        1.0
    } else if slope < 0.0 {
        -1.0
    } else {
        0.0
    };
    for (j, o) in out.iter_mut().enumerate().take(prediction.input_dim) {
        *o = sign * prediction.mean_hessian[axis][axis][j];
    }
}
