//! The GP-MPC planner (paper section 4): force reference and admittance planned by SQP.
//!
//! [`Planner`] solves the multiple-shooting problem of eq. 13 with the stage cost of eq. 14, the human joint
//! torque cost (eq. 15), the disturbance cost (eqs. 16-17), the force chance constraint (eq. 18) and the
//! well-damped constraint (eq. 20), over the stochastic admittance dynamics of eqs. 7-9 from
//! [`comanip_models`], for N modes weighted by the belief. [`PlannerSettings`] holds every weight, bound and
//! constraint (validated in one place); a call returns a [`Plan`] with a [`SolveStatus`]. [`ProblemFile`] is the
//! JSON problem (models, settings, initial impedance, a replay of states); [`run_planner_benchmark`] replays
//! the paper's Table 2 rows. The formulation, settings and status codes (the README, included below):
//!
#![doc = include_str!("../README.md")]
#![deny(missing_docs)]

mod bench;
mod hard;
mod model;
mod planner;
mod problem;
mod qp;
mod settings;

pub use bench::{
    BenchRow, PlannerBenchReport, PlannerBenchSettings, Table2Row, run_planner_benchmark, table2_rows,
};
pub use hard::{
    HARD_DWELL_DEPTH, HARD_RECORDS, HARD_STIFFNESSES, hard_gp_models, hard_problem_name, hard_problems,
    hard_replay, hard_settings,
};
pub use model::{AnalyticContact, AnalyticModel, PlannerModel, SharedForceModel};
pub use planner::{IterationRecord, Linearisation, Plan, Planner, PlannerError, PlannerInput, SolveStatus};
pub use problem::{
    ModelSpec, PROBLEM_FILE_VERSION, ProblemError, ProblemFile, ReplayRecord, ReplaySummary,
    builtin_analytic_mode, builtin_gp_models, builtin_problem, builtin_replay, read_problem, run_replay,
    write_problem,
};
pub use qp::{DenseIpm, DenseQp, QpSolution, QpStatus, solve_clarabel};
pub use settings::{
    Bounds, ChanceConstraint, CostWeights, DisturbanceCost, ForceCost, HessianKind, ImpedanceSchedule,
    JointTorqueCost, PlannerSettings, QpBackend, SettingsError, SolveMode, SolverSettings, WellDamped,
};
