//! One GP for one force dimension: eqs. 1-2 with precomputed `alpha` and `K^-1`.

use faer::Mat;
use faer::linalg::solvers::{DenseSolveCore, Solve};

use super::error::GpError;
use super::mean::{Hyperparameters, MeanFunction};
use crate::{ForcePrediction, MAX_DIM};

/// Most training points a GP may hold: the prediction keeps its `k_*` vector on the stack
/// (`MAX_TRAINING_POINTS` f64s) so it never allocates. The paper uses 50; the MPC cost grows as M^2.
pub const MAX_TRAINING_POINTS: usize = 256;

/// A GP over the pose for one force dimension (eqs. 1-2), ready to predict.
///
/// At construction it factors `K_y = K + sigma_n^2 I` once (faer Cholesky) and stores
/// `alpha = K_y^-1 (y - m(X))` and the dense inverse `K_y^-1`. The dense inverse, rather than the Cholesky
/// factor, is kept because the prediction takes `&self` and must not allocate: with `K_y^-1` the variance
/// `k_*^T K_y^-1 k_*` and its gradient `-2 (dk_*/dx)^T K_y^-1 k_*` are one pass of M dot products over
/// contiguous rows (vectorisable, no triangular solve, no scratch beyond a stack array of `k_*`),
/// and at M <= 200 the conditioning of `K_y` (noise variance >= 1e-6 relative) makes the explicit inverse
/// as accurate as two triangular solves for our purposes (checked against scikit-learn to 1e-9).
///
/// Cost of one prediction per force dimension: M kernel evaluations (one `exp` each) and O(M d) for the mean
/// and its gradient, O(M d^2) for the mean Hessian, O(M^2) for the variance and its gradient (one dense
/// `K_y^-1 k_*` product). The O(M^2) term dominates from M of about 50 up, as the paper's fig. 5 found for the
/// MPC solve time.
#[derive(Debug, Clone)]
pub struct ScalarGp {
    input_dim: usize,
    inputs: Vec<f64>,
    targets: Vec<f64>,
    hyper: Hyperparameters,
    mean: MeanFunction,
    inv_l2: [f64; MAX_DIM],
    alpha: Vec<f64>,
    k_inv: Vec<f64>,
}

/// Squared-exponential ARD kernel, eq. 1 (with a separate signal variance).
#[inline]
pub fn se_ard_kernel(x: &[f64], x2: &[f64], hyper: &Hyperparameters) -> f64 {
    let mut s = 0.0;
    for ((a, b), l) in x.iter().zip(x2).zip(&hyper.length_scales) {
        let r = (a - b) / l;
        s += r * r;
    }
    hyper.signal_variance * (-0.5 * s).exp()
}

