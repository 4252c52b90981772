//! Every analytic derivative of the GP part against central finite differences: the likelihood gradient
//! w.r.t. the hyperparameters (fitting, section 3.1.1) and the prediction's pose derivatives (eq. 2).
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use comanip_models::{
    ForceModel, ForcePrediction, GpForceModel, HingeSide, Hyperparameters, MeanFunction, ModelSet, NllData,
    ScalarGp, SplitMix64, negative_log_likelihood, negative_log_likelihood_profiled,
};

fn data(rng: &mut SplitMix64, d: usize, m: usize) -> (Vec<f64>, Vec<f64>) {
    let x: Vec<f64> = (0..m * d).map(|_| 0.3 * rng.next_f64() - 0.15).collect();
    let y: Vec<f64> = x
        .chunks(d)
        .map(|p| 5.0 * (10.0 * p[0]).sin() + 800.0 * (-0.02 - p[d - 1]).max(0.0) + rng.next_normal())
        .collect();
    (x, y)
}

fn hinge(input: usize, side: HingeSide) -> MeanFunction {
    MeanFunction::Hinge {
        input,
        side,
        c1: 1.5,
        c2: 700.0,
        c3: -0.02,
        smoothing: 0.0,
    }
}

fn set_c(mean: &MeanFunction, c1n: f64, c2n: f64) -> MeanFunction {
    match *mean {
        MeanFunction::Hinge {
            input,
            side,
            c3,
            smoothing,
            ..
        } => MeanFunction::Hinge {
            input,
            side,
            c1: c1n,
            c2: c2n,
            c3,
            smoothing,
        },
        MeanFunction::Zero => MeanFunction::Zero,
    }
}

#[test]
fn nll_gradient_matches_finite_differences() {
    let mut rng = SplitMix64::new(3);
    for (d, mean) in [
        (3, MeanFunction::Zero),
        (3, hinge(2, HingeSide::Below)),
        (6, hinge(5, HingeSide::Above)),
        (6, MeanFunction::Zero),
    ] {
        let (x, y) = data(&mut rng, d, 30);
        let data = NllData::new(d, x, y).unwrap();
        let mut theta: Vec<f64> = (0..d).map(|k| (0.08 + 0.03 * k as f64).ln()).collect();
        theta.push(1.3f64.ln());
        theta.push(0.7f64.ln());
        let v = negative_log_likelihood(&data, &theta, &mean).unwrap();
        for i in 0..theta.len() {
            let h = 1e-6;
            let mut tp = theta.clone();
            tp[i] += h;
            let mut tm = theta.clone();
            tm[i] -= h;
            let fd = (negative_log_likelihood(&data, &tp, &mean).unwrap().nll
                - negative_log_likelihood(&data, &tm, &mean).unwrap().nll)
                / (2.0 * h);
            assert!(
                (fd - v.grad[i]).abs() <= 1e-6 * fd.abs().max(1.0),
                "d={d} theta[{i}]: {} vs fd {fd}",
                v.grad[i]
            );
        }
        if let MeanFunction::Hinge { c1, c2, .. } = mean {
            assert_eq!(v.grad.len(), d + 4);
            for (i, h) in [(0usize, 1e-5), (1, 1e-2)] {
                let (p, m) = if i == 0 {
                    ((c1 + h, c2), (c1 - h, c2))
                } else {
                    ((c1, c2 + h), (c1, c2 - h))
                };
                let fp = negative_log_likelihood(&data, &theta, &set_c(&mean, p.0, p.1))
                    .unwrap()
                    .nll;
                let fm = negative_log_likelihood(&data, &theta, &set_c(&mean, m.0, m.1))
                    .unwrap()
                    .nll;
                let fd = (fp - fm) / (2.0 * h);
                let g = v.grad[d + 2 + i];
                assert!(
                    (fd - g).abs() <= 1e-5 * fd.abs().max(1.0),
                    "d={d} c{}: {g} vs fd {fd}",
                    i + 1
                );
            }
        }
    }
}

