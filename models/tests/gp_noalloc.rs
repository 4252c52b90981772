//! `ForceModel::predict_into` of the GP model allocates nothing (it runs inside the planner's iteration).
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use comanip_models::{
    FitSettings, ForceModel, ForcePrediction, HingeSide, MeanSpec, SyntheticContact, fit_mode,
};

#[global_allocator]
static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;

#[test]
fn prediction_does_not_allocate() {
    let mut s = FitSettings::new(3, 3);
    s.means[2] = MeanSpec::Hinge {
        input: 2,
        side: Some(HingeSide::Below),
    };
    s.starts = 1;
    let model = fit_mode(
        "press",
        &SyntheticContact::default().demonstrations().unwrap(),
        &s,
    )
    .unwrap();
    let mut out = ForcePrediction::zeros(3, 3);
    let before = comanip_alloc_counter::this_thread();
    let mut acc = 0.0;
    for i in 0..1000 {
        let x = [0.45 + 1e-4 * i as f64, 0.0, -0.36 + 4e-5 * i as f64];
        model.predict_into(&x, &mut out);
        acc += out.mean[2] + out.variance[0];
    }
    let after = comanip_alloc_counter::this_thread();
    assert!(acc.is_finite());
    assert_eq!(after - before, 0, "predict_into allocated");
}
