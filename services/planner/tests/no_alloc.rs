//! The planner service's own per-solve work (state prediction, robot clock, latency estimate, plan message after
//! the first fill) allocates nothing; the MPC library tests its own solve. The test thread's allocations are
//! counted by `comanip-alloc-counter`.
#![allow(clippy::unwrap_used)] // Test fixtures fail loudly.

use comanip_models::Integrator;
use comanip_mpc::{AnalyticModel, Planner, PlannerInput, PlannerModel, PlannerSettings};
use comanip_planner::{LatencyEstimator, PlanContext, PlanMessage, RobotClock, predict_state};
use comanip_protocol::ros::Time;

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

#[test]
fn per_solve_service_work_does_not_allocate() {
    let mut push = AnalyticModel::free("push", 3);
    push.offset = vec![0.0, 5.0, 0.0];
    let modes = vec![AnalyticModel::free("free", 3), push];
    let names = vec!["free".to_string(), "push".to_string()];
    let mut planner = Planner::new(PlannerModel::Analytic(modes), PlannerSettings::default()).unwrap();
    let mut msg = PlanMessage::new(&names, "control");
    let ctx = |i: u64| PlanContext {
        stamp: Time::from_nanos(i * 1_000_000),
        plan_id: i,
        step_dt: 0.045,
        valid_for: 0.135,
        belief: &[0.4, 0.6],
        rotational_mass: [0.5; 3],
        rotational_damping: [20.0; 3],
    };
    // The first fill sizes the message.
    let plan = planner
        .solve(&PlannerInput {
            pose: &[0.5, 0.0, 0.4],
            velocity: &[0.0; 3],
            belief: &[0.4, 0.6],
            mass: &[10.0; 3],
            damping: &[800.0; 3],
        })
        .unwrap()
        .clone();
    msg.fill(&plan, &ctx(0));
    let mut latency = LatencyEstimator::new(0.002, 15, 0.1);
    let mut clock = RobotClock::new();
    let before = comanip_alloc_counter::this_thread();
    for i in 1..500u64 {
        let mut pose = [0.5, 0.0, 0.4];
        let mut vel = [0.01, 0.0, 0.0];
        predict_state(
            &mut pose,
            &mut vel,
            &[8.0, 0.0, 0.0],
            &[0.0; 3],
            &[10.0; 3],
            &[800.0; 3],
            Integrator::Implicit,
            latency.estimate_s(),
            0.001,
        );
        clock.observe(i * 1_000_000, i * 100_000);
        let now = clock.now(i * 1_000_000, i * 100_000, i * 100_000 + 50_000, 100_000_000);
        latency.observe((now - i * 1_000_000) as f64 * 1e-9);
        msg.fill(&plan, &ctx(i));
    }
    let after = comanip_alloc_counter::this_thread();
    // Validation (protocol crate) formats field names, so it runs outside the counted loop.
    comanip_protocol::Validate::validate(msg.message()).unwrap();
    assert_eq!(msg.message().plan_id, 499);
    assert_eq!(after - before, 0, "the per-solve service work allocated");
}
