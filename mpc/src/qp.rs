//! The condensed QP of one SQP iteration and its two solvers.
//!
//! ```text
//! min_x,sigma  1/2 x^T P x + q^T x + sum_j rho_j sigma_j
//! s.t.         lb <= x <= ub
//!              a_j^T x - sigma_j <= b_j,  sigma_j >= 0   (soft rows, rho_j > 0: exact L1 penalty)
//!              a_j^T x <= b_j                            (hard rows, rho_j = 0)
//! ```
//!
//! [`DenseIpm`] is a Mehrotra predictor-corrector interior point that keeps the box as a diagonal and eliminates
//! the soft rows' slacks, so each iteration factors one `n x n` matrix `P + D + A^T W A` (n = number of condensed
//! inputs: 21 at horizon 5, 66 at horizon 20); all its storage is allocated once. [`solve_clarabel`] hands the
//! same QP to Clarabel (a checked reference path; it allocates per solve).
// Index loops mirror the matrix formulas (rows, columns, steps); iterator chains would hide them.
#![allow(clippy::needless_range_loop)]
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltRegularization, cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::cholesky::llt::solve::{solve_in_place, solve_in_place_scratch};
use faer::{MatMut, MatRef, Par};

/// A dense QP of the form in the module docs. Matrices are row-major; `p` is the full symmetric matrix.
#[derive(Debug, Clone, Default)]
pub struct DenseQp {
    /// Number of primal variables in use.
    pub n: usize,
    /// Number of general rows in use.
    pub m: usize,
    /// Leading dimension (capacity) of `p` and `a` rows.
    pub ld: usize,
    /// Hessian `P` (`n x n` within `ld x ld`).
    pub p: Vec<f64>,
    /// Linear term.
    pub q: Vec<f64>,
    /// Lower bounds.
    pub lb: Vec<f64>,
    /// Upper bounds.
    pub ub: Vec<f64>,
    /// Rows `a_j` (`m x n` within `m_cap x ld`).
    pub a: Vec<f64>,
    /// Right-hand sides.
    pub b: Vec<f64>,
    /// L1 penalty per row (> 0 soft, 0 hard).
    pub penalty: Vec<f64>,
}

impl DenseQp {
    /// Storage for up to `n_cap` variables and `m_cap` rows.
    pub fn with_capacity(n_cap: usize, m_cap: usize) -> Self {
        Self {
            n: 0,
            m: 0,
            ld: n_cap,
            p: vec![0.0; n_cap * n_cap],
            q: vec![0.0; n_cap],
            lb: vec![0.0; n_cap],
            ub: vec![0.0; n_cap],
            a: vec![0.0; m_cap.max(1) * n_cap],
            b: vec![0.0; m_cap.max(1)],
            penalty: vec![0.0; m_cap.max(1)],
        }
    }

    /// Clears `P`, `q` and the rows for a problem of size `n`, `m`.
    pub fn reset(&mut self, n: usize, m: usize) {
        self.n = n;
        self.m = m;
        let ld = self.ld;
        for i in 0..n {
            self.p[i * ld..i * ld + n].fill(0.0);
        }
        self.q[..n].fill(0.0);
        for j in 0..m {
            self.a[j * ld..j * ld + n].fill(0.0);
            self.b[j] = 0.0;
            self.penalty[j] = 0.0;
        }
    }

    /// The QP objective at `x`, `sigma`.
    pub fn objective(&self, x: &[f64], sigma: &[f64]) -> f64 {
        let (n, ld) = (self.n, self.ld);
        let mut v = 0.0;
        for i in 0..n {
            let mut px = 0.0;
            for k in 0..n {
                px += self.p[i * ld + k] * x[k];
            }
            v += 0.5 * x[i] * px + self.q[i] * x[i];
        }
        for j in 0..self.m {
            v += self.penalty[j] * sigma[j];
        }
        v
    }
}

/// Outcome of a QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Converged to tolerance.
    Solved,
    /// Iteration limit; the iterate is interior but not optimal.
    IterationLimit,
    /// Numerical failure (non-finite values, factorisation failure).
    Failed,
}

/// Primal and dual solution of a [`DenseQp`].
#[derive(Debug, Clone)]
pub struct QpSolution {
    /// Primal `x`.
    pub x: Vec<f64>,
    /// Slack of each soft row (0 for hard rows).
    pub sigma: Vec<f64>,
    /// Row multipliers.
    pub lambda: Vec<f64>,
    /// Lower-bound multipliers.
    pub z_lower: Vec<f64>,
    /// Upper-bound multipliers.
    pub z_upper: Vec<f64>,
    /// Factorisations of the solve: the active-set method's, plus the interior point's iterations when it ran.
    pub iterations: usize,
    /// Status.
    pub status: QpStatus,
}

