//! Behaviour of the planner on analytic models (the paper's qualitative results, section 6).
use comanip_models::contact_stiffness;
use comanip_models::{ForceModel, ForcePrediction};
use comanip_mpc::{
    AnalyticModel, Plan, Planner, PlannerInput, PlannerModel, PlannerSettings, SolveStatus,
    builtin_analytic_mode, builtin_problem,
};

/// Repeated solves from a state, feeding back the first-step impedance (as the robot would), until it settles.
fn settle(p: &mut Planner, x: [f64; 3], v: [f64; 3], belief: &[f64], m0: f64, d0: f64, calls: usize) -> Plan {
    let (mut m, mut d) = ([m0; 3], [d0; 3]);
    for _ in 0..calls {
        let plan = p
            .solve(&PlannerInput {
                pose: &x,
                velocity: &v,
                belief,
                mass: &m,
                damping: &d,
            })
            .expect("solve");
        m.copy_from_slice(plan.mass_at(0));
        d.copy_from_slice(plan.damping_at(0));
    }
    p.plan().clone()
}

/// (i) Rail assembly (section 6.2): the axis whose force the model cannot predict (high GP variance) gets the
/// lower damping. The mechanism is the expected human joint torque: the person supplies `D v` for the motion
/// the model cannot predict, and that motion's variance grows with the force variance.
#[test]
fn higher_force_variance_on_an_axis_lowers_its_damping() {
    let run = |var: [f64; 3]| -> [f64; 3] {
        let mut m = AnalyticModel::free("pull", 3);
        m.gain = vec![100.0, 100.0, 0.0];
        m.goal = vec![0.55, 0.05, 0.0];
        m.variance = var.to_vec();
        let mut s = PlannerSettings::default();
        s.costs.joint_torque.enabled = true;
        s.costs.joint_torque.weights = [3e-2; 4];
        s.costs.joint_torque.arm.shoulder = [0.9, -0.3, 0.3];
        s.costs.velocity = vec![300.0; 3];
        s.costs.covariance_position = vec![1e4; 3];
        s.costs.covariance_velocity = vec![1e2; 3];
        let mut p = Planner::new(PlannerModel::Analytic(vec![m]), s).expect("planner");
        let plan = settle(
            &mut p,
            [0.5, 0.0, 0.3],
            [0.05, 0.05, 0.0],
            &[1.0],
            10.0,
            1000.0,
            40,
        );
        assert_eq!(plan.status, SolveStatus::Converged);
        let d = plan.damping_at(0);
        [d[0], d[1], d[2]]
    };
    let control = run([1.0, 1.0, 1.0]);
    let x_var = run([25.0, 1.0, 1.0]);
    let y_var = run([1.0, 25.0, 1.0]);
    println!("damping: control {control:?}, variance on x {x_var:?}, variance on y {y_var:?}");
    assert!(
        x_var[0] < control[0] - 50.0,
        "x: {} vs control {}",
        x_var[0],
        control[0]
    );
    assert!(
        y_var[1] < control[1] - 50.0,
        "y: {} vs control {}",
        y_var[1],
        control[1]
    );
    assert!(x_var[0] < x_var[1] && y_var[1] < y_var[0]);
}

