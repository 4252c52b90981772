//! The dense-QP planner call allocates nothing after the first call (the test thread's allocations, counted by
//! `comanip-alloc-counter`).

use comanip_mpc::{
    Planner, PlannerInput, PlannerModel, PlannerSettings, SolveMode, builtin_analytic_mode, builtin_gp_models,
};

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

#[test]
fn planner_calls_do_not_allocate() {
    let gp = builtin_gp_models().expect("fit");
    for (mode, use_gp) in [
        (SolveMode::Converge, false),
        (SolveMode::RealTimeIteration, false),
        (SolveMode::Converge, true),
    ] {
        let mut s = PlannerSettings::default();
        s.solver.mode = mode;
        s.costs.joint_torque.enabled = true;
        s.costs.force_variance = vec![0.05; 3];
        s.costs.disturbance.enabled = true;
        s.chance.enabled = true;
        s.well_damped.enabled = true;
        let model = if use_gp {
            PlannerModel::Gp(gp.clone())
        } else {
            PlannerModel::Analytic(vec![
                builtin_analytic_mode("a", 0.5),
                builtin_analytic_mode("b", 0.4),
            ])
        };
        let mut p = Planner::new(model, s).expect("planner");
        let (mut m, mut d) = ([10.0; 3], [800.0; 3]);
        let mut run = |p: &mut Planner, k: usize| {
            let z = -0.30 - 0.0002 * k as f64;
            let plan = p
                .solve(&PlannerInput {
                    pose: &[0.46, 0.0, z],
                    velocity: &[0.0, 0.0, -0.01],
                    belief: &[0.6, 0.4],
                    mass: &m,
                    damping: &d,
                })
                .expect("solve");
            m.copy_from_slice(plan.mass_at(0));
            d.copy_from_slice(plan.damping_at(0));
        };
        for k in 0..3 {
            run(&mut p, k);
        }
        let before = comanip_alloc_counter::this_thread();
        for k in 3..40 {
            run(&mut p, k);
        }
        let n = comanip_alloc_counter::this_thread() - before;
        assert_eq!(n, 0, "{mode:?} (GP: {use_gp}): {n} allocations in 37 calls");
    }
}