impl QpSolution {
    /// Storage for up to `n_cap` variables and `m_cap` rows.
    pub fn with_capacity(n_cap: usize, m_cap: usize) -> Self {
        Self {
            x: vec![0.0; n_cap],
            sigma: vec![0.0; m_cap.max(1)],
            lambda: vec![0.0; m_cap.max(1)],
            z_lower: vec![0.0; n_cap],
            z_upper: vec![0.0; n_cap],
            iterations: 0,
            status: QpStatus::Failed,
        }
    }
}

const ROW_INACTIVE: i8 = 0;
const ROW_ACTIVE: i8 = 1;
const ROW_VIOLATED: i8 = 2;

/// The dense interior-point solver's workspace (allocated once).
pub struct DenseIpm {
    ld: usize,
    kkt: Vec<f64>,
    rhs: Vec<f64>,
    dx: Vec<f64>,
    dx_aff: Vec<f64>,
    // Per-row scratch.
    s: Vec<f64>,
    ds: Vec<f64>,
    dl: Vec<f64>,
    dsig: Vec<f64>,
    dzs: Vec<f64>,
    zs: Vec<f64>,
    omega: Vec<f64>,
    beta: Vec<f64>,
    ax: Vec<f64>,
    // Per-variable scratch.
    dzl: Vec<f64>,
    dzu: Vec<f64>,
    rx: Vec<f64>,
    // Affine-step copies for the Mehrotra corrector.
    aff: Vec<f64>,
    factor: Factor,
    // Active set of the last solve: bounds (-1 lower, +1 upper, 0 free), the free indices, and the rows
    // (ROW_INACTIVE, ROW_ACTIVE: a^T x = b, ROW_VIOLATED: a soft row paying its penalty).
    active: Vec<i8>,
    free: Vec<usize>,
    row_state: Vec<i8>,
    active_rows: Vec<usize>,
    // Per active row e, `K_FF^-1 a_e` over the free variables (row-major, leading dimension `ld`).
    row_solves: Vec<f64>,
    // The active rows' Schur complement `A_E K_FF^-1 A_E^T` (leading dimension `m_ld`) and its factor.
    schur: Vec<f64>,
    schur_rhs: Vec<f64>,
    schur_factor: Factor,
    m_ld: usize,
    active_valid: bool,
    /// Convergence tolerance. Default 1e-9.
    pub tolerance: f64,
    /// Iteration limit. Default 60.
    pub max_iterations: usize,
    /// Factorisations the active-set method may take before the interior point takes over; 0 disables it.
    /// Default 4.
    pub active_set_iterations: usize,
}

impl DenseIpm {
    /// A workspace for up to `n_cap` variables and `m_cap` rows.
    pub fn new(n_cap: usize, m_cap: usize) -> Self {
        let m = m_cap.max(1);
        Self {
            ld: n_cap,
            kkt: vec![0.0; n_cap * n_cap],
            rhs: vec![0.0; n_cap],
            dx: vec![0.0; n_cap],
            dx_aff: vec![0.0; n_cap],
            s: vec![0.0; m],
            ds: vec![0.0; m],
            dl: vec![0.0; m],
            dsig: vec![0.0; m],
            dzs: vec![0.0; m],
            zs: vec![0.0; m],
            omega: vec![0.0; m],
            beta: vec![0.0; m],
            ax: vec![0.0; m],
            dzl: vec![0.0; n_cap],
            dzu: vec![0.0; n_cap],
            rx: vec![0.0; n_cap],
            aff: vec![0.0; 4 * n_cap + 4 * m],
            factor: Factor::new(n_cap),
            active: vec![0; n_cap],
            free: vec![0; n_cap],
            row_state: vec![ROW_INACTIVE; m],
            active_rows: vec![0; m],
            row_solves: vec![0.0; m * n_cap],
            schur: vec![0.0; m * m],
            schur_rhs: vec![0.0; m],
            schur_factor: Factor::new(m),
            m_ld: m,
            active_valid: false,
            tolerance: 1e-9,
            max_iterations: 60,
            active_set_iterations: 4,
        }
    }

    /// Forgets the active set of the last solve (the next solve starts with the interior point).
    pub fn forget_active_set(&mut self) {
        self.active_valid = false;
    }