impl ScalarGp {
    /// Builds the GP of eq. 2 from training inputs (row-major, `M x input_dim`), targets (M forces),
    /// hyperparameters and mean function; factors `K_y` and precomputes `alpha` and `K_y^-1`.
    pub fn new(
        input_dim: usize,
        inputs: Vec<f64>,
        targets: Vec<f64>,
        hyper: Hyperparameters,
        mean: MeanFunction,
    ) -> Result<Self, GpError> {
        let what = "gp";
        if input_dim == 0 || input_dim > MAX_DIM {
            return Err(super::error::invalid("input_dim", input_dim, "1..=6"));
        }
        let m = targets.len();
        if m == 0 {
            return Err(GpError::NotEnoughData {
                what: what.into(),
                found: 0,
                needed: 1,
            });
        }
        if m > MAX_TRAINING_POINTS {
            return Err(GpError::TooManyPoints {
                what: what.into(),
                found: m,
                max: MAX_TRAINING_POINTS,
            });
        }
        if inputs.len() != m * input_dim {
            return Err(GpError::ShapeMismatch {
                what: "gp inputs (M x input_dim values)".into(),
                expected: m * input_dim,
                found: inputs.len(),
            });
        }
        hyper.validate(input_dim, what)?;
        mean.validate(input_dim, what)?;
        if let Some(i) = inputs.iter().position(|v| !v.is_finite()) {
            return Err(super::error::invalid(format!("inputs[{i}]"), inputs[i], "finite"));
        }
        if let Some(i) = targets.iter().position(|v| !v.is_finite()) {
            return Err(super::error::invalid(
                format!("targets[{i}]"),
                targets[i],
                "finite",
            ));
        }
        let mut inv_l2 = [0.0; MAX_DIM];
        for (d, l) in hyper.length_scales.iter().enumerate() {
            inv_l2[d] = 1.0 / (l * l);
        }
        let row = |i: usize| &inputs[i * input_dim..(i + 1) * input_dim];
        let ky = Mat::<f64>::from_fn(m, m, |i, j| {
            se_ard_kernel(row(i), row(j), &hyper) + if i == j { hyper.noise_variance } else { 0.0 }
        });
        let llt = ky
            .llt(faer::Side::Lower)
            .map_err(|_| GpError::NotPositiveDefinite { what: what.into() })?;
        let resid = Mat::<f64>::from_fn(m, 1, |i, _| targets[i] - mean.eval(row(i)).0);
        let alpha_m = llt.solve(&resid);
        let kinv_m = llt.inverse();
        let alpha: Vec<f64> = (0..m).map(|i| alpha_m[(i, 0)]).collect();
        let mut k_inv = vec![0.0; m * m];
        for i in 0..m {
            for j in 0..m {
                // Symmetrise: the inverse's two triangles differ in the last bits.
                k_inv[i * m + j] = 0.5 * (kinv_m[(i, j)] + kinv_m[(j, i)]);
            }
        }
        if alpha.iter().chain(&k_inv).any(|v| !v.is_finite()) {
            return Err(GpError::NotPositiveDefinite { what: what.into() });
        }
        Ok(Self {
            input_dim,
            inputs,
            targets,
            hyper,
            mean,
            inv_l2,
            alpha,
            k_inv,
        })
    }

