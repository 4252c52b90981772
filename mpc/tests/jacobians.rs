//! Every cost and constraint Jacobian of the condensed QP against finite differences of the simulated NLP.
use comanip_mpc::{
    ForceCost, ImpedanceSchedule, Planner, PlannerInput, PlannerModel, PlannerSettings, builtin_analytic_mode,
};

fn model() -> PlannerModel {
    PlannerModel::Analytic(vec![
        builtin_analytic_mode("a", 0.50),
        builtin_analytic_mode("b", 0.40),
    ])
}

/// Pose, velocity, belief, mass, damping.
type Input = ([f64; 3], [f64; 3], [f64; 2], [f64; 3], [f64; 3]);

fn input() -> Input {
    // Near the surface (z = -0.34) and inside the variance bump, moving down.
    (
        [0.46, 0.004, -0.3385],
        [0.02, -0.01, -0.05],
        [0.7, 0.3],
        [9.0, 11.0, 10.0],
        [700.0, 900.0, 1100.0],
    )
}

fn all_terms(schedule: ImpedanceSchedule, force_cost: ForceCost) -> PlannerSettings {
    let mut s = PlannerSettings {
        horizon: 4,
        ..PlannerSettings::default()
    };
    s.impedance_schedule = schedule;
    s.costs.force_cost = force_cost;
    s.costs.force_variance = vec![0.05, 0.1, 0.2];
    s.costs.joint_torque.enabled = true;
    s.costs.joint_torque.arm.shoulder = [1.0, 0.2, 0.0];
    s.costs.disturbance.enabled = true;
    s.costs.mass_change = 0.3;
    s.costs.damping_change = 2e-6;
    s
}

fn prepared(settings: PlannerSettings) -> (Planner, Vec<f64>) {
    let mut p = Planner::new(model(), settings).expect("planner");
    let (x, v, b, m, d) = input();
    p.solve(&PlannerInput {
        pose: &x,
        velocity: &v,
        belief: &b,
        mass: &m,
        damping: &d,
    })
    .expect("solve");
    // A point with every input non-zero and inside the bounds.
    let mut z = p.decision().to_vec();
    let bounds = p.decision_bounds();
    for (j, zj) in z.iter_mut().enumerate() {
        let (lo, hi) = bounds[j];
        let t = 0.3 + 0.4 * ((j * 7919) % 13) as f64 / 13.0;
        *zj = 0.5 * *zj + 0.5 * (lo + t * (hi - lo));
    }
    (p, z)
}

fn check_gradient(settings: PlannerSettings) {
    let (mut p, z) = prepared(settings);
    let lin = p.linearisation_at(&z);
    for j in 0..z.len() {
        let h = if j < 3 * p.settings().horizon {
            1e-4
        } else if lin.gradient.len() - j <= z.len() / 2 {
            1e-3
        } else {
            1e-5
        };
        let mut zp = z.clone();
        zp[j] += h;
        let mut zm = z.clone();
        zm[j] -= h;
        let fd = (p.objective_of(&zp) - p.objective_of(&zm)) / (2.0 * h);
        let an = lin.gradient[j];
        assert!(
            (fd - an).abs() <= 1e-5 * (1.0 + an.abs()) + 1e-4 * an.abs(),
            "gradient[{j}]: fd {fd:.9e} analytic {an:.9e}"
        );
    }
}

#[test]
fn cost_gradient_matches_finite_differences_held() {
    check_gradient(all_terms(ImpedanceSchedule::Held, ForceCost::Mean));
}

#[test]
fn cost_gradient_matches_finite_differences_per_step_match_force() {
    check_gradient(all_terms(
        ImpedanceSchedule::PerStep,
        ForceCost::MatchForceSetpoint,
    ));
}