    /// Solves `qp` into `sol`. Allocation-free.
    ///
    /// The QP is first tried with a primal-dual active-set method (the semismooth Newton method of box QPs,
    /// extended to the rows: each row inactive, active `a^T x = b`, or, soft, violated and paying its
    /// penalty) started from the active set of the previous solve: between SQP iterations, and between
    /// consecutive warm-started planner calls, the set of inputs at their bounds and of rows at their limits
    /// rarely changes, and the method then ends after one factorisation of the free block instead of the
    /// interior point's 6-10. It returns only a point that meets the KKT conditions; if it does not settle
    /// within [`Self::active_set_iterations`] factorisations, the interior point solves the QP as before.
    pub fn solve(&mut self, qp: &DenseQp, sol: &mut QpSolution) {
        // Factorisations of an active-set attempt that did not settle, counted in the solve's iterations.
        let mut tried = 0;
        if self.active_valid && self.active_set_iterations > 0 {
            match self.solve_active_set(qp, sol) {
                Ok(()) => return,
                Err(factorisations) => tried = factorisations,
            }
        }
        self.solve_ipm(qp, sol);
        sol.iterations += tried;
        // Record the active set: a bound or row is active where its multiplier exceeds its slack, a soft row
        // violated where its slack variable exceeds the slack variable's multiplier.
        self.active_valid = sol.status == QpStatus::Solved;
        if self.active_valid {
            for i in 0..qp.n {
                let (sl, su) = (sol.x[i] - qp.lb[i], qp.ub[i] - sol.x[i]);
                self.active[i] = if sol.z_lower[i] > sl {
                    -1
                } else if sol.z_upper[i] > su {
                    1
                } else {
                    0
                };
            }
            let (n, ld) = (qp.n, qp.ld);
            for j in 0..qp.m {
                let ax = dot(&qp.a[j * ld..j * ld + n], &sol.x[..n]);
                let slack = (qp.b[j] - ax + sol.sigma[j]).max(0.0);
                let soft = qp.penalty[j] > 0.0;
                self.row_state[j] = if soft && sol.sigma[j] > qp.penalty[j] - sol.lambda[j] {
                    ROW_VIOLATED
                } else if sol.lambda[j] > slack {
                    ROW_ACTIVE
                } else {
                    ROW_INACTIVE
                };
            }
        }
    }

