//! Disturbance cost (eqs. 16-17): Lyapunov route vs closed form vs a numerical frequency integral.
#![allow(clippy::needless_range_loop)]
use comanip_models::{DisturbanceModel, h2_free_closed_form, h2_norm_squared};

const MODEL: DisturbanceModel = DisturbanceModel {
    alpha: 3.0,
    cutoff: 7.0,
};

/// `(1/pi) int_0^inf |X(jw)|^2 dw` with `X = alpha s / ((M s^2 + D s + K)(s + w))`, substituting w = tan(t).
fn frequency_integral(m: f64, d: f64, k: f64) -> f64 {
    let n = 400_000;
    let mut sum = 0.0;
    for i in 0..n {
        let t = (i as f64 + 0.5) / n as f64 * std::f64::consts::FRAC_PI_2;
        let om = t.tan();
        let jac = 1.0 / t.cos().powi(2);
        // |alpha j om|^2 / (|K - M om^2 + j D om|^2 |j om + w|^2)
        let num = (MODEL.alpha * om).powi(2);
        let den = ((k - m * om * om).powi(2) + (d * om).powi(2)) * (om * om + MODEL.cutoff.powi(2));
        sum += num / den * jac;
    }
    sum * std::f64::consts::FRAC_PI_2 / n as f64 / std::f64::consts::PI
}

#[test]
fn lyapunov_matches_closed_form_at_zero_stiffness() {
    for (m, d) in [(7.0, 500.0), (10.0, 1000.0), (20.0, 2000.0), (5.0, 50.0)] {
        let l = h2_norm_squared(&MODEL, m, d, 0.0).expect("valid");
        let c = h2_free_closed_form(&MODEL, m, d).expect("valid");
        let a = d / m;
        let paper = (MODEL.alpha / m).powi(2) / (2.0 * a * MODEL.cutoff * (a + MODEL.cutoff));
        assert!(
            (l.value - c.value).abs() < 1e-10 * c.value,
            "{} {}",
            l.value,
            c.value
        );
        assert!((paper - c.value).abs() < 1e-12 * c.value);
        assert!((l.d_mass - c.gradient[0]).abs() < 1e-8 * c.gradient[0].abs());
        assert!((l.d_damping - c.gradient[1]).abs() < 1e-8 * c.gradient[1].abs());
        assert!(l.d_stiffness.is_none());
    }
}

#[test]
fn lyapunov_matches_frequency_integral_with_stiffness() {
    for (m, d, k) in [(10.0, 800.0, 0.0), (10.0, 300.0, 5.0e3), (8.0, 100.0, 2.0e4)] {
        let l = h2_norm_squared(&MODEL, m, d, k).expect("valid");
        let f = frequency_integral(m, d, k);
        assert!(
            (l.value - f).abs() < 1e-5 * f,
            "m {m} d {d} k {k}: {} vs {f}",
            l.value
        );
    }
}

#[test]
fn gradients_match_finite_differences() {
    for (m, d, k) in [(10.0, 800.0, 0.0), (10.0, 300.0, 5.0e3), (8.0, 100.0, 2.0e4)] {
        let l = h2_norm_squared(&MODEL, m, d, k).expect("valid");
        let h = 1e-5;
        let dm = (h2_norm_squared(&MODEL, m + h, d, k).expect("v").value
            - h2_norm_squared(&MODEL, m - h, d, k).expect("v").value)
            / (2.0 * h);
        let dd = (h2_norm_squared(&MODEL, m, d + h, k).expect("v").value
            - h2_norm_squared(&MODEL, m, d - h, k).expect("v").value)
            / (2.0 * h);
        assert!((dm - l.d_mass).abs() < 1e-5 * dm.abs(), "{dm} {}", l.d_mass);
        assert!((dd - l.d_damping).abs() < 1e-5 * dd.abs(), "{dd} {}", l.d_damping);
        if k > 0.0 {
            let hk = 1e-2;
            let dk = (h2_norm_squared(&MODEL, m, d, k + hk).expect("v").value
                - h2_norm_squared(&MODEL, m, d, k - hk).expect("v").value)
                / (2.0 * hk);
            let an = l.d_stiffness.expect("K > 0");
            assert!((dk - an).abs() < 1e-5 * dk.abs(), "{dk} {an}");
        }
    }
    // Closed-form Hessian by differencing the closed-form gradient.
    let (m, d) = (12.0, 900.0);
    let c = h2_free_closed_form(&MODEL, m, d).expect("valid");
    let h = 1e-4;
    let gm = h2_free_closed_form(&MODEL, m + h, d).expect("v").gradient;
    let gd = h2_free_closed_form(&MODEL, m, d + h).expect("v").gradient;
    for r in 0..2 {
        assert!(((gm[r] - c.gradient[r]) / h - c.hessian[r][0]).abs() < 1e-4 * c.hessian[r][0].abs());
        assert!(((gd[r] - c.gradient[r]) / h - c.hessian[r][1]).abs() < 1e-4 * c.hessian[r][1].abs());
    }
    let det = c.hessian[0][0] * c.hessian[1][1] - c.hessian[0][1] * c.hessian[1][0];
    assert!(c.hessian[0][0] > 0.0 && det > 0.0, "convex");
    // More mass or damping rejects the disturbance better.
    assert!(c.gradient[0] < 0.0 && c.gradient[1] < 0.0);
}

#[test]
fn bad_parameters_are_errors() {
    assert!(h2_norm_squared(&MODEL, 0.0, 1.0, 0.0).is_err());
    assert!(h2_norm_squared(&MODEL, 1.0, -1.0, 0.0).is_err());
    assert!(h2_norm_squared(&MODEL, 1.0, 1.0, f64::NAN).is_err());
    assert!(
        h2_free_closed_form(
            &DisturbanceModel {
                alpha: 1.0,
                cutoff: 0.0
            },
            1.0,
            1.0
        )
        .is_err()
    );
}
