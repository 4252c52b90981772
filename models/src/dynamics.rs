//! Stochastic admittance dynamics (paper section 3.2, eqs. 4-9).
//!
//! Per axis `i` the rendered admittance is `M_i a + D_i v = f_i - f^r_i` (eq. 4 without stiffness), where `f` is the
//! external force measured at the tool and `f^r` the force reference: the force the robot itself tries to apply
//! to the environment/human. A positive `f^r_i` therefore pushes the tool towards negative `x_i` when no external
//! force acts, and the admittance settles where the external force equals the reference.
//!
//! # Integrator (eq. 5, as the authors' code has it)
//! Damping is integrated implicitly, then the position with the new velocity:
//!
//! ```text
//! (M + dt D) v+ = M v + dt (f - f_r)   =>   v+ = a v + b (f - f_r),  a = M/(M + dt D),  b = dt/(M + dt D)
//! x+ = x + dt v+
//! ```
//!
//! This is [`Integrator::Implicit`], the default: it is the backward-Euler step of the velocity equation, so the
//! steady velocity is exactly `(f - f_r)/D` for every `dt`. The paper's eq. 5 and the authors' code instead use
//! `b = dt/M` ([`Integrator::Authors`]); that mixes an implicit damping with an explicit force and overestimates
//! the steady velocity by a factor `1 + dt D/M` (5.5 at `dt` = 45 ms, `D` = 1000 Ns/m, `M` = 10 kg). It is kept
//! for comparison with the authors' figures.
//!
//! # Mean and covariance (eqs. 7-9)
//! The mean steps with the force model's mean evaluated at the mean pose (eq. 7); the covariance with the force
//! model's variance at the mean pose (eq. 8, linearised with the admittance matrices only, as the paper does).
//! Because M, D and the GP variance are diagonal, the state covariance stays block-diagonal per axis and is kept
//! as three numbers per axis ([`AxisCovariance`]); eq. 9 vectorised correctly reads
//! `vec(A S A^T) = (A kron A) vec(S)` (the printed `A kron A^T` is an erratum).
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]
use crate::force_model::{ForceModel, ForcePrediction, MAX_DIM};

/// Which discretisation of eq. 4 is used (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// `v+ = M/(M+dt D) v + dt/(M+dt D) (f - f_r)`: backward Euler in velocity (consistent; default).
    #[default]
    Implicit,
    /// `v+ = M/(M+dt D) v + dt/M (f - f_r)`: eq. 5 as printed and as in the authors' code.
    Authors,
}

/// The scalar coefficients `a`, `b` of one axis' velocity step and their partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisCoefficients {
    /// Velocity retention `a = M/(M + dt D)`.
    pub a: f64,
    /// Force gain `b` (s/kg): `dt/(M + dt D)` or `dt/M`.
    pub b: f64,
    /// d a / d M.
    pub da_dm: f64,
    /// d a / d D.
    pub da_dd: f64,
    /// d b / d M.
    pub db_dm: f64,
    /// d b / d D.
    pub db_dd: f64,
}

/// The coefficients of eq. 5/6 for one axis with mass `mass` (kg), damping `damping` (Ns/m) and step `dt` (s).
pub fn axis_coefficients(mass: f64, damping: f64, dt: f64, integrator: Integrator) -> AxisCoefficients {
    let den = mass + dt * damping;
    let den2 = den * den;
    let a = mass / den;
    let da_dm = dt * damping / den2;
    let da_dd = -mass * dt / den2;
    let (b, db_dm, db_dd) = match integrator {
        Integrator::Implicit => (dt / den, -dt / den2, -dt * dt / den2),
        Integrator::Authors => (dt / mass, -dt / (mass * mass), 0.0),
    };
    AxisCoefficients {
        a,
        b,
        da_dm,
        da_dd,
        db_dm,
        db_dd,
    }
}

/// The covariance of one axis' state `(x_i, v_i)`: one 2x2 block of the block-diagonal state covariance.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct AxisCovariance {
    /// Position variance (m^2).
    pub pos: f64,
    /// Position-velocity covariance (m^2/s).
    pub cross: f64,
    /// Velocity variance (m^2/s^2).
    pub vel: f64,
}

impl AxisCovariance {
    /// As a 2x2 matrix `[[pos, cross], [cross, vel]]`.
    pub fn matrix(&self) -> [[f64; 2]; 2] {
        [[self.pos, self.cross], [self.cross, self.vel]]
    }
}

/// Mean step of one axis (eq. 7): returns `(x+, v+)` from `(x, v)`, external force `force` and reference.
pub fn step_mean_axis(
    x: f64,
    v: f64,
    force: f64,
    force_reference: f64,
    c: &AxisCoefficients,
    dt: f64,
) -> (f64, f64) {
    let v_next = c.a * v + c.b * (force - force_reference);
    (x + dt * v_next, v_next)
}