#[test]
fn profiled_nll_is_the_optimum_over_c_and_its_gradient_is_exact() {
    let mut rng = SplitMix64::new(11);
    let (x, y) = data(&mut rng, 3, 40);
    let data = NllData::new(3, x, y).unwrap();
    let theta = vec![0.1f64.ln(), 0.1f64.ln(), 0.1f64.ln(), 0.0, 1.0f64.ln()];
    let mean = hinge(2, HingeSide::Below);
    let p = negative_log_likelihood_profiled(&data, &theta, &mean).unwrap();
    // At the profiled c the full gradient w.r.t. c vanishes and the value is not beaten by nearby c.
    let full = negative_log_likelihood(&data, &theta, &set_c(&mean, p.c[0], p.c[1])).unwrap();
    assert!((full.nll - p.nll).abs() < 1e-9);
    assert!(
        full.grad[5].abs() < 1e-6 && full.grad[6].abs() < 1e-6 * p.c[1].abs().max(1.0),
        "{:?}",
        full.grad
    );
    for (dc1, dc2) in [(0.1, 0.0), (-0.1, 0.0), (0.0, 10.0), (0.0, -10.0)] {
        let other =
            negative_log_likelihood(&data, &theta, &set_c(&mean, p.c[0] + dc1, p.c[1] + dc2)).unwrap();
        assert!(other.nll > p.nll);
    }
    for i in 0..theta.len() {
        let h = 1e-6;
        let mut tp = theta.clone();
        tp[i] += h;
        let mut tm = theta.clone();
        tm[i] -= h;
        let fd = (negative_log_likelihood_profiled(&data, &tp, &mean).unwrap().nll
            - negative_log_likelihood_profiled(&data, &tm, &mean).unwrap().nll)
            / (2.0 * h);
        assert!(
            (fd - p.grad[i]).abs() <= 1e-6 * fd.abs().max(1.0),
            "theta[{i}]: {} vs fd {fd}",
            p.grad[i]
        );
    }
}

fn model(rng: &mut SplitMix64, d: usize, m: usize) -> GpForceModel {
    let (x, _) = data(rng, d, m);
    let mut gps = Vec::new();
    for j in 0..d.min(3) {
        let y: Vec<f64> = x
            .chunks(d)
            .map(|p| 4.0 * (9.0 * p[j]).cos() + p[0] * 20.0 + rng.next_normal())
            .collect();
        let hyper = Hyperparameters {
            length_scales: (0..d).map(|k| 0.06 + 0.02 * ((k + j) % 3) as f64).collect(),
            signal_variance: 2.0 + j as f64,
            noise_variance: 0.5,
        };
        let mean = if j == 1 {
            hinge(d - 1, HingeSide::Below)
        } else {
            MeanFunction::Zero
        };
        gps.push(ScalarGp::new(d, x.clone(), y, hyper, mean).unwrap());
    }
    GpForceModel::new("m", gps).unwrap()
}

