//! The hard problem set (stiff hinges, low GP noise, a replay that dwells past the kink): solves converge or
//! soften, none fails, the best iterate is returned, and the benchmark runs a problem at its own H and dt.
use comanip_mpc::{
    ImpedanceSchedule, Planner, PlannerBenchSettings, PlannerInput, PlannerModel, ProblemFile, SolveMode,
    SolveStatus, hard_gp_models, hard_replay, hard_settings, run_planner_benchmark, table2_rows,
};

/// One hard problem: stiffness `k` (N/m), schedule, horizon and step.
fn problem(k: f64, schedule: ImpedanceSchedule, h: usize, dt: f64) -> (PlannerModel, ProblemFile) {
    let set = hard_gp_models(k).expect("fit");
    let model = PlannerModel::Gp(set.clone());
    let file = ProblemFile {
        version: comanip_mpc::PROBLEM_FILE_VERSION,
        description: "hard test".into(),
        model: comanip_mpc::ModelSpec::GpInline {
            model_set: serde_json::from_str(&set.to_json().expect("json")).expect("value"),
        },
        settings: hard_settings(h, dt, schedule),
        initial_mass: vec![10.0; 3],
        initial_damping: vec![800.0; 3],
        replay: hard_replay(dt, 2),
    };
    (model, file)
}

/// Replays `row` of the problem; returns the statuses, and checks on every solve that the plan is the best
/// iterate of its call (its merit no higher than any iteration's) and within the bounds.
fn replay(model: &PlannerModel, file: &ProblemFile, row: &str, mode: SolveMode) -> Vec<SolveStatus> {
    let (_, _, apply) = table2_rows()
        .into_iter()
        .find(|r| r.0.contains(row))
        .expect("row");
    let mut s = file.settings.clone();
    s.solver.mode = mode;
    let modes = apply(&mut s);
    let b = s.bounds.clone();
    let mut planner = Planner::new(model.truncated(modes), s).expect("planner");
    let (mut m, mut d) = (file.initial_mass.clone(), file.initial_damping.clone());
    let mut out = Vec::new();
    for (i, rec) in file.replay.iter().enumerate() {
        let plan = planner
            .solve(&PlannerInput {
                pose: &rec.pose,
                velocity: &rec.velocity,
                belief: &rec.belief[..modes],
                mass: &m,
                damping: &d,
            })
            .expect("solve")
            .clone();
        let best = planner
            .trace()
            .iter()
            .flat_map(|t| [t.merit, t.merit_after])
            .fold(f64::INFINITY, f64::min);
        assert!(
            plan.objective <= best + 1e-12 * best.abs().max(1.0),
            "solve {i}: plan objective {} above the best iterate's {best}",
            plan.objective
        );
        for k in 0..plan.horizon {
            for ax in 0..3 {
                assert!(plan.force_reference_at(k)[ax].abs() <= b.force_reference[ax] + 1e-9);
                assert!(plan.mass_at(k)[ax] >= b.mass_min - 1e-9 && plan.mass_at(k)[ax] <= b.mass_max + 1e-9);
                assert!(
                    plan.damping_at(k)[ax] >= b.damping_min - 1e-9
                        && plan.damping_at(k)[ax] <= b.damping_max + 1e-9
                );
            }
        }
        m.copy_from_slice(plan.mass_at(0));
        d.copy_from_slice(plan.damping_at(0));
        out.push(plan.status);
    }
    out
}

fn share_ok(st: &[SolveStatus]) -> (usize, usize) {
    let ok = st
        .iter()
        .filter(|s| matches!(s, SolveStatus::Converged | SolveStatus::Softened))
        .count();
    let failed = st.iter().filter(|s| **s == SolveStatus::Failed).count();
    (ok, failed)
}

/// At the exact hinge of a 126 N/mm contact the planned trajectory of a tool resting on the surface sits on
/// the kink; the SQP used to stall there (193 of 201 at H = 5, 158 of 201 at H = 20 in the baseline row).
#[test]
fn stiff_hinge_replay_converges_and_never_fails() {
    for (h, dt) in [(5, 0.045), (20, 0.02)] {
        let (model, file) = problem(126_000.0, ImpedanceSchedule::Held, h, dt);
        let st = replay(&model, &file, "baseline", SolveMode::Converge);
        let (ok, failed) = share_ok(&st);
        println!(
            "k126 held H {h} baseline: {ok} of {} converged or softened, {failed} failed",
            st.len()
        );
        assert_eq!(failed, 0);
        assert!(ok * 100 >= 99 * st.len(), "H {h}: {ok} of {}", st.len());
    }
}

/// The per-step schedule with wide rate limits and the well-damped constraint on every axis.
#[test]
fn per_step_well_damped_replay_converges_and_never_fails() {
    let (model, file) = problem(45_000.0, ImpedanceSchedule::PerStep, 5, 0.045);
    let st = replay(&model, &file, "well-damped", SolveMode::Converge);
    let (ok, failed) = share_ok(&st);
    println!(
        "k45 per-step H 5 well-damped: {ok} of {} converged or softened, {failed} failed",
        st.len()
    );
    assert_eq!(failed, 0);
    assert!(ok * 100 >= 99 * st.len(), "{ok} of {}", st.len());
}

