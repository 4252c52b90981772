//! Fitting (section 3.1.1): a known contact hinge (eq. 3) is recovered from noisy synthetic demonstrations.
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use comanip_models::{
    Demonstration, FitSettings, ForceModel, GpError, HingeSide, Hyperparameters, MeanFunction, MeanSpec,
    SplitMix64, Subsampling, SyntheticContact, fit_dimension, fit_mode, subsample_even,
    subsample_greedy_variance,
};

fn hinge_of(model: &comanip_models::GpForceModel) -> (HingeSide, f64, f64, f64) {
    match *model.dims()[2].mean_function() {
        MeanFunction::Hinge { side, c1, c2, c3, .. } => (side, c1, c2, c3),
        MeanFunction::Zero => panic!("z has no hinge"),
    }
}

fn contact_settings(side: Option<HingeSide>, subsampling: Subsampling) -> FitSettings {
    let mut s = FitSettings::new(3, 3);
    s.means[2] = MeanSpec::Hinge { input: 2, side };
    s.subsampling = subsampling;
    s
}

#[test]
fn recovers_a_45_n_per_mm_contact_at_minus_0_34_m() {
    // 3 demos x 1500 samples, noise 3.5 N; force ON the tool: +45000 * max(0, -0.34 - z).
    let spec = SyntheticContact::default();
    let demos = spec.demonstrations().unwrap();
    assert_eq!(demos.len(), 3);
    assert_eq!(demos[0].len(), 1500);
    for subsampling in [Subsampling::Even, Subsampling::GreedyVariance] {
        let model = fit_mode(
            "contact",
            &demos,
            &contact_settings(Some(HingeSide::Below), subsampling),
        )
        .unwrap();
        let (side, c1, c2, c3) = hinge_of(&model);
        eprintln!(
            "{subsampling:?}: c1 {c1:.2} N, c2 {c2:.0} N/m, c3 {c3:.5} m, {:?}",
            model.dims()[2].hyperparameters()
        );
        assert_eq!(side, HingeSide::Below);
        assert!((c3 - -0.34).abs() < 0.005, "{subsampling:?}: kink {c3} m");
        assert!((c2 - 45_000.0).abs() < 4_500.0, "{subsampling:?}: slope {c2} N/m");
        assert!(c1.abs() < 10.0, "{subsampling:?}: offset {c1} N");
        // The prediction then pushes back in contact and is near zero in free space.
        let inside = model.try_predict(&[0.47, 0.0, -0.341]).unwrap();
        let free = model.try_predict(&[0.47, 0.0, -0.32]).unwrap();
        assert!(
            inside.mean[2] > 20.0 && inside.mean[2] < 70.0,
            "{}",
            inside.mean[2]
        );
        assert!(free.mean[2].abs() < 8.0, "{}", free.mean[2]);
        assert!(
            inside.mean_grad[2][2] < -30_000.0,
            "contact stiffness dF/dz {}",
            inside.mean_grad[2][2]
        );
        assert_eq!(model.training_points(), 50);
    }
}

#[test]
fn hinge_side_and_sign_are_found_automatically() {
    // The other sign convention (force the tool exerts on the surface) and an automatic side choice.
    let spec = SyntheticContact {
        sign: -1.0,
        seed: 4,
        ..SyntheticContact::default()
    };
    let demos = spec.demonstrations().unwrap();
    let model = fit_mode("contact", &demos, &contact_settings(None, Subsampling::Even)).unwrap();
    let (side, _, c2, c3) = hinge_of(&model);
    assert_eq!(side, HingeSide::Below);
    assert!((c3 - -0.34).abs() < 0.005, "kink {c3}");
    assert!((c2 + 45_000.0).abs() < 4_500.0, "slope {c2}");
}

