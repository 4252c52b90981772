//! The planner benchmark: the paper's Table 2 rows replayed along a trajectory into contact.
use std::fmt;

use serde::Serialize;

use crate::model::PlannerModel;
use crate::problem::{ProblemError, ProblemFile, builtin_problem, builtin_replay, run_replay};
use crate::settings::{HessianKind, PlannerSettings, SolveMode};

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct PlannerBenchSettings {
    /// The problem (models, base settings, replay); `None` = the built-in problem with fitted GPs.
    pub problem: Option<ProblemFile>,
    /// `(horizon, dt)` configurations. Default (5, 0.045 s) and (20, 0.02 s).
    pub configurations: Vec<(usize, f64)>,
    /// Solves per row (consecutive replay records, warm-started). Default 200.
    pub solves: usize,
    /// Solve modes to run every row in. Default converge and real-time iteration.
    pub modes: Vec<SolveMode>,
    /// Only the rows whose name contains this text (`None` = all rows).
    pub row_filter: Option<String>,
    /// The QP Hessians to run every row with. Default Gauss-Newton only.
    pub hessians: Vec<HessianKind>,
    /// Regenerate the built-in replay at each configuration's step even with a `problem` given (for a
    /// built-in problem with changed settings). Default false.
    pub regenerate_replay: bool,
}

impl Default for PlannerBenchSettings {
    fn default() -> Self {
        Self {
            problem: None,
            configurations: vec![(5, 0.045), (20, 0.02)],
            solves: 200,
            modes: vec![SolveMode::Converge, SolveMode::RealTimeIteration],
            row_filter: None,
            hessians: vec![HessianKind::GaussNewton],
            regenerate_replay: false,
        }
    }
}

/// One row of the report.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Feature (Table 2 row) name.
    pub feature: String,
    /// Solve mode (`converge` or `real_time_iteration`).
    pub mode: SolveMode,
    /// The QP Hessian (`gauss_newton` or `exact`).
    pub hessian: HessianKind,
    /// Horizon steps.
    pub horizon: usize,
    /// Step (s).
    pub dt_s: f64,
    /// Modes.
    pub modes: usize,
    /// Median solve time (ms).
    pub median_solve_ms: f64,
    /// 95th percentile solve time (ms).
    pub p95_solve_ms: f64,
    /// Rate at the median solve time (Hz).
    pub rate_hz: f64,
    /// Mean on-CPU time per solve (ms) of this thread (Linux schedstat; `None` elsewhere). On a loaded machine
    /// the wall-clock figures include time the thread waited for a core; this one does not.
    pub mean_cpu_ms: Option<f64>,
    /// Median SQP iterations per solve.
    pub sqp_iterations_median: f64,
    /// Mean SQP iterations per solve.
    pub sqp_iterations_mean: f64,
    /// Median QP (interior-point) iterations per solve.
    pub qp_iterations_median: f64,
    /// Objective of the last solve.
    pub final_objective: f64,
    /// Share of solves converged (KKT below tolerance, constraints met).
    pub converged_share: f64,
    /// Share of solves with a softened constraint.
    pub softened_share: f64,
    /// Share at the iteration limit.
    pub iteration_limit_share: f64,
    /// Number of failed solves.
    pub failed: usize,
    /// The paper's rate for this row (Hz, Python + CasADi + IPOPT), for comparison.
    pub paper_rate_hz: Option<f64>,
}

/// The benchmark report.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerBenchReport {
    /// Problem description.
    pub problem: String,
    /// Model kind (gp / analytic).
    pub model: String,
    /// Solves per row.
    pub solves: usize,
    /// QP backend.
    pub qp_backend: String,
    /// Rows.
    pub rows: Vec<BenchRow>,
}

