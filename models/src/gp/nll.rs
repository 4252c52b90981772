//! Negative log marginal likelihood of eq. 2's GP and its analytic gradient (the fitting objective of
//! section 3.1.1), with log-parameterised kernel hyperparameters and the hinge constants of eq. 3.

use faer::Mat;
use faer::linalg::solvers::{DenseSolveCore, Solve};

use super::error::GpError;
use super::mean::MeanFunction;
use crate::MAX_DIM;

/// Training data of one force dimension, with the pairwise squared distances per input precomputed
/// (they do not change while the hyperparameters are optimised).
#[derive(Debug, Clone)]
pub struct NllData {
    input_dim: usize,
    inputs: Vec<f64>,
    targets: Vec<f64>,
    sqdiff: Vec<f64>,
}

impl NllData {
    /// Data from row-major inputs (`M x input_dim`) and M targets.
    pub fn new(input_dim: usize, inputs: Vec<f64>, targets: Vec<f64>) -> Result<Self, GpError> {
        let m = targets.len();
        if input_dim == 0 || input_dim > MAX_DIM {
            return Err(super::error::invalid("input_dim", input_dim, "1..=6"));
        }
        if inputs.len() != m * input_dim {
            return Err(GpError::ShapeMismatch {
                what: "nll inputs (M x input_dim values)".into(),
                expected: m * input_dim,
                found: inputs.len(),
            });
        }
        if m < 2 {
            return Err(GpError::NotEnoughData {
                what: "likelihood".into(),
                found: m,
                needed: 2,
            });
        }
        let mut sqdiff = vec![0.0; input_dim * m * m];
        for k in 0..input_dim {
            for i in 0..m {
                for j in 0..m {
                    let r = inputs[i * input_dim + k] - inputs[j * input_dim + k];
                    sqdiff[(k * m + i) * m + j] = r * r;
                }
            }
        }
        Ok(Self {
            input_dim,
            inputs,
            targets,
            sqdiff,
        })
    }
    /// Number of points M.
    pub fn len(&self) -> usize {
        self.targets.len()
    }
    /// Always false (at least two points).
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }
    /// Input dimension.
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }
    /// Row-major inputs.
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }
    /// Targets.
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }
    /// Number of kernel parameters: `input_dim` log length scales, log signal variance, log noise variance.
    pub fn n_kernel_params(&self) -> usize {
        self.input_dim + 2
    }
}

/// Value and gradient of the negative log marginal likelihood.
#[derive(Debug, Clone, PartialEq)]
pub struct NllValue {
    /// `1/2 r^T K_y^-1 r + 1/2 log|K_y| + M/2 log(2 pi)`, `r = y - m(X)`.
    pub nll: f64,
    /// Gradient w.r.t. `[log l_1.. log l_d, log sigma_f^2, log sigma_n^2]`, then `[c1, c2]` for a hinge.
    pub grad: Vec<f64>,
    /// Hinge constants used: the given ones, or the generalised-least-squares optimum when profiled.
    pub c: [f64; 2],
}

