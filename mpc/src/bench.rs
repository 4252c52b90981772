//! The planner benchmark: the paper's Table 2 rows replayed along a trajectory into contact, on the built-in
//! problem, a problem file or the hard set, with the objective of each plan against an exact-Hessian
//! reference solve of the same state.
use std::fmt;

use serde::Serialize;

use crate::model::PlannerModel;
use crate::planner::{Planner, PlannerInput, SolveStatus};
use crate::problem::{ProblemError, ProblemFile, builtin_problem, builtin_replay};
use crate::settings::{HessianKind, PlannerSettings, SolveMode};

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct PlannerBenchSettings {
    /// The problem (models, base settings, replay); `None` = the built-in problem with fitted GPs (unless
    /// `problems` is given).
    pub problem: Option<ProblemFile>,
    /// Several problems, each run at its own horizon and step (e.g. [`crate::hard_problems`]); when not empty
    /// it replaces `problem`.
    pub problems: Vec<ProblemFile>,
    /// `(horizon, dt)` configurations of the built-in problem. Default (5, 0.045 s) and (20, 0.02 s). A
    /// problem file runs at its own `settings.horizon` and `settings.dt`.
    pub configurations: Vec<(usize, f64)>,
    /// Overrides the horizon of every configuration and problem.
    pub horizon: Option<usize>,
    /// Overrides the step of every configuration and problem (s).
    pub dt: Option<f64>,
    /// Every `reference_every`-th solve of a row (the first included) is also solved by the reference: the
    /// exact Hessian, up to 100 SQP iterations, started from the plan and from a cold start; the best of them
    /// and the plan is the reference objective. 0 = no reference. Default 0.
    pub reference_every: usize,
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
    /// Overrides `solver.kink_width` of every row's planner (m; the reference always plans on the problem's
    /// own hinge, without it). Default `None` (the problem's).
    pub kink_width: Option<f64>,
    /// Overrides `solver.max_iterations` of every row's planner. Default `None` (the problem's).
    pub max_iterations: Option<usize>,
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
            problems: Vec::new(),
            horizon: None,
            dt: None,
            reference_every: 0,
            kink_width: None,
            max_iterations: None,
        }
    }
}

/// One row of the report.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// The problem (its description up to the first `:`).
    pub problem: String,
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
    /// Solves compared with the reference.
    pub reference_solves: usize,
    /// Share of the compared solves whose objective is within 1 % of the reference's (`None`: no reference).
    pub objective_within_1pct_share: Option<f64>,
    /// Median of the relative objective excess over the reference, `(J - J_ref) / J_ref`.
    pub objective_excess_median: Option<f64>,
    /// 95th percentile of the relative objective excess.
    pub objective_excess_p95: Option<f64>,
    /// Largest relative objective excess.
    pub objective_excess_max: Option<f64>,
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

/// Per-solve results of one row, with the reference comparison.
struct RowRun {
    times_ms: Vec<f64>,
    sqp: Vec<f64>,
    qp: Vec<f64>,
    status: Vec<SolveStatus>,
    objective: Vec<f64>,
    excess: Vec<f64>,
}

/// Relative excess of `j` over the reference `j_ref` (both >= 0).
fn relative_excess(j: f64, j_ref: f64) -> f64 {
    (j - j_ref) / j_ref.abs().max(1e-9)
}