/// One Table 2 row: name, the paper's rate (Hz), and the change to the baseline settings returning the number
/// of modes to use.
pub type Table2Row = (&'static str, Option<f64>, fn(&mut PlannerSettings) -> usize);

/// The Table 2 rows: name, the paper's rate, and the change to the baseline settings (and the mode count).
pub fn table2_rows() -> Vec<Table2Row> {
    fn baseline(_: &mut PlannerSettings) -> usize {
        1
    }
    fn modes(_: &mut PlannerSettings) -> usize {
        2
    }
    fn torque(s: &mut PlannerSettings) -> usize {
        s.costs.joint_torque.enabled = true;
        1
    }
    fn variance(s: &mut PlannerSettings) -> usize {
        s.costs.force_variance = vec![0.05; s.dim];
        1
    }
    fn disturbance(s: &mut PlannerSettings) -> usize {
        s.costs.disturbance.enabled = true;
        1
    }
    fn well_damped(s: &mut PlannerSettings) -> usize {
        s.well_damped.enabled = true;
        1
    }
    fn chance(s: &mut PlannerSettings) -> usize {
        s.chance.enabled = true;
        1
    }
    fn all(s: &mut PlannerSettings) -> usize {
        torque(s);
        variance(s);
        disturbance(s);
        well_damped(s);
        chance(s);
        2
    }
    vec![
        ("baseline", Some(26.2), baseline),
        ("+ discrete modes (N=2)", Some(10.6), modes),
        ("+ human joint torque", Some(16.6), torque),
        ("+ model variance", Some(24.2), variance),
        ("+ disturbance rejection", Some(14.6), disturbance),
        ("+ well-damped", Some(22.2), well_damped),
        ("+ chance constraint", Some(13.0), chance),
        ("all (N=2)", None, all),
    ]
}

fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let idx = ((s.len() - 1) as f64 * q).round() as usize;
    s[idx.min(s.len() - 1)]
}

/// On-CPU time of the calling thread (ns), from `/proc/thread-self/schedstat` (Linux).
fn thread_cpu_ns() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// Runs the benchmark (release build, one thread).
pub fn run_planner_benchmark(settings: &PlannerBenchSettings) -> Result<PlannerBenchReport, ProblemError> {
    let problem = match &settings.problem {
        Some(p) => p.clone(),
        None => builtin_problem(5, 0.045, true)?,
    };
    let full_model = problem.planner_model(None)?;
    let model_kind = match full_model {
        PlannerModel::Gp(_) => "gp",
        PlannerModel::Analytic(_) => "analytic",
        PlannerModel::Dyn(_) => "custom",
    };
    let mut rows = Vec::new();
    for &(horizon, dt) in &settings.configurations {
        let mut prob = problem.clone();
        // The replay's velocities follow the record period; regenerate the built-in path at this dt.
        if settings.problem.is_none() || settings.regenerate_replay {
            prob.replay = builtin_replay(settings.solves, dt, full_model.modes());
        }
        prob.replay.truncate(settings.solves);
        for (&mode, &hessian) in settings
            .modes
            .iter()
            .flat_map(|m| settings.hessians.iter().map(move |h| (m, h)))
        {
            for (name, paper, apply) in table2_rows() {
                if settings
                    .row_filter
                    .as_ref()
                    .is_some_and(|f| !name.contains(f.as_str()))
                {
                    continue;
                }
                let mut s = prob.settings.clone();
                s.horizon = horizon;
                s.dt = dt;
                s.solver.mode = mode;
                s.solver.hessian = hessian;
                let modes = apply(&mut s).min(full_model.modes());
                let model = full_model.truncated(modes);
                let cpu0 = thread_cpu_ns();
                let summary = run_replay(&prob, model, s)?;
                let cpu = match (cpu0, thread_cpu_ns()) {
                    (Some(a), Some(b)) => {
                        Some((b - a) as f64 * 1e-6 / summary.solve_time_s.len().max(1) as f64)
                    }
                    _ => None,
                };
                let times: Vec<f64> = summary.solve_time_s.iter().map(|t| t * 1e3).collect();
                let sqp: Vec<f64> = summary.sqp_iterations.iter().map(|v| *v as f64).collect();
                let qp: Vec<f64> = summary.qp_iterations.iter().map(|v| *v as f64).collect();
                let count = |st: crate::SolveStatus| summary.status.iter().filter(|s| **s == st).count();
                let total = summary.status.len().max(1) as f64;
                let median = quantile(&times, 0.5);
                rows.push(BenchRow {
                    feature: name.to_string(),
                    mode,
                    hessian,
                    horizon,
                    dt_s: dt,
                    modes,
                    median_solve_ms: median,
                    p95_solve_ms: quantile(&times, 0.95),
                    rate_hz: 1e3 / median,
                    mean_cpu_ms: cpu,
                    sqp_iterations_median: quantile(&sqp, 0.5),
                    sqp_iterations_mean: sqp.iter().sum::<f64>() / sqp.len().max(1) as f64,
                    qp_iterations_median: quantile(&qp, 0.5),
                    final_objective: summary.objective.last().copied().unwrap_or(f64::NAN),
                    converged_share: count(crate::SolveStatus::Converged) as f64 / total,
                    softened_share: count(crate::SolveStatus::Softened) as f64 / total,
                    iteration_limit_share: count(crate::SolveStatus::IterationLimit) as f64 / total,
                    failed: count(crate::SolveStatus::Failed),
                    paper_rate_hz: paper,
                });
            }
        }
    }
    Ok(PlannerBenchReport {
        problem: problem.description.clone(),
        model: model_kind.to_string(),
        solves: settings.solves,
        qp_backend: format!("{:?}", problem.settings.solver.qp_backend).to_lowercase(),
        rows,
    })
}