/// (ii) Contact (section 6.1): with the well-damped constraint the damping rises before the tool reaches the
/// surface, and eq. 20 holds along every plan.
#[test]
fn well_damped_raises_damping_before_contact() {
    let prob = builtin_problem(5, 0.045, false).expect("builtin");
    let model = PlannerModel::Analytic(vec![builtin_analytic_mode("a", 0.50)]);
    let mut s = prob.settings.clone();
    s.well_damped.enabled = true;
    let zeta = s.well_damped.zeta;
    let mut off = prob.settings.clone();
    off.well_damped.enabled = false;
    let mut planners = [
        Planner::new(model.clone(), s).expect("planner"),
        Planner::new(model.clone(), off).expect("planner"),
    ];
    let mut state = [
        (prob.initial_mass.clone(), prob.initial_damping.clone()),
        (prob.initial_mass.clone(), prob.initial_damping.clone()),
    ];
    let mut pred = ForcePrediction::zeros(3, 3);
    let surface = -0.34;
    let mut at_contact = None;
    for rec in &prob.replay {
        for (j, p) in planners.iter_mut().enumerate() {
            let (m, d) = &mut state[j];
            let plan = p
                .solve(&PlannerInput {
                    pose: &rec.pose,
                    velocity: &rec.velocity,
                    belief: &[1.0],
                    mass: m,
                    damping: d,
                })
                .expect("solve")
                .clone();
            m.copy_from_slice(plan.mass_at(0));
            d.copy_from_slice(plan.damping_at(0));
            if j == 0 {
                assert_ne!(plan.status, SolveStatus::Failed);
                assert_ne!(plan.status, SolveStatus::Softened, "at z = {}", rec.pose[2]);
                // Eq. 20 along the plan (unsquared form, with the model's stiffness at each predicted pose).
                for k in 1..=plan.horizon {
                    let st = plan.predicted_state(0, k);
                    builtin_analytic_mode("a", 0.50).predict_into(&st.pose[..3], &mut pred);
                    // The planner's smoothed eq. 19 stiffness, sqrt(s^2 + e^2) - e with e = 100 N/m.
                    let ke = (contact_stiffness(&pred, 2).powi(2) + 1e4).sqrt() - 100.0;
                    let kc = k.min(plan.horizon - 1);
                    let need = 2.0 * zeta * (plan.mass_at(kc)[2] * ke).sqrt();
                    assert!(
                        plan.damping_at(kc)[2] >= need - 1e-3,
                        "step {k}: D {} < {need}",
                        plan.damping_at(kc)[2]
                    );
                }
            }
        }
        if at_contact.is_none() && rec.pose[2] < surface {
            builtin_analytic_mode("a", 0.50).predict_into(&rec.pose, &mut pred);
            at_contact = Some((
                state[0].1[2],
                state[1].1[2],
                state[0].0[2],
                contact_stiffness(&pred, 2),
            ));
        }
    }
    let (d_on, d_off, m_on, ke) = at_contact.expect("the replay reaches the surface");
    let need = 2.0 * zeta * (m_on * ke).sqrt();
    let need_full = 2.0 * zeta * (m_on * 45_000.0).sqrt();
    println!(
        "damping when the tool reaches the surface: {d_on:.0} Ns/m with well-damped (eq. 20 needs {need:.0} there, \
         {need_full:.0} in full contact), {d_off:.0} without; final {:.0} vs {:.0}",
        state[0].1[2], state[1].1[2]
    );
    assert!(d_on >= need && d_on > d_off);
    // In full contact (end of the replay) the constrained damping meets the full-stiffness condition.
    assert!(state[0].1[2] >= 0.98 * need_full);
}

/// (iii) Chance constraint (eq. 18): the person pushes up with 13 N, less as the tool follows; with a high force
/// variance the planned terminal force stays below the bound minus the margin, lower than with a small
/// variance, and lower than without the constraint.
#[test]
fn chance_constraint_lowers_the_terminal_force_with_variance() {
    let terminal_force = |bump: f64, chance: bool| -> (f64, f64, f64, SolveStatus) {
        let mut m = AnalyticModel::free("push", 3);
        m.offset = vec![0.0, 0.0, 13.0];
        m.gain = vec![0.0, 0.0, 400.0];
        m.goal = vec![0.0, 0.0, 0.0];
        m.variance = vec![1.0, 1.0, 2.0];
        m.variance_bump = vec![0.0, 0.0, bump];
        m.bump_center = vec![0.0, 0.0, 0.0];
        m.bump_width = 0.05;
        let mut s = PlannerSettings::default();
        s.chance.enabled = chance;
        s.costs.force_mean = vec![0.01, 0.01, 1e-3];
        let kappa = s.chance.quantile.kappa();
        let mut p = Planner::new(PlannerModel::Analytic(vec![m.clone()]), s).expect("planner");
        let plan = settle(&mut p, [0.0, 0.0, 0.0], [0.0; 3], &[1.0], 10.0, 800.0, 10);
        let st = plan.predicted_state(0, plan.horizon);
        let mut pred = ForcePrediction::zeros(3, 3);
        m.predict_into(&st.pose[..3], &mut pred);
        (
            pred.mean[2],
            11.8 - kappa * pred.variance[2].sqrt(),
            pred.variance[2],
            plan.status,
        )
    };
    let (f_free, _, _, _) = terminal_force(20.0, false);
    let (f_hi, limit_hi, var_hi, st_hi) = terminal_force(20.0, true);
    let (f_lo, limit_lo, _, st_lo) = terminal_force(0.0, true);
    println!(
        "terminal force: unconstrained {f_free:.2} N; constrained high variance {f_hi:.2} N (limit {limit_hi:.2}, var {var_hi:.1}, {st_hi:?}); low variance {f_lo:.2} N (limit {limit_lo:.2}, {st_lo:?})"
    );
    assert!(
        f_free > limit_hi + 1.0,
        "the test needs an active constraint: {f_free}"
    );
    assert!(f_hi <= limit_hi + 1e-6, "{f_hi} > {limit_hi}");
    assert!(f_hi < f_lo - 1.0);
    assert!(f_lo <= limit_lo + 1e-6);
    assert_eq!(st_hi, SolveStatus::Converged);
}

