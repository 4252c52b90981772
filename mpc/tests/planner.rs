//! Planner behaviour: KKT at convergence, clarabel vs the dense IPM, RTI tracking, re-simulation, fallback,
//! settings validation, the problem file.
use std::sync::Arc;

use comanip_models::{ForceModel, ForcePrediction};
use comanip_mpc::{
    Plan, Planner, PlannerInput, PlannerModel, PlannerSettings, QpBackend, SettingsError, SolveMode,
    SolveStatus, builtin_analytic_mode, builtin_problem, read_problem, run_replay, write_problem,
};

fn one_mode() -> PlannerModel {
    PlannerModel::Analytic(vec![builtin_analytic_mode("a", 0.50)])
}

fn solve(p: &mut Planner, x: [f64; 3], v: [f64; 3], m: f64, d: f64) -> Plan {
    let belief = vec![1.0 / p.modes() as f64; p.modes()];
    p.solve(&PlannerInput {
        pose: &x,
        velocity: &v,
        belief: &belief,
        mass: &[m; 3],
        damping: &[d; 3],
    })
    .expect("solve")
    .clone()
}

const NEAR: [f64; 3] = [0.46, 0.004, -0.336];
const DOWN: [f64; 3] = [0.02, 0.0, -0.05];

/// Projected-gradient stationarity (scaled like the QP: 10 N, 1 kg, 100 Ns/m) from the analytic gradient.
fn projected_gradient(p: &mut Planner) -> f64 {
    let z = p.decision().to_vec();
    let bounds = p.decision_bounds();
    let g = p.linearisation_at(&z).gradient;
    let h3 = 3 * p.settings().horizon;
    let nimp = (z.len() - h3) / 2;
    let mut worst = 0.0f64;
    for j in 0..z.len() {
        let scale = if j < h3 {
            10.0
        } else if j < h3 + nimp {
            1.0
        } else {
            100.0
        };
        let gs = g[j] * scale;
        let (lo, hi) = bounds[j];
        // The interior point stops within about 1e-6 (scaled) of an active bound.
        let tol = 1e-5 * scale;
        let r = if z[j] <= lo + tol {
            (-gs).max(0.0)
        } else if z[j] >= hi - tol {
            gs.max(0.0)
        } else {
            gs.abs()
        };
        worst = worst.max(r);
    }
    worst
}

#[test]
fn converged_plans_satisfy_kkt_and_bounds() {
    for constraints in [false, true] {
        let mut s = PlannerSettings::default();
        s.solver.max_iterations = 100;
        s.solver.tolerance = 1e-7;
        s.chance.enabled = constraints;
        s.well_damped.enabled = constraints;
        s.chance.bound = vec![30.0; 3];
        let mut p = Planner::new(one_mode(), s).expect("planner");
        let plan = solve(&mut p, NEAR, DOWN, 10.0, 1500.0);
        assert_eq!(plan.status, SolveStatus::Converged, "{plan:?}");
        assert!(plan.kkt_residual <= 1e-6, "kkt {}", plan.kkt_residual);
        assert!(plan.max_violation <= 1e-6);
        if !constraints {
            let pg = projected_gradient(&mut p);
            assert!(pg <= 1e-6, "projected gradient {pg}");
        }
        for k in 0..plan.horizon {
            assert!(plan.force_reference_at(k).iter().all(|f| f.abs() <= 20.0 + 1e-12));
            assert!(
                plan.mass_at(k)
                    .iter()
                    .all(|m| (7.0 - 1e-12..=20.0 + 1e-12).contains(m))
            );
            assert!(
                plan.damping_at(k)
                    .iter()
                    .all(|d| (500.0 - 1e-9..=2000.0 + 1e-9).contains(d))
            );
            // Held impedance within one rate step of the rendered one.
            assert!(plan.mass_at(k).iter().all(|m| (m - 10.0).abs() <= 0.4 + 1e-12));
            assert!(
                plan.damping_at(k)
                    .iter()
                    .all(|d| (d - 1500.0).abs() <= 250.0 + 1e-9)
            );
        }
    }
}

