//! The SQP planner: multiple-shooting NLP of eq. 13, condensed Gauss-Newton QPs, warm start, RTI, status.
// Index loops mirror the matrix formulas (rows, columns, steps); iterator chains would hide them.
#![allow(clippy::needless_range_loop)]
use std::time::Instant;

use comanip_models::dynamics::axis_coefficients;
use comanip_models::{
    Admittance, ChanceQuantile, Discretisation, ForcePrediction, MAX_DIM, StepJacobian, StochasticState,
    h2_free_closed_form, step,
};

use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};

use crate::model::PlannerModel;
use crate::qp::{DenseIpm, DenseQp, QpSolution, QpStatus, solve_clarabel};
use crate::settings::{
    ForceCost, HessianKind, ImpedanceSchedule, PlannerSettings, QpBackend, SettingsError, SolveMode,
};

/// Errors building a planner or of a malformed call (numerical trouble is a [`SolveStatus`], never an error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlannerError {
    /// A setting is out of range.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The force models do not fit the settings.
    #[error("force model: {0}")]
    Model(String),
    /// An input of [`Planner::solve`] has the wrong length or a non-finite value.
    #[error("planner input `{field}`: {reason}")]
    Input {
        /// The input field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Outcome of one planner call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// KKT residual below the tolerance, every soft constraint satisfied.
    Converged,
    /// Iteration limit (always after one RTI step unless already converged); the plan is feasible for the bounds.
    IterationLimit,
    /// A soft constraint (chance, well-damped) is violated at the plan: no plan satisfies it within the bounds
    /// and rate limits, the exact penalty chose the least violation.
    Softened,
    /// The QP failed (numerical trouble); the plan is the shifted previous plan clamped into the bounds.
    Failed,
}

/// The inputs of one planner call: the measured state, the belief and the impedance currently rendered.
#[derive(Debug, Clone, Copy)]
pub struct PlannerInput<'a> {
    /// Tool pose (m), `dim` entries.
    pub pose: &'a [f64],
    /// Tool velocity (m/s), `dim` entries.
    pub velocity: &'a [f64],
    /// Belief over the modes (sums to 1), one entry per mode.
    pub belief: &'a [f64],
    /// Mass currently rendered per axis (kg).
    pub mass: &'a [f64],
    /// Damping currently rendered per axis (Ns/m).
    pub damping: &'a [f64],
}

/// The plan of one call.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Plan {
    /// Axes.
    pub dim: usize,
    /// Horizon steps.
    pub horizon: usize,
    /// Modes.
    pub modes: usize,
    /// Force reference per step, `horizon x dim` (N). Send step 0.
    pub force_reference: Vec<f64>,
    /// Mass in effect during each step, `horizon x dim` (kg).
    pub mass: Vec<f64>,
    /// Damping in effect during each step, `horizon x dim` (Ns/m).
    pub damping: Vec<f64>,
    /// Predicted state per mode and step `0..=horizon` (step 0 is the measured state).
    pub predicted: Vec<StochasticState>,
    /// Status.
    pub status: SolveStatus,
    /// SQP iterations of this call.
    pub sqp_iterations: usize,
    /// QP (interior-point) iterations summed over the SQP iterations.
    pub qp_iterations: usize,
    /// Objective at the plan.
    pub objective: f64,
    /// KKT residual at the plan (scaled units), from the last QP.
    pub kkt_residual: f64,
    /// Largest soft-constraint violation at the plan (N for chance, Ns/m for well-damped).
    pub max_violation: f64,
    /// Wall time of the call (s).
    pub solve_time_s: f64,
}

impl Plan {
    /// Force reference of step `k`.
    pub fn force_reference_at(&self, k: usize) -> &[f64] {
        &self.force_reference[k * self.dim..(k + 1) * self.dim]
    }
    /// Mass of step `k`.
    pub fn mass_at(&self, k: usize) -> &[f64] {
        &self.mass[k * self.dim..(k + 1) * self.dim]
    }
    /// Damping of step `k`.
    pub fn damping_at(&self, k: usize) -> &[f64] {
        &self.damping[k * self.dim..(k + 1) * self.dim]
    }
    /// Predicted state of mode `mode` after `k` steps.
    pub fn predicted_state(&self, mode: usize, k: usize) -> &StochasticState {
        &self.predicted[mode * (self.horizon + 1) + k]
    }
}

/// One SQP iteration of the last call, for diagnostics ([`Planner::trace`]).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct IterationRecord {
    /// Merit (objective + penalties) at the start of the iteration.
    pub merit: f64,
    /// KKT residual at the start of the iteration (scaled units).
    pub kkt: f64,
    /// Merit decrease the QP predicts for its full step.
    pub predicted: f64,
    /// Largest component of the QP step (scaled units).
    pub step_max: f64,
    /// Step length accepted by the line search (0: none).
    pub alpha: f64,
    /// Merit after the iteration.
    pub merit_after: f64,
    /// Trial points simulated in the iteration.
    pub trials: usize,
    /// QP iterations (factorisations).
    pub qp_iterations: usize,
}

/// The condensed linearisation at a point (see [`Planner::linearisation_at`]), physical units.
#[derive(Debug, Clone)]
pub struct Linearisation {
    /// Gradient of the objective with respect to the decision vector.
    pub gradient: Vec<f64>,
    /// Gauss-Newton Hessian (row-major, `nz x nz`, the objective is `1/2 dz^T H dz + g^T dz`).
    pub hessian: Vec<f64>,
    /// Constraint rows: `c_j(z + dz) ~ c_j(z) + rows[j] . dz`.
    pub rows: Vec<Vec<f64>>,
    /// `-c_j(z)`.
    pub rhs: Vec<f64>,
}

/// Scaling of the decision variables in the QP (physical = scale * scaled).
const SCALE_FORCE: f64 = 10.0;
/// Longest step (in QP steps) the line search extrapolates to when the merit along a full step is still
/// falling steeply (Gauss-Newton converging linearly with full steps).
const MAX_EXTRAPOLATION: f64 = 3.0;
const SCALE_MASS: f64 = 1.0;
const SCALE_DAMPING: f64 = 100.0;

/// Gauss-Newton residual rows buffered before one `P += J^T J` product (more are flushed in batches).
const RESIDUAL_ROWS: usize = 256;

/// The Gauss-Newton residual rows `sqrt(2 w) J` of one QP (row-major, `cap x nz`) waiting for one product.
#[derive(Default)]
struct ResidualRows {
    rows: Vec<f64>,
    count: usize,
    cap: usize,
    nz: usize,
}

impl ResidualRows {
    fn new(nz: usize) -> Self {
        Self {
            rows: vec![0.0; RESIDUAL_ROWS * nz],
            count: 0,
            cap: RESIDUAL_ROWS,
            nz,
        }
    }

    /// Adds a Gauss-Newton residual `weight * (r + J dz)^2` to the QP (physical units; scaled later): the
    /// gradient `2 w r J` now, the row `sqrt(2 w) J` into the buffer for the Hessian `sum 2 w J^T J`.
    fn add(&mut self, qp: &mut DenseQp, row: &[f64], r: f64, weight: f64) {
        let nz = self.nz;
        if weight <= 0.0 {
            return;
        }
        axpy(&mut qp.q[..nz], 2.0 * weight * r, &row[..nz]);
        if self.count == self.cap {
            self.flush(qp);
        }
        let sw = (2.0 * weight).sqrt();
        let dst = &mut self.rows[self.count * nz..(self.count + 1) * nz];
        for (d, v) in dst.iter_mut().zip(&row[..nz]) {
            *d = sw * v;
        }
        self.count += 1;
    }

    /// Adds only the Hessian `2 w J^T J` of a residual whose gradient is in the QP already.
    fn add_curvature(&mut self, qp: &mut DenseQp, row: &[f64], weight: f64) {
        let nz = self.nz;
        if weight <= 0.0 || !weight.is_finite() {
            return;
        }
        if self.count == self.cap {
            self.flush(qp);
        }
        let sw = (2.0 * weight).sqrt();
        let dst = &mut self.rows[self.count * nz..(self.count + 1) * nz];
        for (d, v) in dst.iter_mut().zip(&row[..nz]) {
            *d = sw * v;
        }
        self.count += 1;
    }