    /// The primal-dual active-set method for the QP from `self.active` and `self.row_state`. Returns `Ok`
    /// (and fills `sol`) when an active set is consistent, else the factorisations it spent: the free variables' Newton solution lies within
    /// their bounds and satisfies the inactive rows, every active bound's multiplier has the right sign, and
    /// every active row's multiplier lies in `[0, penalty]` (`[0, inf)` for a hard row).
    fn solve_active_set(&mut self, qp: &DenseQp, sol: &mut QpSolution) -> Result<(), usize> {
        let (n, m, ld, m_ld) = (qp.n, qp.m, qp.ld, self.m_ld);
        for it in 0..self.active_set_iterations {
            let x = &mut sol.x;
            // x on the active bounds; the free block's Newton system with the active rows as equalities:
            // K x_F + A_EF^T lambda_E = r,  A_EF x_F = b_E - A_EA x_A,  K = P_FF,
            // r = -(q_F + P_FA x_A + sum over violated rows of penalty a_F).
            let mut nf = 0;
            for i in 0..n {
                match self.active[i] {
                    -1 => x[i] = qp.lb[i],
                    1 => x[i] = qp.ub[i],
                    _ => {
                        self.free[nf] = i;
                        nf += 1;
                    }
                }
            }
            let mut ne = 0;
            for j in 0..m {
                if self.row_state[j] == ROW_ACTIVE {
                    self.active_rows[ne] = j;
                    ne += 1;
                }
            }
            for (a, &i) in self.free[..nf].iter().enumerate() {
                let prow = &qp.p[i * ld..i * ld + n];
                let mut r = -qp.q[i];
                for k in 0..n {
                    if self.active[k] != 0 {
                        r -= prow[k] * x[k];
                    }
                }
                for j in 0..m {
                    if self.row_state[j] == ROW_VIOLATED {
                        r -= qp.penalty[j] * qp.a[j * ld + i];
                    }
                }
                self.rhs[a] = r;
                for (b, &k) in self.free[..=a].iter().enumerate() {
                    self.kkt[a * ld + b] = prow[k];
                    self.kkt[b * ld + a] = prow[k];
                }
            }
            if !self.factor.factor(&mut self.kkt, nf, ld) {
                return Err(it + 1);
            }
            self.factor.solve(&self.kkt, nf, ld, &mut self.rhs);
            if ne > 0 {
                // Y_e = K^-1 a_e,F; S = A_EF Y; S lambda_E = A_EF x0 - (b_E - A_EA x_A); x_F = x0 - Y lambda_E.
                for e in 0..ne {
                    let j = self.active_rows[e];
                    let y = &mut self.row_solves[e * ld..e * ld + nf];
                    for (a, &i) in self.free[..nf].iter().enumerate() {
                        y[a] = qp.a[j * ld + i];
                    }
                    self.factor.solve(&self.kkt, nf, ld, y);
                }
                for e in 0..ne {
                    let j = self.active_rows[e];
                    let row = &qp.a[j * ld..j * ld + n];
                    let mut c = -qp.b[j];
                    for (a, &i) in self.free[..nf].iter().enumerate() {
                        c += row[i] * self.rhs[a];
                    }
                    for k in 0..n {
                        if self.active[k] != 0 {
                            c += row[k] * x[k];
                        }
                    }
                    self.schur_rhs[e] = c;
                    for f in 0..=e {
                        let yf = &self.row_solves[f * ld..f * ld + nf];
                        let mut v = 0.0;
                        for (a, &i) in self.free[..nf].iter().enumerate() {
                            v += row[i] * yf[a];
                        }
                        self.schur[e * m_ld + f] = v;
                        self.schur[f * m_ld + e] = v;
                    }
                }
                if !self.schur_factor.factor(&mut self.schur, ne, m_ld) {
                    return Err(it + 1);
                }
                self.schur_factor
                    .solve(&self.schur, ne, m_ld, &mut self.schur_rhs);
                for e in 0..ne {
                    let l = self.schur_rhs[e];
                    let y = &self.row_solves[e * ld..e * ld + nf];
                    for a in 0..nf {
                        self.rhs[a] -= l * y[a];
                    }
                }
            }
            for (a, &i) in self.free[..nf].iter().enumerate() {
                x[i] = self.rhs[a];
            }
            // Row multipliers and slacks of this set.
            for j in 0..m {
                sol.lambda[j] = 0.0;
                sol.sigma[j] = 0.0;
            }
            for e in 0..ne {
                sol.lambda[self.active_rows[e]] = self.schur_rhs[e];
            }
            let mut changed = false;
            let mut finite = true;
            for j in 0..m {
                let row = &qp.a[j * ld..j * ld + n];
                let r = dot(row, &x[..n]) - qp.b[j];
                let scale = qp.b[j].abs() + row.iter().zip(&x[..n]).map(|(a, x)| (a * x).abs()).sum::<f64>();
                finite &= r.is_finite();
                let soft = qp.penalty[j] > 0.0;
                let next = match self.row_state[j] {
                    ROW_VIOLATED => {
                        sol.lambda[j] = qp.penalty[j];
                        sol.sigma[j] = r.max(0.0);
                        if r < 0.0 { ROW_ACTIVE } else { ROW_VIOLATED }
                    }
                    ROW_ACTIVE => {
                        let l = sol.lambda[j];
                        // The equality must hold: a dependent set of active rows cannot be solved for.
                        // (NaN-safe: a non-finite residual fails it too.)
                        if r.is_nan() || r.abs() > 1e-9 * (1.0 + scale) {
                            return Err(it + 1);
                        }
                        if l < 0.0 {
                            ROW_INACTIVE
                        } else if soft && l > qp.penalty[j] {
                            ROW_VIOLATED
                        } else {
                            ROW_ACTIVE
                        }
                    }
                    _ if r > 0.0 => ROW_ACTIVE,
                    _ => ROW_INACTIVE,
                };
                if next != self.row_state[j] {
                    changed = true;
                    self.row_state[j] = next;
                }
            }
            // Bound multipliers from the gradient g = P x + q + A^T lambda (g = z_l - z_u).
            for i in 0..n {
                let prow = &qp.p[i * ld..i * ld + n];
                let mut g = qp.q[i] + dot(prow, &x[..n]);
                let mut scale =
                    qp.q[i].abs() + prow.iter().zip(&x[..n]).map(|(p, x)| (p * x).abs()).sum::<f64>();
                for j in 0..m {
                    g += qp.a[j * ld + i] * sol.lambda[j];
                    scale += (qp.a[j * ld + i] * sol.lambda[j]).abs();
                }
                finite &= g.is_finite() && x[i].is_finite();
                let (zl, zu) = match self.active[i] {
                    -1 => (g.max(0.0), 0.0),
                    1 => (0.0, (-g).max(0.0)),
                    _ => {
                        // Stationarity of a free variable holds by construction, up to the factorisation.
                        finite &= g.abs() <= 1e-8 * (1.0 + scale);
                        (0.0, 0.0)
                    }
                };
                sol.z_lower[i] = zl;
                sol.z_upper[i] = zu;
                // The primal-dual active-set update (c = 1, scaled units): a free variable outside its box
                // becomes active there, an active bound whose multiplier has the wrong sign is released (or,
                // pulled across the whole box, becomes the opposite bound).
                let width = qp.ub[i] - qp.lb[i];
                let next = match self.active[i] {
                    0 if x[i] < qp.lb[i] => -1,
                    0 if x[i] > qp.ub[i] => 1,
                    0 => 0,
                    -1 if g >= 0.0 => -1,
                    -1 if -g > width => 1,
                    -1 => 0,
                    _ if g <= 0.0 => 1,
                    _ if g > width => -1,
                    _ => 0,
                };
                if next != self.active[i] {
                    changed = true;
                    self.active[i] = next;
                }
            }
            if !finite {
                return Err(it + 1);
            }
            if !changed {
                sol.iterations = it + 1;
                sol.status = QpStatus::Solved;
                return Ok(());
            }
        }
        Err(self.active_set_iterations)
    }