#[test]
fn gauss_newton_hessian_is_exact_for_least_squares_terms() {
    // With a linear force field (springs, no contact) the velocity and the mean force are affine in the force
    // reference: the Gauss-Newton Hessian's force-reference block is then the exact Hessian.
    let mut s = PlannerSettings {
        horizon: 3,
        ..PlannerSettings::default()
    };
    s.costs.covariance_position = vec![0.0; 3];
    s.costs.covariance_velocity = vec![0.0; 3];
    let mut lin_model = comanip_mpc::AnalyticModel::free("spring", 3);
    lin_model.gain = vec![150.0, 80.0, 300.0];
    lin_model.goal = vec![0.5, 0.0, -0.3];
    let mut p = Planner::new(PlannerModel::Analytic(vec![lin_model]), s).expect("planner");
    let (x, v, _, m, d) = input();
    p.solve(&PlannerInput {
        pose: &x,
        velocity: &v,
        belief: &[1.0],
        mass: &m,
        damping: &d,
    })
    .expect("solve");
    let z: Vec<f64> = p
        .decision()
        .iter()
        .enumerate()
        .map(|(j, v)| v + 0.5 * ((j % 5) as f64 - 2.0))
        .collect();
    let lin = p.linearisation_at(&z);
    let nz = z.len();
    let h = 1e-3;
    for a in 0..9 {
        let mut zp = z.clone();
        zp[a] += h;
        let mut zm = z.clone();
        zm[a] -= h;
        let gp = p.linearisation_at(&zp).gradient;
        let gm = p.linearisation_at(&zm).gradient;
        for b in 0..9 {
            let fd = (gp[b] - gm[b]) / (2.0 * h);
            let an = lin.hessian[a * nz + b];
            assert!(
                (fd - an).abs() <= 1e-3 * (1e-6 + an.abs()),
                "H[{a}][{b}] fd {fd} an {an}"
            );
        }
    }
}

#[test]
fn constraint_rows_match_finite_differences() {
    for schedule in [ImpedanceSchedule::Held, ImpedanceSchedule::PerStep] {
        let mut s = all_terms(schedule, ForceCost::Mean);
        s.chance.enabled = true;
        s.chance.axes = vec![true, false, true];
        s.well_damped.enabled = true;
        s.well_damped.axes = vec![false, true, true];
        let (mut p, z) = prepared(s);
        let lin = p.linearisation_at(&z);
        let c0 = p.constraint_values(&z);
        assert_eq!(c0.len(), lin.rows.len());
        assert!(!c0.is_empty());
        for (j, c) in c0.iter().enumerate() {
            assert!(
                (lin.rhs[j] + c).abs() <= 1e-9 * (1.0 + c.abs()),
                "rhs[{j}] {} vs -{c}",
                lin.rhs[j]
            );
        }
        for k in 0..z.len() {
            let h = if k < 3 * p.settings().horizon {
                1e-4
            } else {
                1e-4 * (1.0 + z[k].abs())
            };
            let mut zp = z.clone();
            zp[k] += h;
            let mut zm = z.clone();
            zm[k] -= h;
            let (cp, cm) = (p.constraint_values(&zp), p.constraint_values(&zm));
            for j in 0..c0.len() {
                let fd = (cp[j] - cm[j]) / (2.0 * h);
                let an = lin.rows[j][k];
                assert!(
                    (fd - an).abs() <= 1e-5 * (1.0 + an.abs()) + 1e-4 * an.abs(),
                    "{schedule:?} row {j} col {k}: fd {fd:.9e} analytic {an:.9e}"
                );
            }
        }
    }
}

#[test]
fn joint_torque_gradient_is_exact_out_of_reach_too() {
    // Shoulder 1.7 m from the tool: the hand point is clamped onto the reachable shell.
    let mut s = all_terms(ImpedanceSchedule::Held, ForceCost::Mean);
    s.costs.joint_torque.arm.shoulder = [2.0, 0.3, 0.5];
    s.costs.disturbance.enabled = false;
    check_gradient(s);
}