impl fmt::Display for PlannerBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "planner benchmark: {}", self.problem)?;
        writeln!(
            f,
            "model {}, QP {}, {} warm-started solves per row (medians; paper: Python/CasADi/IPOPT)",
            self.model, self.qp_backend, self.solves
        )?;
        writeln!(
            f,
            "{:<26} {:>4} {:>5} {:>3} {:>6} {:>2} {:>9} {:>9} {:>9} {:>8} {:>5} {:>5} {:>5} {:>12} {:>6} {:>6} {:>6} {:>4} {:>6}",
            "feature",
            "mode",
            "hess",
            "H",
            "dt",
            "N",
            "med ms",
            "p95 ms",
            "rate Hz",
            "cpu ms",
            "sqp",
            "mean",
            "qp",
            "objective",
            "conv",
            "soft",
            "limit",
            "fail",
            "paper"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<26} {:>4} {:>5} {:>3} {:>6.3} {:>2} {:>9.3} {:>9.3} {:>9.0} {:>8} {:>5.0} {:>5.2} {:>5.0} {:>12.5e} {:>5.1}% {:>5.1}% {:>5.1}% {:>4} {:>6}",
                r.feature,
                match r.mode {
                    SolveMode::Converge => "conv",
                    SolveMode::RealTimeIteration => "rti",
                },
                match r.hessian {
                    HessianKind::GaussNewton => "gn",
                    HessianKind::Exact => "exact",
                },
                r.horizon,
                r.dt_s,
                r.modes,
                r.median_solve_ms,
                r.p95_solve_ms,
                r.rate_hz,
                r.mean_cpu_ms.map_or("-".to_string(), |c| format!("{c:.3}")),
                r.sqp_iterations_median,
                r.sqp_iterations_mean,
                r.qp_iterations_median,
                r.final_objective,
                100.0 * r.converged_share,
                100.0 * r.softened_share,
                100.0 * r.iteration_limit_share,
                r.failed,
                r.paper_rate_hz.map_or("-".to_string(), |p| format!("{p:.1}"))
            )?;
        }
        Ok(())
    }
}
