//! A counting allocator proves that `Driver::tick`, `PlanBuffer::load` and `Driver::offer_plan` allocate nothing.

mod common;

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

/// The safety paths allocate nothing either: the wall-clock watchdogs, a wrench stamped ahead, a state stamped
/// in the future, a clock reset, compliance above the quasi-static limit, a transient stop and its release, and
/// the status window.
#[test]
fn the_safety_paths_allocate_nothing() {
    use comanip_driver::{InputWatch, fault};
    use comanip_protocol::msgs::DriverMode;
    let config = Config::default();
    let mut driver = Driver::new(&config);
    let mut spare = PlanBuffer::boxed();
    let mut plan = common::test_plan(1, 0, 5);
    let mut position = [0.7, 0.0, 0.5];
    let mut seen = 0u32;
    let before = comanip_alloc_counter::this_thread();
    let mut t = 1_000_000_000u64;
    let mut wrench_wall = 0u64;
    for k in 0..6000u64 {
        let wall = k * 1_000_000;
        t += 1_000_000;
        // A reset of the robot clock at k = 3000: it starts again at 1 ms.
        if k == 3000 {
            t = 1_000_000;
        }
        if k.is_multiple_of(10) {
            plan.plan_id += 1;
            plan.header.stamp = Time::from_nanos(t);
            spare.load(&plan, &config).expect("valid plan");
            let _ = driver.offer_plan(&mut spare, t);
        }
        // One state stamped far in the future at k = 1500.
        let stamp = if k == 1500 { t + 1_000_000_000_000 } else { t };
        let state = StateInput {
            stamp_ns: stamp,
            position,
            orientation: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
        };
        let force = match k {
            500..700 => 150.0,   // compliant
            1000..1020 => 300.0, // transient stop, released a second later
            _ => 5.0,
        };
        let ahead = if (4000..4050).contains(&k) { 50_000_000 } else { 0 };
        let silent = (5000..5100).contains(&k);
        if !silent {
            wrench_wall = wall;
        }
        let wrench = WrenchInput {
            stamp_ns: t + ahead,
            wrench: [force, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let watch = InputWatch {
            state_gap_s: Some(1e-3),
            wrench_age_s: Some((wall - wrench_wall) as f64 * 1e-9),
            states_since_wrench: if silent { 1 + (k - 5000) as u32 } else { 1 },
            plan_age_s: Some((wall % 10_000_000) as f64 * 1e-9),
        };
        let command = driver
            .tick_watched(&state, Some(&wrench), &watch)
            .expect("valid state");
        position = command.position;
        seen |= driver.snapshot().faults;
        if k.is_multiple_of(20) {
            std::hint::black_box(driver.take_window());
        }
        std::hint::black_box(driver.mode() == DriverMode::Compliant);
    }
    let after = comanip_alloc_counter::this_thread();
    assert_eq!(after - before, 0, "allocations in 6000 ticks");
    for bit in [
        fault::FORCE_QUASI_STATIC,
        fault::FORCE_TRANSIENT,
        fault::PROTECTIVE_STOP,
        fault::STATE_STAMP_FUTURE,
        fault::CLOCK_RESET,
        fault::WRENCH_STAMP_AHEAD,
        fault::WRENCH_SILENT,
    ] {
        assert_ne!(seen & bit, 0, "path {bit:#x} not covered");
    }
}
