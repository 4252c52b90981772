//! Chance-constraint margin (eq. 18) and stiffness estimate (eq. 19).
#![allow(clippy::needless_range_loop)]
use comanip_models::{
    ChanceQuantile, ForcePrediction, chance_margin, contact_stiffness, contact_stiffness_gradient, erfinv,
    normal_quantile,
};

#[test]
fn erfinv_inverts_erf() {
    for i in -999..=999 {
        let y = i as f64 / 1000.0;
        let x = erfinv(y);
        assert!((libm::erf(x) - y).abs() < 1e-15, "{y}");
    }
    let x = erfinv(1.0 - 1e-12);
    assert!((libm::erfc(x) / 1e-12 - 1.0).abs() < 1e-3, "{x}");
    assert_eq!(erfinv(1.0), f64::INFINITY);
    assert!(erfinv(1.5).is_nan());
}

#[test]
fn gaussian_quantile_values() {
    // Known quantiles of the standard normal.
    assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-12);
    assert!((normal_quantile(0.8) - 0.841_621_233_572_914_2).abs() < 1e-12);
    assert!(normal_quantile(0.5).abs() < 1e-15);
    let g = ChanceQuantile::Gaussian { epsilon: 0.2 }.kappa();
    assert!((g - 0.841_621_233_572_914_2).abs() < 1e-12);
    // The authors' variant with their p = 0.2 is a much smaller margin.
    let au = ChanceQuantile::AuthorsErfinv { p: 0.2 }.kappa();
    assert!((au - 0.179_143_454_621_291_7).abs() < 1e-12, "{au}");
    // Margin: satisfied iff mean <= bound - kappa sigma.
    assert!(chance_margin(11.0, 4.0, 11.8, g) < 0.0);
    assert!((chance_margin(5.0, 4.0, 11.8, g) - (11.8 - 2.0 * g - 5.0)).abs() < 1e-14);
}

#[test]
fn gaussian_margin_gives_the_probability() {
    // Monte-Carlo-free check: P(f < bound) at the margin equals 1 - eps via erf.
    for eps in [0.01, 0.1, 0.3] {
        let k = ChanceQuantile::Gaussian { epsilon: eps }.kappa();
        let (sigma, bound) = (3.0, 12.0);
        let mu = bound - k * sigma;
        let p = 0.5 * (1.0 + libm::erf((bound - mu) / (sigma * std::f64::consts::SQRT_2)));
        assert!((p - (1.0 - eps)).abs() < 1e-12);
    }
}

#[test]
fn stiffness_is_the_mean_slope_magnitude() {
    let mut p = ForcePrediction::zeros(3, 3);
    p.mean_grad[2][2] = -30_000.0;
    p.mean_hessian[2][2] = [1.0, 2.0, 3.0, 0.0, 0.0, 0.0];
    assert_eq!(contact_stiffness(&p, 2), 30_000.0);
    let mut g = [0.0; 3];
    contact_stiffness_gradient(&p, 2, &mut g);
    assert_eq!(g, [-1.0, -2.0, -3.0]);
}