/// Covariance step of one axis (eq. 8, block form of eq. 9): `S+ = A S A^T + B s B^T` with
/// `A = [[1, dt a], [0, a]]`, `B = [dt b, b]^T` and force variance `force_variance` (N^2).
pub fn step_covariance_axis(
    cov: &AxisCovariance,
    force_variance: f64,
    c: &AxisCoefficients,
    dt: f64,
) -> AxisCovariance {
    let vel = c.a * c.a * cov.vel + c.b * c.b * force_variance;
    let cross = c.a * cov.cross + dt * vel;
    let pos = cov.pos + 2.0 * dt * c.a * cov.cross + dt * dt * vel;
    AxisCovariance { pos, cross, vel }
}

/// Partial derivatives of [`step_covariance_axis`]: rows are `(pos+, cross+, vel+)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisCovarianceJacobian {
    /// d S+ / d (pos, cross, vel).
    pub wrt_cov: [[f64; 3]; 3],
    /// d S+ / d s (the force variance).
    pub wrt_force_variance: [f64; 3],
    /// d S+ / d M.
    pub wrt_mass: [f64; 3],
    /// d S+ / d D.
    pub wrt_damping: [f64; 3],
}

/// The Jacobian of the covariance step of one axis.
pub fn covariance_axis_jacobian(
    cov: &AxisCovariance,
    force_variance: f64,
    c: &AxisCoefficients,
    dt: f64,
) -> AxisCovarianceJacobian {
    let (a, b) = (c.a, c.b);
    // Partials of (pos+, cross+, vel+) with respect to a and b.
    let dvel_da = 2.0 * a * cov.vel;
    let dvel_db = 2.0 * b * force_variance;
    let d_da = [
        2.0 * dt * cov.cross + dt * dt * dvel_da,
        cov.cross + dt * dvel_da,
        dvel_da,
    ];
    let d_db = [dt * dt * dvel_db, dt * dvel_db, dvel_db];
    let b2 = b * b;
    let a2 = a * a;
    let mut j = AxisCovarianceJacobian {
        wrt_cov: [
            [1.0, 2.0 * dt * a, dt * dt * a2],
            [0.0, a, dt * a2],
            [0.0, 0.0, a2],
        ],
        wrt_force_variance: [dt * dt * b2, dt * b2, b2],
        ..Default::default()
    };
    for r in 0..3 {
        j.wrt_mass[r] = d_da[r] * c.da_dm + d_db[r] * c.db_dm;
        j.wrt_damping[r] = d_da[r] * c.da_dd + d_db[r] * c.db_dd;
    }
    j
}

/// The time step and integrator of eq. 5.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Discretisation {
    /// Step `dt` (s).
    pub dt: f64,
    /// Integrator variant.
    pub integrator: Integrator,
}

/// The diagonal admittance parameters of all axes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Admittance {
    /// Number of axes in use (3 or 6).
    pub dim: usize,
    /// Virtual mass per axis (kg, or kg m^2 for rotations).
    pub mass: [f64; MAX_DIM],
    /// Virtual damping per axis (Ns/m, or Nms/rad).
    pub damping: [f64; MAX_DIM],
}

impl Admittance {
    /// The same mass and damping on the first `dim` axes.
    pub fn uniform(dim: usize, mass: f64, damping: f64) -> Self {
        let mut m = [0.0; MAX_DIM];
        let mut d = [0.0; MAX_DIM];
        for i in 0..dim.min(MAX_DIM) {
            m[i] = mass;
            d[i] = damping;
        }
        Self {
            dim: dim.min(MAX_DIM),
            mass: m,
            damping: d,
        }
    }
}

/// The Gaussian state of the stochastic dynamics for one mode: mean pose/velocity and block-diagonal covariance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StochasticState {
    /// Number of axes in use (3 or 6).
    pub dim: usize,
    /// Mean pose (m, rad).
    pub pose: [f64; MAX_DIM],
    /// Mean velocity (m/s, rad/s).
    pub velocity: [f64; MAX_DIM],
    /// Covariance block of each axis.
    pub covariance: [AxisCovariance; MAX_DIM],
}

impl StochasticState {
    /// A state with zero covariance (the paper's initial condition `Sigma_t = 0`, eq. 13).
    pub fn deterministic(dim: usize, pose: &[f64], velocity: &[f64]) -> Self {
        let dim = dim.min(MAX_DIM);
        let mut s = Self {
            dim,
            pose: [0.0; MAX_DIM],
            velocity: [0.0; MAX_DIM],
            covariance: [AxisCovariance::default(); MAX_DIM],
        };
        for i in 0..dim {
            s.pose[i] = pose.get(i).copied().unwrap_or(0.0);
            s.velocity[i] = velocity.get(i).copied().unwrap_or(0.0);
        }
        s
    }
}

