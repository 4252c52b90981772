//! A counting allocator proves that `Driver::tick`, `PlanBuffer::load` and `Driver::offer_plan` allocate nothing.

use comanip_driver::{Config, Driver, PlanBuffer, StateInput, WrenchInput};
use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::{Time, Wrench};

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

#[test]
fn tick_load_and_offer_allocate_nothing() {
    let config = Config::default();
    let mut driver = Driver::new(&config);
    let mut spare = PlanBuffer::boxed();
    let mut plan = ImpedancePlan {
        plan_id: 1,
        step_dt: 0.05,
        valid_for: 0.3,
        steps: vec![
            ImpedanceStep {
                force_reference: Wrench::from_array([3.0, 0.0, -2.0, 0.0, 0.0, 0.0]),
                mass: [20.0, 20.0, 20.0, 0.5, 0.5, 0.5],
                damping: [1000.0, 1000.0, 1000.0, 10.0, 10.0, 10.0],
            };
            5
        ],
        ..ImpedancePlan::default()
    };
    let mut position = [0.7, 0.0, 0.5];
    // Warm up (first tick initialises), then count over ticks covering MPC, fallback and hold.
    let before = comanip_alloc_counter::this_thread();
    let mut t = 1_000_000_000u64;
    for k in 0..5000u64 {
        t += 1_000_000;
        if k % 100 == 0 && k < 2500 {
            plan.plan_id += 1;
            plan.header.stamp = Time::from_nanos(t);
            spare.load(&plan, &config).expect("valid plan");
            driver.offer_plan(&mut spare, t).expect("accepted");
        }
        let state = StateInput {
            stamp_ns: t,
            position,
            orientation: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
        };
        let wrench_stamp = if (4000..4100).contains(&k) {
            t - 50_000_000
        } else {
            t
        };
        let wrench = WrenchInput {
            stamp_ns: wrench_stamp,
            wrench: [15.0 * ((k as f64) * 0.01).sin(), 5.0, -3.0, 0.1, 0.0, 0.0],
        };
        let command = driver.tick(&state, Some(&wrench)).expect("valid state");
        position = command.position;
        std::hint::black_box(driver.snapshot());
    }
    let after = comanip_alloc_counter::this_thread();
    assert_eq!(after - before, 0, "allocations in 5000 ticks");
    assert!(driver.snapshot().plans_accepted >= 25);
}
