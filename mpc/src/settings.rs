//! Planner settings: every weight, bound and constraint of the formulation, with defaults, units and one
//! validation function ([`PlannerSettings::validate`]).
use comanip_models::{ChanceQuantile, DisturbanceModel, HumanArm, Integrator, MAX_DIM};
use serde::{Deserialize, Serialize};

/// A setting out of its allowed range (names the field, e.g. `costs.velocity[2]`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// A value is out of range.
    #[error("setting `{field}` = {value} is out of range: {range}")]
    OutOfRange {
        /// Dotted path of the field.
        field: String,
        /// The value.
        value: f64,
        /// The allowed range.
        range: &'static str,
    },
    /// A per-axis list has the wrong length.
    #[error("setting `{field}` has {got} entries, expected {expected} (one per axis)")]
    Length {
        /// Dotted path of the field.
        field: String,
        /// Expected length (`dim`).
        expected: usize,
        /// Actual length.
        got: usize,
    },
}

/// How the impedance changes over the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImpedanceSchedule {
    /// One change of mass and damping per solve, held over the horizon (the paper's `Delta_t^M, Delta_t^D`).
    #[default]
    Held,
    /// A change per step, each within the per-step rate limit.
    PerStep,
}

/// Which GP mean force cost of eq. 14 is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForceCost {
    /// `mu_f^T Q_f mu_f`: move where the modelled external force vanishes.
    #[default]
    Mean,
    /// `(mu_f + f_r)^T Q_f (mu_f + f_r)`: the force reference reproduces the demonstrated force (section 4.2.1).
    MatchForceSetpoint,
}

/// Real-time iteration or full convergence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveMode {
    /// One SQP step (one QP) per call from the shifted previous solution, full step.
    RealTimeIteration,
    /// SQP iterations with a merit line search until the KKT residual is below `tolerance`.
    #[default]
    Converge,
}

/// The QP solver used inside the SQP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpBackend {
    /// Our condensed dense primal-dual interior point (allocation-free, structure-exploiting).
    #[default]
    Dense,
    /// Clarabel 0.11 on the same condensed QP (allocates per solve; a checked reference path).
    Clarabel,
}

/// The Hessian of each SQP iteration's QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HessianKind {
    /// Gauss-Newton `sum 2 w J^T J` over the least-squares costs, plus the exact curvature where Gauss-Newton
    /// sees none (covariance trace and disturbance over `(M, D)`, the well-damped row with its multiplier).
    /// Positive semidefinite by construction, first derivatives only, allocation-free: what runs online.
    #[default]
    GaussNewton,
    /// The exact Hessian of the Lagrangian (costs plus every row weighted by the last QP's multiplier), by
    /// central differences of the exact condensed gradient over the single-shooting trajectory, projected onto
    /// the positive semidefinite cone by its eigenvalues. Costs `2 nz` linearisations per iteration and
    /// allocates: an offline reference to measure Gauss-Newton against, not a real-time path.
    Exact,
}

/// Bounds and rate limits on the decision variables (defaults after the authors' published configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Bounds {
    /// Bound on `|f_r|` per axis (N). Default 20.
    pub force_reference: Vec<f64>,
    /// Smallest mass (kg). Default 7 (the low-impedance tests use 5).
    pub mass_min: f64,
    /// Largest mass (kg). Default 20.
    pub mass_max: f64,
    /// Smallest damping (Ns/m). Default 500.
    pub damping_min: f64,
    /// Largest damping (Ns/m). Default 2000.
    pub damping_max: f64,
    /// Largest mass change per MPC step (kg). Default 0.4.
    pub mass_rate: f64,
    /// Largest damping change per MPC step (Ns/m). Default 250.
    pub damping_rate: f64,
}

impl Default for Bounds {
    fn default() -> Self {
        Self {
            force_reference: vec![20.0; 3],
            mass_min: 7.0,
            mass_max: 20.0,
            damping_min: 500.0,
            damping_max: 2000.0,
            mass_rate: 0.4,
            damping_rate: 250.0,
        }
    }
}