/// Solves the replay of `prob` in order with `model` and `s`, warm-started, feeding back the first-step
/// impedance (as [`crate::run_replay`]); every `reference_every`-th solve is also solved by the reference.
fn replay_row(
    prob: &ProblemFile,
    model: PlannerModel,
    s: PlannerSettings,
    reference_every: usize,
) -> Result<RowRun, ProblemError> {
    let dim = s.dim;
    if prob.initial_mass.len() != dim || prob.initial_damping.len() != dim {
        return Err(ProblemError::Invalid(format!(
            "initial_mass/initial_damping need {dim} entries"
        )));
    }
    let modes = model.modes();
    let mut reference = if reference_every > 0 {
        let mut r = s.clone();
        r.solver.mode = SolveMode::Converge;
        r.solver.hessian = HessianKind::Exact;
        r.solver.max_iterations = 100;
        // The problem's own hinge: no kink smoothing beyond the problem's `hinge_smoothing`.
        r.solver.kink_width = 0.0;
        Some(Planner::new(model.clone(), r)?)
    } else {
        None
    };
    let mut planner = Planner::new(model, s)?;
    let (mut mass, mut damping) = (prob.initial_mass.clone(), prob.initial_damping.clone());
    let n = prob.replay.len();
    let mut out = RowRun {
        times_ms: Vec::with_capacity(n),
        sqp: Vec::with_capacity(n),
        qp: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        objective: Vec::with_capacity(n),
        excess: Vec::new(),
    };
    let mut belief = vec![0.0; modes];
    for (i, rec) in prob.replay.iter().enumerate() {
        if rec.belief.len() < modes {
            return Err(ProblemError::Invalid(format!(
                "replay[{i}].belief has {} entries, need {modes}",
                rec.belief.len()
            )));
        }
        belief.copy_from_slice(&rec.belief[..modes]);
        if belief.iter().sum::<f64>() <= 0.0 {
            belief.fill(1.0);
        }
        let input = PlannerInput {
            pose: &rec.pose,
            velocity: &rec.velocity,
            belief: &belief,
            mass: &mass,
            damping: &damping,
        };
        let plan = planner.solve(&input)?;
        out.times_ms.push(plan.solve_time_s * 1e3);
        out.sqp.push(plan.sqp_iterations as f64);
        out.qp.push(plan.qp_iterations as f64);
        out.status.push(plan.status);
        out.objective.push(plan.objective);
        let next_mass = plan.mass_at(0).to_vec();
        let next_damping = plan.damping_at(0).to_vec();
        if let Some(r) = reference.as_mut()
            && i % reference_every == 0
        {
            let z = planner.decision().to_vec();
            let warm = r.solve_from(&input, &z)?.objective;
            // The plan's objective on the reference's model (the problem's, without any planning aid).
            let own = r.objective_of(&z);
            r.reset();
            let cold = r.solve(&input)?.objective;
            let best = own.min(warm).min(cold);
            out.excess.push(relative_excess(own, best));
        }
        mass.copy_from_slice(&next_mass);
        damping.copy_from_slice(&next_damping);
    }
    Ok(out)
}