#[test]
fn prediction_derivatives_match_finite_differences() {
    let mut rng = SplitMix64::new(5);
    for d in [3usize, 6] {
        let model = model(&mut rng, d, 40);
        let o = model.output_dim();
        let mut out = ForcePrediction::zeros(d, o);
        let (mut op, mut om) = (out, out);
        for _ in 0..20 {
            let x: Vec<f64> = (0..d).map(|_| 0.3 * rng.next_f64() - 0.15).collect();
            // Keep clear of the hinge's kink, where the mean is not differentiable.
            if (x[d - 1] + 0.02).abs() < 1e-3 {
                continue;
            }
            model.predict_into(&x, &mut out);
            for j in 0..d {
                let h = 1e-6;
                let mut xp = x.clone();
                xp[j] += h;
                let mut xm = x.clone();
                xm[j] -= h;
                model.predict_into(&xp, &mut op);
                model.predict_into(&xm, &mut om);
                for i in 0..o {
                    let fd_mean = (op.mean[i] - om.mean[i]) / (2.0 * h);
                    let fd_var = (op.variance[i] - om.variance[i]) / (2.0 * h);
                    let tol = |v: f64| 1e-5 * v.abs().max(1.0);
                    assert!(
                        (fd_mean - out.mean_grad[i][j]).abs() < tol(fd_mean),
                        "d={d} dmean{i}/dx{j}"
                    );
                    assert!(
                        (fd_var - out.variance_grad[i][j]).abs() < tol(fd_var),
                        "d={d} dvar{i}/dx{j}"
                    );
                    for k in 0..d {
                        let fd_h = (op.mean_grad[i][k] - om.mean_grad[i][k]) / (2.0 * h);
                        assert!(
                            (fd_h - out.mean_hessian[i][j][k]).abs() < 1e-4 * fd_h.abs().max(1.0),
                            "d={d} d2mean{i}/dx{j}dx{k}: {} vs fd {fd_h}",
                            out.mean_hessian[i][j][k]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn variance_reverts_to_signal_variance_far_from_data_and_shrinks_near_it() {
    let mut rng = SplitMix64::new(9);
    let model = model(&mut rng, 3, 30);
    let far = model.try_predict(&[5.0, 5.0, 5.0]).unwrap();
    let near = model.try_predict(&model.dims()[0].inputs()[0..3]).unwrap();
    for i in 0..3 {
        let sf2 = model.dims()[i].hyperparameters().signal_variance;
        assert!((far.variance[i] - sf2).abs() < 1e-12);
        assert!(near.variance[i] < 0.5 * sf2);
    }
    assert!(model.try_predict(&[0.0, 0.0]).is_err());
    assert!(model.try_predict(&[0.0, f64::NAN, 0.0]).is_err());
    let mut out = ForcePrediction::zeros(3, 3);
    model.predict_into(&[0.0], &mut out);
    assert!(out.mean[0].is_nan());
}

#[test]
fn smoothed_hinge_is_differentiable_at_the_kink_and_close_to_the_hinge() {
    // A stiff contact (45 N/mm) below z = -0.34 m, smoothed over 0.1 mm.
    let (c1, c2, c3, w) = (0.5, 45_000.0, -0.34, 1e-4);
    let exact = MeanFunction::Hinge {
        input: 2,
        side: HingeSide::Below,
        c1,
        c2,
        c3,
        smoothing: 0.0,
    };
    let smooth = exact.with_smoothing(w);
    let mut worst_gap = 0.0f64;
    for i in 0..=200 {
        let z = c3 - 2e-3 + 2e-5 * i as f64;
        let x = [0.4, 0.0, z];
        let (m, k, dm, d2m) = smooth.eval2(&x);
        assert_eq!(k, 2);
        let h = 1e-8;
        let (mp, _, dmp, _) = smooth.eval2(&[0.4, 0.0, z + h]);
        let (mm, _, dmm, _) = smooth.eval2(&[0.4, 0.0, z - h]);
        let fd = (mp - mm) / (2.0 * h);
        let fd2 = (dmp - dmm) / (2.0 * h);
        assert!(
            (fd - dm).abs() <= 1e-5 * fd.abs().max(1.0),
            "z {z}: dm {dm} vs fd {fd}"
        );
        // Central differences of a slope of 45 kN/m with h = 1e-8 m round at about 1e-3 (N/m)/m; the
        // curvature peaks at c2 / (4 w) = 1.1e8 (N/m)/m.
        assert!((fd2 - d2m).abs() <= 1e-6 * c2 / w, "z {z}: d2m {d2m} vs fd {fd2}");
        // Above the exact hinge by at most c2 w ln 2 (at the kink), and the regressor matches the mean.
        let gap = m - exact.eval(&x).0;
        assert!(gap >= 0.0 && gap <= c2 * w * 2f64.ln() + 1e-9, "z {z}: gap {gap}");
        assert!((c1 + c2 * smooth.basis(&x) - m).abs() < 1e-9);
        if (z - c3).abs() > 10.0 * w {
            assert!(
                gap < 1e-3 * c2 * w,
                "z {z}: {gap} N from the hinge 10 widths from the kink"
            );
        }
        worst_gap = worst_gap.max(gap);
    }
    eprintln!(
        "smoothed hinge: largest gap to the exact hinge {worst_gap:.3} N (bound {:.3} N)",
        c2 * w * 2f64.ln()
    );
    // A model set smoothed this way keeps its predictions away from the kink and has the kink's curvature in
    // the mean Hessian.
    let mut rng = SplitMix64::new(3);
    let (x, _) = data(&mut rng, 3, 30);
    let y: Vec<f64> = x
        .chunks(3)
        .map(|p| exact.eval(p).0 + 0.1 * rng.next_normal())
        .collect();
    let hyper = Hyperparameters {
        length_scales: vec![0.1; 3],
        signal_variance: 1.0,
        noise_variance: 1.0,
    };
    let gp = ScalarGp::new(3, x, y, hyper, exact).unwrap();
    let set = ModelSet::new("base", "m", "N", vec![GpForceModel::new("a", vec![gp]).unwrap()]).unwrap();
    let smoothed = set.with_hinge_smoothing(w).unwrap();
    let mut a = ForcePrediction::zeros(3, 1);
    let mut b = a;
    set.modes()[0].predict_into(&[0.0, 0.0, c3 + 0.01], &mut a);
    smoothed.modes()[0].predict_into(&[0.0, 0.0, c3 + 0.01], &mut b);
    assert!(
        (a.mean[0] - b.mean[0]).abs() < 0.05,
        "{} vs {}",
        a.mean[0],
        b.mean[0]
    );
    smoothed.modes()[0].predict_into(&[0.0, 0.0, c3], &mut b);
    assert!((b.mean_hessian[0][2][2] - c2 / (4.0 * w)).abs() < 1e-3 * c2 / w);
    assert!(set.with_hinge_smoothing(-1.0).is_err());
}
