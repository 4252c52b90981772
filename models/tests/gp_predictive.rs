//! The predictive variance (`sigma_n^2 + sigma_f^2 - k_*^T K_y^-1 k_*`) against the latent one of eq. 2.
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use comanip_models::{
    ForceModel, ForcePrediction, GpForceModel, HingeSide, Hyperparameters, MeanFunction, ModelSet, ScalarGp,
    SplitMix64,
};

fn gp(noise: f64) -> ScalarGp {
    let mut rng = SplitMix64::new(11);
    let x: Vec<f64> = (0..40 * 3).map(|_| 0.2 * rng.next_f64() - 0.1).collect();
    let y: Vec<f64> = x
        .chunks(3)
        .map(|p| 4.0 * (8.0 * p[0]).sin() + rng.next_normal())
        .collect();
    let hyper = Hyperparameters {
        length_scales: vec![0.1, 0.1, 0.1],
        signal_variance: 1.2,
        noise_variance: noise,
    };
    let mean = MeanFunction::Hinge {
        input: 2,
        side: HingeSide::Below,
        c1: 0.5,
        c2: 3.0e4,
        c3: -0.05,
        smoothing: 0.0,
    };
    ScalarGp::new(3, x, y, hyper, mean).unwrap()
}

#[test]
fn predictive_variance_adds_the_noise_variance_and_nothing_else() {
    let noise = 13.0;
    let latent = GpForceModel::new("a", vec![gp(noise), gp(noise), gp(noise)]).unwrap();
    let set = ModelSet::new("base", "m", "N", vec![latent]).unwrap();
    let predictive = set.with_predictive_variance(true);
    assert!(
        predictive.modes()[0]
            .dims()
            .iter()
            .all(ScalarGp::predictive_variance)
    );
    assert!(!set.modes()[0].dims()[0].predictive_variance());
    // Smoothing the hinge rebuilds the GPs: the flag survives it.
    let smoothed = predictive.with_hinge_smoothing(5e-4).unwrap();
    assert!(
        smoothed.modes()[0]
            .dims()
            .iter()
            .all(ScalarGp::predictive_variance)
    );
    let (mut a, mut b) = (ForcePrediction::zeros(3, 3), ForcePrediction::zeros(3, 3));
    for x in [[0.0, 0.0, 0.0], [0.05, -0.02, 0.01], [0.5, 0.5, 0.5]] {
        set.modes()[0].predict_into(&x, &mut a);
        predictive.modes()[0].predict_into(&x, &mut b);
        for i in 0..3 {
            assert!((b.variance[i] - a.variance[i] - noise).abs() < 1e-9, "{x:?} {i}");
            assert!(a.variance[i] <= 1.2 + 1e-9);
            assert_eq!(a.mean[i], b.mean[i]);
            assert_eq!(a.variance_grad[i], b.variance_grad[i]);
        }
    }
    // Far from the data the predictive variance is the prior's sigma_f^2 + sigma_n^2.
    predictive.modes()[0].predict_into(&[0.5, 0.5, 0.5], &mut b);
    assert!((b.variance[0] - (1.2 + noise)).abs() < 1e-6, "{}", b.variance[0]);
    // And switching it off again gives the latent variance back.
    let back = predictive.with_predictive_variance(false);
    back.modes()[0].predict_into(&[0.0, 0.0, 0.0], &mut b);
    set.modes()[0].predict_into(&[0.0, 0.0, 0.0], &mut a);
    assert_eq!(a.variance, b.variance);
}
