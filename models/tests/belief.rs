//! Belief over modes (eq. 12 corrected): picks the right mode quickly, recovers after a switch, gates small forces.
#![allow(clippy::needless_range_loop)]
use comanip_models::{Belief, BeliefSettings, ForcePrediction, log_likelihood};

fn prediction(mean: [f64; 3], var: f64) -> ForcePrediction {
    let mut p = ForcePrediction::zeros(3, 3);
    p.mean[..3].copy_from_slice(&mean);
    p.variance[..3].copy_from_slice(&[var; 3]);
    p
}

/// Deterministic pseudo-noise in [-1, 1].
fn noise(i: u64) -> f64 {
    let x = (i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
    2.0 * x - 1.0
}

#[test]
fn likelihood_is_the_corrected_gaussian() {
    let p = prediction([1.0, 2.0, 3.0], 3.0);
    let f = [2.0, 0.0, 3.5];
    let s = 3.0 + 1.0;
    let expected: f64 = f
        .iter()
        .zip([1.0f64, 2.0, 3.0])
        .map(|(fi, mi)| -0.5 * ((2.0 * std::f64::consts::PI * s).ln() + (fi - mi).powi(2) / s))
        .sum();
    assert!((log_likelihood(&f, &p, 1.0) - expected).abs() < 1e-14);
    // Larger residual, lower likelihood (the printed eq. 12 has this backwards).
    assert!(log_likelihood(&[10.0, 2.0, 3.0], &p, 1.0) < log_likelihood(&[1.0, 2.0, 3.0], &p, 1.0));
}

#[test]
fn picks_the_right_mode_and_recovers_after_a_switch() {
    // Mode 0: the person pushes +x; mode 1: -y.
    let preds = [
        prediction([8.0, 0.0, 0.0], 4.0),
        prediction([0.0, -8.0, 0.0], 4.0),
    ];
    let mut b = Belief::uniform(2, BeliefSettings::default()).expect("valid");
    let mut t = 0;
    let mut samples_to_decide = None;
    for k in 0..20 {
        let f = [8.0 + 2.0 * noise(t), 2.0 * noise(t + 1), 2.0 * noise(t + 2)];
        t += 3;
        assert!(b.update(&f, &preds).expect("two modes"));
        if samples_to_decide.is_none() && b.probability(0) > 0.95 {
            samples_to_decide = Some(k + 1);
        }
    }
    let n = samples_to_decide.expect("mode 0 chosen");
    assert!(n <= 3, "took {n} samples");
    // The floor keeps mode 1 recoverable: after the person switches goal it wins within a few samples.
    assert!(b.log_belief()[1] >= -8.0 - 1e-3, "{:?}", b.log_belief());
    let mut switched = None;
    for k in 0..20 {
        let f = [2.0 * noise(t), -8.0 + 2.0 * noise(t + 1), 2.0 * noise(t + 2)];
        t += 3;
        b.update(&f, &preds).expect("two modes");
        if switched.is_none() && b.probability(1) > 0.95 {
            switched = Some(k + 1);
        }
    }
    let s = switched.expect("recovered mode 1");
    assert!(s <= 5, "took {s} samples to switch");
    let sum: f64 = (0..2).map(|n| b.probability(n)).sum();
    assert!((sum - 1.0).abs() < 1e-12);
    assert_eq!(b.most_likely(), 1);
}

#[test]
fn small_forces_are_gated_and_bad_input_is_safe() {
    let preds = [
        prediction([8.0, 0.0, 0.0], 4.0),
        prediction([0.0, -8.0, 0.0], 4.0),
    ];
    let mut b = Belief::uniform(2, BeliefSettings::default()).expect("valid");
    assert!(!b.update(&[1.0, 1.0, 1.0], &preds).expect("ok"));
    assert!((b.probability(0) - 0.5).abs() < 1e-15);
    assert!(!b.update(&[f64::NAN, 0.0, 0.0], &preds).expect("ok"));
    assert!(b.update(&[10.0, 0.0, 0.0], &preds[..1]).is_err());
    assert!(Belief::uniform(0, BeliefSettings::default()).is_err());
    let bad = BeliefSettings {
        log_floor: 1.0,
        ..BeliefSettings::default()
    };
    assert!(Belief::uniform(2, bad).is_err());
    b.set_probabilities(&[1.0, 0.0]).expect("two modes");
    assert!(b.probability(1) > 0.0, "floored");
}
