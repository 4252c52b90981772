//! Evaluating the arm and decimating allocate nothing (the test thread's allocations, counted by
//! `comanip-alloc-counter`).

use comanip_ergonomics::{ArmEvaluator, Decimator};
use comanip_models::HumanArm;

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

#[test]
fn evaluation_does_not_allocate() {
    let e = ArmEvaluator::new(HumanArm::default(), [1.0; 4]);
    let mut d = Decimator::new(100.0);
    let mut acc = 0.0;
    let before = comanip_alloc_counter::this_thread();
    for i in 0..5000u64 {
        let s = i as f64 * 1e-3;
        if d.due(i * 1_000_000) {
            // In and out of reach.
            let snap = e.evaluate(&[1.0 - s * 0.2, 0.1, 0.4], &[2.0, 3.0, 10.0]);
            acc += snap.cost + snap.manipulability;
        }
    }
    let after = comanip_alloc_counter::this_thread();
    assert!(acc.is_finite() && acc > 0.0);
    assert_eq!(after - before, 0, "the arm evaluation allocated");
}
