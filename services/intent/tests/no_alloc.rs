//! The per-sample path of the estimator (pose, GP predictions of every mode, eq. 12 update, probabilities)
//! allocates nothing (the test thread's allocations, counted by `comanip-alloc-counter`).
#![allow(clippy::unwrap_used)] // Test fixtures fail loudly.

use comanip_intent::{IntentEstimator, pose_vector};
use comanip_models::{
    BeliefSettings, GpForceModel, Hyperparameters, MeanFunction, ModelSet, ScalarGp, SplitMix64,
};
use comanip_protocol::ros::{Point, Pose};

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

fn mode(name: &str, fy: f64) -> GpForceModel {
    let mut rng = SplitMix64::new(3);
    let inputs: Vec<f64> = (0..150).map(|_| rng.next_f64()).collect();
    let dims = [0.0, fy, 0.0]
        .iter()
        .map(|&f| {
            let h = Hyperparameters::typical(3);
            ScalarGp::new(3, inputs.clone(), vec![f; 50], h, MeanFunction::Zero).unwrap()
        })
        .collect();
    GpForceModel::new(name, dims).unwrap()
}

#[test]
fn per_sample_work_does_not_allocate() {
    let set = ModelSet::new(
        "base",
        "m",
        "N",
        vec![mode("a", 5.0), mode("b", -5.0), mode("c", 0.0)],
    )
    .unwrap();
    let mut e = IntentEstimator::from_model_set(&set, BeliefSettings::default(), true, 0.05).unwrap();
    let mut p = [0.0; 3];
    let mut updated = 0;
    let before = comanip_alloc_counter::this_thread();
    for i in 0..2000u64 {
        let s = i as f64 * 1e-3;
        let pose = Pose {
            position: Point::new(0.5 + 0.1 * s.sin(), 0.5, 0.5),
            ..Pose::default()
        };
        e.observe_state(i * 1_000_000, &pose_vector(&pose));
        let f = [1.0, 4.0 * (s * 3.0).cos(), 0.5, 0.0, 0.0, 0.0];
        updated += usize::from(e.observe_wrench(i * 1_000_000, &f).updated());
        e.probabilities_into(&mut p);
    }
    let after = comanip_alloc_counter::this_thread();
    assert!(updated > 500 && updated < 2000, "{updated}");
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    assert_eq!(after - before, 0, "the per-sample path allocated");
}