/// How the mean's linear constants enter.
#[derive(Clone, Copy)]
enum MeanMode<'a> {
    Zero,
    Fixed { basis: &'a [f64], c1: f64, c2: f64 },
    Profiled { basis: &'a [f64] },
}

/// Negative log marginal likelihood (section 3.1.1, eq. 2's evidence) and its analytic gradient.
///
/// `log_theta = [log l_1, .., log l_d, log sigma_f^2, log sigma_n^2]`. For a hinge mean (eq. 3) the gradient
/// also holds `d/dc1, d/dc2` (the constants are not log-parameterised: offset and stiffness take either sign);
/// `c3` is not differentiated (the fit searches it in 1-D, the likelihood has kinks in it).
pub fn negative_log_likelihood(
    data: &NllData,
    log_theta: &[f64],
    mean: &MeanFunction,
) -> Result<NllValue, GpError> {
    match *mean {
        MeanFunction::Zero => nll_core(data, log_theta, MeanMode::Zero),
        MeanFunction::Hinge { c1, c2, .. } => {
            let basis = hinge_basis(data, mean);
            nll_core(
                data,
                log_theta,
                MeanMode::Fixed {
                    basis: &basis,
                    c1,
                    c2,
                },
            )
        }
    }
}

/// The likelihood with the hinge's `c1, c2` replaced by their optimum for the given kernel parameters
/// (generalised least squares, `c = (H^T K_y^-1 H)^-1 H^T K_y^-1 y`), so the fit optimises only the kernel.
/// By the envelope theorem the returned gradient (kernel part only) is the exact gradient of this profile.
pub fn negative_log_likelihood_profiled(
    data: &NllData,
    log_theta: &[f64],
    hinge: &MeanFunction,
) -> Result<NllValue, GpError> {
    let basis = hinge_basis(data, hinge);
    let mut v = nll_core(data, log_theta, MeanMode::Profiled { basis: &basis })?;
    v.grad.truncate(data.n_kernel_params());
    Ok(v)
}

fn hinge_basis(data: &NllData, mean: &MeanFunction) -> Vec<f64> {
    data.inputs
        .chunks_exact(data.input_dim)
        .map(|x| mean.basis(x))
        .collect()
}

fn nll_core(data: &NllData, log_theta: &[f64], mean: MeanMode<'_>) -> Result<NllValue, GpError> {
    let d = data.input_dim;
    let m = data.len();
    if log_theta.len() != d + 2 {
        return Err(GpError::ShapeMismatch {
            what: "log_theta".into(),
            expected: d + 2,
            found: log_theta.len(),
        });
    }
    let not_pd = || GpError::NotPositiveDefinite {
        what: "likelihood".into(),
    };
    if log_theta.iter().any(|v| !v.is_finite() || v.abs() > 700.0) {
        return Err(not_pd());
    }
    let mut il2 = [0.0; MAX_DIM];
    for k in 0..d {
        il2[k] = (-2.0 * log_theta[k]).exp();
    }
    let sf2 = log_theta[d].exp();
    let sn2 = log_theta[d + 1].exp();

    let mut kf = vec![0.0; m * m];
    for i in 0..m {
        for j in i..m {
            let mut s = 0.0;
            for (k, l) in il2.iter().enumerate().take(d) {
                s += data.sqdiff[(k * m + i) * m + j] * l;
            }
            let v = sf2 * (-0.5 * s).exp();
            kf[i * m + j] = v;
            kf[j * m + i] = v;
        }
    }
    let ky = Mat::<f64>::from_fn(m, m, |i, j| kf[i * m + j] + if i == j { sn2 } else { 0.0 });
    let llt = ky.llt(faer::Side::Lower).map_err(|_| not_pd())?;

    let y = &data.targets;
    let (c, basis) = match mean {
        MeanMode::Zero => ([0.0, 0.0], None),
        MeanMode::Fixed { basis, c1, c2 } => ([c1, c2], Some(basis)),
        MeanMode::Profiled { basis } => {
            let rhs = Mat::<f64>::from_fn(m, 3, |i, j| match j {
                0 => y[i],
                1 => 1.0,
                _ => basis[i],
            });
            let sol = llt.solve(&rhs);
            let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for i in 0..m {
                a11 += sol[(i, 1)];
                a12 += sol[(i, 2)];
                a22 += basis[i] * sol[(i, 2)];
                b1 += sol[(i, 0)];
                b2 += basis[i] * sol[(i, 0)];
            }
            let det = a11 * a22 - a12 * a12;
            // An inactive hinge (no point past the kink) leaves only the offset identifiable.
            let c = if det > 1e-12 * a11 * a22.max(f64::MIN_POSITIVE) && a22 > 0.0 {
                [(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det]
            } else {
                [b1 / a11, 0.0]
            };
            (c, Some(basis))
        }
    };
    let resid = Mat::<f64>::from_fn(m, 1, |i, _| y[i] - c[0] - basis.map_or(0.0, |b| c[1] * b[i]));
    let alpha_m = llt.solve(&resid);
    let w = llt.inverse();
    let alpha: Vec<f64> = (0..m).map(|i| alpha_m[(i, 0)]).collect();
    if alpha.iter().any(|v| !v.is_finite()) {
        return Err(not_pd());
    }

    let lmat = llt.L();
    let mut logdet_half = 0.0;
    for i in 0..m {
        logdet_half += lmat[(i, i)].ln();
    }
    let quad: f64 = (0..m).map(|i| resid[(i, 0)] * alpha[i]).sum();
    let nll = 0.5 * quad + logdet_half + 0.5 * m as f64 * (2.0 * std::f64::consts::PI).ln();

    // dNLL/dtheta = -1/2 tr((alpha alpha^T - K_y^-1) dK_y/dtheta).
    let n_mean = if basis.is_some() { 2 } else { 0 };
    let mut grad = vec![0.0; d + 2 + n_mean];
    let mut g_sf = 0.0;
    let mut g_sn = 0.0;
    for i in 0..m {
        for j in 0..m {
            let a = alpha[i] * alpha[j] - w[(i, j)];
            let akf = a * kf[i * m + j];
            g_sf += akf;
            for (k, gk) in grad.iter_mut().enumerate().take(d) {
                *gk += akf * data.sqdiff[(k * m + i) * m + j];
            }
            if i == j {
                g_sn += a;
            }
        }
    }
    for k in 0..d {
        grad[k] *= -0.5 * il2[k];
    }
    grad[d] = -0.5 * g_sf;
    grad[d + 1] = -0.5 * sn2 * g_sn;
    if let Some(b) = basis {
        // dNLL/dc = -(dm/dc)^T alpha.
        grad[d + 2] = -alpha.iter().sum::<f64>();
        grad[d + 3] = -alpha.iter().zip(b).map(|(a, h)| a * h).sum::<f64>();
    }
    if !nll.is_finite() {
        return Err(not_pd());
    }
    Ok(NllValue { nll, grad, c })
}