/// Runs the benchmark (release build, one thread).
pub fn run_planner_benchmark(settings: &PlannerBenchSettings) -> Result<PlannerBenchReport, ProblemError> {
    // (problem, configurations, regenerate the built-in replay at each step)
    type Job = (ProblemFile, Vec<(usize, f64)>, bool);
    let mut jobs: Vec<Job> = Vec::new();
    let override_cfg = |(h, dt): (usize, f64)| (settings.horizon.unwrap_or(h), settings.dt.unwrap_or(dt));
    // The configurations with the overrides applied, each once.
    let configurations: Vec<(usize, f64)> =
        settings
            .configurations
            .iter()
            .map(|c| override_cfg(*c))
            .fold(Vec::new(), |mut v, c| {
                if !v.contains(&c) {
                    v.push(c);
                }
                v
            });
    if !settings.problems.is_empty() {
        for p in &settings.problems {
            let cfg = override_cfg((p.settings.horizon, p.settings.dt));
            jobs.push((p.clone(), vec![cfg], settings.regenerate_replay));
        }
    } else if let Some(p) = &settings.problem {
        // A built-in problem with changed settings (`regenerate_replay`) runs at the configurations, a
        // problem file at its own horizon and step.
        let cfgs = if settings.regenerate_replay {
            configurations.clone()
        } else {
            vec![override_cfg((p.settings.horizon, p.settings.dt))]
        };
        jobs.push((p.clone(), cfgs, settings.regenerate_replay));
    } else {
        jobs.push((builtin_problem(5, 0.045, true)?, configurations, true));
    }
    let mut rows = Vec::new();
    let mut model_kinds = Vec::new();
    for (problem, configurations, regenerate) in &jobs {
        let full_model = problem.planner_model(None)?;
        let kind = match full_model {
            PlannerModel::Gp(_) => "gp",
            PlannerModel::Analytic(_) => "analytic",
            PlannerModel::Dyn(_) => "custom",
        };
        if !model_kinds.contains(&kind) {
            model_kinds.push(kind);
        }
        let problem_name = problem.description.split(':').next().unwrap_or("").to_string();
        for &(horizon, dt) in configurations {
            let mut prob = problem.clone();
            // The replay's velocities follow the record period; regenerate the built-in path at this dt.
            if *regenerate {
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
                    if let Some(w) = settings.kink_width {
                        s.solver.kink_width = w;
                    }
                    if let Some(it) = settings.max_iterations {
                        s.solver.max_iterations = it;
                    }
                    let model = full_model.truncated(modes);
                    let cpu0 = thread_cpu_ns();
                    let run = replay_row(&prob, model, s, settings.reference_every)?;
                    let cpu = match (cpu0, thread_cpu_ns()) {
                        (Some(a), Some(b)) if settings.reference_every == 0 => {
                            Some((b - a) as f64 * 1e-6 / run.times_ms.len().max(1) as f64)
                        }
                        _ => None,
                    };
                    let count = |st: SolveStatus| run.status.iter().filter(|s| **s == st).count();
                    let total = run.status.len().max(1) as f64;
                    let median = quantile(&run.times_ms, 0.5);
                    let refs = run.excess.len();
                    let some = |v: f64| (refs > 0).then_some(v);
                    rows.push(BenchRow {
                        problem: problem_name.clone(),
                        feature: name.to_string(),
                        mode,
                        hessian,
                        horizon,
                        dt_s: dt,
                        modes,
                        median_solve_ms: median,
                        p95_solve_ms: quantile(&run.times_ms, 0.95),
                        rate_hz: 1e3 / median,
                        mean_cpu_ms: cpu,
                        sqp_iterations_median: quantile(&run.sqp, 0.5),
                        sqp_iterations_mean: run.sqp.iter().sum::<f64>() / run.sqp.len().max(1) as f64,
                        qp_iterations_median: quantile(&run.qp, 0.5),
                        final_objective: run.objective.last().copied().unwrap_or(f64::NAN),
                        converged_share: count(SolveStatus::Converged) as f64 / total,
                        softened_share: count(SolveStatus::Softened) as f64 / total,
                        iteration_limit_share: count(SolveStatus::IterationLimit) as f64 / total,
                        failed: count(SolveStatus::Failed),
                        reference_solves: refs,
                        objective_within_1pct_share: some(
                            run.excess.iter().filter(|e| **e <= 0.01).count() as f64 / refs.max(1) as f64,
                        ),
                        objective_excess_median: some(quantile(&run.excess, 0.5)),
                        objective_excess_p95: some(quantile(&run.excess, 0.95)),
                        objective_excess_max: some(run.excess.iter().fold(0.0f64, |a, e| a.max(*e))),
                        paper_rate_hz: paper,
                    });
                }
            }
        }
    }
    let description = if jobs.len() == 1 {
        jobs[0].0.description.clone()
    } else {
        format!("{} problems", jobs.len())
    };
    let qp_backend = jobs
        .first()
        .map(|j| format!("{:?}", j.0.settings.solver.qp_backend).to_lowercase())
        .unwrap_or_default();
    Ok(PlannerBenchReport {
        problem: description,
        model: model_kinds.join("+"),
        solves: settings.solves,
        qp_backend,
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
            "{:<18} {:<26} {:>4} {:>5} {:>3} {:>6} {:>2} {:>9} {:>9} {:>9} {:>8} {:>5} {:>5} {:>5} {:>12} {:>6} {:>6} {:>6} {:>4} {:>4} {:>6} {:>8} {:>6}",
            "problem",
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
            "ref",
            "<=1%",
            "exc p95",
            "paper"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<18} {:<26} {:>4} {:>5} {:>3} {:>6.3} {:>2} {:>9.3} {:>9.3} {:>9.0} {:>8} {:>5.0} {:>5.2} {:>5.0} {:>12.5e} {:>5.1}% {:>5.1}% {:>5.1}% {:>4} {:>4} {:>6} {:>8} {:>6}",
                r.problem,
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
                r.reference_solves,
                r.objective_within_1pct_share
                    .map_or("-".to_string(), |v| format!("{:.1}%", 100.0 * v)),
                r.objective_excess_p95
                    .map_or("-".to_string(), |v| format!("{:.2}%", 100.0 * v)),
                r.paper_rate_hz.map_or("-".to_string(), |p| format!("{p:.1}"))
            )?;
        }
        Ok(())
    }
}