    /// `P += J^T J` over the buffered rows (faer's blocked SIMD product, one triangle; it replaces one rank-1
    /// update per residual), then empties the buffer.
    fn flush(&mut self, qp: &mut DenseQp) {
        let (nz, ld, rows) = (self.nz, qp.ld, self.count);
        if rows == 0 || nz == 0 {
            return;
        }
        // Row-major J (rows x nz) read column-major is J^T (nz x rows); row-major P read column-major is P^T,
        // and J^T J is symmetric.
        let jt =
            MatRef::from_column_major_slice_with_stride(&self.rows[..(rows - 1) * nz + nz], nz, rows, nz);
        let p = MatMut::from_column_major_slice_with_stride_mut(&mut qp.p[..(nz - 1) * ld + nz], nz, nz, ld);
        // Only P's lower triangle (row-major; the upper one column-major) is read: `build_qp` mirrors it.
        triangular::matmul(
            p,
            BlockStructure::TriangularUpper,
            Accum::Add,
            jt,
            BlockStructure::Rectangular,
            jt.transpose(),
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        self.count = 0;
    }
}

/// A stage's GP variance Hessian (`hessian[i][j][l]` = d^2 Sigma_f,i / dx_j dx_l) and the pose it was taken at.
#[derive(Debug, Clone, Copy, Default)]
struct VarianceHessian {
    pose: [f64; MAX_DIM],
    valid: bool,
    /// The call (`Planner::calls`) that last used it.
    call: u64,
    hessian: [[[f64; MAX_DIM]; MAX_DIM]; MAX_DIM],
}

/// A stage's variance Hessian is taken again once its pose moved by more than this (m) on some axis: with the
/// kernels' length scales of 1.3 cm and more (the hard set's fits) it changes by a few per cent over it, and
/// the QP only needs the curvature's size (the line search and the KKT test use the exact gradient).
const HVAR_REUSE: f64 = 5e-4;

/// Objective, merit and constraint values of one trajectory.
#[derive(Debug, Clone, Copy, Default)]
struct Eval {
    objective: f64,
    penalty: f64,
    max_violation: f64,
}

/// The GP-MPC planner. Build once with [`Planner::new`], call [`Planner::solve`] every control period.
pub struct Planner {
    s: PlannerSettings,
    model: PlannerModel,
    n: usize,
    h: usize,
    modes: usize,
    segs: usize,
    nfr: usize,
    nz: usize,
    ns: usize,
    n_chance: usize,
    n_wd: usize,
    n_range: usize,
    kappa: f64,
    disc: Discretisation,
    // Parameters of the current call.
    x0: StochasticState,
    m0: [f64; MAX_DIM],
    d0: [f64; MAX_DIM],
    belief: Vec<f64>,
    // Iterate.
    z: Vec<f64>,
    states: Vec<StochasticState>,
    z_trial: Vec<f64>,
    states_trial: Vec<StochasticState>,
    z_prev: Vec<f64>,
    have_prev: bool,
    /// The next call starts from `z_prev` as it is (set by [`Planner::solve_from`]), not shifted.
    start_given: bool,
    // Linearisation. `preds[md * (h + 1) + k]` is the prediction at state k of mode md; fresh when it matches
    // `states` (after a simulation), so the next linearisation does not evaluate the models again.
    preds: Vec<ForcePrediction>,
    preds_trial: Vec<ForcePrediction>,
    preds_fresh: bool,
    jacs: Vec<StepJacobian>,
    sens: Vec<f64>,
    off: Vec<f64>,
    amat: Vec<f64>,
    row: Vec<f64>,
    scale: Vec<f64>,
    qp: DenseQp,
    sol: QpSolution,
    ipm: DenseIpm,
    plan: Plan,
    plan_objective_estimate: f64,
    residuals: ResidualRows,
    /// Per stage (`md * h + k - 1`), the GP variance Hessian of the stage curvature.
    hvar_cache: Vec<VarianceHessian>,
    /// Calls of [`Planner::solve`] so far.
    calls: u64,
    trace: Vec<IterationRecord>,
    last_alpha: f64,
    last_trials: usize,
    last_merit: f64,
    /// Step length the line search starts from (1.5 times the last accepted one, at most 1).
    alpha_start: f64,
}

fn seg_of(schedule: ImpedanceSchedule, k: usize) -> usize {
    match schedule {
        ImpedanceSchedule::Held => 0,
        ImpedanceSchedule::PerStep => k,
    }
}

impl Planner {
    /// A planner for `model` (one force model per mode) with validated `settings`.
    pub fn new(model: PlannerModel, settings: PlannerSettings) -> Result<Self, PlannerError> {
        settings.validate()?;
        // The GP hinge means are planned on smoothed over `hinge_smoothing`, at least `solver.kink_width`.
        let width = settings.hinge_smoothing.max(settings.solver.kink_width);
        let model = match model {
            PlannerModel::Gp(set) if width > 0.0 => PlannerModel::Gp(
                set.with_hinge_smoothing(width)
                    .map_err(|e| PlannerError::Model(e.to_string()))?,
            ),
            other => other,
        };
        let model = match model {
            PlannerModel::Gp(set) if settings.predictive_variance => {
                PlannerModel::Gp(set.with_predictive_variance(true))
            }
            other => other,
        };
        let n = settings.dim;
        let modes = model.modes();
        if modes == 0 {
            return Err(PlannerError::Model("no modes".into()));
        }
        if model.input_dim() < n || model.output_dim() < n {
            return Err(PlannerError::Model(format!(
                "models map {} -> {} dimensions, the planner needs {n} -> {n}",
                model.input_dim(),
                model.output_dim()
            )));
        }
        if let PlannerModel::Analytic(ms) = &model {
            for m in ms {
                m.validate(n).map_err(PlannerError::Model)?;
            }
        }
        let h = settings.horizon;
        let segs = match settings.impedance_schedule {
            ImpedanceSchedule::Held => 1,
            ImpedanceSchedule::PerStep => h,
        };
        let nfr = h * n;
        let nz = nfr + 2 * segs * n;
        let ns = 5 * n;
        let chance_axes = settings.chance.axes.iter().filter(|a| **a).count();
        let wd_axes = settings.well_damped.axes.iter().filter(|a| **a).count();
        let n_chance = if settings.chance.enabled {
            modes * chance_axes
        } else {
            0
        };
        let n_wd = if settings.well_damped.enabled {
            modes * h * wd_axes
        } else {
            0
        };
        let n_range = match settings.impedance_schedule {
            ImpedanceSchedule::Held => 0,
            ImpedanceSchedule::PerStep => 4 * h * n,
        };
        let m_cap = n_chance + n_wd + n_range;
        let kappa = settings.chance.quantile.kappa();
        let mut scale = vec![SCALE_FORCE; nz];
        for j in nfr..nfr + segs * n {
            scale[j] = SCALE_MASS;
        }
        for j in nfr + segs * n..nz {
            scale[j] = SCALE_DAMPING;
        }
        let zero = StochasticState::deterministic(n, &[], &[]);
        let disc = Discretisation {
            dt: settings.dt,
            integrator: settings.integrator,
        };
        let mut ipm = DenseIpm::new(nz, m_cap);
        ipm.max_iterations = settings.solver.qp_max_iterations;
        Ok(Self {
            n,
            h,
            modes,
            segs,
            nfr,
            nz,
            ns,
            n_chance,
            n_wd,
            n_range,
            kappa,
            disc,
            x0: zero,
            m0: [0.0; MAX_DIM],
            d0: [0.0; MAX_DIM],
            belief: vec![1.0 / modes as f64; modes],
            z: vec![0.0; nz],
            states: vec![zero; modes * h],
            z_trial: vec![0.0; nz],
            states_trial: vec![zero; modes * h],
            z_prev: vec![0.0; nz],
            have_prev: false,
            start_given: false,
            preds: vec![ForcePrediction::zeros(n, n); modes * (h + 1)],
            preds_trial: vec![ForcePrediction::zeros(n, n); modes * (h + 1)],
            preds_fresh: false,
            jacs: vec![StepJacobian::zeros(); modes * h],
            sens: vec![0.0; modes * h * ns * nz],
            off: vec![0.0; modes * h * ns],
            amat: vec![0.0; ns * ns],
            row: vec![0.0; nz],
            scale,
            qp: DenseQp::with_capacity(nz, m_cap),
            sol: QpSolution::with_capacity(nz, m_cap),
            ipm,
            plan_objective_estimate: 1.0,
            residuals: ResidualRows::new(nz),
            hvar_cache: vec![VarianceHessian::default(); modes * h],
            calls: 0,
            trace: Vec::with_capacity(settings.solver.max_iterations + 1),
            last_alpha: 0.0,
            last_trials: 0,
            last_merit: 0.0,
            alpha_start: 1.0,
            plan: Plan {
                dim: n,
                horizon: h,
                modes,
                force_reference: vec![0.0; h * n],
                mass: vec![0.0; h * n],
                damping: vec![0.0; h * n],
                predicted: vec![zero; modes * (h + 1)],
                status: SolveStatus::IterationLimit,
                sqp_iterations: 0,
                qp_iterations: 0,
                objective: 0.0,
                kkt_residual: 0.0,
                max_violation: 0.0,
                solve_time_s: 0.0,
            },
            model,
            s: settings,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &PlannerSettings {
        &self.s
    }

    /// Number of modes.
    pub fn modes(&self) -> usize {
        self.modes
    }

    /// The last plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The SQP iterations of the last call (merit, KKT residual, predicted decrease, step, line search).
    pub fn trace(&self) -> &[IterationRecord] {
        &self.trace
    }

    /// Forgets the warm start (the next call starts from zero force reference and unchanged impedance).
    pub fn reset(&mut self) {
        self.have_prev = false;
    }

    /// Number of condensed decision variables (force references and impedance changes).
    pub fn decision_dim(&self) -> usize {
        self.nz
    }

    /// The decision vector of the last plan: `[f_r (H x dim), dM (segments x dim), dD (segments x dim)]`.
    pub fn decision(&self) -> &[f64] {
        &self.z
    }

    fn check_input(&self, inp: &PlannerInput) -> Result<(), PlannerError> {
        let n = self.n;
        let fields: [(&'static str, &[f64], usize); 5] = [
            ("pose", inp.pose, n),
            ("velocity", inp.velocity, n),
            ("belief", inp.belief, self.modes),
            ("mass", inp.mass, n),
            ("damping", inp.damping, n),
        ];
        for (field, v, len) in fields {
            if v.len() != len {
                return Err(PlannerError::Input {
                    field,
                    reason: format!("{} entries, expected {len}", v.len()),
                });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PlannerError::Input {
                    field,
                    reason: "non-finite value".into(),
                });
            }
        }
        if inp.mass.iter().chain(inp.damping).any(|v| *v <= 0.0) {
            return Err(PlannerError::Input {
                field: "mass/damping",
                reason: "must be > 0".into(),
            });
        }
        if inp.belief.iter().any(|b| *b < 0.0) || inp.belief.iter().sum::<f64>() <= 0.0 {
            return Err(PlannerError::Input {
                field: "belief",
                reason: "must be >= 0 and not all zero".into(),
            });
        }
        Ok(())
    }

    /// One planner call from the measured state, belief and rendered impedance. Warm-started from the previous
    /// call's plan shifted by one step. In RTI mode one SQP iteration is made, in converge mode up to
    /// `max_iterations`. Never returns a plan outside the bounds.
    pub fn solve(&mut self, inp: &PlannerInput) -> Result<&Plan, PlannerError> {
        self.check_input(inp)?;
        let t0 = Instant::now();
        self.calls += 1;
        let n = self.n;
        self.x0 = StochasticState::deterministic(n, inp.pose, inp.velocity);
        let bs: f64 = inp.belief.iter().sum();
        for (b, v) in self.belief.iter_mut().zip(inp.belief) {
            *b = v / bs;
        }
        self.m0[..n].copy_from_slice(inp.mass);
        self.d0[..n].copy_from_slice(inp.damping);
        self.warm_start();
        let mut status = SolveStatus::IterationLimit;
        let mut sqp_it = 0;
        let mut qp_it = 0;
        let mut kkt = f64::INFINITY;
        let max_it = match self.s.solver.mode {
            SolveMode::RealTimeIteration => 1,
            SolveMode::Converge => self.s.solver.max_iterations,
        };
        let tol = self.s.solver.tolerance;
        let mut failed = false;
        self.trace.clear();
        self.alpha_start = 1.0;
        for it in 0..max_it {
            self.linearise();
            self.build_qp();
            if self.s.solver.hessian == HessianKind::Exact {
                self.exact_hessian();
            }
            match self.s.solver.qp_backend {
                QpBackend::Dense => self.ipm.solve(&self.qp, &mut self.sol),
                QpBackend::Clarabel => solve_clarabel(
                    &self.qp,
                    &mut self.sol,
                    1e-9,
                    self.s.solver.qp_max_iterations as u32,
                ),
            }
            qp_it += self.sol.iterations;
            sqp_it = it + 1;
            if self.sol.status == QpStatus::Failed || self.sol.x[..self.nz].iter().any(|v| !v.is_finite()) {
                // The current iterate (the warm start or an accepted point: within the bounds, simulated) is
                // the best found; it is kept (iteration limit). Only a non-finite one fails below.
                break;
            }
            kkt = self.kkt_residual();
            let step_max = self.sol.x[..self.nz].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            // Stationary to rounding: the QP predicts a decrease of the merit below 1e-12 of its value (the
            // Gauss-Newton model cannot improve the point in any feasible direction).
            let predicted = self.predicted_decrease();
            let stalled =
                predicted <= 1e-12 * (1.0 + self.plan_objective_estimate.abs()) && kkt <= 10.0 * tol;
            let converged = (kkt <= tol && step_max <= 1e3 * tol.sqrt()) || stalled;
            if converged {
                status = SolveStatus::Converged;
                // Take the (tiny) step anyway so the plan is the QP's.
            }
            let progressed = match self.s.solver.mode {
                // RTI takes its one step with the same line search: in stiff contact a full Gauss-Newton step
                // can overshoot, and RTI would then drift away call after call.
                SolveMode::RealTimeIteration if !self.s.solver.rti_line_search => {
                    self.full_step();
                    true
                }
                _ => {
                    let lin = self.predicted_linear();
                    self.line_search_step(lin)
                }
            };
            if self.trace.len() < self.trace.capacity() {
                self.trace.push(IterationRecord {
                    merit: self.plan_objective_estimate,
                    kkt,
                    predicted,
                    step_max,
                    alpha: self.last_alpha,
                    merit_after: self.last_merit,
                    trials: self.last_trials,
                    qp_iterations: self.sol.iterations,
                });
            }
            if converged || !progressed {
                break;
            }
        }
        if !failed {
            // A model that returned non-finite values along the plan also fails the solve.
            let e = self.evaluate_current();
            let finite = |s: &StochasticState| {
                s.pose.iter().chain(&s.velocity).all(|v| v.is_finite())
                    && s.covariance
                        .iter()
                        .all(|c| c.pos.is_finite() && c.vel.is_finite())
            };
            failed = !(e.objective + e.penalty).is_finite() || !self.states.iter().all(finite);
        }
        if failed {
            self.fallback();
            status = SolveStatus::Failed;
        }
        let eval = self.evaluate_current();
        if status != SolveStatus::Failed && eval.max_violation > 1e-6 {
            status = SolveStatus::Softened;
        }
        self.write_plan(eval, status, sqp_it, qp_it, kkt, t0.elapsed().as_secs_f64());
        self.z_prev.copy_from_slice(&self.z);
        self.have_prev = true;
        Ok(&self.plan)
    }

    /// [`Self::solve`] started from the decision vector `start` (`[f_r, dM, dD]` relative to the rendered
    /// impedance in `inp`, clamped into the bounds) instead of the shifted previous plan: a reference solve of
    /// a plan's state from that plan (allocates nothing more than `solve`).
    pub fn solve_from(&mut self, inp: &PlannerInput, start: &[f64]) -> Result<&Plan, PlannerError> {
        if start.len() != self.nz || start.iter().any(|v| !v.is_finite()) {
            return Err(PlannerError::Input {
                field: "start",
                reason: format!("{} finite entries expected", self.nz),
            });
        }
        self.check_input(inp)?;
        self.z_prev.copy_from_slice(start);
        // Consumed by the warm start of this call (the input is valid, so `solve` reaches it).
        self.start_given = true;
        self.solve(inp)
    }

    // ----- decision vector helpers -----

    fn mass_col(&self, seg: usize, i: usize) -> usize {
        self.nfr + seg * self.n + i
    }

    fn damping_col(&self, seg: usize, i: usize) -> usize {
        self.nfr + self.segs * self.n + seg * self.n + i
    }

    /// Mass and damping in effect during step `k` for decision vector `z`.
    fn impedance_at(&self, z: &[f64], k: usize) -> Admittance {
        let mut a = Admittance::uniform(self.n, 0.0, 0.0);
        for i in 0..self.n {
            let (mut m, mut d) = (self.m0[i], self.d0[i]);
            let last = seg_of(self.s.impedance_schedule, k);
            for sgm in 0..=last {
                m += z[self.mass_col(sgm, i)];
                d += z[self.damping_col(sgm, i)];
            }
            a.mass[i] = m.max(1e-3);
            a.damping[i] = d.max(1e-3);
        }
        a
    }

    /// Bounds of the held impedance change given the current impedance: range and rate, moving towards the
    /// range at the full rate when the current value is outside it.
    fn held_change_bounds(current: f64, lo: f64, hi: f64, rate: f64) -> (f64, f64) {
        let a = (-rate).max(lo - current);
        let b = rate.min(hi - current);
        if a <= b {
            (a, b)
        } else if current < lo {
            (rate, rate)
        } else {
            (-rate, -rate)
        }
    }

    /// Physical bounds of each decision variable (the box of the QP before shifting by `z`).
    fn var_bounds(&self, j: usize) -> (f64, f64) {
        let b = &self.s.bounds;
        let n = self.n;
        if j < self.nfr {
            let f = b.force_reference[j % n];
            return (-f, f);
        }
        let is_mass = j < self.nfr + self.segs * n;
        let i = (j - self.nfr) % n;
        let (lo, hi, rate, cur) = if is_mass {
            (b.mass_min, b.mass_max, b.mass_rate, self.m0[i])
        } else {
            (b.damping_min, b.damping_max, b.damping_rate, self.d0[i])
        };
        match self.s.impedance_schedule {
            ImpedanceSchedule::Held => Self::held_change_bounds(cur, lo, hi, rate),
            ImpedanceSchedule::PerStep => (-rate, rate),
        }
    }

    fn clamp_decision(&self, z: &mut [f64]) {
        for j in 0..self.nz {
            let (lo, hi) = self.var_bounds(j);
            z[j] = z[j].clamp(lo, hi);
        }
        if self.s.impedance_schedule == ImpedanceSchedule::PerStep {
            // Keep the cumulative impedance inside the range, step by step (towards it at the rate limit when
            // the rendered impedance is outside).
            let b = &self.s.bounds;
            for i in 0..self.n {
                let (mut m, mut d) = (self.m0[i], self.d0[i]);
                for k in 0..self.h {
                    let (cm, cd) = (self.mass_col(k, i), self.damping_col(k, i));
                    z[cm] = range_step(m, z[cm], b.mass_min, b.mass_max, b.mass_rate);
                    m += z[cm];
                    z[cd] = range_step(d, z[cd], b.damping_min, b.damping_max, b.damping_rate);
                    d += z[cd];
                }
            }
        }
    }

    // ----- warm start, simulation -----

    fn warm_start(&mut self) {
        let (n, h) = (self.n, self.h);
        let mut z = std::mem::take(&mut self.z_trial);
        z.fill(0.0);
        if self.start_given {
            z.copy_from_slice(&self.z_prev);
            self.start_given = false;
        } else if self.have_prev {
            // Shift the force reference; keep the absolute impedance plan (relative to the new current one).
            for k in 0..h {
                let src = (k + 1).min(h - 1);
                for i in 0..n {
                    z[k * n + i] = self.z_prev[src * n + i];
                }
            }
            match self.s.impedance_schedule {
                ImpedanceSchedule::Held => {
                    // Previous planned absolute impedance minus the now rendered one.
                    for i in 0..n {
                        let pm = self.plan.mass[i];
                        let pd = self.plan.damping[i];
                        let (cm, cd) = (self.mass_col(0, i), self.damping_col(0, i));
                        z[cm] = pm - self.m0[i];
                        z[cd] = pd - self.d0[i];
                    }
                }
                ImpedanceSchedule::PerStep => {
                    for i in 0..n {
                        let (mut pm, mut pd) = (self.m0[i], self.d0[i]);
                        for k in 0..h {
                            let src = (k + 1).min(h - 1);
                            let tm = self.plan.mass[src * n + i];
                            let td = self.plan.damping[src * n + i];
                            let (cm, cd) = (self.mass_col(k, i), self.damping_col(k, i));
                            z[cm] = tm - pm;
                            z[cd] = td - pd;
                            pm = tm;
                            pd = td;
                        }
                    }
                }
            }
        }
        self.clamp_decision(&mut z);
        self.z.copy_from_slice(&z);
        self.z_trial = z;
        // States: the shifted previous prediction is a poor guess after a new measurement; simulate instead
        // (multiple shooting keeps the lifted states for the iterations of this call).
        let zz = std::mem::take(&mut self.z);
        let mut st = std::mem::take(&mut self.states);
        let mut pr = std::mem::take(&mut self.preds);
        self.simulate_with(&zz, &mut st, Some(&mut pr));
        self.z = zz;
        self.states = st;
        self.preds = pr;
        self.preds_fresh = true;
    }

    /// Forward simulation of every mode from the measured state with decision vector `z`.
    fn simulate(&self, z: &[f64], states: &mut [StochasticState]) {
        self.simulate_with(z, states, None);
    }

    /// Forward simulation that also keeps the model predictions at every state (steps 0..=h).
    fn simulate_with(
        &self,
        z: &[f64],
        states: &mut [StochasticState],
        mut preds: Option<&mut [ForcePrediction]>,
    ) {
        let (n, h) = (self.n, self.h);
        let mut pred = ForcePrediction::zeros(n, n);
        for md in 0..self.modes {
            let mut cur = self.x0;
            for k in 0..h {
                self.model.predict(md, &cur.pose[..n], &mut pred);
                if let Some(p) = preds.as_deref_mut() {
                    p[md * (h + 1) + k] = pred;
                }
                let adm = self.impedance_at(z, k);
                let mut next = cur;
                step(
                    &cur,
                    &pred,
                    &adm,
                    &z[k * n..(k + 1) * n],
                    self.disc,
                    &mut next,
                    None,
                );
                states[md * h + k] = next;
                cur = next;
            }
            if let Some(p) = preds.as_deref_mut() {
                self.model.predict(md, &cur.pose[..n], &mut pred);
                p[md * (h + 1) + h] = pred;
            }
        }
    }

    /// The state after `k` steps of mode `md` (k = 0 is the measured state).
    fn state_ref<'a>(&'a self, states: &'a [StochasticState], md: usize, k: usize) -> &'a StochasticState {
        if k == 0 {
            &self.x0
        } else {
            &states[md * self.h + k - 1]
        }
    }

    // ----- evaluation -----

    /// Objective and soft-constraint penalty of a trajectory (exact, not Gauss-Newton).
    fn evaluate(&self, z: &[f64], states: &[StochasticState]) -> Eval {
        self.evaluate_with(z, states, None)
    }

    /// [`Self::evaluate`] with the predictions at the states already computed (`preds`, as in `simulate_with`).
    fn evaluate_with(
        &self,
        z: &[f64],
        states: &[StochasticState],
        preds: Option<&[ForcePrediction]>,
    ) -> Eval {
        let (n, h) = (self.n, self.h);
        let w = &self.s.costs;
        let mut e = Eval::default();
        let mut pred = ForcePrediction::zeros(n, n);
        for md in 0..self.modes {
            let b = self.belief[md];
            for k in 1..=h {
                let st = self.state_ref(states, md, k);
                match preds {
                    Some(p) => pred = p[md * (h + 1) + k],
                    None => self.model.predict(md, &st.pose[..n], &mut pred),
                }
                let adm = self.impedance_at(z, k - 1);
                let fr = &z[(k - 1) * n..k * n];
                let mut c = 0.0;
                for i in 0..n {
                    c += w.velocity[i] * st.velocity[i].powi(2);
                    c += w.covariance_position[i] * st.covariance[i].pos
                        + w.covariance_velocity[i] * st.covariance[i].vel;
                    let f = match w.force_cost {
                        ForceCost::Mean => pred.mean[i],
                        ForceCost::MatchForceSetpoint => pred.mean[i] + fr[i],
                    };
                    c += w.force_mean[i] * f * f;
                    c += w.force_variance[i] * pred.variance[i].max(0.0);
                }
                if w.joint_torque.enabled {
                    c += self.torque_cost_value(st, &adm);
                }
                e.objective += b * c;
                if self.s.well_damped.enabled {
                    let adm_c = self.impedance_at(z, k.min(h - 1));
                    for i in 0..n {
                        if self.s.well_damped.axes[i] {
                            let hv = self.well_damped_value(&pred, &adm_c, i);
                            let v = (-hv).max(0.0);
                            e.penalty += self.s.well_damped.penalty * v;
                            e.max_violation = e.max_violation.max(v);
                        }
                    }
                }
                if k == h && self.s.chance.enabled {
                    for i in 0..n {
                        if self.s.chance.axes[i] {
                            let v = self.chance_value(&pred, i).max(0.0);
                            e.penalty += self.s.chance.penalty * v;
                            e.max_violation = e.max_violation.max(v);
                        }
                    }
                }
            }
        }
        // Input cost.
        for k in 0..h {
            for i in 0..n {
                let fr = z[k * n + i];
                e.objective += w.force_reference[i] * fr * fr;
                let wt = w.force_reference_target_weight[i];
                if wt > 0.0 {
                    e.objective += wt * (fr - w.force_reference_target_n[i]).powi(2);
                }
            }
        }
        for sgm in 0..self.segs {
            for i in 0..n {
                e.objective += w.mass_change * z[self.mass_col(sgm, i)].powi(2);
                e.objective += w.damping_change * z[self.damping_col(sgm, i)].powi(2);
            }
        }
        if w.disturbance.enabled {
            let steps = if self.segs == 1 { 1 } else { h };
            for k in 0..steps {
                let adm = self.impedance_at(z, k);
                for i in 0..n {
                    if let Ok(c) = h2_free_closed_form(&w.disturbance.model, adm.mass[i], adm.damping[i]) {
                        e.objective += w.disturbance.weight[i] * c.value / steps as f64;
                    }
                }
            }
        }
        // Range rows of the per-step schedule are hard in the QP; count any violation too.
        e
    }

    fn evaluate_current(&self) -> Eval {
        if self.preds_fresh {
            self.evaluate_with(&self.z, &self.states, Some(&self.preds))
        } else {
            self.evaluate(&self.z, &self.states)
        }
    }

    fn chance_value(&self, p: &ForcePrediction, i: usize) -> f64 {
        p.mean[i] + self.kappa * p.variance[i].max(0.0).sqrt() - self.s.chance.bound[i]
    }

    /// `D - 4 zeta^2 M K_e / D` (eq. 20 squared, divided by D); >= 0 when satisfied.
    fn well_damped_value(&self, p: &ForcePrediction, adm: &Admittance, i: usize) -> f64 {
        let z2 = 4.0 * self.s.well_damped.zeta.powi(2);
        let k = smooth_stiffness(p, i).0;
        adm.damping[i] - z2 * adm.mass[i] * k / adm.damping[i]
    }

    fn torque_cost_value(&self, st: &StochasticState, adm: &Admittance) -> f64 {
        let jt = &self.s.costs.joint_torque;
        let hand = [st.pose[0], st.pose[1], st.pose[2]];
        let (q, _) = jt.arm.inverse_kinematics_clamped(&hand);
        let f = [
            adm.damping[0] * st.velocity[0],
            adm.damping[1] * st.velocity[1],
            adm.damping[2] * st.velocity[2],
        ];
        let tau = jt.arm.joint_torques(&q, &f);
        let mut c: f64 = (0..4).map(|k| jt.weights[k] * tau[k] * tau[k]).sum();
        if jt.velocity_variance {
            let j = jt.arm.jacobian(&q);
            for i in 0..3 {
                let w = st.covariance[i].vel.max(0.0);
                for k in 0..4 {
                    c += jt.weights[k] * (j[i][k] * adm.damping[i]).powi(2) * w;
                }
            }
        }
        c
    }

    // ----- linearisation and QP -----

    fn linearise(&mut self) {
        let (n, h, ns, nz) = (self.n, self.h, self.ns, self.nz);
        let _ = n;
        let fresh = self.preds_fresh;
        for md in 0..self.modes {
            for k in 0..=h {
                if fresh {
                    break;
                }
                let pose = if k == 0 {
                    self.x0.pose
                } else {
                    self.states[md * h + k - 1].pose
                };
                let idx = md * (h + 1) + k;
                let mut p = self.preds[idx];
                self.model.predict(md, &pose[..n], &mut p);
                self.preds[idx] = p;
            }
            for k in 0..h {
                let cur = *self.state_ref(&self.states, md, k);
                let adm = self.impedance_at(&self.z, k);
                let mut next = cur;
                let mut jac = StepJacobian::zeros();
                step(
                    &cur,
                    &self.preds[md * (h + 1) + k],
                    &adm,
                    &self.z[k * n..(k + 1) * n],
                    self.disc,
                    &mut next,
                    Some(&mut jac),
                );
                self.jacs[md * h + k] = jac;
                // Defect d_k = F(s_k) - s_{k+1}, stored first in `off` and turned into e_{k+1} below.
                let target = self.states[md * h + k];
                let d = flat_diff(&next, &target, n);
                let o = (md * h + k) * ns;
                self.off[o..o + ns].copy_from_slice(&d[..ns]);
            }
            // Sensitivities G_{k+1} = A_k G_k + B_k, offsets e_{k+1} = A_k e_k + d_k.
            for k in 0..h {
                self.fill_a(md, k);
                let gbase = (md * h + k) * ns * nz;
                let obase = (md * h + k) * ns;
                if k == 0 {
                    self.sens[gbase..gbase + ns * nz].fill(0.0);
                } else {
                    let pbase = (md * h + k - 1) * ns * nz;
                    let pobase = (md * h + k - 1) * ns;
                    let act = k * n;
                    for r in 0..ns {
                        let dst = gbase + r * nz;
                        self.sens[dst..dst + nz].fill(0.0);
                        let mut eo = 0.0;
                        for c in 0..ns {
                            let a = self.amat[r * ns + c];
                            if a == 0.0 {
                                continue;
                            }
                            // Rows of G_k before row r of G_{k+1}: `src < dst`, split so both are slices.
                            let src = pbase + c * nz;
                            let (head, tail) = self.sens.split_at_mut(dst);
                            let (s_row, d_row) = (&head[src..src + nz], &mut tail[..nz]);
                            axpy(&mut d_row[..act], a, &s_row[..act]);
                            axpy(&mut d_row[self.nfr..], a, &s_row[self.nfr..]);
                            eo += a * self.off[pobase + c];
                        }
                        self.off[obase + r] += eo;
                    }
                }
                // + B_k.
                let jac = self.jacs[md * h + k];
                let last = seg_of(self.s.impedance_schedule, k);
                for i in 0..n {
                    let col = k * n + i;
                    self.sens[gbase + i * nz + col] += jac.mean_wrt_force_reference[i][0];
                    self.sens[gbase + (n + i) * nz + col] += jac.mean_wrt_force_reference[i][1];
                    for sgm in 0..=last {
                        let cm = self.mass_col(sgm, i);
                        let cd = self.damping_col(sgm, i);
                        self.sens[gbase + i * nz + cm] += jac.mean_wrt_mass[i][0];
                        self.sens[gbase + (n + i) * nz + cm] += jac.mean_wrt_mass[i][1];
                        self.sens[gbase + i * nz + cd] += jac.mean_wrt_damping[i][0];
                        self.sens[gbase + (n + i) * nz + cd] += jac.mean_wrt_damping[i][1];
                        for r in 0..3 {
                            let row = 2 * n + 3 * i + r;
                            self.sens[gbase + row * nz + cm] += jac.cov_axis[i].wrt_mass[r];
                            self.sens[gbase + row * nz + cd] += jac.cov_axis[i].wrt_damping[r];
                        }
                    }
                }
            }
        }
    }

    /// Dense `A_k = dF/ds` of mode `md`, step `k` into `amat`.
    fn fill_a(&mut self, md: usize, k: usize) {
        let (n, ns) = (self.n, self.ns);
        let jac = &self.jacs[md * self.h + k];
        self.amat.fill(0.0);
        for r in 0..2 * n {
            for c in 0..2 * n {
                self.amat[r * ns + c] = jac.mean_wrt_mean[r][c];
            }
        }
        for i in 0..n {
            for r in 0..3 {
                let row = 2 * n + 3 * i + r;
                for j in 0..n {
                    self.amat[row * ns + j] = jac.cov_wrt_pose[i][r][j];
                }
                for c in 0..3 {
                    self.amat[row * ns + 2 * n + 3 * i + c] = jac.cov_axis[i].wrt_cov[r][c];
                }
            }
        }
    }

    /// Row `r` of `G_k` (k >= 1) for mode `md`.
    fn g_row(&self, md: usize, k: usize, r: usize) -> &[f64] {
        let base = ((md * self.h + k - 1) * self.ns + r) * self.nz;
        &self.sens[base..base + self.nz]
    }

    fn e_val(&self, md: usize, k: usize, r: usize) -> f64 {
        self.off[(md * self.h + k - 1) * self.ns + r]
    }

    /// Adds `coef * (impedance column of step k, axis i)` to `row` (mass or damping).
    fn scatter_impedance(&self, row: &mut [f64], k: usize, i: usize, d_mass: f64, d_damping: f64) {
        let last = seg_of(self.s.impedance_schedule, k);
        for sgm in 0..=last {
            row[self.mass_col(sgm, i)] += d_mass;
            row[self.damping_col(sgm, i)] += d_damping;
        }
    }

    fn build_qp(&mut self) {
        let (n, h, nz, nfr) = (self.n, self.h, self.nz, self.nfr);
        let m = self.n_chance + self.n_wd + self.n_range;
        let mut qp = std::mem::take(&mut self.qp);
        let mut row = std::mem::take(&mut self.row);
        let mut res = std::mem::take(&mut self.residuals);
        qp.reset(nz, m);
        let w = &self.s.costs;
        for md in 0..self.modes {
            let bw = self.belief[md];
            if bw <= 0.0 {
                continue;
            }
            for k in 1..=h {
                let p = self.preds[md * (h + 1) + k];
                let st = self.states[md * h + k - 1];
                let adm = self.impedance_at(&self.z, k - 1);
                let act = k * n;
                // Linear covariance terms: gradient only.
                for i in 0..n {
                    for (r, q) in [(0, w.covariance_position[i]), (2, w.covariance_velocity[i])] {
                        if q == 0.0 {
                            continue;
                        }
                        let g = self.g_row(md, k, 2 * n + 3 * i + r);
                        axpy(&mut qp.q[..act], bw * q, &g[..act]);
                        axpy(&mut qp.q[nfr..nz], bw * q, &g[nfr..nz]);
                    }
                }
                // Velocity.
                for i in 0..n {
                    if w.velocity[i] == 0.0 {
                        continue;
                    }
                    row[..nz].copy_from_slice(self.g_row(md, k, n + i));
                    let r = st.velocity[i] + self.e_val(md, k, n + i);
                    res.add(&mut qp, &row, r, bw * w.velocity[i]);
                }
                // GP mean force (or match the force setpoint).
                for i in 0..n {
                    if w.force_mean[i] == 0.0 {
                        continue;
                    }
                    row[..nz].fill(0.0);
                    let mut r = p.mean[i];
                    for j in 0..n {
                        let gj = p.mean_grad[i][j];
                        if gj != 0.0 {
                            axpy(&mut row[..nz], gj, self.g_row(md, k, j));
                            r += gj * self.e_val(md, k, j);
                        }
                    }
                    if w.force_cost == ForceCost::MatchForceSetpoint {
                        row[(k - 1) * n + i] += 1.0;
                        r += self.z[(k - 1) * n + i];
                    }
                    res.add(&mut qp, &row, r, bw * w.force_mean[i]);
                }
                // GP variance as the square of the standard deviation.
                for i in 0..n {
                    if w.force_variance[i] == 0.0 {
                        continue;
                    }
                    let var = p.variance[i].max(1e-12);
                    let sd = var.sqrt();
                    row[..nz].fill(0.0);
                    let mut r = sd;
                    for j in 0..n {
                        let gj = p.variance_grad[i][j] / (2.0 * sd);
                        if gj != 0.0 {
                            axpy(&mut row[..nz], gj, self.g_row(md, k, j));
                            r += gj * self.e_val(md, k, j);
                        }
                    }
                    res.add(&mut qp, &row, r, bw * w.force_variance[i]);
                }
                // Human joint torque, eq. 15 with f_H = D v.
                if w.joint_torque.enabled {
                    let jt = &w.joint_torque;
                    let (q, jp, tj) = hand_torque(&jt.arm, &st, &adm);
                    for t in 0..4 {
                        if jt.weights[t] == 0.0 {
                            continue;
                        }
                        row[..nz].fill(0.0);
                        let mut r = tj.torque[t];
                        for j in 0..3 {
                            let gx = tj.wrt_position[t][j];
                            axpy(&mut row[..nz], gx, self.g_row(md, k, j));
                            r += gx * self.e_val(md, k, j);
                            let gv = tj.wrt_force[t][j] * adm.damping[j];
                            axpy(&mut row[..nz], gv, self.g_row(md, k, n + j));
                            r += gv * self.e_val(md, k, n + j);
                            let gd = tj.wrt_force[t][j] * st.velocity[j];
                            self.scatter_impedance(&mut row, k - 1, j, 0.0, gd);
                        }
                        res.add(&mut qp, &row, r, bw * jt.weights[t]);
                    }
                    if jt.velocity_variance {
                        // r_ti = J_it D_i sqrt(Var v_i); dJ_it/dx from the torque Jacobian of a unit force e_i.
                        for i in 0..3 {
                            let mut e = [0.0; 3];
                            e[i] = 1.0;
                            let mut tu = jt.arm.torque_jacobians(&q, &e);
                            tu.wrt_position = chain_position(&tu.wrt_position, &jp);
                            let vrow = 2 * n + 3 * i + 2;
                            let w = (st.covariance[i].vel + 0.0).max(1e-18);
                            let sw = w.sqrt();
                            let dd = adm.damping[i];
                            for t in 0..4 {
                                if jt.weights[t] == 0.0 {
                                    continue;
                                }
                                let jit = tu.torque[t];
                                row[..nz].fill(0.0);
                                let mut r = jit * dd * sw;
                                for j in 0..3 {
                                    let gx = tu.wrt_position[t][j] * dd * sw;
                                    axpy(&mut row[..nz], gx, self.g_row(md, k, j));
                                    r += gx * self.e_val(md, k, j);
                                }
                                let gw = jit * dd / (2.0 * sw);
                                axpy(&mut row[..nz], gw, self.g_row(md, k, vrow));
                                r += gw * self.e_val(md, k, vrow);
                                self.scatter_impedance(&mut row, k - 1, i, 0.0, jit * sw);
                                res.add(&mut qp, &row, r, bw * jt.weights[t]);
                            }
                        }
                    }
                }
            }
        }
        // With the stage curvature (`solver.stage_curvature`) the chain term below is added, with the complete
        // costates, by `add_stage_curvature`, together with the second-order terms it lacks.
        let chain_here = !self.stage_curvature_on();
        // Covariance trace through the force variance along the path: the trace is linear in the covariance,
        // which is linear in the force variances `Sigma_f(x_k)` with weights `W_k >= 0` (the adjoint of the
        // covariance recursion), so Gauss-Newton sees no curvature in the poses. With a GP of low noise the
        // variance changes sharply with the pose and the QP's steps were hundreds of times too long. Each
        // `W_k Sigma_f(x_k)` is written as `W_k (sqrt Sigma_f)^2`, whose Gauss-Newton curvature is added (the
        // gradient is in the QP already, through the covariance sensitivities).
        for md in 0..self.modes {
            let bw = self.belief[md];
            if bw <= 0.0 || !chain_here {
                continue;
            }
            for i in 0..n {
                let (q_pos, q_vel) = (w.covariance_position[i], w.covariance_velocity[i]);
                if q_pos == 0.0 && q_vel == 0.0 {
                    continue;
                }
                // lambda = d cost / d (pos, cross, vel) of the state after step k.
                let mut lambda = [q_pos, 0.0, q_vel];
                for k in (1..h).rev() {
                    let jac = &self.jacs[md * h + k].cov_axis[i];
                    let weight: f64 = (0..3).map(|r| lambda[r] * jac.wrt_force_variance[r]).sum();
                    let mut next = [q_pos, 0.0, q_vel];
                    for c in 0..3 {
                        for r in 0..3 {
                            next[c] += jac.wrt_cov[r][c] * lambda[r];
                        }
                    }
                    let any = self.std_dev_row(md, k, i, &mut row);
                    // Skip a curvature below 1e-6 in the QP's scaled units (the force reference's input cost
                    // alone is 0.2 there): a flat variance (a noisy GP) adds a product row for nothing.
                    let scaled: f64 = (0..nz).map(|c| (row[c] * self.scale[c]).powi(2)).sum();
                    if any && 2.0 * bw * weight * scaled >= 1e-6 {
                        res.add_curvature(&mut qp, &row, bw * weight);
                    }
                    lambda = next;
                }
            }
        }
        // Input cost (exact quadratics).
        let ld = qp.ld;
        for k in 0..h {
            for i in 0..n {
                let j = k * n + i;
                qp.p[j * ld + j] += 2.0 * w.force_reference[i];
                qp.q[j] += 2.0 * w.force_reference[i] * self.z[j];
                // The force-reference target cost (section 6.2), also an exact quadratic.
                let wt = w.force_reference_target_weight[i];
                if wt > 0.0 {
                    qp.p[j * ld + j] += 2.0 * wt;
                    qp.q[j] += 2.0 * wt * (self.z[j] - w.force_reference_target_n[i]);
                }
            }
        }
        for sgm in 0..self.segs {
            for i in 0..n {
                for (j, q) in [
                    (self.mass_col(sgm, i), w.mass_change),
                    (self.damping_col(sgm, i), w.damping_change),
                ] {
                    qp.p[j * ld + j] += 2.0 * q;
                    qp.q[j] += 2.0 * q * self.z[j];
                }
            }
        }
        // Curvature of the covariance trace over the held (M_i, D_i): Gauss-Newton sees none (the cost is linear
        // in the covariance), which makes the SQP crawl where the damping optimum is interior. Add the 2x2 block
        // of the exact Hessian with the poses (hence the force variances) frozen, projected onto PSD.
        if self.s.impedance_schedule == ImpedanceSchedule::Held {
            let adm = self.impedance_at(&self.z, 0);
            for i in 0..n {
                let (qp_i, qv_i) = (w.covariance_position[i], w.covariance_velocity[i]);
                if qp_i == 0.0 && qv_i == 0.0 {
                    continue;
                }
                let mut hsum = [[0.0; 2]; 2];
                for md in 0..self.modes {
                    let bw = self.belief[md];
                    if bw <= 0.0 {
                        continue;
                    }
                    let cost = |m: f64, d: f64| -> f64 {
                        let c = axis_coefficients(m, d, self.s.dt, self.s.integrator);
                        let mut cov = comanip_models::AxisCovariance::default();
                        let mut total = 0.0;
                        for k in 0..h {
                            let sv = self.preds[md * (h + 1) + k].variance[i].max(0.0);
                            cov = comanip_models::dynamics::step_covariance_axis(&cov, sv, &c, self.s.dt);
                            total += qp_i * cov.pos + qv_i * cov.vel;
                        }
                        total
                    };
                    let (m0, d0) = (adm.mass[i], adm.damping[i]);
                    let (hm, hd) = (1e-3 * m0, 1e-3 * d0);
                    let f0 = cost(m0, d0);
                    let hmm = (cost(m0 + hm, d0) - 2.0 * f0 + cost(m0 - hm, d0)) / (hm * hm);
                    let hdd = (cost(m0, d0 + hd) - 2.0 * f0 + cost(m0, d0 - hd)) / (hd * hd);
                    let hmd = (cost(m0 + hm, d0 + hd) - cost(m0 + hm, d0 - hd) - cost(m0 - hm, d0 + hd)
                        + cost(m0 - hm, d0 - hd))
                        / (4.0 * hm * hd);
                    hsum[0][0] += bw * hmm;
                    hsum[1][1] += bw * hdd;
                    hsum[0][1] += bw * hmd;
                }
                let psd = psd2(hsum[0][0], hsum[0][1], hsum[1][1]);
                let (cm, cd) = (self.mass_col(0, i), self.damping_col(0, i));
                qp.p[cm * ld + cm] += psd[0];
                qp.p[cd * ld + cm] += psd[1];
                qp.p[cd * ld + cd] += psd[2];
            }
        }
        // Disturbance cost: exact (convex) Hessian of the closed form over (M, D).
        if w.disturbance.enabled {
            let steps = if self.segs == 1 { 1 } else { h };
            for k in 0..steps {
                let adm = self.impedance_at(&self.z, k);
                for i in 0..n {
                    let Ok(c) = h2_free_closed_form(&w.disturbance.model, adm.mass[i], adm.damping[i]) else {
                        continue;
                    };
                    let wt = w.disturbance.weight[i] / steps as f64;
                    let last = seg_of(self.s.impedance_schedule, k);
                    for s1 in 0..=last {
                        let c1 = [self.mass_col(s1, i), self.damping_col(s1, i)];
                        qp.q[c1[0]] += wt * c.gradient[0];
                        qp.q[c1[1]] += wt * c.gradient[1];
                        for s2 in 0..=last {
                            let c2 = [self.mass_col(s2, i), self.damping_col(s2, i)];
                            for a in 0..2 {
                                for b in 0..2 {
                                    if c2[b] <= c1[a] {
                                        qp.p[c1[a] * ld + c2[b]] += wt * c.hessian[a][b];
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // Constraint rows.
        let mut rix = 0;
        if self.s.chance.enabled {
            for md in 0..self.modes {
                let p = self.preds[md * (h + 1) + h];
                for i in 0..n {
                    if !self.s.chance.axes[i] {
                        continue;
                    }
                    let c = self.chance_value(&p, i);
                    let sd = p.variance[i].max(1e-12).sqrt();
                    let arow = &mut qp.a[rix * ld..rix * ld + nz];
                    arow.fill(0.0);
                    let mut rhs = -c;
                    for j in 0..n {
                        let gj = p.mean_grad[i][j] + self.kappa * p.variance_grad[i][j] / (2.0 * sd);
                        if gj != 0.0 {
                            axpy(arow, gj, self.g_row(md, h, j));
                            rhs -= gj * self.e_val(md, h, j);
                        }
                    }
                    qp.b[rix] = rhs;
                    qp.penalty[rix] = self.s.chance.penalty;
                    rix += 1;
                }
            }
        }
        if self.s.well_damped.enabled {
            let z2 = 4.0 * self.s.well_damped.zeta.powi(2);
            let mut gk = [0.0; MAX_DIM];
            for md in 0..self.modes {
                for k in 1..=h {
                    let p = self.preds[md * (h + 1) + k];
                    let kc = k.min(h - 1);
                    let adm = self.impedance_at(&self.z, kc);
                    for i in 0..n {
                        if !self.s.well_damped.axes[i] {
                            continue;
                        }
                        let hv = self.well_damped_value(&p, &adm, i);
                        let (mm, dd) = (adm.mass[i], adm.damping[i]);
                        let (ke, dke) = smooth_stiffness(&p, i);
                        for j in 0..n {
                            gk[j] = dke * p.mean_hessian[i][i][j];
                        }
                        let dh_dd = 1.0 + z2 * mm * ke / (dd * dd);
                        let dh_dm = -z2 * ke / dd;
                        row[..nz].fill(0.0);
                        // -h linearised <= sigma.
                        let mut rhs = hv;
                        for j in 0..n {
                            let gj = -z2 * mm / dd * gk[j];
                            if gj != 0.0 {
                                axpy(&mut row[..nz], -gj, self.g_row(md, k, j));
                                rhs += gj * self.e_val(md, k, j);
                            }
                        }
                        self.scatter_impedance(&mut row, kc, i, -dh_dm, -dh_dd);
                        // Lagrangian curvature of the row over (M_i, D_i) with the last QP's multiplier: the
                        // constraint is curved in the impedance, and Gauss-Newton alone overshoots along it.
                        let lam = self
                            .sol
                            .lambda
                            .get(rix)
                            .copied()
                            .unwrap_or(0.0)
                            .clamp(0.0, self.s.well_damped.penalty);
                        if lam > 0.0 && self.s.impedance_schedule == ImpedanceSchedule::Held {
                            let c_dd = 2.0 * z2 * mm * ke / (dd * dd * dd);
                            let c_md = -z2 * ke / (dd * dd);
                            let psd = psd2(0.0, lam * c_md, lam * c_dd);
                            let (cm, cd) = (self.mass_col(0, i), self.damping_col(0, i));
                            qp.p[cm * ld + cm] += psd[0];
                            qp.p[cd * ld + cm] += psd[1];
                            qp.p[cd * ld + cd] += psd[2];
                        }
                        qp.a[rix * ld..rix * ld + nz].copy_from_slice(&row[..nz]);
                        qp.b[rix] = rhs;
                        qp.penalty[rix] = self.s.well_damped.penalty;
                        rix += 1;
                    }
                }
            }
        }
        if self.n_range > 0 {
            let b = &self.s.bounds;
            for k in 0..h {
                let adm = self.impedance_at(&self.z, k);
                for i in 0..n {
                    for (is_mass, lo, hi, cur) in [
                        (true, b.mass_min, b.mass_max, adm.mass[i]),
                        (false, b.damping_min, b.damping_max, adm.damping[i]),
                    ] {
                        for upper in [true, false] {
                            let arow = &mut qp.a[rix * ld..rix * ld + nz];
                            arow.fill(0.0);
                            let sign = if upper { 1.0 } else { -1.0 };
                            for sgm in 0..=k {
                                let col = if is_mass {
                                    self.mass_col(sgm, i)
                                } else {
                                    self.damping_col(sgm, i)
                                };
                                arow[col] = sign;
                            }
                            qp.b[rix] = if upper { hi - cur } else { cur - lo };
                            // Soft with a large penalty: a current impedance outside the range can only
                            // return at the rate limit.
                            qp.penalty[rix] = 1e4;
                            rix += 1;
                        }
                    }
                }
            }
        }
        debug_assert_eq!(rix, m);
        if !chain_here {
            let mut cache = std::mem::take(&mut self.hvar_cache);
            self.add_stage_curvature(&mut qp, &mut res, &mut row, &mut cache);
            self.hvar_cache = cache;
        }
        res.flush(&mut qp);
        self.residuals = res;
        // Symmetrise, scale, bounds, regularise.
        for a in 0..nz {
            for b in 0..a {
                qp.p[b * ld + a] = qp.p[a * ld + b];
            }
        }
        let reg = self.s.solver.regularisation;
        for a in 0..nz {
            let sa = self.scale[a];
            for b in 0..nz {
                qp.p[a * ld + b] *= sa * self.scale[b];
            }
            qp.p[a * ld + a] += reg;
            qp.q[a] *= sa;
            let (lo, hi) = self.var_bounds(a);
            let (mut l, mut u) = ((lo - self.z[a]) / sa, (hi - self.z[a]) / sa);
            if l > 0.0 {
                l = 0.0;
            }
            if u < 0.0 {
                u = 0.0;
            }
            if u - l < 1e-9 {
                l -= 0.5e-9;
                u += 0.5e-9;
            }
            qp.lb[a] = l;
            qp.ub[a] = u;
        }
        for r in 0..m {
            for a in 0..nz {
                qp.a[r * ld + a] *= self.scale[a];
            }
        }
        self.row = row;
        self.qp = qp;
    }

    /// `row` = the gradient of the force variance's standard deviation (at least 1e-2 N) of axis i at stage k
    /// of mode md in the decision vector (through the pose rows of `G_k`); false if it is zero.
    fn std_dev_row(&self, md: usize, k: usize, i: usize, row: &mut [f64]) -> bool {
        let p = &self.preds[md * (self.h + 1) + k];
        let sd = p.variance[i].max(1e-4).sqrt();
        row[..self.nz].fill(0.0);
        let mut any = false;
        for j in 0..self.n {
            let gj = p.variance_grad[i][j] / (2.0 * sd);
            if gj != 0.0 {
                axpy(&mut row[..self.nz], gj, self.g_row(md, k, j));
                any = true;
            }
        }
        any
    }

    /// The stage curvature applies to converge mode with the Gauss-Newton Hessian: in RTI mode (one step per
    /// call) its larger curvature shortened the steps, and the built-in problem's RTI plans at H = 20 fell
    /// behind the optimum (mpc/README.md, "Stage curvature").
    fn stage_curvature_on(&self) -> bool {
        self.s.solver.stage_curvature
            && self.s.solver.hessian == HessianKind::GaussNewton
            && self.s.solver.mode == SolveMode::Converge
    }

    /// The positive part of the second-order terms Gauss-Newton leaves out, stage by stage in the pose
    /// (`solver.stage_curvature`). With the costates `lambda_k = grad_s c_k + A_k^T lambda_k+1` of each
    /// mode (every cost's gradient in the state, and the chance and well-damped rows with the last QP's
    /// multipliers), the exact Hessian of the condensed Lagrangian in the pose `x_k` of stage k adds to
    /// Gauss-Newton
    ///
    /// `E_k = sum_i (2 b w_f f_i + lambda_k+1 . dF/df_i) Hess mu_i + (b w_s + W_i) Hess Sigma_f,i - (the
    /// Gauss-Newton parts of the variance terms) + chance row's multiplier times its Hessian`,
    ///
    /// `W_i = lambda_k+1 . dF/dSigma_f,i` (the covariance recursion's weight of the force variance). Each
    /// `E_k` (n x n) is projected onto the PSD cone by its eigenvalues and added through the pose rows of
    /// the sensitivities `G_k` (products of the stage's pose Jacobian with itself: the curvature of the
    /// dynamics in the impedance and the cross terms stay out). The GP mean's Hessian is the model's; the
    /// variance's is a forward difference of its gradient (n more predictions per stage, only where a
    /// variance term has weight). Also adds the covariance trace's Gauss-Newton term through the force
    /// variance (`W_i (sqrt Sigma_f)^2`, see `build_qp`). Allocation-free.
    fn add_stage_curvature(
        &self,
        qp: &mut DenseQp,
        res: &mut ResidualRows,
        row: &mut [f64],
        cache: &mut [VarianceHessian],
    ) {
        const NS: usize = 5 * MAX_DIM;
        let (n, h, nz) = (self.n, self.h, self.nz);
        let w = &self.s.costs;
        let jt = &w.joint_torque;
        let chance_axes = self.s.chance.axes.iter().filter(|a| **a).count();
        let wd_axes = self.s.well_damped.axes.iter().filter(|a| **a).count();
        let z2 = 4.0 * self.s.well_damped.zeta.powi(2);
        let multiplier = |j: usize, cap: f64| -> f64 {
            let l = self.sol.lambda.get(j).copied().unwrap_or(0.0);
            if l.is_finite() { l.clamp(0.0, cap) } else { 0.0 }
        };
        let scaled_norm = |row: &[f64]| -> f64 { (0..nz).map(|c| (row[c] * self.scale[c]).powi(2)).sum() };
        let mut pp = ForcePrediction::zeros(n, n);
        // Any variance term: the covariance recursion's (through a covariance cost), the variance cost's or the
        // chance row's.
        let var_terms = (0..n).any(|i| {
            w.covariance_position[i] != 0.0 || w.covariance_velocity[i] != 0.0 || w.force_variance[i] != 0.0
        }) || self.s.chance.enabled
            || (jt.enabled && jt.velocity_variance);
        for md in 0..self.modes {
            let bw = self.belief[md];
            if bw <= 0.0 {
                continue;
            }
            // The variance's Hessian at every stage's pose, kept per stage while the pose stays within
            // `HVAR_REUSE` of where it was taken (iterations of a call, a tool at rest), or taken over from the
            // next stage of the previous call (the warm start's shift), in ascending order so that one is
            // still the previous call's.
            if var_terms {
                for k in 1..=h {
                    let pose = self.states[md * h + k - 1].pose;
                    let near = |e: &VarianceHessian| {
                        e.valid && (0..n).all(|j| (pose[j] - e.pose[j]).abs() <= HVAR_REUSE)
                    };
                    let idx = md * h + k - 1;
                    if near(&cache[idx]) {
                        cache[idx].call = self.calls;
                        continue;
                    }
                    if k < h && cache[idx + 1].call != self.calls && near(&cache[idx + 1]) {
                        cache[idx] = cache[idx + 1];
                        cache[idx].call = self.calls;
                        continue;
                    }
                    const STEP: f64 = 1e-5;
                    let p = &self.preds[md * (h + 1) + k];
                    let entry = &mut cache[idx];
                    for l in 0..n {
                        let mut x = pose;
                        x[l] += STEP;
                        self.model.predict(md, &x[..n], &mut pp);
                        for i in 0..n {
                            for j in 0..n {
                                entry.hessian[i][j][l] =
                                    (pp.variance_grad[i][j] - p.variance_grad[i][j]) / STEP;
                            }
                        }
                    }
                    entry.pose = pose;
                    entry.valid = true;
                    entry.call = self.calls;
                }
            }
            // lambda_{k+1}, then lambda_k.
            let mut lam_next = [0.0; NS];
            for k in (1..=h).rev() {
                let st = &self.states[md * h + k - 1];
                let p = &self.preds[md * (h + 1) + k];
                let adm = self.impedance_at(&self.z, k - 1);
                let fr = &self.z[(k - 1) * n..k * n];
                // Direct gradient of stage k's costs and rows in its state.
                let mut g = [0.0; NS];
                let mut e = [[0.0; MAX_DIM]; MAX_DIM];
                let mut var_coef = [0.0; MAX_DIM];
                let mut var_gn = [0.0; MAX_DIM];
                for i in 0..n {
                    g[n + i] += 2.0 * bw * w.velocity[i] * st.velocity[i];
                    g[2 * n + 3 * i] += bw * w.covariance_position[i];
                    g[2 * n + 3 * i + 2] += bw * w.covariance_velocity[i];
                    let f = match w.force_cost {
                        ForceCost::Mean => p.mean[i],
                        ForceCost::MatchForceSetpoint => p.mean[i] + fr[i],
                    };
                    let cf = 2.0 * bw * w.force_mean[i] * f;
                    let cs = bw * w.force_variance[i];
                    for j in 0..n {
                        g[j] += cf * p.mean_grad[i][j] + cs * p.variance_grad[i][j];
                        for l in 0..n {
                            e[j][l] += cf * p.mean_hessian[i][j][l];
                        }
                    }
                    var_coef[i] += cs;
                    // Gauss-Newton of `w_s (sqrt Sigma_f)^2` (build_qp): `w_s grad Sigma grad Sigma^T / (2 Sigma)`.
                    var_gn[i] += cs / (2.0 * p.variance[i].max(1e-12));
                }
                if jt.enabled && n == 3 {
                    let (q, _, tj) = hand_torque(&jt.arm, st, &adm);
                    for t in 0..4 {
                        let c = 2.0 * bw * jt.weights[t] * tj.torque[t];
                        for j in 0..3 {
                            g[j] += c * tj.wrt_position[t][j];
                            g[n + j] += c * tj.wrt_force[t][j] * adm.damping[j];
                        }
                    }
                    if jt.velocity_variance {
                        let jm = jt.arm.jacobian(&q);
                        for i in 0..3 {
                            for t in 0..4 {
                                g[2 * n + 3 * i + 2] +=
                                    bw * jt.weights[t] * (jm[i][t] * adm.damping[i]).powi(2);
                            }
                        }
                    }
                }
                // Rows (Lagrangian terms; the penalties are not belief-weighted).
                let mut chance_lam = [0.0; MAX_DIM];
                if k == h && self.s.chance.enabled {
                    let mut rix = md * chance_axes;
                    for i in 0..n {
                        if !self.s.chance.axes[i] {
                            continue;
                        }
                        let lam = multiplier(rix, self.s.chance.penalty);
                        rix += 1;
                        let sd = p.variance[i].max(1e-12).sqrt();
                        for j in 0..n {
                            g[j] +=
                                lam * (p.mean_grad[i][j] + self.kappa * p.variance_grad[i][j] / (2.0 * sd));
                            for l in 0..n {
                                e[j][l] += lam * p.mean_hessian[i][j][l];
                            }
                        }
                        chance_lam[i] = lam;
                    }
                }
                if self.s.well_damped.enabled {
                    let mut rix = self.n_chance + (md * h + k - 1) * wd_axes;
                    let adm_c = self.impedance_at(&self.z, k.min(h - 1));
                    for i in 0..n {
                        if !self.s.well_damped.axes[i] {
                            continue;
                        }
                        let lam = multiplier(rix, self.s.well_damped.penalty);
                        rix += 1;
                        let dke = smooth_stiffness(p, i).1;
                        let c = lam * z2 * adm_c.mass[i] / adm_c.damping[i] * dke;
                        for j in 0..n {
                            g[j] += c * p.mean_hessian[i][i][j];
                        }
                    }
                }
                // The transition k -> k+1 (the prediction at x_k drives it): lambda_{k+1} . d^2 F / dx^2.
                if k < h {
                    let jac = &self.jacs[md * h + k];
                    for i in 0..n {
                        // dF/df_i = -dF/df_r,i.
                        let cm = -(lam_next[i] * jac.mean_wrt_force_reference[i][0]
                            + lam_next[n + i] * jac.mean_wrt_force_reference[i][1]);
                        for j in 0..n {
                            for l in 0..n {
                                e[j][l] += cm * p.mean_hessian[i][j][l];
                            }
                        }
                        let wi: f64 = (0..3)
                            .map(|r| lam_next[2 * n + 3 * i + r] * jac.cov_axis[i].wrt_force_variance[r])
                            .sum();
                        var_coef[i] += wi;
                        // The covariance trace's Gauss-Newton term through the force variance, as in build_qp.
                        if wi > 0.0 {
                            let any = self.std_dev_row(md, k, i, row);
                            if any && 2.0 * wi * scaled_norm(&row[..]) >= 1e-6 {
                                res.add_curvature(qp, &row[..], wi);
                                var_gn[i] += wi / (2.0 * p.variance[i].max(1e-4));
                            }
                        }
                    }
                }
                // The variance terms: `c Hess Sigma_f - (their Gauss-Newton part)`, and the chance row's
                // `kappa Hess sqrt(Sigma_f)`.
                let need_var = (0..n).any(|i| var_coef[i] != 0.0 || chance_lam[i] > 0.0);
                if need_var && var_terms {
                    let hv = &cache[md * h + k - 1].hessian;
                    for i in 0..n {
                        let sd = p.variance[i].max(1e-12).sqrt();
                        let c = var_coef[i] + chance_lam[i] * self.kappa / (2.0 * sd);
                        let c_gn = var_gn[i] + chance_lam[i] * self.kappa / (4.0 * sd * sd * sd);
                        if c == 0.0 && c_gn == 0.0 {
                            continue;
                        }
                        let gv = &p.variance_grad[i];
                        for j in 0..n {
                            for l in 0..n {
                                let hjl = 0.5 * (hv[i][j][l] + hv[i][l][j]);
                                e[j][l] += c * hjl - c_gn * gv[j] * gv[l];
                            }
                        }
                    }
                }
                // PSD part of E, through the pose rows of G_k.
                if e[..n].iter().all(|r| r[..n].iter().all(|v| v.is_finite())) {
                    let (vals, vecs) = sym_eigen(&e, n);
                    for a in 0..n {
                        if vals[a] <= 0.0 {
                            continue;
                        }
                        row[..nz].fill(0.0);
                        for j in 0..n {
                            if vecs[j][a] != 0.0 {
                                axpy(&mut row[..nz], vecs[j][a], self.g_row(md, k, j));
                            }
                        }
                        if vals[a] * scaled_norm(&row[..]) >= 1e-6 {
                            res.add_curvature(qp, &row[..], 0.5 * vals[a]);
                        }
                    }
                }
                // lambda_k = g_k + A_k^T lambda_{k+1}.
                let mut lam = g;
                if k < h {
                    let jac = &self.jacs[md * h + k];
                    for c in 0..2 * n {
                        let mut v = 0.0;
                        for r in 0..2 * n {
                            v += jac.mean_wrt_mean[r][c] * lam_next[r];
                        }
                        lam[c] += v;
                    }
                    for i in 0..n {
                        for r in 0..3 {
                            let ln = lam_next[2 * n + 3 * i + r];
                            if ln == 0.0 {
                                continue;
                            }
                            for j in 0..n {
                                lam[j] += jac.cov_wrt_pose[i][r][j] * ln;
                            }
                            for c in 0..3 {
                                lam[2 * n + 3 * i + c] += jac.cov_axis[i].wrt_cov[r][c] * ln;
                            }
                        }
                    }
                }
                lam_next = lam;
            }
        }
    }

    /// Replaces the QP's Hessian by the exact Hessian of the Lagrangian `f + sum lambda_j c_j` (scaled units)
    /// with the last QP's multipliers (each in `[0, penalty_j]`): central differences of the exact condensed
    /// gradient `q + A^T lambda` over the single-shooting trajectory, symmetrised, its negative eigenvalues set
    /// to zero, plus the regularisation. The point, its states (defects included) and its QP are then rebuilt
    /// as they were. [`HessianKind::Exact`]: allocates, `2 nz` linearisations.
    fn exact_hessian(&mut self) {
        let (nz, ld, m) = (self.nz, self.qp.ld, self.qp.m);
        let lambda: Vec<f64> = (0..m)
            .map(|j| {
                let cap = if self.qp.penalty[j] > 0.0 {
                    self.qp.penalty[j]
                } else {
                    f64::INFINITY
                };
                self.sol.lambda.get(j).copied().unwrap_or(0.0).clamp(0.0, cap)
            })
            .collect();
        let z0 = self.z.clone();
        let states0 = self.states.clone();
        // Step in scaled units: the scaled variables are all of order one.
        let step = 1e-5;
        let lagrangian_gradient = |planner: &mut Self, b: usize, sign: f64| -> Vec<f64> {
            planner.z.copy_from_slice(&z0);
            planner.z[b] += sign * step * planner.scale[b];
            planner.build_qp_on_simulated();
            (0..nz)
                .map(|a| planner.qp.q[a] + (0..m).map(|j| lambda[j] * planner.qp.a[j * ld + a]).sum::<f64>())
                .collect()
        };
        let mut hess = faer::Mat::<f64>::zeros(nz, nz);
        for b in 0..nz {
            let plus = lagrangian_gradient(self, b, 1.0);
            let minus = lagrangian_gradient(self, b, -1.0);
            for a in 0..nz {
                hess[(a, b)] = (plus[a] - minus[a]) / (2.0 * step);
            }
        }
        self.z.copy_from_slice(&z0);
        self.states.copy_from_slice(&states0);
        self.preds_fresh = false;
        self.linearise();
        self.build_qp();
        let sym = faer::Mat::<f64>::from_fn(nz, nz, |a, b| 0.5 * (hess[(a, b)] + hess[(b, a)]));
        let reg = self.s.solver.regularisation;
        let Ok(eig) = sym.self_adjoint_eigen(faer::Side::Lower) else {
            return; // keep Gauss-Newton for this iteration
        };
        let (u, s) = (eig.U(), eig.S().column_vector());
        for a in 0..nz {
            for b in 0..nz {
                let mut v = 0.0;
                for k in 0..nz {
                    v += u[(a, k)] * s[k].max(0.0) * u[(b, k)];
                }
                self.qp.p[a * ld + b] = v + if a == b { reg } else { 0.0 };
            }
        }
    }

    /// The merit decrease the QP predicts for its full step (scaled units): `-(q^T x + x^T P x / 2)` minus the
    /// change of the L1 penalties of the linearised rows.
    fn predicted_decrease(&self) -> f64 {
        let (nz, ld) = (self.nz, self.qp.ld);
        let x = &self.sol.x;
        let mut v = 0.0;
        for a in 0..nz {
            let mut px = 0.0;
            for b in 0..nz {
                px += self.qp.p[a * ld + b] * x[b];
            }
            v += self.qp.q[a] * x[a] + 0.5 * x[a] * px;
        }
        for j in 0..self.qp.m {
            // Penalty now (violation -b_j at dz = 0) minus at the step (sigma_j).
            let now = (-self.qp.b[j]).max(0.0);
            v += self.qp.penalty[j] * (self.sol.sigma[j] - now);
        }
        -v
    }

    /// KKT residual of the NLP at the current point, from the QP solution: stationarity `||P dz||_inf`
    /// (= the Lagrangian gradient with the QP multipliers), complementarity of the rows at `dz = 0`.
    fn kkt_residual(&self) -> f64 {
        let (nz, ld) = (self.nz, self.qp.ld);
        let x = &self.sol.x;
        let mut r = 0.0f64;
        for a in 0..nz {
            let mut s = 0.0;
            for b in 0..nz {
                s += self.qp.p[a * ld + b] * x[b];
            }
            r = r.max(s.abs());
            // Bound complementarity at dz = 0.
            r = r.max((self.sol.z_lower[a] * self.qp.lb[a]).abs());
            r = r.max((self.sol.z_upper[a] * self.qp.ub[a]).abs());
        }
        for j in 0..self.qp.m {
            // At dz = 0 row j has slack b_j: complementarity lambda_j b_j when satisfied; when violated the
            // exact penalty's multiplier must be at its cap rho_j.
            let (b, lam, rho) = (self.qp.b[j], self.sol.lambda[j], self.qp.penalty[j]);
            r = r.max(lam * b.max(0.0)).max((rho - lam).abs() * (-b).max(0.0));
        }
        r
    }

    fn apply_step(&mut self, alpha: f64, linear_states: bool) {
        let (h, ns, nz) = (self.h, self.ns, self.nz);
        for j in 0..nz {
            self.z_trial[j] = self.z[j] + alpha * self.scale[j] * self.sol.x[j];
        }
        let mut zt = std::mem::take(&mut self.z_trial);
        self.clamp_decision(&mut zt);
        self.z_trial = zt;
        if linear_states {
            let n = self.n;
            for md in 0..self.modes {
                for k in 1..=h {
                    let mut d = [0.0; 5 * MAX_DIM];
                    for (r, dr) in d.iter_mut().enumerate().take(ns) {
                        let g = self.g_row(md, k, r);
                        let mut v = self.e_val(md, k, r);
                        for c in 0..nz {
                            v += g[c] * self.scale[c] * self.sol.x[c];
                        }
                        *dr = alpha * v;
                    }
                    let st = &mut self.states_trial[md * h + k - 1];
                    *st = self.states[md * h + k - 1];
                    add_flat(st, &d, n);
                }
            }
        } else {
            let zt = std::mem::take(&mut self.z_trial);
            let mut st = std::mem::take(&mut self.states_trial);
            let mut pt = std::mem::take(&mut self.preds_trial);
            self.simulate_with(&zt, &mut st, Some(&mut pt));
            self.z_trial = zt;
            self.states_trial = st;
            self.preds_trial = pt;
        }
    }

    /// A simulated trial at the current point plus `rel` times the QP step (after a step was accepted).
    fn apply_step_from_current(&mut self, rel: f64) {
        for j in 0..self.nz {
            self.z_trial[j] = self.z[j] + rel * self.scale[j] * self.sol.x[j];
        }
        let mut zt = std::mem::take(&mut self.z_trial);
        self.clamp_decision(&mut zt);
        let mut st = std::mem::take(&mut self.states_trial);
        let mut pt = std::mem::take(&mut self.preds_trial);
        self.simulate_with(&zt, &mut st, Some(&mut pt));
        self.z_trial = zt;
        self.states_trial = st;
        self.preds_trial = pt;
    }

    fn accept_trial(&mut self) {
        std::mem::swap(&mut self.z, &mut self.z_trial);
        std::mem::swap(&mut self.states, &mut self.states_trial);
    }

    fn full_step(&mut self) {
        self.apply_step(1.0, true);
        self.accept_trial();
        self.preds_fresh = false;
    }

    /// The first-order part of the merit change the QP predicts for its full step: `q^T x` plus the change of
    /// the linearised rows' L1 penalties (negative for a descent direction).
    fn predicted_linear(&self) -> f64 {
        let x = &self.sol.x;
        let mut v: f64 = (0..self.nz).map(|a| self.qp.q[a] * x[a]).sum();
        for j in 0..self.qp.m {
            let now = (-self.qp.b[j]).max(0.0);
            v += self.qp.penalty[j] * (self.sol.sigma[j] - now);
        }
        v
    }

    /// Line search on the exact merit (objective + L1 penalties) of the simulated trajectory along the QP
    /// step: halving from twice the length the previous iteration of this call accepted (at most 1; with
    /// rows, a rejected full step is tried at 0.9 before 0.5); an
    /// accepted length far from the minimiser of the quadratic through the merit, its predicted slope `lin`
    /// and the accepted value is tried against that minimiser once. Where the Gauss-Newton model misses
    /// curvature, the QP's steps are too long by a similar factor iteration after iteration; halving from 1
    /// then paid the same rejected trials every iteration and overshot the minimiser along the step (linear
    /// convergence near 1/2). Interpolating rejected lengths as well stalled at the L1 kinks of the soft
    /// constraints (tests/behaviour.rs). Returns false if no step along the QP direction decreases the merit.
    fn line_search_step(&mut self, lin: f64) -> bool {
        // In converge mode the states are always a simulation of `z` (warm start and accepted trials), and
        // `preds` holds the predictions along them.
        if !self.preds_fresh {
            let mut st = std::mem::take(&mut self.states);
            let mut pr = std::mem::take(&mut self.preds);
            self.simulate_with(&self.z, &mut st, Some(&mut pr));
            self.states = st;
            self.preds = pr;
            self.preds_fresh = true;
        }
        let e0 = self.evaluate_with(&self.z, &self.states, Some(&self.preds));
        let phi0 = e0.objective + e0.penalty;
        self.plan_objective_estimate = phi0;
        let mut alpha = self.alpha_start.min(1.0);
        self.last_merit = phi0;
        let accept_tol = 1e-12 * phi0.abs().max(1.0);
        // The minimiser of phi0 + lin a + c a^2 through the merit `phi` at `a`, if the fit is convex.
        let minimiser = |a: f64, phi: f64| -> Option<f64> {
            let c = (phi - phi0 - a * lin) / (a * a);
            (lin < 0.0 && c > 0.0 && c.is_finite()).then(|| -lin / (2.0 * c))
        };
        for t in 0..12 {
            self.last_trials = t + 1;
            self.apply_step(alpha, false);
            let e = self.evaluate_with(&self.z_trial, &self.states_trial, Some(&self.preds_trial));
            let phi = e.objective + e.penalty;
            if phi <= phi0 + accept_tol {
                self.accept_trial();
                std::mem::swap(&mut self.preds, &mut self.preds_trial);
                self.preds_fresh = true;
                let mut merit = phi;
                let mut accepted = alpha;
                // An accepted length far below the quadratic's minimiser (or far above it): try that once.
                if let Some(a) = minimiser(alpha, phi).map(|a| a.min(MAX_EXTRAPOLATION))
                    && (a < 0.6 * alpha || a > 1.5 * alpha)
                {
                    // The accepted point is now `z`; the trial is relative to it: scale the QP step.
                    let rel = a - alpha;
                    self.last_trials += 1;
                    self.apply_step_from_current(rel);
                    let e2 = self.evaluate_with(&self.z_trial, &self.states_trial, Some(&self.preds_trial));
                    let phi2 = e2.objective + e2.penalty;
                    if phi2 < phi {
                        self.accept_trial();
                        std::mem::swap(&mut self.preds, &mut self.preds_trial);
                        merit = phi2;
                        accepted = a;
                    }
                }
                self.last_alpha = accepted;
                self.alpha_start = (2.0 * accepted).min(1.0);
                self.last_merit = merit;
                return true;
            }
            // With rows, a rejected full step is tried at 0.9 first: a row the QP sets at its limit at the
            // step's end is crossed just short of it (the row's curvature), where the merit's L1 kink sits.
            // Halving to 0.5 there cut the step in half on every iteration, and the KKT residual with it
            // (the all-features rows converged at a rate of 1/2).
            alpha = if alpha == 1.0 && self.qp.m > 0 {
                0.9
            } else if alpha == 0.9 {
                0.5
            } else {
                alpha * 0.5
            };
        }
        // No decrease along the QP direction: keep the (simulated) point.
        self.last_alpha = 0.0;
        self.alpha_start = 1.0;
        false
    }

    fn fallback(&mut self) {
        let (n, h) = (self.n, self.h);
        self.z.fill(0.0);
        if self.have_prev {
            for k in 0..h {
                let src = (k + 1).min(h - 1);
                for i in 0..n {
                    self.z[k * n + i] = self.z_prev[src * n + i];
                }
            }
        }
        for j in 0..self.nz {
            if !self.z[j].is_finite() {
                self.z[j] = 0.0;
            }
        }
        let mut z = std::mem::take(&mut self.z);
        self.clamp_decision(&mut z);
        let mut st = std::mem::take(&mut self.states);
        self.simulate(&z, &mut st);
        self.z = z;
        self.states = st;
        self.preds_fresh = false;
    }

    fn write_plan(&mut self, eval: Eval, status: SolveStatus, sqp: usize, qp: usize, kkt: f64, time: f64) {
        let (n, h) = (self.n, self.h);
        for k in 0..h {
            let adm = self.impedance_at(&self.z, k);
            for i in 0..n {
                self.plan.force_reference[k * n + i] = self.z[k * n + i];
                self.plan.mass[k * n + i] = adm.mass[i];
                self.plan.damping[k * n + i] = adm.damping[i];
            }
        }
        for md in 0..self.modes {
            self.plan.predicted[md * (h + 1)] = self.x0;
            for k in 1..=h {
                self.plan.predicted[md * (h + 1) + k] = self.states[md * h + k - 1];
            }
        }
        self.plan.status = status;
        self.plan.sqp_iterations = sqp;
        self.plan.qp_iterations = qp;
        self.plan.objective = eval.objective + eval.penalty;
        self.plan.kkt_residual = kkt;
        self.plan.max_violation = eval.max_violation;
        self.plan.solve_time_s = time;
    }

    /// The objective (with soft-constraint penalties) of decision vector `z` on the simulated trajectory for the
    /// last call's state, belief and impedance (for tests and diagnostics; allocates).
    pub fn objective_of(&self, z: &[f64]) -> f64 {
        let mut st = self.states.clone();
        self.simulate(z, &mut st);
        let e = self.evaluate(z, &st);
        e.objective + e.penalty
    }

    /// Physical bounds `(lower, upper)` of each decision variable for the last call (the box; the per-step
    /// schedule adds range rows).
    pub fn decision_bounds(&self) -> Vec<(f64, f64)> {
        (0..self.nz).map(|j| self.var_bounds(j)).collect()
    }

    /// Re-simulates the last plan's decision vector from the last measured state (for tests; allocates).
    pub fn resimulate(&self) -> Vec<StochasticState> {
        let mut st = self.states.clone();
        self.simulate(&self.z, &mut st);
        st
    }

    /// Simulates the states of the current decision vector (no defects), then linearises and builds the QP there.
    fn build_qp_on_simulated(&mut self) {
        let z = std::mem::take(&mut self.z);
        let mut st = std::mem::take(&mut self.states);
        self.simulate(&z, &mut st);
        self.z = z;
        self.states = st;
        self.preds_fresh = false;
        self.linearise();
        self.build_qp();
    }

    /// Diagnostics for tests: linearises at decision vector `z` (on the simulated trajectory, so no defects)
    /// for the last call's state, belief and impedance, and returns the condensed objective gradient, the
    /// Gauss-Newton Hessian and the constraint rows in physical units (allocates).
    pub fn linearisation_at(&mut self, z: &[f64]) -> Linearisation {
        self.z.copy_from_slice(z);
        self.build_qp_on_simulated();
        let (nz, ld, m) = (self.nz, self.qp.ld, self.qp.m);
        let reg = self.s.solver.regularisation;
        let mut hess = vec![0.0; nz * nz];
        for a in 0..nz {
            for b in 0..nz {
                let mut v = self.qp.p[a * ld + b];
                if a == b {
                    v -= reg;
                }
                hess[a * nz + b] = v / (self.scale[a] * self.scale[b]);
            }
        }
        Linearisation {
            gradient: (0..nz).map(|a| self.qp.q[a] / self.scale[a]).collect(),
            hessian: hess,
            rows: (0..m)
                .map(|j| (0..nz).map(|a| self.qp.a[j * ld + a] / self.scale[a]).collect())
                .collect(),
            rhs: self.qp.b[..m].to_vec(),
        }
    }

    /// The soft-constraint functions `c_j(z)` (satisfied when `<= 0`) in the QP's row order: chance rows
    /// (mode, axis), well-damped rows (mode, step, axis), range rows of the per-step schedule (allocates).
    pub fn constraint_values(&self, z: &[f64]) -> Vec<f64> {
        let (n, h) = (self.n, self.h);
        let mut st = self.states.clone();
        self.simulate(z, &mut st);
        let mut out = Vec::new();
        let mut p = ForcePrediction::zeros(n, n);
        if self.s.chance.enabled {
            for md in 0..self.modes {
                self.model
                    .predict(md, &self.state_ref(&st, md, h).pose[..n], &mut p);
                for i in 0..n {
                    if self.s.chance.axes[i] {
                        out.push(self.chance_value(&p, i));
                    }
                }
            }
        }
        if self.s.well_damped.enabled {
            for md in 0..self.modes {
                for k in 1..=h {
                    self.model
                        .predict(md, &self.state_ref(&st, md, k).pose[..n], &mut p);
                    let adm = self.impedance_at(z, k.min(h - 1));
                    for i in 0..n {
                        if self.s.well_damped.axes[i] {
                            out.push(-self.well_damped_value(&p, &adm, i));
                        }
                    }
                }
            }
        }
        if self.n_range > 0 {
            let b = &self.s.bounds;
            for k in 0..h {
                let adm = self.impedance_at(z, k);
                for i in 0..n {
                    out.push(adm.mass[i] - b.mass_max);
                    out.push(b.mass_min - adm.mass[i]);
                    out.push(adm.damping[i] - b.damping_max);
                    out.push(b.damping_min - adm.damping[i]);
                }
            }
        }
        out
    }

    /// The stiffness-free velocity gain `b` of eq. 5 for the given impedance (diagnostics).
    pub fn force_gain(&self, mass: f64, damping: f64) -> f64 {
        axis_coefficients(mass, damping, self.s.dt, self.s.integrator).b
    }

    /// The chance margin factor `kappa` in use.
    pub fn chance_kappa(&self) -> f64 {
        self.kappa
    }

    /// The quantile setting in use.
    pub fn chance_quantile(&self) -> ChanceQuantile {
        self.s.chance.quantile
    }
}

/// The arm angles for the hand at `hand` and `dP/dx`, the Jacobian of the point actually used: the identity
/// inside the reach, the radial projection onto the reachable shell outside (so the cost's gradient is exact
/// for the clamped point).
fn arm_point(arm: &comanip_models::HumanArm, hand: &[f64; 3]) -> ([f64; 4], [[f64; 3]; 3]) {
    let (q, clamped) = arm.inverse_kinematics_clamped(hand);
    let mut jp = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if clamped {
        let d = [
            hand[0] - arm.shoulder[0],
            hand[1] - arm.shoulder[1],
            hand[2] - arm.shoulder[2],
        ];
        let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if r > 1e-9 {
            let p = arm.forward_kinematics(&q);
            let rc = ((p[0] - arm.shoulder[0]).powi(2)
                + (p[1] - arm.shoulder[1]).powi(2)
                + (p[2] - arm.shoulder[2]).powi(2))
            .sqrt();
            let u = [d[0] / r, d[1] / r, d[2] / r];
            for a in 0..3 {
                for b in 0..3 {
                    jp[a][b] = rc / r * (if a == b { 1.0 } else { 0.0 } - u[a] * u[b]);
                }
            }
        } else {
            jp = [[0.0; 3]; 3];
        }
    }
    (q, jp)
}

/// `m . jp` for a 4x3 torque-position Jacobian.
/// The arm's joint angles at the tool point of `st` (projected onto the reachable shell), that point's
/// Jacobian in the tool position, and the torque Jacobians of the hand force `D v` (eq. 15), chained to the
/// tool position.
fn hand_torque(
    arm: &comanip_models::HumanArm,
    st: &StochasticState,
    adm: &Admittance,
) -> ([f64; 4], [[f64; 3]; 3], comanip_models::TorqueJacobians) {
    let hand = [st.pose[0], st.pose[1], st.pose[2]];
    let (q, jp) = arm_point(arm, &hand);
    let f = [
        adm.damping[0] * st.velocity[0],
        adm.damping[1] * st.velocity[1],
        adm.damping[2] * st.velocity[2],
    ];
    let mut tj = arm.torque_jacobians(&q, &f);
    tj.wrt_position = chain_position(&tj.wrt_position, &jp);
    (q, jp, tj)
}

fn chain_position(m: &[[f64; 3]; 4], jp: &[[f64; 3]; 3]) -> [[f64; 3]; 4] {
    let mut out = [[0.0; 3]; 4];
    for t in 0..4 {
        for b in 0..3 {
            out[t][b] = (0..3).map(|a| m[t][a] * jp[a][b]).sum();
        }
    }
    out
}

/// Smoothed eq. 19 stiffness `sqrt(s^2 + e^2) - e` of the mean slope `s = d mu_i/d x_i` (e = 100 N/m) and its
/// derivative with respect to `s`: the magnitude `|s|` of [`comanip_models::contact_stiffness`] without its
/// kink at zero slope, where a GP's slope changes sign in free space and would stall the line search.
fn smooth_stiffness(p: &ForcePrediction, i: usize) -> (f64, f64) {
    const EPS: f64 = 100.0;
    let s = p.mean_grad[i][i];
    let r = (s * s + EPS * EPS).sqrt();
    (r - EPS, s / r)
}

/// The projection of the symmetric 2x2 `[[a, b], [b, c]]` onto the PSD cone, as `(a', b', c')`.
fn psd2(a: f64, b: f64, c: f64) -> [f64; 3] {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return [0.0; 3];
    }
    let tr = 0.5 * (a + c);
    let disc = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = (tr + disc, tr - disc);
    if l2 >= 0.0 {
        return [a, b, c];
    }
    if l1 <= 0.0 {
        return [0.0; 3];
    }
    // Keep the positive eigenpair: v = (b, l1 - a) normalised (or the axis when b = 0).
    let (vx, vy) = if b.abs() > 1e-300 {
        (b, l1 - a)
    } else if a >= c {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let nn = vx * vx + vy * vy;
    [l1 * vx * vx / nn, l1 * vx * vy / nn, l1 * vy * vy / nn]
}

/// Eigenvalues and eigenvectors (columns of the second result) of the symmetric `n x n` block of `a`, by
/// cyclic Jacobi rotations (n <= 6; allocation-free).
fn sym_eigen(a: &[[f64; MAX_DIM]; MAX_DIM], n: usize) -> ([f64; MAX_DIM], [[f64; MAX_DIM]; MAX_DIM]) {
    let mut m = *a;
    let mut v = [[0.0; MAX_DIM]; MAX_DIM];
    for i in 0..n {
        v[i][i] = 1.0;
    }
    for _sweep in 0..30 {
        let mut off = 0.0;
        let mut diag = 0.0;
        for p in 0..n {
            diag += m[p][p] * m[p][p];
            for q in p + 1..n {
                off += m[p][q] * m[p][q];
            }
        }
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if m[p][q] == 0.0 {
                    continue;
                }
                let theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (mkp, mkq) = (m[k][p], m[k][q]);
                    m[k][p] = c * mkp - s * mkq;
                    m[k][q] = s * mkp + c * mkq;
                }
                for k in 0..n {
                    let (mpk, mqk) = (m[p][k], m[q][k]);
                    m[p][k] = c * mpk - s * mqk;
                    m[q][k] = s * mpk + c * mqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k][p], v[k][q]);
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut vals = [0.0; MAX_DIM];
    for i in 0..n {
        vals[i] = m[i][i];
    }
    (vals, v)
}

/// The change from `cur` nearest to `delta` that keeps `cur + change` in `[lo, hi]` within `+-rate`.
fn range_step(cur: f64, delta: f64, lo: f64, hi: f64, rate: f64) -> f64 {
    let target = if cur < lo {
        cur + rate
    } else if cur > hi {
        cur - rate
    } else {
        (cur + delta).clamp(lo, hi)
    };
    (target - cur).clamp(-rate, rate)
}

fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `a - b` as a flat state vector `[x, v, (pos, cross, vel) per axis]`.
fn flat_diff(a: &StochasticState, b: &StochasticState, n: usize) -> [f64; 5 * MAX_DIM] {
    let mut d = [0.0; 5 * MAX_DIM];
    for i in 0..n {
        d[i] = a.pose[i] - b.pose[i];
        d[n + i] = a.velocity[i] - b.velocity[i];
        d[2 * n + 3 * i] = a.covariance[i].pos - b.covariance[i].pos;
        d[2 * n + 3 * i + 1] = a.covariance[i].cross - b.covariance[i].cross;
        d[2 * n + 3 * i + 2] = a.covariance[i].vel - b.covariance[i].vel;
    }
    d
}

fn add_flat(s: &mut StochasticState, d: &[f64], n: usize) {
    for i in 0..n {
        s.pose[i] += d[i];
        s.velocity[i] += d[n + i];
        s.covariance[i].pos += d[2 * n + 3 * i];
        s.covariance[i].cross += d[2 * n + 3 * i + 1];
        s.covariance[i].vel += d[2 * n + 3 * i + 2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `V diag(vals) V^T` rebuilds the matrix and `V` is orthonormal, for a 3x3 and an indefinite 6x6.
    #[test]
    fn sym_eigen_decomposes() {
        let mut cases = Vec::new();
        let mut a = [[0.0; MAX_DIM]; MAX_DIM];
        a[0] = [4.0, 1.0, -2.0, 0.0, 0.0, 0.0];
        a[1] = [1.0, -3.0, 0.5, 0.0, 0.0, 0.0];
        a[2] = [-2.0, 0.5, 1e-3, 0.0, 0.0, 0.0];
        cases.push((a, 3));
        let mut b = [[0.0; MAX_DIM]; MAX_DIM];
        for i in 0..6 {
            for j in 0..6 {
                b[i][j] = ((i * 7 + j * 3) % 5) as f64 - 2.0 + ((j * 7 + i * 3) % 5) as f64 - 2.0;
            }
        }
        cases.push((b, 6));
        for (a, n) in cases {
            let (vals, v) = sym_eigen(&a, n);
            for i in 0..n {
                for j in 0..n {
                    let rebuilt: f64 = (0..n).map(|k| v[i][k] * vals[k] * v[j][k]).sum();
                    assert!(
                        (rebuilt - a[i][j]).abs() < 1e-10,
                        "({i}, {j}): {rebuilt} vs {}",
                        a[i][j]
                    );
                    let dot: f64 = (0..n).map(|k| v[k][i] * v[k][j]).sum();
                    assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
                }
            }
            assert!(vals[..n].iter().any(|v| *v < 0.0), "the cases are indefinite");
        }
    }
}