#[test]
fn clarabel_and_the_dense_ipm_agree() {
    for constraints in [false, true] {
        let mut plans = Vec::new();
        for backend in [QpBackend::Dense, QpBackend::Clarabel] {
            let mut s = PlannerSettings::default();
            s.solver.qp_backend = backend;
            s.solver.max_iterations = 100;
            s.solver.tolerance = 1e-8;
            s.chance.enabled = constraints;
            s.well_damped.enabled = constraints;
            let mut p = Planner::new(one_mode(), s).expect("planner");
            let plan = solve(&mut p, NEAR, DOWN, 10.0, 1000.0);
            assert_ne!(plan.status, SolveStatus::Failed);
            plans.push((plan, p.decision().to_vec()));
        }
        let (a, b) = (&plans[0].1, &plans[1].1);
        for j in 0..a.len() {
            assert!(
                (a[j] - b[j]).abs() <= 1e-4 * (1.0 + a[j].abs()),
                "z[{j}]: dense {} clarabel {}",
                a[j],
                b[j]
            );
        }
        assert!(
            (plans[0].0.objective - plans[1].0.objective).abs() <= 1e-6 * (1.0 + plans[0].0.objective.abs())
        );
    }
}

#[test]
fn predicted_trajectory_equals_a_resimulation() {
    let mut s = PlannerSettings::default();
    s.well_damped.enabled = true;
    let mut p = Planner::new(one_mode(), s).expect("planner");
    let plan = solve(&mut p, NEAR, DOWN, 10.0, 900.0);
    let sim = p.resimulate();
    for k in 1..=plan.horizon {
        let (a, b) = (plan.predicted_state(0, k), &sim[k - 1]);
        for i in 0..3 {
            assert!((a.pose[i] - b.pose[i]).abs() < 1e-12);
            assert!((a.velocity[i] - b.velocity[i]).abs() < 1e-12);
            assert!((a.covariance[i].vel - b.covariance[i].vel).abs() < 1e-18);
        }
    }
    // (In RTI mode the lifted states after the one QP step are its linearisation, not a simulation; the next
    // call re-simulates them from the shifted inputs.)
}

#[test]
fn rti_tracks_the_converged_solution_along_a_replay() {
    // Both planners see the same states and the same rendered impedance (the converged plan's), so the RTI
    // plan is compared with the converged plan of the same problem at every record.
    let prob = builtin_problem(5, 0.045, false).expect("builtin");
    let model = prob.planner_model(None).expect("model");
    let mut conv = prob.settings.clone();
    conv.solver.max_iterations = 50;
    conv.well_damped.enabled = true;
    let mut rti = conv.clone();
    rti.solver.mode = SolveMode::RealTimeIteration;
    let mut pc = Planner::new(model.clone(), conv).expect("planner");
    let mut pr = Planner::new(model, rti).expect("planner");
    let (mut mass, mut damping) = (prob.initial_mass.clone(), prob.initial_damping.clone());
    let (mut fr_err, mut d_err, mut count, mut d_mean) = (0.0, 0.0f64, 0, 0.0);
    for (k, rec) in prob.replay.iter().enumerate() {
        let inp = PlannerInput {
            pose: &rec.pose,
            velocity: &rec.velocity,
            belief: &rec.belief,
            mass: &mass,
            damping: &damping,
        };
        let a = pc.solve(&inp).expect("converge").clone();
        let b = pr.solve(&inp).expect("rti").clone();
        assert_ne!(b.status, SolveStatus::Failed);
        if k >= 10 {
            for i in 0..3 {
                fr_err += (a.force_reference_at(0)[i] - b.force_reference_at(0)[i]).abs();
                let rel = (a.damping_at(0)[i] - b.damping_at(0)[i]).abs() / a.damping_at(0)[i];
                d_err = d_err.max(rel);
                d_mean += rel;
                count += 1;
            }
        }
        mass.copy_from_slice(a.mass_at(0));
        damping.copy_from_slice(a.damping_at(0));
    }
    fr_err /= count as f64;
    d_mean /= count as f64;
    println!(
        "RTI vs converged: mean |f_r| difference {fr_err:.4} N, relative damping difference mean {d_mean:.4} max {d_err:.4}"
    );
    assert!(fr_err < 0.2, "mean force reference difference {fr_err} N");
    assert!(d_mean < 0.02, "mean damping difference {d_mean}");
    assert!(d_err < 0.2, "max damping difference {d_err}");
}

/// A model that returns NaN below z = -0.338: the QP fails and the plan must fall back.
struct Broken;