#[test]
fn zero_mean_fit_finds_the_noise_level_and_beats_the_prior_start() {
    let mut rng = SplitMix64::new(21);
    let m = 60;
    let x: Vec<f64> = (0..m * 3).map(|_| 0.4 * rng.next_f64()).collect();
    let y: Vec<f64> = x
        .chunks(3)
        .map(|p| 10.0 * (8.0 * p[0]).sin() + 2.0 * rng.next_normal())
        .collect();
    let s = FitSettings::new(3, 1);
    let gp = fit_dimension(3, x, y, &MeanSpec::Zero, &s).unwrap();
    let h = gp.hyperparameters();
    eprintln!("{h:?}");
    // True noise variance 4 N^2; the fit should land within a factor 2.5 despite the prior at 13.
    assert!(h.noise_variance > 1.6 && h.noise_variance < 10.0, "{h:?}");
    assert!(
        h.signal_variance > 10.0,
        "the sin of amplitude 10 needs signal variance: {h:?}"
    );
    // Irrelevant inputs (y does not depend on x2, x3) get longer length scales than the relevant one.
    assert!(
        h.length_scales[0] < h.length_scales[1] && h.length_scales[0] < h.length_scales[2],
        "{h:?}"
    );
}

#[test]
fn subsampling_even_and_greedy() {
    assert_eq!(subsample_even(10, 4), vec![0, 3, 6, 9]);
    assert_eq!(subsample_even(3, 5), vec![0, 1, 2]);
    // Greedy by variance: a long pause at one pose gets few points, the spread-out part many.
    let mut poses = Vec::new();
    for i in 0..100 {
        poses.extend_from_slice(&[i as f64 * 0.01, 0.0, 0.0]);
    }
    for _ in 0..900 {
        poses.extend_from_slice(&[0.0, 0.5, 0.0]);
    }
    let hyper = Hyperparameters {
        noise_variance: 1e-3,
        ..Hyperparameters::typical(3)
    };
    let picks = subsample_greedy_variance(&poses, 3, 20, &hyper);
    assert_eq!(picks.len(), 20);
    let in_pause = picks.iter().filter(|&&i| i >= 100).count();
    assert_eq!(in_pause, 1, "{picks:?}");
    let even = subsample_even(1000, 20);
    assert!(even.iter().filter(|&&i| i >= 100).count() >= 17);
}

#[test]
fn bad_settings_and_data_are_typed_errors() {
    let mut s = FitSettings::new(3, 3);
    s.points = 1000;
    assert!(matches!(s.validate(), Err(GpError::InvalidSetting { ref field, .. }) if field == "fit.points"));
    let mut s = FitSettings::new(3, 3);
    s.means.pop();
    assert!(matches!(s.validate(), Err(GpError::ShapeMismatch { .. })));
    let mut s = FitSettings::new(3, 3);
    s.means[0] = MeanSpec::Hinge { input: 3, side: None };
    let e = s.validate().unwrap_err();
    assert!(e.to_string().contains("fit.means[0].input"), "{e}");
    let mut s = FitSettings::new(3, 3);
    s.priors.noise_variance = -1.0;
    assert!(
        s.validate()
            .unwrap_err()
            .to_string()
            .contains("fit.priors.noise_variance")
    );

    let mut d = Demonstration::new(3, 3).unwrap();
    assert!(d.push(&[0.0, 0.0], &[0.0, 0.0, 0.0]).is_err());
    assert!(d.push(&[0.0, f64::NAN, 0.0], &[0.0, 0.0, 0.0]).is_err());
    d.push(&[0.0, 0.0, 0.0], &[0.0, 0.0, 0.0]).unwrap();
    assert!(matches!(
        fit_mode("m", &[d], &FitSettings::new(3, 3)),
        Err(GpError::NotEnoughData { .. })
    ));
    let d6 = Demonstration::new(6, 3).unwrap();
    assert!(matches!(
        fit_mode("m", &[d6], &FitSettings::new(3, 3)),
        Err(GpError::ShapeMismatch { .. })
    ));
}

