//! One GP for one force dimension: eqs. 1-2 with precomputed `alpha` and `K^-1`.

use faer::Mat;
use faer::linalg::solvers::{DenseSolveCore, Solve};

use super::error::GpError;
use super::mean::{Hyperparameters, MeanFunction};
use crate::{ForcePrediction, MAX_DIM};

/// Most training points a GP may hold: the prediction keeps its `k_*` vector on the stack
/// (`MAX_TRAINING_POINTS` f64s) so it never allocates. The paper uses 50; the MPC cost grows as M^2.
pub const MAX_TRAINING_POINTS: usize = 256;
/// Training sets up to this size predict with a smaller stack buffer (the paper's 50 points fit).
const SMALL_TRAINING_SET: usize = 64;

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
    /// The inputs transposed (`input_dim x M`: coordinate k of every point in row k), so the prediction's
    /// loops over the points run over contiguous lanes.
    inputs_by_axis: Vec<f64>,
    targets: Vec<f64>,
    hyper: Hyperparameters,
    mean: MeanFunction,
    inv_l2: [f64; MAX_DIM],
    alpha: Vec<f64>,
    k_inv: Vec<f64>,
    /// Predict the variance of a new measurement (`sigma_n^2` added) rather than of the latent force.
    predictive: bool,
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
        let mut inputs_by_axis = vec![0.0; m * input_dim];
        for (j, xj) in inputs.chunks_exact(input_dim).enumerate() {
            for (k, v) in xj.iter().enumerate() {
                inputs_by_axis[k * m + j] = *v;
            }
        }
        Ok(Self {
            input_dim,
            inputs,
            inputs_by_axis,
            targets,
            hyper,
            mean,
            inv_l2,
            alpha,
            k_inv,
            predictive: false,
        })
    }

    /// The same GP predicting the variance of a new measurement, `sigma_n^2 + sigma_f^2 - k_*^T K_y^-1 k_*`
    /// (the predictive variance the authors' planner uses), when `on`; the latent variance of eq. 2 (no
    /// observation noise, the default) when not. The variance gradient is the same either way.
    pub fn with_predictive_variance(mut self, on: bool) -> Self {
        self.predictive = on;
        self
    }

    /// Whether predictions include the observation noise variance (see
    /// [`ScalarGp::with_predictive_variance`]).
    pub fn predictive_variance(&self) -> bool {
        self.predictive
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

    /// Predicts mean, variance (latent, or predictive with [`ScalarGp::with_predictive_variance`]) and their
    /// derivatives at `x` into row `row` of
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
        // The kernel buffer lives on the stack, sized for the paper's 50 points unless the model has more (so a
        // prediction does not clear 2 KB it does not use).
        match (self.input_dim, self.targets.len() <= SMALL_TRAINING_SET) {
            (1, true) => self.predict_d::<1, SMALL_TRAINING_SET>(x, out, row),
            (2, true) => self.predict_d::<2, SMALL_TRAINING_SET>(x, out, row),
            (3, true) => self.predict_d::<3, SMALL_TRAINING_SET>(x, out, row),
            (4, true) => self.predict_d::<4, SMALL_TRAINING_SET>(x, out, row),
            (5, true) => self.predict_d::<5, SMALL_TRAINING_SET>(x, out, row),
            (_, true) => self.predict_d::<6, SMALL_TRAINING_SET>(x, out, row),
            (1, false) => self.predict_d::<1, MAX_TRAINING_POINTS>(x, out, row),
            (2, false) => self.predict_d::<2, MAX_TRAINING_POINTS>(x, out, row),
            (3, false) => self.predict_d::<3, MAX_TRAINING_POINTS>(x, out, row),
            (4, false) => self.predict_d::<4, MAX_TRAINING_POINTS>(x, out, row),
            (5, false) => self.predict_d::<5, MAX_TRAINING_POINTS>(x, out, row),
            (_, false) => self.predict_d::<6, MAX_TRAINING_POINTS>(x, out, row),
        }
    }

    // The input dimension is a const generic so the per-point loops over D unroll (3-D is the common case).
    fn predict_d<const D: usize, const M: usize>(&self, x: &[f64], out: &mut ForcePrediction, row: usize) {
        // One runtime dispatch per prediction: the whole body compiles for the CPU's vector extensions.
        pulp::Arch::new().dispatch(PredictRow::<D, M> {
            gp: self,
            x,
            out,
            row,
        });
    }

    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // The symmetric Hessian triangle reads clearest with indices.
    fn predict_body<S: pulp::Simd, const D: usize, const M: usize>(
        &self,
        simd: S,
        x: &[f64],
        out: &mut ForcePrediction,
        row: usize,
    ) {
        let m = self.targets.len();
        let mut xq = [0.0; D];
        xq.copy_from_slice(&x[..D]);
        let mut il2 = [0.0; D];
        il2.copy_from_slice(&self.inv_l2[..D]);
        let sf2 = self.hyper.signal_variance;
        let axis = |k: usize| &self.inputs_by_axis[k * m..(k + 1) * m];

        // Kernel values k_j = sf2 exp(-s_j / 2), s_j = sum_k (x_k - x_jk)^2 / l_k^2 (eq. 1), elementwise over
        // the points (vectorised), the exp included.
        let mut kbuf = [0.0f64; M];
        let kv = &mut kbuf[..m];
        for k in 0..D {
            let (xk, c) = (xq[k], -0.5 * il2[k]);
            for (s, xjk) in kv.iter_mut().zip(axis(k)) {
                let r = xk - xjk;
                *s += r * r * c;
            }
        }
        for v in kv.iter_mut() {
            *v = sf2 * super::vexp::exp_lane(*v);
        }
        let mut abuf = [0.0f64; M];
        let av = &mut abuf[..m];
        for ((a, kj), alpha) in av.iter_mut().zip(kv.iter()).zip(&self.alpha) {
            *a = alpha * kj;
        }

        // Eq. 2 mean: sum_j a_j with a_j = alpha_j k_j; dk_j/dx = -k_j q_j, d2k_j/dx2 = k_j (q_j q_j^T -
        // diag(l^-2)), with q_j = diag(l^-2) (x - x_j). Ten reductions over the points for D = 3, in vector
        // accumulators (the compiler does not reorder a float sum by itself).
        let zero = simd.splat_f64s(0.0);
        let mut acc_sum = zero;
        let mut acc_g = [zero; D];
        let mut acc_h = [[zero; D]; D];
        let (a_head, a_tail) = S::as_simd_f64s(av);
        let lanes = m - a_tail.len();
        let mut heads: [&[S::f64s]; D] = [&[]; D];
        for k in 0..D {
            heads[k] = S::as_simd_f64s(axis(k)).0;
        }
        let xs: [S::f64s; D] = std::array::from_fn(|k| simd.splat_f64s(xq[k]));
        let ls: [S::f64s; D] = std::array::from_fn(|k| simd.splat_f64s(il2[k]));
        for (v, a) in a_head.iter().enumerate() {
            let q: [S::f64s; D] =
                std::array::from_fn(|k| simd.mul_f64s(simd.sub_f64s(xs[k], heads[k][v]), ls[k]));
            acc_sum = simd.add_f64s(acc_sum, *a);
            for k in 0..D {
                let aq = simd.mul_f64s(*a, q[k]);
                acc_g[k] = simd.add_f64s(acc_g[k], aq);
                for l in k..D {
                    acc_h[k][l] = simd.mul_add_f64s(aq, q[l], acc_h[k][l]);
                }
            }
        }
        let mut sum_ak = simd.reduce_sum_f64s(acc_sum);
        let mut g = [0.0; D];
        let mut h = [[0.0; D]; D];
        for k in 0..D {
            g[k] = -simd.reduce_sum_f64s(acc_g[k]);
            for l in k..D {
                h[k][l] = simd.reduce_sum_f64s(acc_h[k][l]);
            }
        }
        for (j, a) in a_tail.iter().enumerate() {
            let j = lanes + j;
            let q: [f64; D] = std::array::from_fn(|k| (xq[k] - axis(k)[j]) * il2[k]);
            sum_ak += a;
            for k in 0..D {
                g[k] -= a * q[k];
                for l in k..D {
                    h[k][l] += a * q[k] * q[l];
                }
            }
        }

        // Eq. 2 variance: sf2 - k^T K_y^-1 k; d/dx = -2 sum_i (K_y^-1 k)_i dk_i/dx = 2 sum_i w_i k_i q_i.
        let variance = pulp::WithSimd::with_simd(
            KernelQuadratic::<D, M> {
                k_inv: &self.k_inv,
                k: kv,
                inputs_by_axis: &self.inputs_by_axis,
                x: xq,
                inv_l2: il2,
            },
            simd,
        );
        let (quad, vg) = (variance.quad, variance.grad);

        let (m0, mk, dm, d2m) = self.mean.eval2(x);
        out.mean[row] = sum_ak + m0;
        // Eq. 2's latent variance, plus sigma_n^2 for the predictive variance of a measurement.
        let noise = if self.predictive {
            self.hyper.noise_variance
        } else {
            0.0
        };
        out.variance[row] = (sf2 - quad).max(0.0) + noise;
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

/// [`ScalarGp::predict_body`] under pulp's runtime dispatch.
struct PredictRow<'a, 'b, const D: usize, const M: usize> {
    gp: &'a ScalarGp,
    x: &'a [f64],
    out: &'b mut ForcePrediction,
    row: usize,
}

impl<const D: usize, const M: usize> pulp::WithSimd for PredictRow<'_, '_, D, M> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        self.gp.predict_body::<S, D, M>(simd, self.x, self.out, self.row);
    }
}

