//! Kernel hyperparameters (eq. 1) and mean functions (eq. 3).

use serde::{Deserialize, Serialize};

use super::error::{GpError, invalid};
use crate::MAX_DIM;

/// Hyperparameters of the squared-exponential ARD kernel of eq. 1, for one force dimension.
///
/// `k(x, x') = signal_variance * exp(-1/2 (x - x')^T diag(l^-2) (x - x'))`, and the observations carry an
/// independent `noise_variance` (erratum: the paper's eq. 1 writes sigma_n^2 for both).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hyperparameters {
    /// One length scale per input dimension, in the input's unit (m, rad). All > 0.
    pub length_scales: Vec<f64>,
    /// Signal variance sigma_f^2 of the kernel, in N^2. > 0.
    pub signal_variance: f64,
    /// Observation noise variance sigma_n^2, in N^2. > 0.
    pub noise_variance: f64,
}

impl Hyperparameters {
    /// The authors' typical fit: length 0.1 m, signal variance 1 N^2, noise 13 N^2.
    pub fn typical(input_dim: usize) -> Self {
        Self {
            length_scales: vec![0.1; input_dim],
            signal_variance: 1.0,
            noise_variance: 13.0,
        }
    }

    /// Checks sizes and ranges; `what` names the model in the error.
    pub fn validate(&self, input_dim: usize, what: &str) -> Result<(), GpError> {
        if self.length_scales.len() != input_dim {
            return Err(GpError::ShapeMismatch {
                what: format!("{what}.length_scales"),
                expected: input_dim,
                found: self.length_scales.len(),
            });
        }
        for (i, l) in self.length_scales.iter().enumerate() {
            if !(l.is_finite() && *l > 0.0) {
                return Err(invalid(format!("{what}.length_scales[{i}]"), l, "finite and > 0"));
            }
        }
        if !(self.signal_variance.is_finite() && self.signal_variance > 0.0) {
            return Err(invalid(
                format!("{what}.signal_variance"),
                self.signal_variance,
                "finite and > 0",
            ));
        }
        if !(self.noise_variance.is_finite() && self.noise_variance > 0.0) {
            return Err(invalid(
                format!("{what}.noise_variance"),
                self.noise_variance,
                "finite and > 0",
            ));
        }
        Ok(())
    }
}

/// On which side of the kink `c3` the hinge of eq. 3 is active.
///
/// `Above`: active for `x_k > c3` (the paper's printed form, contact "on the right"). `Below`: active for
/// `x_k < c3`, e.g. a table under the tool, touched when z drops below the surface height.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HingeSide {
    /// Active for `x_k > c3`, sign `s = +1`.
    Above,
    /// Active for `x_k < c3`, sign `s = -1`.
    Below,
}

impl HingeSide {
    /// The sign `s` in `max(0, s (x_k - c3))`.
    pub fn sign(self) -> f64 {
        match self {
            HingeSide::Above => 1.0,
            HingeSide::Below => -1.0,
        }
    }
}

/// Prior mean `m(x)` of one force dimension (eq. 2's `m`, eq. 3's hinge).
///
/// The hinge uses the continuous form `c1 + c2 * max(0, s (x_k - c3))` (erratum: the printed eq. 3,
/// `c1 + c2 x` above `c3`, jumps at the kink). With the force convention of this crate (the force the
/// environment or human exerts ON the tool, the `f` of eq. 4), a surface below the tool at height `c3`
/// is `side = Below` with `c2 = +stiffness` (N/m): `f_z = c1 + k * max(0, c3 - z)` pushes the tool back up.
///
/// With `smoothing = w > 0` the hinge's `max(0, u)` is the softplus `w ln(1 + exp(u / w))`: the same line
/// a few `w` past the kink on either side (at most `w ln 2` above it, at the kink), but with a continuous slope
/// and a finite second derivative `c2 / (4 w)` at the kink, which a Newton-type optimiser (the planner's SQP)
/// needs to converge on trajectories that touch the surface. `smoothing = 0` (the default, and what a model
/// file without the key means) is the exact hinge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum MeanFunction {
    /// `m(x) = 0`.
    Zero,
    /// `m(x) = c1 + c2 * max(0, s (x[input] - c3))`, eq. 3 in continuous form.
    Hinge {
        /// Index `k` of the input (pose) dimension the hinge acts on.
        input: usize,
        /// Side of the kink where the hinge is active.
        side: HingeSide,
        /// Offset, in N.
        c1: f64,
        /// Slope (stiffness), in N per input unit (N/m).
        c2: f64,
        /// Kink position, in the input's unit (m).
        c3: f64,
        /// Softplus width `w` of the kink, in the input's unit (m); 0 = the exact hinge.
        #[serde(default, skip_serializing_if = "is_zero")]
        smoothing: f64,
    },
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `ln(1 + e^t)` without overflow.
#[inline]
fn softplus(t: f64) -> f64 {
    if t > 30.0 {
        t
    } else if t < -30.0 {
        t.exp()
    } else {
        t.exp().ln_1p()
    }
}