/// (iv) Polishing (section 6.3): the disturbance cost raises the mass.
#[test]
fn disturbance_cost_raises_the_mass() {
    let settled_mass = |on: bool| -> Vec<f64> {
        let mut s = PlannerSettings::default();
        s.costs.disturbance.enabled = on;
        s.costs.disturbance.model.alpha = 10.0;
        let mut p =
            Planner::new(PlannerModel::Analytic(vec![builtin_analytic_mode("a", 0.50)]), s).expect("planner");
        settle(
            &mut p,
            [0.46, 0.0, -0.30],
            [0.02, 0.0, 0.0],
            &[1.0],
            10.0,
            800.0,
            30,
        )
        .mass_at(0)
        .to_vec()
    };
    let (off, on) = (settled_mass(false), settled_mass(true));
    println!("mass without disturbance cost {off:?}, with {on:?}");
    for i in 0..3 {
        assert!(on[i] > off[i] + 0.5, "axis {i}: {} vs {}", on[i], off[i]);
    }
}

/// (v) Two modes (section 6.4): the force reference assists the goal the belief holds, and the believed mode's
/// predicted motion towards its goal is faster than with an undecided belief.
#[test]
fn two_modes_plan_towards_the_believed_goal() {
    let model = PlannerModel::Analytic(vec![
        builtin_analytic_mode("a", 0.50),
        builtin_analytic_mode("b", 0.40),
    ]);
    let mut out = Vec::new();
    for belief in [[0.9, 0.1], [0.1, 0.9], [0.5, 0.5]] {
        let mut p = Planner::new(model.clone(), PlannerSettings::default()).expect("planner");
        let plan = settle(&mut p, [0.45, 0.0, -0.30], [0.0; 3], &belief, 10.0, 800.0, 5);
        assert_eq!(plan.status, SolveStatus::Converged);
        let dx = |mode: usize| plan.predicted_state(mode, plan.horizon).pose[0] - 0.45;
        out.push((plan.force_reference_at(0)[0], dx(0), dx(1)));
    }
    println!("(f_r,x, dx of mode a, dx of mode b) for beliefs a, b, even: {out:?}");
    // f_r > 0 pushes the tool towards -x (eq. 4: the admittance is driven by f - f_r).
    assert!(out[0].0 < -1.0 && out[1].0 > 1.0 && out[2].0.abs() < 0.1);
    assert!(
        out[0].1 > out[2].1 + 1e-4,
        "mode a moves further towards 0.50 when believed"
    );
    assert!(
        out[1].2 < out[2].2 - 1e-4,
        "mode b moves further towards 0.40 when believed"
    );
    assert!(out[0].1 > 0.0 && out[1].2 < 0.0);
}