/// The human joint torque cost (eq. 15 with `f_H = D x_dot`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JointTorqueCost {
    /// On or off. Default off.
    pub enabled: bool,
    /// Diagonal `Q_tau` per joint (1/(N m)^2). Default 1e-3 each.
    pub weights: [f64; 4],
    /// The arm (shoulder in the robot base frame, segment lengths). Default shoulder [1.5, 0.15, 0.5] m, 0.45 m.
    pub arm: HumanArm,
    /// Use the expected cost `E[tau^T Q tau]` over the predicted velocity distribution: adds
    /// `sum_i Var(v_i) D_i^2 sum_k Q_k J_ik^2` (the damping force the person must supply for the motion the
    /// model cannot predict). Default true.
    pub velocity_variance: bool,
}

impl Default for JointTorqueCost {
    fn default() -> Self {
        Self {
            enabled: false,
            weights: [1e-3; 4],
            arm: HumanArm::default(),
            velocity_variance: true,
        }
    }
}

/// The disturbance rejection cost (eqs. 16-17, `K = 0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisturbanceCost {
    /// On or off. Default off.
    pub enabled: bool,
    /// `F^d(s) = alpha s/(s + w)`. Default alpha 1, w 7 rad/s.
    pub model: DisturbanceModel,
    /// Weight per axis (1/(m^2 s)). Default 1e6.
    pub weight: Vec<f64>,
}

impl Default for DisturbanceCost {
    fn default() -> Self {
        Self {
            enabled: false,
            model: DisturbanceModel {
                alpha: 1.0,
                cutoff: 7.0,
            },
            weight: vec![1e6; 3],
        }
    }
}

/// The weights of the stage cost (eq. 14) and the input cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostWeights {
    /// `Q_mu` on the velocity per axis (1/(m/s)^2). Default 10.
    pub velocity: Vec<f64>,
    /// `Q_Sigma` on the position variance per axis (1/m^2). Default 1e5.
    pub covariance_position: Vec<f64>,
    /// `Q_Sigma` on the velocity variance per axis (1/(m/s)^2). Default 1e3.
    pub covariance_velocity: Vec<f64>,
    /// `Q_f` on the GP mean force per axis (1/N^2). Default 0.01.
    pub force_mean: Vec<f64>,
    /// Which mean-force cost. Default `mean`.
    pub force_cost: ForceCost,
    /// `Q_Sigma_f` on the GP force variance per axis (1/N^2). Default 0 (the "model variance" feature).
    pub force_variance: Vec<f64>,
    /// The human joint torque cost.
    pub joint_torque: JointTorqueCost,
    /// Input weight on the force reference per axis (1/N^2). Default 1e-3.
    pub force_reference: Vec<f64>,
    /// Target of the force-reference target cost per axis (N):
    /// `sum_k sum_i force_reference_target_weight[i] (f_r,i[k] - force_reference_target_n[i])^2`, the cost the
    /// paper adds on the rail, `||15 - f_2^r||` (Haninger, Hegeler, Peternel 2023, section 6.2). Sign as eq. 4
    /// (`M a + D v = f - f_r`): a positive `f_r,i` presses the tool towards negative `x_i`, so a target
    /// `[0, 0, 15]` pushes the tool down (-z) into a surface below it with 15 N. Default [0, 0, 0].
    pub force_reference_target_n: Vec<f64>,
    /// Weight of the force-reference target cost per axis (1/N^2), `>= 0`. Default [0, 0, 0] (off).
    pub force_reference_target_weight: Vec<f64>,
    /// Input weight on each mass change (1/kg^2). Default 0.1.
    pub mass_change: f64,
    /// Input weight on each damping change (1/(Ns/m)^2). Default 1e-6.
    pub damping_change: f64,
    /// The disturbance cost.
    pub disturbance: DisturbanceCost,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            velocity: vec![10.0; 3],
            covariance_position: vec![1e5; 3],
            covariance_velocity: vec![1e3; 3],
            force_mean: vec![0.01; 3],
            force_cost: ForceCost::Mean,
            force_variance: vec![0.0; 3],
            joint_torque: JointTorqueCost::default(),
            force_reference: vec![1e-3; 3],
            force_reference_target_n: vec![0.0; 3],
            force_reference_target_weight: vec![0.0; 3],
            mass_change: 0.1,
            damping_change: 1e-6,
            disturbance: DisturbanceCost::default(),
        }
    }
}

/// The force chance constraint (eq. 18) at the last horizon step, softened with an exact L1 penalty.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChanceConstraint {
    /// On or off. Default off.
    pub enabled: bool,
    /// Axes it applies to. Default z only.
    pub axes: Vec<bool>,
    /// Upper bound `fbar` on the force per axis (N). Default 11.8.
    pub bound: Vec<f64>,
    /// The quantile (margin factor). Default Gaussian with epsilon 0.2.
    pub quantile: ChanceQuantile,
    /// L1 penalty per N of violation. Default 100.
    pub penalty: f64,
}