impl ForceModel for Broken {
    fn input_dim(&self) -> usize {
        3
    }
    fn output_dim(&self) -> usize {
        3
    }
    fn predict_into(&self, x: &[f64], out: &mut ForcePrediction) {
        *out = ForcePrediction::zeros(3, 3);
        out.variance[..3].copy_from_slice(&[1.0; 3]);
        out.mean[2] = if x[2] < -0.338 { f64::NAN } else { -15.0 };
    }
}

#[test]
fn a_failed_solve_falls_back_inside_the_bounds() {
    let mut s = PlannerSettings::default();
    s.bounds.force_reference = vec![5.0; 3];
    let mut p = Planner::new(PlannerModel::Dyn(vec![Arc::new(Broken)]), s).expect("planner");
    let ok = solve(&mut p, [0.4, 0.0, -0.30], [0.0; 3], 10.0, 800.0);
    assert_ne!(ok.status, SolveStatus::Failed);
    let plan = solve(&mut p, [0.4, 0.0, -0.3379], [0.0, 0.0, -0.2], 25.0, 3000.0);
    assert_eq!(plan.status, SolveStatus::Failed);
    for k in 0..plan.horizon {
        assert!(
            plan.force_reference_at(k)
                .iter()
                .all(|f| f.is_finite() && f.abs() <= 5.0)
        );
        // Rendered 25 kg / 3000 Ns/m is above the range: the fallback moves towards it at the rate limit.
        assert!(
            plan.mass_at(k).iter().all(|m| (*m - 24.6).abs() < 1e-9),
            "{:?}",
            plan.mass
        );
        assert!(plan.damping_at(k).iter().all(|d| (*d - 2750.0).abs() < 1e-9));
    }
}

#[test]
fn bad_settings_and_inputs_are_typed_errors() {
    let mut s = PlannerSettings::default();
    s.costs.velocity = vec![1.0, -1.0, 1.0];
    match s.validate() {
        Err(SettingsError::OutOfRange { field, .. }) => assert_eq!(field, "costs.velocity[1]"),
        other => panic!("{other:?}"),
    }
    let mut s = PlannerSettings::default();
    s.bounds.mass_max = 1.0;
    assert!(
        matches!(s.validate(), Err(SettingsError::OutOfRange { field, .. }) if field == "bounds.mass_max")
    );
    let mut s = PlannerSettings::default();
    s.chance.axes = vec![true];
    assert!(matches!(s.validate(), Err(SettingsError::Length { .. })));
    let mut p = Planner::new(one_mode(), PlannerSettings::default()).expect("planner");
    let r = p.solve(&PlannerInput {
        pose: &[0.0; 2],
        velocity: &[0.0; 3],
        belief: &[1.0],
        mass: &[10.0; 3],
        damping: &[800.0; 3],
    });
    assert!(r.is_err());
    let r = p.solve(&PlannerInput {
        pose: &[f64::NAN; 3],
        velocity: &[0.0; 3],
        belief: &[1.0],
        mass: &[10.0; 3],
        damping: &[800.0; 3],
    });
    assert!(r.is_err());
}