#[test]
fn six_dimensional_pose_fit_predicts() {
    let mut rng = SplitMix64::new(8);
    let mut d = Demonstration::new(6, 3).unwrap();
    for i in 0..600 {
        let t = i as f64 / 600.0;
        let pose = [
            0.4 + 0.1 * t,
            0.05 * t,
            0.2 - 0.05 * t,
            0.1 * t,
            -0.05 * t,
            0.2 * (3.0 * t).sin(),
        ];
        let f = [
            5.0 * (6.0 * t).sin() + rng.next_normal(),
            rng.next_normal(),
            -3.0 + rng.next_normal(),
        ];
        d.push(&pose, &f).unwrap();
    }
    let model = fit_mode("six", &[d], &FitSettings::new(6, 3)).unwrap();
    assert_eq!(model.input_dim(), 6);
    let p = model
        .try_predict(&[0.45, 0.025, 0.175, 0.05, -0.025, 0.2 * 1.5f64.sin()])
        .unwrap();
    assert!((p.mean[0] - 5.0 * 3.0f64.sin()).abs() < 2.0, "{}", p.mean[0]);
    assert!(p.variance.iter().take(3).all(|v| v.is_finite() && *v >= 0.0));
}

#[test]
fn recovers_the_papers_three_stiffnesses_over_seeds() {
    // Section 5.4: 15, 45 and 126 N/mm; several noise seeds each.
    for stiffness in [15_000.0f64, 45_000.0, 126_000.0] {
        for seed in [10, 11, 12] {
            // Keep the peak force in the range of the experiments (about 50-150 N).
            let penetration = (90.0 / stiffness).min(0.004);
            let spec = SyntheticContact {
                stiffness,
                seed,
                penetration,
                ..SyntheticContact::default()
            };
            let demos = spec.demonstrations().unwrap();
            let model = fit_mode(
                "contact",
                &demos,
                &contact_settings(Some(HingeSide::Below), Subsampling::Even),
            )
            .unwrap();
            let (_, _, c2, c3) = hinge_of(&model);
            assert!((c3 - -0.34).abs() < 0.005, "k={stiffness} seed={seed}: kink {c3}");
            assert!(
                (c2 - stiffness).abs() < 0.1 * stiffness,
                "k={stiffness} seed={seed}: slope {c2}"
            );
        }
    }
}

#[test]
fn the_length_scale_floor_holds_where_the_data_would_shrink_it() {
    // One straight path along x, a centimetre wide, with a sharp turn of the force at x = 0.15 m: the
    // likelihood shrinks a length scale below 2 cm.
    let mut rng = SplitMix64::new(3);
    let (mut inputs, mut targets) = (Vec::new(), Vec::new());
    for i in 0..50 {
        let x = 0.3 * i as f64 / 49.0;
        inputs.extend([x, 0.01 * (rng.next_f64() - 0.5), 0.01 * (rng.next_f64() - 0.5)]);
        targets.push(20.0 * ((x - 0.15) / 0.002).tanh() + 0.3 * (rng.next_f64() - 0.5));
    }
    let fit = |floor: f64| {
        let mut s = FitSettings::new(3, 1);
        s.priors.length_scale_min = floor;
        fit_dimension(3, inputs.clone(), targets.clone(), &MeanSpec::Zero, &s)
            .unwrap()
            .hyperparameters()
            .length_scales
            .clone()
    };
    let free = fit(0.0);
    let floored = fit(0.02);
    eprintln!("length scales without a floor {free:?}, with a 0.02 m floor {floored:?}");
    assert!(
        free.iter().any(|&l| l < 0.02),
        "the free fit shrinks a length scale: {free:?}"
    );
    assert!(floored.iter().all(|&l| l >= 0.02), "{floored:?}");

    let mut s = FitSettings::new(3, 3);
    for bad in [-0.01, f64::NAN, 0.1, 1.0] {
        s.priors.length_scale_min = bad;
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("fit.priors.length_scale_min"), "{e}");
    }
}