    fn solve_ipm(&mut self, qp: &DenseQp, sol: &mut QpSolution) {
        let (n, m, ld) = (qp.n, qp.m, qp.ld);
        debug_assert_eq!(ld, self.ld);
        let x = &mut sol.x;
        let zl = &mut sol.z_lower;
        let zu = &mut sol.z_upper;
        let lam = &mut sol.lambda;
        let sig = &mut sol.sigma;
        // Interior start.
        for i in 0..n {
            let (lo, hi) = (qp.lb[i], qp.ub[i]);
            let w = hi - lo;
            x[i] = 0.0f64.clamp(lo + 0.1 * w, hi - 0.1 * w);
            zl[i] = 1.0;
            zu[i] = 1.0;
        }
        for j in 0..m {
            let mut ax = 0.0;
            for k in 0..n {
                ax += qp.a[j * ld + k] * x[k];
            }
            let soft = qp.penalty[j] > 0.0;
            sig[j] = if soft { (ax - qp.b[j]).max(0.0) + 1.0 } else { 0.0 };
            self.s[j] = (qp.b[j] - ax + sig[j]).max(1.0);
            if soft {
                lam[j] = 0.5 * qp.penalty[j];
                self.zs[j] = 0.5 * qp.penalty[j];
            } else {
                lam[j] = 1.0;
                self.zs[j] = 0.0;
            }
        }
        let count = (2 * n + m + (0..m).filter(|&j| qp.penalty[j] > 0.0).count()) as f64;
        let qn = qp.q[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let bn = qp.b[..m].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        sol.status = QpStatus::IterationLimit;
        sol.iterations = 0;
        for it in 0..self.max_iterations {
            sol.iterations = it + 1;
            // Residuals.
            let mut rx_max = 0.0f64;
            for i in 0..n {
                let mut r = qp.q[i] - zl[i] + zu[i] + dot(&qp.p[i * ld..i * ld + n], &x[..n]);
                for j in 0..m {
                    r += qp.a[j * ld + i] * lam[j];
                }
                self.rx[i] = r;
                rx_max = rx_max.max(r.abs());
            }
            let mut rr_max = 0.0f64;
            let mut rs_max = 0.0f64;
            let mut mu = 0.0;
            for j in 0..m {
                let ax = dot(&qp.a[j * ld..j * ld + n], &x[..n]);
                self.ax[j] = ax;
                let rr = ax - sig[j] + self.s[j] - qp.b[j];
                rr_max = rr_max.max(rr.abs());
                mu += self.s[j] * lam[j];
                if qp.penalty[j] > 0.0 {
                    rs_max = rs_max.max((qp.penalty[j] - lam[j] - self.zs[j]).abs());
                    mu += sig[j] * self.zs[j];
                }
            }
            for i in 0..n {
                mu += (x[i] - qp.lb[i]) * zl[i] + (qp.ub[i] - x[i]) * zu[i];
            }
            mu /= count.max(1.0);
            if !(mu.is_finite() && rx_max.is_finite() && rr_max.is_finite()) {
                sol.status = QpStatus::Failed;
                return;
            }
            let tol = self.tolerance;
            if rx_max <= tol * (1.0 + qn) && rr_max <= tol * (1.0 + bn) && rs_max <= tol && mu <= tol {
                sol.status = QpStatus::Solved;
                return;
            }
            // Rounding floor: complementarity vanished but the residuals stall a little above the tolerance
            // (ill-conditioned normal matrix); the point is as good as this precision allows.
            let loose = 1e3 * tol;
            let acceptable = rx_max <= loose * (1.0 + qn) && rr_max <= loose * (1.0 + bn) && rs_max <= loose;
            if acceptable && mu <= 1e-3 * tol {
                sol.status = QpStatus::Solved;
                return;
            }
            // Normal matrix K = P + D_l + D_u + A^T Omega A.
            for j in 0..m {
                let soft = qp.penalty[j] > 0.0;
                let e = if soft { sig[j] / self.zs[j] } else { 0.0 };
                self.omega[j] = 1.0 / (e + self.s[j] / lam[j]);
            }
            for i in 0..n {
                let row = &mut self.kkt[i * ld..i * ld + n];
                row.copy_from_slice(&qp.p[i * ld..i * ld + n]);
                row[i] += zl[i] / (x[i] - qp.lb[i]) + zu[i] / (qp.ub[i] - x[i]);
            }
            for j in 0..m {
                let w = self.omega[j];
                let aj = &qp.a[j * ld..j * ld + n];
                for (i, &ai) in aj.iter().enumerate() {
                    if ai == 0.0 {
                        continue;
                    }
                    let wai = w * ai;
                    let row = &mut self.kkt[i * ld..i * ld + i + 1];
                    for (r, a) in row.iter_mut().zip(&aj[..=i]) {
                        *r += wai * a;
                    }
                }
            }
            for i in 0..n {
                for k in 0..i {
                    self.kkt[k * ld + i] = self.kkt[i * ld + k];
                }
            }
            if !self.factor.factor(&mut self.kkt, n, ld) {
                sol.status = if acceptable {
                    QpStatus::IterationLimit
                } else {
                    QpStatus::Failed
                };
                return;
            }
            // Predictor (tau = 0), then corrector with the Mehrotra centring.
            let mut alpha_aff = 0.0;
            let mut tau = 0.0;
            for pass in 0..2 {
                let corr = pass == 1;
                // Complementarity residuals r_c = s z (+ ds_aff dz_aff) - tau.
                let rc = |s: f64, z: f64, dsa: f64, dza: f64| {
                    if corr { s * z + dsa * dza - tau } else { s * z }
                };
                let (off_l, off_u, off_r, off_s) = (0, n, 2 * n, 2 * n + m);
                // Row quantities beta_j.
                for j in 0..m {
                    let soft = qp.penalty[j] > 0.0;
                    let rr = self.ax[j] - sig[j] + self.s[j] - qp.b[j];
                    let rcr = rc(
                        self.s[j],
                        lam[j],
                        self.aff_get(off_r + j, 0),
                        self.aff_get(off_r + j, 1),
                    );
                    let mut beta = rr - rcr / lam[j];
                    if soft {
                        let rsig = qp.penalty[j] - lam[j] - self.zs[j];
                        let rcs = rc(
                            sig[j],
                            self.zs[j],
                            self.aff_get(off_s + j, 0),
                            self.aff_get(off_s + j, 1),
                        );
                        let e = sig[j] / self.zs[j];
                        let psi = -rsig - rcs / sig[j];
                        beta -= e * psi;
                        self.dzs[j] = psi; // stash psi
                    }
                    self.beta[j] = beta;
                }
                for i in 0..n {
                    let sl = x[i] - qp.lb[i];
                    let su = qp.ub[i] - x[i];
                    let rcl = rc(sl, zl[i], self.aff_get(off_l + i, 0), self.aff_get(off_l + i, 1));
                    let rcu = rc(su, zu[i], self.aff_get(off_u + i, 0), self.aff_get(off_u + i, 1));
                    let mut r = -self.rx[i] - rcl / sl + rcu / su;
                    for j in 0..m {
                        r -= qp.a[j * ld + i] * self.omega[j] * self.beta[j];
                    }
                    self.rhs[i] = r;
                }
                self.factor.solve(&self.kkt, n, ld, &mut self.rhs);
                self.dx[..n].copy_from_slice(&self.rhs[..n]);
                // Recover the other directions.
                for j in 0..m {
                    let soft = qp.penalty[j] > 0.0;
                    let adx = dot(&qp.a[j * ld..j * ld + n], &self.dx[..n]);
                    let dl = self.omega[j] * (adx + self.beta[j]);
                    self.dl[j] = dl;
                    let rcr = rc(
                        self.s[j],
                        lam[j],
                        self.aff_get(off_r + j, 0),
                        self.aff_get(off_r + j, 1),
                    );
                    self.ds[j] = (-rcr - self.s[j] * dl) / lam[j];
                    if soft {
                        let e = sig[j] / self.zs[j];
                        let dsig = e * (dl + self.dzs[j]);
                        self.dsig[j] = dsig;
                        let rcs = rc(
                            sig[j],
                            self.zs[j],
                            self.aff_get(off_s + j, 0),
                            self.aff_get(off_s + j, 1),
                        );
                        self.dzs[j] = (-rcs - self.zs[j] * dsig) / sig[j];
                    } else {
                        self.dsig[j] = 0.0;
                        self.dzs[j] = 0.0;
                    }
                }
                for i in 0..n {
                    let sl = x[i] - qp.lb[i];
                    let su = qp.ub[i] - x[i];
                    let rcl = rc(sl, zl[i], self.aff_get(off_l + i, 0), self.aff_get(off_l + i, 1));
                    let rcu = rc(su, zu[i], self.aff_get(off_u + i, 0), self.aff_get(off_u + i, 1));
                    self.dzl[i] = (-rcl - zl[i] * self.dx[i]) / sl;
                    self.dzu[i] = (-rcu + zu[i] * self.dx[i]) / su;
                }
                // Largest step keeping every slack and dual positive.
                let mut amax = 1.0f64;
                let mut ratio = |v: f64, dv: f64| {
                    if dv < 0.0 {
                        amax = amax.min(-v / dv);
                    }
                };
                for i in 0..n {
                    ratio(x[i] - qp.lb[i], self.dx[i]);
                    ratio(qp.ub[i] - x[i], -self.dx[i]);
                    ratio(zl[i], self.dzl[i]);
                    ratio(zu[i], self.dzu[i]);
                }
                for j in 0..m {
                    ratio(self.s[j], self.ds[j]);
                    ratio(lam[j], self.dl[j]);
                    if qp.penalty[j] > 0.0 {
                        ratio(sig[j], self.dsig[j]);
                        ratio(self.zs[j], self.dzs[j]);
                    }
                }
                if pass == 0 {
                    alpha_aff = amax;
                    // mu after the affine step, and store the affine products for the corrector.
                    let mut mu_aff = 0.0;
                    for i in 0..n {
                        let sl = x[i] - qp.lb[i] + alpha_aff * self.dx[i];
                        let su = qp.ub[i] - x[i] - alpha_aff * self.dx[i];
                        mu_aff +=
                            sl * (zl[i] + alpha_aff * self.dzl[i]) + su * (zu[i] + alpha_aff * self.dzu[i]);
                        self.aff_set(off_l + i, self.dx[i], self.dzl[i]);
                        self.aff_set(off_u + i, -self.dx[i], self.dzu[i]);
                    }
                    for j in 0..m {
                        mu_aff += (self.s[j] + alpha_aff * self.ds[j]) * (lam[j] + alpha_aff * self.dl[j]);
                        self.aff_set(off_r + j, self.ds[j], self.dl[j]);
                        if qp.penalty[j] > 0.0 {
                            mu_aff +=
                                (sig[j] + alpha_aff * self.dsig[j]) * (self.zs[j] + alpha_aff * self.dzs[j]);
                            self.aff_set(off_s + j, self.dsig[j], self.dzs[j]);
                        } else {
                            self.aff_set(off_s + j, 0.0, 0.0);
                        }
                    }
                    mu_aff /= count.max(1.0);
                    let centring = (mu_aff / mu).powi(3).min(1.0);
                    tau = centring * mu;
                    self.dx_aff[..n].copy_from_slice(&self.dx[..n]);
                } else {
                    let alpha = (0.99 * amax).min(1.0);
                    for i in 0..n {
                        x[i] += alpha * self.dx[i];
                        zl[i] += alpha * self.dzl[i];
                        zu[i] += alpha * self.dzu[i];
                    }
                    for j in 0..m {
                        self.s[j] += alpha * self.ds[j];
                        lam[j] += alpha * self.dl[j];
                        if qp.penalty[j] > 0.0 {
                            sig[j] += alpha * self.dsig[j];
                            self.zs[j] += alpha * self.dzs[j];
                        }
                    }
                    // Clear the affine store for the next iteration's predictor.
                    self.aff.iter_mut().for_each(|v| *v = 0.0);
                }
            }
            let _ = alpha_aff;
        }
    }

    fn aff_get(&self, idx: usize, which: usize) -> f64 {
        self.aff[2 * idx + which]
    }

    fn aff_set(&mut self, idx: usize, ds: f64, dz: f64) {
        self.aff[2 * idx] = ds;
        self.aff[2 * idx + 1] = dz;
    }
}

/// Dot product with four accumulators (lets the compiler use SIMD lanes despite strict FP ordering).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// The normal matrix's Cholesky factorisation and solves, with faer (blocked, SIMD by runtime dispatch) on
/// preallocated storage: `k` is the symmetric `n x n` matrix with leading dimension `ld` (as faer reads a
/// column-major lower triangle, and `k` is symmetric, the row-major layout serves as it is).
struct Factor {
    stack: MemBuffer,
}

impl Factor {
    fn new(n_cap: usize) -> Self {
        let req = cholesky_in_place_scratch::<f64>(n_cap, Par::Seq, Default::default())
            .or(solve_in_place_scratch::<f64>(n_cap, 1, Par::Seq));
        Self {
            stack: MemBuffer::new(req),
        }
    }