#[test]
fn problem_file_round_trip_and_replay() {
    let prob = builtin_problem(5, 0.045, false).expect("builtin");
    let dir = std::env::temp_dir().join(format!("comanip-mpc-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("problem.json");
    write_problem(&path, &prob).expect("write");
    let back = read_problem(&path).expect("read");
    assert_eq!(back.replay, prob.replay);
    assert_eq!(back.settings, prob.settings);
    let model = back.planner_model(Some(&dir)).expect("model");
    let mut short = back.clone();
    short.replay.truncate(10);
    let s = run_replay(&short, model, back.settings.clone()).expect("replay");
    assert_eq!(s.status.len(), 10);
    // A bad value in the file is an error naming the field.
    let text = std::fs::read_to_string(&path)
        .expect("read")
        .replacen("\"horizon\": 5", "\"horizon\": 0", 1);
    std::fs::write(&path, text).expect("write");
    let err = read_problem(&path).expect_err("horizon 0");
    assert!(err.to_string().contains("horizon"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn six_dof_problem_solves_and_converges() {
    // Translation and rotation: a spring towards a pose, unit variances; per-axis settings with 6 entries.
    let mut m = comanip_mpc::AnalyticModel::free("pose", 6);
    m.gain = vec![200.0, 200.0, 200.0, 5.0, 5.0, 5.0];
    m.goal = vec![0.5, 0.0, 0.1, 0.1, -0.1, 0.0];
    let mut s = PlannerSettings {
        dim: 6,
        ..PlannerSettings::default()
    };
    s.bounds.force_reference = vec![20.0, 20.0, 20.0, 6.0, 6.0, 6.0];
    for v in [
        &mut s.costs.velocity,
        &mut s.costs.covariance_position,
        &mut s.costs.covariance_velocity,
        &mut s.costs.force_mean,
        &mut s.costs.force_variance,
        &mut s.costs.force_reference,
        &mut s.costs.force_reference_target_n,
        &mut s.costs.force_reference_target_weight,
        &mut s.costs.disturbance.weight,
        &mut s.chance.bound,
    ] {
        let first = v[0];
        *v = vec![first; 6];
    }
    s.chance.axes = vec![false; 6];
    s.well_damped.axes = vec![false; 6];
    s.validate().expect("valid 6-DOF settings");
    let mut p = Planner::new(PlannerModel::Analytic(vec![m]), s).expect("planner");
    let pose = [0.45, 0.0, 0.1, 0.0, 0.0, 0.0];
    let plan = p
        .solve(&PlannerInput {
            pose: &pose,
            velocity: &[0.0; 6],
            belief: &[1.0],
            mass: &[10.0; 6],
            damping: &[800.0; 6],
        })
        .expect("solve")
        .clone();
    assert_eq!(plan.status, SolveStatus::Converged, "{:?}", plan.status);
    assert_eq!(plan.force_reference_at(0).len(), 6);
    // The person pulls +x and +rx, -ry: the force reference assists (negative f_r along +force).
    let fr = plan.force_reference_at(0);
    assert!(fr[0] < 0.0 && fr[3] < 0.0 && fr[4] > 0.0, "{fr:?}");
    assert!(
        fr.iter()
            .zip([20.0, 20.0, 20.0, 6.0, 6.0, 6.0])
            .all(|(f, b)| f.abs() <= b + 1e-9)
    );
}

/// `predictive_variance = true` reaches the GP model the planner plans on: with the impedance held fixed (zero
/// rate limits), the first predicted step's velocity variance is `b^2 Sigma_f(x_0)` (eq. 8 from a deterministic
/// start), so it is larger by exactly the ratio of the predictive (`sn2 + sf2 - k K^-1 k`) to the latent
/// variance at the start, on every axis.
#[test]
fn predictive_variance_reaches_the_planned_model() {
    let set = comanip_mpc::builtin_gp_models().expect("fit");
    let x0 = [0.46, 0.004, -0.30];
    let first_step_variance = |predictive: bool| -> [f64; 3] {
        let mut s = PlannerSettings {
            predictive_variance: predictive,
            ..PlannerSettings::default()
        };
        s.bounds.mass_rate = 0.0;
        s.bounds.damping_rate = 0.0;
        let mut p = Planner::new(PlannerModel::Gp(set.clone()), s).expect("planner");
        let plan = solve(&mut p, x0, DOWN, 10.0, 800.0);
        let st = plan.predicted_state(0, 1);
        [0, 1, 2].map(|i| st.covariance[i].vel)
    };
    let (latent, predictive) = (first_step_variance(false), first_step_variance(true));
    let model_variance = |on: bool| -> [f64; 3] {
        let mut out = ForcePrediction::zeros(3, 3);
        set.with_predictive_variance(on).modes()[0].predict_into(&x0, &mut out);
        [out.variance[0], out.variance[1], out.variance[2]]
    };
    let (v_lat, v_pred) = (model_variance(false), model_variance(true));
    for i in 0..3 {
        let noise = set.modes()[0].dims()[i].hyperparameters().noise_variance;
        assert!(
            (v_pred[i] - v_lat[i] - noise).abs() < 1e-9 * v_pred[i],
            "axis {i}"
        );
        let want = v_pred[i] / v_lat[i];
        let got = predictive[i] / latent[i];
        println!(
            "axis {i}: velocity variance {:.4e} -> {:.4e} (x{got:.3}, model x{want:.3})",
            latent[i], predictive[i]
        );
        assert!(want > 1.01, "the noise variance matters on axis {i}: x{want}");
        assert!(
            (got / want - 1.0).abs() < 1e-6,
            "axis {i}: planner x{got}, model x{want}"
        );
    }
}