/// Jacobian of one full step [`step`] (eqs. 7-8) with respect to state, force reference, mass and damping.
///
/// Mean rows/columns are indexed `[x_0..x_{n-1}, v_0..v_{n-1}]`; covariance rows by axis then
/// `(pos, cross, vel)`. Because the force model's mean and variance depend on the pose, `mean_wrt_mean` has the
/// GP mean gradient in the velocity-from-pose block and `cov_wrt_pose` carries the GP variance gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepJacobian {
    /// d mean+ / d mean (2n x 2n).
    pub mean_wrt_mean: [[f64; 2 * MAX_DIM]; 2 * MAX_DIM],
    /// d mean+ / d f_r: only `(x_i, i)` and `(v_i, i)` are non-zero; stored as `[d x+_i, d v+_i]` per axis.
    pub mean_wrt_force_reference: [[f64; 2]; MAX_DIM],
    /// d mean+ / d M_i, per axis `[d x+_i, d v+_i]` (the mass of axis i only moves axis i).
    pub mean_wrt_mass: [[f64; 2]; MAX_DIM],
    /// d mean+ / d D_i, per axis `[d x+_i, d v+_i]`.
    pub mean_wrt_damping: [[f64; 2]; MAX_DIM],
    /// Per-axis covariance Jacobian (with respect to the axis' own covariance, force variance, M_i, D_i).
    pub cov_axis: [AxisCovarianceJacobian; MAX_DIM],
    /// d cov+_i / d x_j: `cov_wrt_pose[i][r][j]`, r in (pos, cross, vel).
    pub cov_wrt_pose: [[[f64; MAX_DIM]; 3]; MAX_DIM],
}

impl StepJacobian {
    /// All zeros.
    pub fn zeros() -> Self {
        Self {
            mean_wrt_mean: [[0.0; 2 * MAX_DIM]; 2 * MAX_DIM],
            mean_wrt_force_reference: [[0.0; 2]; MAX_DIM],
            mean_wrt_mass: [[0.0; 2]; MAX_DIM],
            mean_wrt_damping: [[0.0; 2]; MAX_DIM],
            cov_axis: [AxisCovarianceJacobian::default(); MAX_DIM],
            cov_wrt_pose: [[[0.0; MAX_DIM]; 3]; MAX_DIM],
        }
    }
}

/// One step of the stochastic dynamics (eqs. 7 and 8) for one mode.
///
/// `prediction` must be the force model's prediction at `state.pose` (see [`predict_at`]); it is taken as an
/// argument so a caller that also needs it for costs evaluates the model once. Writes the next state to `next`
/// and, if `jacobian` is given, the step's Jacobian. Does not allocate.
pub fn step(
    state: &StochasticState,
    prediction: &ForcePrediction,
    admittance: &Admittance,
    force_reference: &[f64],
    discretisation: Discretisation,
    next: &mut StochasticState,
    jacobian: Option<&mut StepJacobian>,
) {
    let Discretisation { dt, integrator } = discretisation;
    let n = state.dim;
    next.dim = n;
    let mut jac = jacobian;
    if let Some(j) = jac.as_deref_mut() {
        *j = StepJacobian::zeros();
    }
    for i in 0..n {
        let c = axis_coefficients(admittance.mass[i], admittance.damping[i], dt, integrator);
        let fr = force_reference.get(i).copied().unwrap_or(0.0);
        let f = prediction.mean[i];
        let (x1, v1) = step_mean_axis(state.pose[i], state.velocity[i], f, fr, &c, dt);
        next.pose[i] = x1;
        next.velocity[i] = v1;
        let s = prediction.variance[i].max(0.0);
        next.covariance[i] = step_covariance_axis(&state.covariance[i], s, &c, dt);
        if let Some(j) = jac.as_deref_mut() {
            // Velocity row, then the position row is identity + dt * velocity row.
            let (xi, vi) = (i, n + i);
            j.mean_wrt_mean[vi][vi] = c.a;
            for k in 0..n {
                j.mean_wrt_mean[vi][k] = c.b * prediction.mean_grad[i][k];
            }
            for col in 0..2 * n {
                j.mean_wrt_mean[xi][col] = dt * j.mean_wrt_mean[vi][col];
            }
            j.mean_wrt_mean[xi][xi] += 1.0;
            let dv_dm = c.da_dm * state.velocity[i] + c.db_dm * (f - fr);
            let dv_dd = c.da_dd * state.velocity[i] + c.db_dd * (f - fr);
            j.mean_wrt_force_reference[i] = [-dt * c.b, -c.b];
            j.mean_wrt_mass[i] = [dt * dv_dm, dv_dm];
            j.mean_wrt_damping[i] = [dt * dv_dd, dv_dd];
            let cj = covariance_axis_jacobian(&state.covariance[i], s, &c, dt);
            for r in 0..3 {
                for k in 0..n {
                    j.cov_wrt_pose[i][r][k] = if prediction.variance[i] > 0.0 {
                        cj.wrt_force_variance[r] * prediction.variance_grad[i][k]
                    } else {
                        0.0
                    };
                }
            }
            j.cov_axis[i] = cj;
        }
    }
}

/// Evaluates `model` at the pose of `state` into `out` (a convenience for [`step`]).
pub fn predict_at<F: ForceModel + ?Sized>(model: &F, state: &StochasticState, out: &mut ForcePrediction) {
    model.predict_into(&state.pose[..state.dim], out);
}
