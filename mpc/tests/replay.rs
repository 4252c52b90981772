//! Replays of the built-in problem: statuses, bounds, RTI vs converged.
use comanip_mpc::{HessianKind, PlannerSettings, SolveMode, SolveStatus, builtin_problem, run_replay};

fn summary_line(name: &str, s: &comanip_mpc::ReplaySummary) {
    let mut t = s.solve_time_s.clone();
    t.sort_by(f64::total_cmp);
    let count = |st| s.status.iter().filter(|x| **x == st).count();
    println!(
        "{name}: median {:.3} ms, conv {}, soft {}, limit {}, fail {}, sqp med {}, last M {:?} D {:?} fr {:?}",
        t[t.len() / 2] * 1e3,
        count(SolveStatus::Converged),
        count(SolveStatus::Softened),
        count(SolveStatus::IterationLimit),
        count(SolveStatus::Failed),
        {
            let mut v = s.sqp_iterations.clone();
            v.sort();
            v[v.len() / 2]
        },
        s.mass.last(),
        s.damping.last(),
        s.force_reference.last()
    );
}

#[test]
fn builtin_analytic_replay_converges_within_bounds() {
    let p = builtin_problem(5, 0.045, false).expect("builtin");
    let model = p.planner_model(None).expect("model");
    let mut settings: PlannerSettings = p.settings.clone();
    settings.chance.enabled = true;
    settings.well_damped.enabled = true;
    let s = run_replay(&p, model.truncated(1), settings).expect("replay");
    summary_line("analytic H5", &s);
    let b = &p.settings.bounds;
    for (k, fr) in s.force_reference.iter().enumerate() {
        for (i, f) in fr.iter().enumerate() {
            assert!(f.abs() <= b.force_reference[i] + 1e-9, "solve {k} axis {i}: {f}");
        }
        for i in 0..3 {
            assert!(s.mass[k][i] >= b.mass_min - 1e-9 && s.mass[k][i] <= b.mass_max + 1e-9);
            assert!(s.damping[k][i] >= b.damping_min - 1e-9 && s.damping[k][i] <= b.damping_max + 1e-9);
        }
    }
    assert_eq!(s.status.iter().filter(|x| **x == SolveStatus::Failed).count(), 0);
    let _ = SolveMode::Converge;
}

/// The exact-Hessian SQP (`solver.hessian = "exact"`) reaches the Gauss-Newton solutions of the fitted-GP
/// problem into contact, in fewer iterations: the measurement behind keeping Gauss-Newton (mpc/README.md).
#[test]
fn exact_hessian_reaches_the_gauss_newton_optimum_in_fewer_iterations() {
    let mut p = builtin_problem(20, 0.02, true).expect("builtin");
    p.replay = comanip_mpc::builtin_replay(30, 0.02, 1);
    let model = p.planner_model(None).expect("model");
    let mut runs = Vec::new();
    for hessian in [HessianKind::GaussNewton, HessianKind::Exact] {
        let mut settings: PlannerSettings = p.settings.clone();
        settings.solver.hessian = hessian;
        let s = run_replay(&p, model.truncated(1), settings).expect("replay");
        summary_line(&format!("{hessian:?} H20"), &s);
        assert!(
            s.status.iter().all(|x| *x == SolveStatus::Converged),
            "{hessian:?}: {:?}",
            s.status
        );
        runs.push(s);
    }
    let (gn, exact) = (&runs[0], &runs[1]);
    for (k, (a, b)) in gn.objective.iter().zip(&exact.objective).enumerate() {
        assert!((a - b).abs() <= 1e-5 * a.abs().max(1e-3), "solve {k}: {a} vs {b}");
    }
    let total = |s: &comanip_mpc::ReplaySummary| s.sqp_iterations.iter().sum::<usize>();
    assert!(
        total(exact) < total(gn),
        "exact {} vs Gauss-Newton {} SQP iterations",
        total(exact),
        total(gn)
    );
}