/// `k^T K_y^-1 k` and its gradient `2 sum_i w_i k_i q_i` with `w = K_y^-1 k` (row-major, m x m for m training
/// points), the O(m^2) part of a prediction; `M` is the stack buffer's size (>= m). Inside pulp's runtime
/// dispatch, so it uses AVX2/AVX-512 FMA where the CPU has them (the workspace builds for baseline x86-64);
/// summation order, hence the last bits, depend on the vector width, but never between two calls on one
/// machine.
struct KernelQuadratic<'a, const D: usize, const M: usize> {
    k_inv: &'a [f64],
    k: &'a [f64],
    /// Training inputs by axis (`D x m`).
    inputs_by_axis: &'a [f64],
    x: [f64; D],
    inv_l2: [f64; D],
}

/// What [`KernelQuadratic`] returns.
struct Quadratic<const D: usize> {
    quad: f64,
    grad: [f64; D],
}

impl<const D: usize, const M: usize> pulp::WithSimd for KernelQuadratic<'_, D, M> {
    type Output = Quadratic<D>;

    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // Indexing the D-arrays side by side reads clearest.
    fn with_simd<S: pulp::Simd>(self, simd: S) -> Quadratic<D> {
        let m = self.k.len();
        let mut out = Quadratic {
            quad: 0.0,
            grad: [0.0; D],
        };
        if m == 0 || m > M {
            return out;
        }
        // w = K_y^-1 k as a sum of columns (K_y^-1 is symmetric: column j = row j), four at a time, so w stays
        // in vector registers and no row needs a horizontal sum.
        // Sized like the kernel buffer (M >= m by the caller's dispatch), not for the largest model.
        let mut wbuf = [0.0f64; M];
        let w = &mut wbuf[..m];
        let mut rows = self.k_inv.chunks_exact(m).zip(self.k);
        while let (Some((r0, k0)), Some((r1, k1)), Some((r2, k2)), Some((r3, k3))) =
            (rows.next(), rows.next(), rows.next(), rows.next())
        {
            let (c0, c1, c2, c3) = (
                simd.splat_f64s(*k0),
                simd.splat_f64s(*k1),
                simd.splat_f64s(*k2),
                simd.splat_f64s(*k3),
            );
            let (wh, wt) = S::as_mut_simd_f64s(w);
            let ((h0, t0), (h1, t1)) = (S::as_simd_f64s(r0), S::as_simd_f64s(r1));
            let ((h2, t2), (h3, t3)) = (S::as_simd_f64s(r2), S::as_simd_f64s(r3));
            for ((((wv, a), b), c), d) in wh.iter_mut().zip(h0).zip(h1).zip(h2).zip(h3) {
                let acc = simd.mul_add_f64s(*a, c0, *wv);
                let acc = simd.mul_add_f64s(*b, c1, acc);
                let acc = simd.mul_add_f64s(*c, c2, acc);
                *wv = simd.mul_add_f64s(*d, c3, acc);
            }
            for ((((wv, a), b), c), d) in wt.iter_mut().zip(t0).zip(t1).zip(t2).zip(t3) {
                *wv += a * k0 + b * k1 + c * k2 + d * k3;
            }
        }
        // The rows left over (m not a multiple of 4): `rows` stopped after taking up to three of them, so redo
        // the last m % 4 rows one at a time.
        let done = m - m % 4;
        for (r, kj) in self.k_inv.chunks_exact(m).zip(self.k).skip(done) {
            let c = simd.splat_f64s(*kj);
            let (wh, wt) = S::as_mut_simd_f64s(w);
            let (h, t) = S::as_simd_f64s(r);
            for (wv, a) in wh.iter_mut().zip(h) {
                *wv = simd.mul_add_f64s(*a, c, *wv);
            }
            for (wv, a) in wt.iter_mut().zip(t) {
                *wv += a * kj;
            }
        }
        // k_i w_i in place, then quad = sum_i k_i w_i and grad_k = 2 l_k^-2 sum_i k_i w_i (x_k - x_ik).
        for (wi, ki) in w.iter_mut().zip(self.k) {
            *wi *= ki;
        }
        let zero = simd.splat_f64s(0.0);
        let (kw_head, kw_tail) = S::as_simd_f64s(w);
        let lanes = m - kw_tail.len();
        let mut acc_q = zero;
        let mut acc_g = [zero; D];
        let xs: [S::f64s; D] = std::array::from_fn(|k| simd.splat_f64s(self.x[k]));
        for k in 0..D {
            let (xh, _) = S::as_simd_f64s(&self.inputs_by_axis[k * m..(k + 1) * m]);
            for (kw, xik) in kw_head.iter().zip(xh) {
                acc_g[k] = simd.mul_add_f64s(*kw, simd.sub_f64s(xs[k], *xik), acc_g[k]);
            }
        }
        for kw in kw_head {
            acc_q = simd.add_f64s(acc_q, *kw);
        }
        out.quad = simd.reduce_sum_f64s(acc_q) + kw_tail.iter().sum::<f64>();
        for k in 0..D {
            let axis = &self.inputs_by_axis[k * m..(k + 1) * m];
            let mut gk = simd.reduce_sum_f64s(acc_g[k]);
            for (j, kw) in kw_tail.iter().enumerate() {
                gk += kw * (self.x[k] - axis[lanes + j]);
            }
            out.grad[k] = 2.0 * self.inv_l2[k] * gk;
        }
        out
    }
}