/// `1 / (1 + e^-t)`.
#[inline]
fn sigmoid(t: f64) -> f64 {
    1.0 / (1.0 + (-t).exp())
}

impl MeanFunction {
    /// Value `m(x)` and its derivative along its input: `(m, k, dm/dx_k)` (eq. 3). For `Zero`, `k = 0`
    /// and the derivative is 0. For the exact hinge the second derivative is 0 almost everywhere (the kink's
    /// Dirac is dropped); a smoothed hinge has one, from [`Self::eval2`].
    /// An `x` too short for the hinge's input gives NaN.
    #[inline]
    pub fn eval(&self, x: &[f64]) -> (f64, usize, f64) {
        let (m, k, dm, _) = self.eval2(x);
        (m, k, dm)
    }

    /// [`Self::eval`] with the second derivative along the input: `(m, k, dm/dx_k, d2m/dx_k^2)`. The second
    /// derivative is 0 for the exact hinge (its Dirac at the kink is dropped) and `c2 sigma (1 - sigma) / w`
    /// for the smoothed one (`sigma` the logistic of `u / w`).
    #[inline]
    pub fn eval2(&self, x: &[f64]) -> (f64, usize, f64, f64) {
        match *self {
            MeanFunction::Zero => (0.0, 0, 0.0, 0.0),
            MeanFunction::Hinge {
                input,
                side,
                c1,
                c2,
                c3,
                smoothing,
            } => {
                let Some(xk) = x.get(input) else {
                    return (f64::NAN, 0, f64::NAN, f64::NAN);
                };
                let s = side.sign();
                let u = s * (xk - c3);
                if smoothing > 0.0 {
                    let t = u / smoothing;
                    let sg = sigmoid(t);
                    (
                        c1 + c2 * smoothing * softplus(t),
                        input,
                        c2 * s * sg,
                        c2 * sg * (1.0 - sg) / smoothing,
                    )
                } else if u > 0.0 {
                    (c1 + c2 * u, input, c2 * s, 0.0)
                } else {
                    (c1, input, 0.0, 0.0)
                }
            }
        }
    }

    /// The hinge basis `max(0, s (x_k - c3))` (or its softplus), the regressor of `c2`; 0 for `Zero`.
    #[inline]
    pub fn basis(&self, x: &[f64]) -> f64 {
        match *self {
            MeanFunction::Zero => 0.0,
            MeanFunction::Hinge {
                input,
                side,
                c3,
                smoothing,
                ..
            } => x.get(input).map_or(f64::NAN, |xk| {
                let u = side.sign() * (xk - c3);
                if smoothing > 0.0 {
                    smoothing * softplus(u / smoothing)
                } else {
                    u.max(0.0)
                }
            }),
        }
    }

    /// The same mean with the hinge's kink smoothed over `width` (see the type's docs); `Zero` unchanged.
    pub fn with_smoothing(&self, width: f64) -> Self {
        let mut mean = *self;
        if let MeanFunction::Hinge { smoothing, .. } = &mut mean {
            *smoothing = width;
        }
        mean
    }

    /// Checks the input index and that the constants are finite; `what` names the model in the error.
    pub fn validate(&self, input_dim: usize, what: &str) -> Result<(), GpError> {
        if let MeanFunction::Hinge {
            input,
            c1,
            c2,
            c3,
            smoothing,
            ..
        } = *self
        {
            if !(smoothing.is_finite() && smoothing >= 0.0) {
                return Err(invalid(
                    format!("{what}.mean.smoothing"),
                    smoothing,
                    "finite and >= 0",
                ));
            }
            if input >= input_dim || input >= MAX_DIM {
                return Err(invalid(
                    format!("{what}.mean.input"),
                    input,
                    &format!("an input index in 0..{input_dim}"),
                ));
            }
            for (name, v) in [("c1", c1), ("c2", c2), ("c3", c3)] {
                if !v.is_finite() {
                    return Err(invalid(format!("{what}.mean.{name}"), v, "finite"));
                }
            }
        }
        Ok(())
    }
}