/// The model-variance row (a low-noise GP's variance costed) converged only linearly with Gauss-Newton: its
/// Hessian misses the variance's curvature through the covariance recursion and the variance cost. The stage
/// curvature (`solver.stage_curvature`, default on) adds it; within the default 20 iterations most solves that
/// hit the limit now converge (the benchmark: 81.5 -> 99 % on this problem).
#[test]
fn stage_curvature_converges_the_model_variance_row() {
    let (model, mut file) = problem(45_000.0, ImpedanceSchedule::Held, 5, 0.045);
    let mut shares = Vec::new();
    for on in [false, true] {
        file.settings.solver.stage_curvature = on;
        let st = replay(&model, &file, "model variance", SolveMode::Converge);
        let (ok, failed) = share_ok(&st);
        println!(
            "k45 held H 5 model variance, stage curvature {on}: {ok} of {} converged",
            st.len()
        );
        assert_eq!(failed, 0);
        shares.push(ok as f64 / st.len() as f64);
    }
    assert!(shares[0] < 0.9, "Gauss-Newton alone: {shares:?}");
    assert!(shares[1] >= 0.97, "with the stage curvature: {shares:?}");
}

/// With soft rows at their limits (all features, two modes, 45 N/mm) the full step crosses a row just short of
/// its end, where the merit's L1 kink sits; the line search tries 0.9 of a rejected full step before halving
/// (70.5 % converged before, halving the step on every iteration).
#[test]
fn all_features_row_converges_at_the_rows_limits() {
    let (model, file) = problem(45_000.0, ImpedanceSchedule::Held, 5, 0.045);
    let st = replay(&model, &file, "all", SolveMode::Converge);
    let (ok, failed) = share_ok(&st);
    println!(
        "k45 held H 5 all: {ok} of {} converged or softened, {failed} failed",
        st.len()
    );
    assert_eq!(failed, 0);
    assert!(ok * 100 >= 95 * st.len(), "{ok} of {}", st.len());
}

/// Where the iteration limit is hit (all features, two modes, 126 N/mm) the plan is still the best iterate
/// and never a failure; RTI too.
#[test]
fn iteration_limit_returns_the_best_iterate() {
    let (model, file) = problem(126_000.0, ImpedanceSchedule::Held, 5, 0.045);
    for mode in [SolveMode::Converge, SolveMode::RealTimeIteration] {
        let st = replay(&model, &file, "all", mode);
        assert_eq!(share_ok(&st).1, 0, "{mode:?}");
    }
}

/// The benchmark runs a problem file at its own horizon and step, and `--horizon` / `--dt` override them, as
/// `--max-iterations` and `--kink-width` override the solver's.
#[test]
fn benchmark_respects_the_problem_horizon_and_step() {
    let (_, mut file) = problem(15_000.0, ImpedanceSchedule::Held, 7, 0.03);
    file.replay.truncate(3);
    let mut settings = PlannerBenchSettings {
        problem: Some(file),
        solves: 3,
        modes: vec![SolveMode::Converge],
        row_filter: Some("baseline".into()),
        ..Default::default()
    };
    let report = run_planner_benchmark(&settings).expect("bench");
    let cfg: Vec<(usize, f64)> = report.rows.iter().map(|r| (r.horizon, r.dt_s)).collect();
    assert_eq!(cfg, vec![(7, 0.03)]);
    settings.horizon = Some(4);
    settings.reference_every = 1;
    let report = run_planner_benchmark(&settings).expect("bench");
    let r = &report.rows[0];
    assert_eq!((r.horizon, r.dt_s), (4, 0.03));
    assert_eq!(r.reference_solves, 3);
    assert!(r.objective_excess_max.is_some_and(|e| e >= 0.0));
    // The solver overrides reach every row's planner (and are validated there).
    settings.reference_every = 0;
    settings.max_iterations = Some(1);
    let report = run_planner_benchmark(&settings).expect("bench");
    assert_eq!(report.rows[0].sqp_iterations_mean, 1.0);
    settings.kink_width = Some(0.02);
    let e = run_planner_benchmark(&settings).expect_err("kink width out of range");
    assert!(e.to_string().contains("solver.kink_width"), "{e}");
}

/// The shipped problem files (mpc/problems/) are the generated hard set: same settings, replay and models.
#[test]
fn shipped_problem_files_are_the_hard_set() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("problems");
    let set = comanip_mpc::hard_problems().expect("hard set");
    assert_eq!(set.len(), 12);
    for p in &set {
        let name = p.description.split(':').next().expect("name");
        let file = comanip_mpc::read_problem(&dir.join(format!("{name}.json"))).expect("problem file");
        assert_eq!(file.description, p.description);
        assert_eq!(file.settings, p.settings, "{name}");
        assert_eq!(file.replay, p.replay, "{name}");
        let (a, b) = (
            file.planner_model(None).expect("model"),
            p.planner_model(None).expect("model"),
        );
        let mut pa = comanip_models::ForcePrediction::zeros(3, 3);
        let mut pb = pa;
        for rec in file.replay.iter().step_by(20) {
            for md in 0..2 {
                a.predict(md, &rec.pose, &mut pa);
                b.predict(md, &rec.pose, &mut pb);
                for i in 0..3 {
                    assert!(
                        (pa.mean[i] - pb.mean[i]).abs() <= 1e-9 * (1.0 + pb.mean[i].abs()),
                        "{name}"
                    );
                }
            }
        }
    }
}