/// (vi) Rail (section 6.2): the force-reference target cost `w (f_r - target)^2` draws the planned force
/// reference towards its target, a positive `f_r,z` moves a free tool down (-z, eq. 4) and presses a resting
/// tool into the surface below it with about the target force, and a zero weight changes nothing.
#[test]
fn force_reference_target_draws_the_reference_and_pushes_down() {
    let free = || {
        let mut m = AnalyticModel::free("free", 3);
        m.variance = vec![0.5; 3];
        PlannerModel::Analytic(vec![m])
    };
    let rail = || {
        let mut m = AnalyticModel::free("rail", 3);
        m.variance = vec![0.5; 3];
        m.contact[2] = Some(comanip_mpc::AnalyticContact {
            surface: -0.30,
            stiffness: 5e4,
            side: 1.0,
            sharpness: 5e3,
        });
        PlannerModel::Analytic(vec![m])
    };
    let run = |model: PlannerModel, weight: f64, target: f64, z0: f64| -> Plan {
        let mut s = PlannerSettings::default();
        s.costs.force_reference_target_n = vec![0.0, 0.0, target];
        s.costs.force_reference_target_weight = vec![0.0, 0.0, weight];
        let mut p = Planner::new(model, s).expect("planner");
        settle(&mut p, [0.45, 0.0, z0], [0.0; 3], &[1.0], 10.0, 800.0, 10)
    };
    let mean_fz =
        |p: &Plan| (0..p.horizon).map(|k| p.force_reference_at(k)[2]).sum::<f64>() / p.horizon as f64;
    let end_z = |p: &Plan| p.predicted_state(0, p.horizon).pose[2];

    // Zero weight: the same plan as without the setting, whatever the target.
    let base = run(free(), 0.0, 0.0, -0.25);
    let zero = run(free(), 0.0, 15.0, -0.25);
    assert_eq!(base.force_reference, zero.force_reference);
    assert_eq!(base.objective, zero.objective);
    assert!(
        mean_fz(&base).abs() < 1e-6,
        "f_r,z without target {}",
        mean_fz(&base)
    );

    // Free space: the reference moves towards +15 N, more with a larger weight, and the tool moves down.
    let weak = run(free(), 1e-3, 15.0, -0.25);
    let strong = run(free(), 1e-1, 15.0, -0.25);
    println!(
        "free: f_r,z {:.3} / {:.3} / {:.3} N, end z {:.5} / {:.5} / {:.5} m",
        mean_fz(&base),
        mean_fz(&weak),
        mean_fz(&strong),
        end_z(&base),
        end_z(&weak),
        end_z(&strong)
    );
    assert_eq!(strong.status, SolveStatus::Converged);
    assert!(mean_fz(&weak) > 0.5, "weak {}", mean_fz(&weak));
    assert!(mean_fz(&strong) > mean_fz(&weak) + 0.5);
    assert!(mean_fz(&strong) <= 15.0 + 1e-9);
    assert!(
        end_z(&strong) < end_z(&base) - 1e-4,
        "a positive f_r,z moves the tool down"
    );
    for k in 0..strong.horizon {
        assert!(strong.force_reference_at(k)[0].abs() < 1e-6 && strong.force_reference_at(k)[1].abs() < 1e-6);
    }

    // Resting on the rail: the reference presses with close to the target, no motion to pay for.
    let on_rail = run(rail(), 1e-1, 15.0, -0.3003);
    println!("rail: f_r,z {:.3} N", mean_fz(&on_rail));
    assert!(
        mean_fz(&on_rail) > 10.0,
        "on the rail f_r,z {}",
        mean_fz(&on_rail)
    );

    // Validation names the key and the range.
    let refused = |edit: fn(&mut PlannerSettings), key: &str, range: &str| {
        let mut s = PlannerSettings::default();
        edit(&mut s);
        let e = Planner::new(free(), s).err().expect("refused").to_string();
        assert!(e.contains(key) && e.contains(range), "{e}");
    };
    refused(
        |s| s.costs.force_reference_target_weight = vec![0.0, -1.0, 0.0],
        "costs.force_reference_target_weight[1]",
        ">= 0",
    );
    refused(
        |s| s.costs.force_reference_target_n = vec![0.0, 0.0, f64::NAN],
        "costs.force_reference_target_n[2]",
        "finite",
    );
}