impl Default for ChanceConstraint {
    fn default() -> Self {
        Self {
            enabled: false,
            axes: vec![false, false, true],
            bound: vec![11.8; 3],
            quantile: ChanceQuantile::Gaussian { epsilon: 0.2 },
            penalty: 100.0,
        }
    }
}

/// The well-damped constraint (eq. 20) on every horizon step, softened with an exact L1 penalty.
///
/// Implemented as `D - 4 zeta^2 M K_e / D >= 0` (eq. 20 squared and divided by `D > 0`: smooth where the
/// stiffness estimate crosses zero, same units as `D`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WellDamped {
    /// On or off. Default off.
    pub enabled: bool,
    /// Axes it applies to. Default z only.
    pub axes: Vec<bool>,
    /// Damping ratio margin `zeta` (1 = critical). Default 1.2.
    pub zeta: f64,
    /// L1 penalty per Ns/m of violation. Default 1.
    pub penalty: f64,
}

impl Default for WellDamped {
    fn default() -> Self {
        Self {
            enabled: false,
            axes: vec![false, false, true],
            zeta: 1.2,
            penalty: 1.0,
        }
    }
}

/// SQP and QP solver settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// RTI or full convergence. Default converge.
    pub mode: SolveMode,
    /// Largest number of SQP iterations in converge mode. Default 20.
    pub max_iterations: usize,
    /// KKT tolerance (scaled units). Default 1e-6.
    pub tolerance: f64,
    /// QP backend. Default dense.
    pub qp_backend: QpBackend,
    /// Largest number of interior-point iterations per QP. Default 60.
    pub qp_max_iterations: usize,
    /// Levenberg regularisation added to the Gauss-Newton Hessian (scaled units). Default 1e-8.
    pub regularisation: f64,
    /// The QP's Hessian: Gauss-Newton (default) or the exact one, for comparison (mpc/README.md, "Solver").
    pub hessian: HessianKind,
    /// In RTI mode, backtrack the one step on the merit of the simulated trajectory (true) or take the full
    /// step with the linearised states (false, classic RTI). Default true.
    pub rti_line_search: bool,
    /// Width (m) below which the planner does not plan on a GP hinge mean's kink: a hinge smoothed over less
    /// than this (`hinge_smoothing`, 0 = exact) is planned on smoothed over `kink_width` (0 = off). At the
    /// exact kink the predicted trajectory of a tool resting on a stiff surface sits on the kink, where the
    /// SQP's Gauss-Newton model sees one side only and the line search stalls (mpc/README.md, "Hard
    /// problems"). Default 1e-5 (10 um: the force error at the kink is `c2 w ln 2`, 0.9 N at 126 N/mm).
    pub kink_width: f64,
    /// Adds to the Gauss-Newton Hessian, stage by stage, the positive part of the second-order terms it
    /// leaves out in the pose: the GP mean's Hessian through the force-mean cost and through the dynamics
    /// (weighted by the costates of the mean), and the GP variance's Hessian (by differences of its
    /// gradient) through the variance cost, the covariance recursion and the chance row. Where the
    /// Gauss-Newton model underestimates the curvature the SQP converged only linearly (mpc/README.md,
    /// "Stage curvature"). Converge mode only (RTI keeps Gauss-Newton). Default true.
    pub stage_curvature: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            mode: SolveMode::Converge,
            max_iterations: 20,
            tolerance: 1e-6,
            qp_backend: QpBackend::Dense,
            qp_max_iterations: 60,
            regularisation: 1e-8,
            hessian: HessianKind::GaussNewton,
            rti_line_search: true,
            kink_width: 1e-5,
            stage_curvature: true,
        }
    }
}