    /// Number of pose dimensions.
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }
    /// Number of training points M.
    pub fn len(&self) -> usize {
        self.targets.len()
    }
    /// Always false: a GP holds at least one point.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }
    /// Training inputs, row-major `M x input_dim`.
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }
    /// Training targets (forces), length M.
    pub fn targets(&self) -> &[f64] {
        &self.targets
    }
    /// Kernel hyperparameters.
    pub fn hyperparameters(&self) -> &Hyperparameters {
        &self.hyper
    }
    /// Mean function.
    pub fn mean_function(&self) -> &MeanFunction {
        &self.mean
    }
    /// `alpha = K_y^-1 (y - m(X))` (eq. 2's weights).
    pub fn alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// Predicts mean, latent variance (no observation noise) and their derivatives at `x` into row `row` of
    /// `out` (eq. 2, differentiated analytically). Allocation-free. An `x` shorter than `input_dim` gives a
    /// NaN mean and variance; a `row` >= [`MAX_DIM`] is ignored.
    #[inline]
    pub fn predict_row_into(&self, x: &[f64], out: &mut ForcePrediction, row: usize) {
        if row >= MAX_DIM {
            return;
        }
        if x.len() < self.input_dim {
            out.mean[row] = f64::NAN;
            out.variance[row] = f64::NAN;
            return;
        }
        match self.input_dim {
            1 => self.predict_d::<1>(x, out, row),
            2 => self.predict_d::<2>(x, out, row),
            3 => self.predict_d::<3>(x, out, row),
            4 => self.predict_d::<4>(x, out, row),
            5 => self.predict_d::<5>(x, out, row),
            _ => self.predict_d::<6>(x, out, row),
        }
    }

    // The input dimension is a const generic so the per-point loops over D unroll (3-D is the common case).
    #[allow(clippy::needless_range_loop)] // The symmetric Hessian triangle reads clearest with indices.
    fn predict_d<const D: usize>(&self, x: &[f64], out: &mut ForcePrediction, row: usize) {
        let m = self.targets.len();
        let mut xq = [0.0; D];
        xq.copy_from_slice(&x[..D]);
        let mut il2 = [0.0; D];
        il2.copy_from_slice(&self.inv_l2[..D]);
        let sf2 = self.hyper.signal_variance;
        let mut kbuf = [0.0f64; MAX_TRAINING_POINTS];

        // Eq. 2 mean: sum_j alpha_j k_j; dk_j/dx = -k_j q_j, d2k_j/dx2 = k_j (q_j q_j^T - diag(l^-2)),
        // with q_j = diag(l^-2) (x - x_j).
        let mut sum_ak = 0.0;
        let mut g = [0.0; D];
        let mut h = [[0.0; D]; D];
        for (j, (xj, aj)) in self.inputs.chunks_exact(D).zip(&self.alpha).enumerate() {
            let mut q = [0.0; D];
            let mut s = 0.0;
            for k in 0..D {
                let r = xq[k] - xj[k];
                q[k] = r * il2[k];
                s += r * q[k];
            }
            let kj = sf2 * (-0.5 * s).exp();
            kbuf[j] = kj;
            let a = aj * kj;
            sum_ak += a;
            for k in 0..D {
                g[k] -= a * q[k];
                for l in k..D {
                    h[k][l] += a * q[k] * q[l];
                }
            }
        }

        // Eq. 2 variance: sf2 - k^T K_y^-1 k; d/dx = -2 sum_i (K_y^-1 k)_i dk_i/dx = 2 sum_i w_i k_i q_i.
        let kv = &kbuf[..m];
        let mut wbuf = [0.0f64; MAX_TRAINING_POINTS];
        pulp::Arch::new().dispatch(KinvTimesK {
            k_inv: &self.k_inv,
            k: kv,
            w: &mut wbuf[..m],
        });
        let mut quad = 0.0;
        let mut vg = [0.0; D];
        for ((ki, wi), xi) in kv.iter().zip(&wbuf[..m]).zip(self.inputs.chunks_exact(D)) {
            let kw = ki * wi;
            quad += kw;
            for k in 0..D {
                vg[k] += 2.0 * kw * (xq[k] - xi[k]) * il2[k];
            }
        }

        let (m0, mk, dm, d2m) = self.mean.eval2(x);
        out.mean[row] = sum_ak + m0;
        out.variance[row] = (sf2 - quad).max(0.0);
        for k in 0..D {
            out.mean_grad[row][k] = g[k];
            out.variance_grad[row][k] = vg[k];
            for l in k..D {
                let v = h[k][l] - if k == l { il2[k] * sum_ak } else { 0.0 };
                out.mean_hessian[row][k][l] = v;
                out.mean_hessian[row][l][k] = v;
            }
        }
        out.mean_grad[row][mk] += dm;
        out.mean_hessian[row][mk][mk] += d2m;
    }
}

/// `w = K_y^-1 k` (row-major, M x M), the O(M^2) part of a prediction. Run through pulp's runtime dispatch
/// so it uses AVX2/AVX-512 FMA where the CPU has them (the workspace builds for baseline x86-64); summation
/// order, hence the last bits, depend on the vector width, but never between two calls on one machine.
struct KinvTimesK<'a> {
    k_inv: &'a [f64],
    k: &'a [f64],
    w: &'a mut [f64],
}

impl pulp::WithSimd for KinvTimesK<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let m = self.k.len();
        if m == 0 {
            return;
        }
        let (kh, kt) = S::as_simd_f64s(self.k);
        for (row, wi) in self.k_inv.chunks_exact(m).zip(self.w.iter_mut()) {
            let (rh, rt) = S::as_simd_f64s(row);
            let mut a0 = simd.splat_f64s(0.0);
            let mut a1 = simd.splat_f64s(0.0);
            let r2 = rh.chunks_exact(2);
            let k2 = kh.chunks_exact(2);
            let (rr, kr) = (r2.remainder(), k2.remainder());
            for (r, k) in r2.zip(k2) {
                a0 = simd.mul_add_f64s(r[0], k[0], a0);
                a1 = simd.mul_add_f64s(r[1], k[1], a1);
            }
            for (r, k) in rr.iter().zip(kr) {
                a0 = simd.mul_add_f64s(*r, *k, a0);
            }
            let mut s = simd.reduce_sum_f64s(a0) + simd.reduce_sum_f64s(a1);
            for (x, y) in rt.iter().zip(kt) {
                s += x * y;
            }
            *wi = s;
        }
    }
}