    /// In-place `K = L L^T`; numerically semidefinite pivots (below 1e-14 of the largest diagonal) are set to
    /// 1e-12 of it. Returns false on a non-finite or failed factorisation.
    fn factor(&mut self, k: &mut [f64], n: usize, ld: usize) -> bool {
        if n == 0 {
            return true;
        }
        let maxdiag = (0..n).fold(0.0f64, |a, i| a.max(k[i * ld + i].abs())).max(1e-300);
        if !maxdiag.is_finite() {
            return false;
        }
        let a = MatMut::from_column_major_slice_with_stride_mut(&mut k[..(n - 1) * ld + n], n, n, ld);
        let reg = LltRegularization {
            dynamic_regularization_delta: 1e-12 * maxdiag,
            dynamic_regularization_epsilon: 1e-14 * maxdiag,
        };
        let ok = cholesky_in_place(
            a,
            reg,
            Par::Seq,
            MemStack::new(&mut self.stack),
            Default::default(),
        )
        .is_ok();
        ok && (0..n).all(|i| k[i * ld + i].is_finite())
    }

    /// Solves `L L^T x = b` in place with the factor of [`Self::factor`].
    fn solve(&mut self, l: &[f64], n: usize, ld: usize, b: &mut [f64]) {
        if n == 0 {
            return;
        }
        let lm = MatRef::from_column_major_slice_with_stride(&l[..(n - 1) * ld + n], n, n, ld);
        let rhs = MatMut::from_column_major_slice_mut(&mut b[..n], n, 1);
        solve_in_place(lm, rhs, Par::Seq, MemStack::new(&mut self.stack));
    }
}

/// Solves `qp` with Clarabel into `sol` (allocates). Returns Clarabel's iteration count.
pub fn solve_clarabel(qp: &DenseQp, sol: &mut QpSolution, tolerance: f64, max_iter: u32) {
    let (n, m, ld) = (qp.n, qp.m, qp.ld);
    let soft: Vec<usize> = (0..m).filter(|&j| qp.penalty[j] > 0.0).collect();
    let ns = soft.len();
    let nv = n + ns;
    // P: upper triangle, column-major.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..nv {
        if c < n {
            for r in 0..=c {
                let v = qp.p[r * ld + c];
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(nv, nv, colptr, rowval, nzval);
    let mut q = qp.q[..n].to_vec();
    q.extend(soft.iter().map(|&j| qp.penalty[j]));
    // Constraints A x + s = b, s >= 0: [-I; I; A -E; 0 -I].
    let rows = 2 * n + m + ns;
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..n {
        rowval.push(c);
        nzval.push(-1.0);
        rowval.push(n + c);
        nzval.push(1.0);
        for j in 0..m {
            let v = qp.a[j * ld + c];
            if v != 0.0 {
                rowval.push(2 * n + j);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    for (k, &j) in soft.iter().enumerate() {
        rowval.push(2 * n + j);
        nzval.push(-1.0);
        rowval.push(2 * n + m + k);
        nzval.push(-1.0);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows, nv, colptr, rowval, nzval);
    let mut b: Vec<f64> = qp.lb[..n].iter().map(|v| -v).collect();
    b.extend_from_slice(&qp.ub[..n]);
    b.extend_from_slice(&qp.b[..m]);
    b.extend(std::iter::repeat_n(0.0, ns));
    let cones = [SupportedConeT::NonnegativeConeT(rows)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(max_iter)
        .tol_gap_abs(tolerance)
        .tol_gap_rel(tolerance)
        .tol_feas(tolerance)
        .tol_ktratio(tolerance.min(1e-6))
        .presolve_enable(false)
        .build();
    let Ok(settings) = settings else {
        sol.status = QpStatus::Failed;
        return;
    };
    let Ok(mut solver) = DefaultSolver::new(&p, &q, &a, &b, &cones, settings) else {
        sol.status = QpStatus::Failed;
        return;
    };
    solver.solve();
    let s = &solver.solution;
    sol.iterations = s.iterations as usize;
    sol.status = match s.status {
        SolverStatus::Solved => QpStatus::Solved,
        SolverStatus::AlmostSolved | SolverStatus::MaxIterations | SolverStatus::MaxTime => {
            QpStatus::IterationLimit
        }
        _ => QpStatus::Failed,
    };
    if s.x.iter().any(|v| !v.is_finite()) {
        sol.status = QpStatus::Failed;
        return;
    }
    sol.x[..n].copy_from_slice(&s.x[..n]);
    for j in 0..m {
        sol.sigma[j] = 0.0;
        sol.lambda[j] = s.z[2 * n + j];
    }
    for (k, &j) in soft.iter().enumerate() {
        sol.sigma[j] = s.x[n + k].max(0.0);
    }
    sol.z_lower[..n].copy_from_slice(&s.z[..n]);
    sol.z_upper[..n].copy_from_slice(&s.z[n..2 * n]);
}