/// All planner settings. Units: SI (m, s, N, kg, Ns/m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerSettings {
    /// Number of axes (3: translation). Default 3.
    pub dim: usize,
    /// Horizon `H` in steps. Default 5.
    pub horizon: usize,
    /// Step `dt` (s). Default 0.045.
    pub dt: f64,
    /// Integrator of eq. 5. Default implicit.
    pub integrator: Integrator,
    /// Held or per-step impedance changes. Default held.
    pub impedance_schedule: ImpedanceSchedule,
    /// Bounds and rate limits.
    pub bounds: Bounds,
    /// Cost weights.
    pub costs: CostWeights,
    /// Chance constraint (eq. 18).
    pub chance: ChanceConstraint,
    /// Well-damped constraint (eq. 20).
    pub well_damped: WellDamped,
    /// Solver.
    pub solver: SolverSettings,
    /// Width (m) over which the planner smooths the kink of every GP hinge mean (eq. 3) with a softplus
    /// ([`comanip_models::ModelSet::with_hinge_smoothing`]); 0 (the default) plans on the exact hinge; 5e-4 m is the width measured in the README.
    /// A trajectory that touches a stiff surface straddles the kink, where the exact hinge's slope jumps by
    /// the contact stiffness and the SQP's steps cycle without converging (see the README).
    pub hinge_smoothing: f64,
    /// The force variance `Sigma_f` the planner propagates (eq. 8) and costs (eq. 14), and the chance
    /// constraint (eq. 18) bounds: the latent variance of eq. 2, `sf2 - k K^-1 k` (false, the default), or the
    /// predictive variance of a measurement, `sn2 + sf2 - k K^-1 k` (true), as the authors' planner uses it
    /// ([`comanip_models::ModelSet::with_predictive_variance`]; GP models only).
    pub predictive_variance: bool,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            dim: 3,
            horizon: 5,
            dt: 0.045,
            integrator: Integrator::Implicit,
            impedance_schedule: ImpedanceSchedule::Held,
            bounds: Bounds::default(),
            costs: CostWeights::default(),
            chance: ChanceConstraint::default(),
            well_damped: WellDamped::default(),
            solver: SolverSettings::default(),
            hinge_smoothing: 0.0,
            predictive_variance: false,
        }
    }
}

struct Check {
    dim: usize,
}

impl Check {
    fn range(&self, field: &str, v: f64, ok: bool, range: &'static str) -> Result<(), SettingsError> {
        if ok && v.is_finite() {
            Ok(())
        } else {
            Err(SettingsError::OutOfRange {
                field: field.to_string(),
                value: v,
                range,
            })
        }
    }
    fn nonneg(&self, field: &str, v: f64) -> Result<(), SettingsError> {
        self.range(field, v, v >= 0.0, ">= 0, finite")
    }
    fn len<T>(&self, field: &str, v: &[T]) -> Result<(), SettingsError> {
        if v.len() == self.dim {
            Ok(())
        } else {
            Err(SettingsError::Length {
                field: field.to_string(),
                expected: self.dim,
                got: v.len(),
            })
        }
    }
    fn axes(
        &self,
        field: &str,
        v: &[f64],
        ok: impl Fn(f64) -> bool,
        range: &'static str,
    ) -> Result<(), SettingsError> {
        self.len(field, v)?;
        for (i, &x) in v.iter().enumerate() {
            self.range(&format!("{field}[{i}]"), x, ok(x), range)?;
        }
        Ok(())
    }
}

impl PlannerSettings {
    /// Checks every field; the error names the first bad one and its allowed range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let dim = self.dim;
        if !(dim == 3 || dim == 6) || dim > MAX_DIM {
            return Err(SettingsError::OutOfRange {
                field: "dim".into(),
                value: dim as f64,
                range: "3 or 6",
            });
        }
        let c = Check { dim };
        c.range(
            "horizon",
            self.horizon as f64,
            (1..=100).contains(&self.horizon),
            "1..=100",
        )?;
        c.range("dt", self.dt, self.dt > 0.0 && self.dt <= 1.0, "(0, 1] s")?;
        c.range(
            "hinge_smoothing",
            self.hinge_smoothing,
            (0.0..=0.01).contains(&self.hinge_smoothing),
            "[0, 0.01] m",
        )?;
        let b = &self.bounds;
        c.axes("bounds.force_reference", &b.force_reference, |x| x > 0.0, "> 0 N")?;
        c.range("bounds.mass_min", b.mass_min, b.mass_min > 0.0, "> 0 kg")?;
        c.range(
            "bounds.mass_max",
            b.mass_max,
            b.mass_max > b.mass_min,
            "> mass_min",
        )?;
        c.range(
            "bounds.damping_min",
            b.damping_min,
            b.damping_min > 0.0,
            "> 0 Ns/m",
        )?;
        c.range(
            "bounds.damping_max",
            b.damping_max,
            b.damping_max > b.damping_min,
            "> damping_min",
        )?;
        c.range(
            "bounds.mass_rate",
            b.mass_rate,
            b.mass_rate >= 0.0,
            ">= 0 kg per step",
        )?;
        c.range(
            "bounds.damping_rate",
            b.damping_rate,
            b.damping_rate >= 0.0,
            ">= 0 Ns/m per step",
        )?;
        let w = &self.costs;
        let nn = |x: f64| x >= 0.0;
        c.axes("costs.velocity", &w.velocity, nn, ">= 0")?;
        c.axes("costs.covariance_position", &w.covariance_position, nn, ">= 0")?;
        c.axes("costs.covariance_velocity", &w.covariance_velocity, nn, ">= 0")?;
        c.axes("costs.force_mean", &w.force_mean, nn, ">= 0")?;
        c.axes("costs.force_variance", &w.force_variance, nn, ">= 0")?;
        c.axes("costs.force_reference", &w.force_reference, nn, ">= 0")?;
        c.axes(
            "costs.force_reference_target_n",
            &w.force_reference_target_n,
            |_| true,
            "finite N",
        )?;
        c.axes(
            "costs.force_reference_target_weight",
            &w.force_reference_target_weight,
            nn,
            ">= 0 1/N^2, finite",
        )?;
        c.nonneg("costs.mass_change", w.mass_change)?;
        c.nonneg("costs.damping_change", w.damping_change)?;
        for (i, &q) in w.joint_torque.weights.iter().enumerate() {
            c.nonneg(&format!("costs.joint_torque.weights[{i}]"), q)?;
        }
        let arm = &w.joint_torque.arm;
        c.range(
            "costs.joint_torque.arm.upper_arm",
            arm.upper_arm,
            arm.upper_arm > 0.0,
            "> 0 m",
        )?;
        c.range(
            "costs.joint_torque.arm.forearm",
            arm.forearm,
            arm.forearm > 0.0,
            "> 0 m",
        )?;
        for (i, &s) in arm.shoulder.iter().enumerate() {
            c.range(
                &format!("costs.joint_torque.arm.shoulder[{i}]"),
                s,
                true,
                "finite",
            )?;
        }
        let d = &w.disturbance;
        c.axes("costs.disturbance.weight", &d.weight, nn, ">= 0")?;
        c.range(
            "costs.disturbance.model.cutoff",
            d.model.cutoff,
            d.model.cutoff > 0.0,
            "> 0 rad/s",
        )?;
        c.range("costs.disturbance.model.alpha", d.model.alpha, true, "finite")?;
        let ch = &self.chance;
        c.len("chance.axes", &ch.axes)?;
        c.axes("chance.bound", &ch.bound, |_| true, "finite N")?;
        c.range("chance.penalty", ch.penalty, ch.penalty > 0.0, "> 0")?;
        match ch.quantile {
            ChanceQuantile::Gaussian { epsilon } => c.range(
                "chance.quantile.epsilon",
                epsilon,
                epsilon > 0.0 && epsilon < 1.0,
                "(0, 1)",
            )?,
            ChanceQuantile::AuthorsErfinv { p } => {
                c.range("chance.quantile.p", p, p > -1.0 && p < 1.0, "(-1, 1)")?
            }
        }
        let wd = &self.well_damped;
        c.len("well_damped.axes", &wd.axes)?;
        c.range("well_damped.zeta", wd.zeta, wd.zeta > 0.0, "> 0")?;
        c.range("well_damped.penalty", wd.penalty, wd.penalty > 0.0, "> 0")?;
        let s = &self.solver;
        c.range(
            "solver.max_iterations",
            s.max_iterations as f64,
            (1..=1000).contains(&s.max_iterations),
            "1..=1000",
        )?;
        c.range(
            "solver.tolerance",
            s.tolerance,
            s.tolerance > 0.0 && s.tolerance < 1.0,
            "(0, 1)",
        )?;
        c.range(
            "solver.qp_max_iterations",
            s.qp_max_iterations as f64,
            (5..=1000).contains(&s.qp_max_iterations),
            "5..=1000",
        )?;
        c.range(
            "solver.kink_width",
            s.kink_width,
            (0.0..=0.01).contains(&s.kink_width),
            "[0, 0.01] m",
        )?;
        c.range(
            "solver.regularisation",
            s.regularisation,
            s.regularisation >= 0.0,
            ">= 0",
        )?;
        Ok(())
    }
}
