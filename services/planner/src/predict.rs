//! Latency compensation: how late a plan arrives, and where the tool will be by then. Plain functions.

use comanip_models::Integrator;
use comanip_models::dynamics::{axis_coefficients, step_mean_axis};

/// Rolls the measured state forward by `horizon_s` with the admittance the driver renders (eq. 4 without
/// stiffness, `M a + D v = f - f_r`, integrated as the models crate does, eq. 5 with the implicit damping) under
/// the force `force` held constant (the latest measurement), in substeps of at most `substep_s`.
///
/// Every slice holds one entry per axis; `pose` and `velocity` are updated in place. A non-positive horizon
/// leaves the state as it is. Allocation-free.
#[allow(clippy::too_many_arguments)]
pub fn predict_state(
    pose: &mut [f64],
    velocity: &mut [f64],
    force: &[f64],
    force_reference: &[f64],
    mass: &[f64],
    damping: &[f64],
    integrator: Integrator,
    horizon_s: f64,
    substep_s: f64,
) {
    if horizon_s.is_nan() || substep_s.is_nan() || horizon_s <= 0.0 || substep_s <= 0.0 {
        return;
    }
    let steps = (horizon_s / substep_s).ceil().max(1.0) as usize;
    let dt = horizon_s / steps as f64;
    let axes = pose
        .len()
        .min(velocity.len())
        .min(force.len())
        .min(force_reference.len())
        .min(mass.len())
        .min(damping.len());
    for i in 0..axes {
        let c = axis_coefficients(mass[i], damping[i], dt, integrator);
        let (mut x, mut v) = (pose[i], velocity[i]);
        for _ in 0..steps {
            (x, v) = step_mean_axis(x, v, force[i], force_reference[i], &c, dt);
        }
        pose[i] = x;
        velocity[i] = v;
    }
}

/// The planner's latency in robot time: from a state's stamp to the publication of the plan made from it
/// (waiting for the state, predicting, solving, building the message). An exponential average of the
/// measurements, so one slow solve moves it only partly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyEstimator {
    estimate_s: f64,
    smoothing: f64,
    max_s: f64,
    measurements: u64,
}

impl LatencyEstimator {
    /// Starts at `initial_s`; each measurement moves the estimate by `smoothing` (in (0, 1]) of the difference;
    /// the estimate stays within `[0, max_s]`.
    pub fn new(initial_s: f64, smoothing: f64, max_s: f64) -> Self {
        let max_s = max_s.max(0.0);
        Self {
            estimate_s: initial_s.clamp(0.0, max_s),
            smoothing: smoothing.clamp(f64::MIN_POSITIVE, 1.0),
            max_s,
            measurements: 0,
        }
    }

    /// Adds a measured latency (s). Non-finite or negative measurements (a clock going backwards) are ignored.
    pub fn observe(&mut self, latency_s: f64) {
        if !latency_s.is_finite() || latency_s < 0.0 {
            return;
        }
        let l = latency_s.min(self.max_s);
        self.estimate_s += self.smoothing * (l - self.estimate_s);
        self.measurements += 1;
    }

    /// The current estimate (s).
    pub fn estimate_s(&self) -> f64 {
        self.estimate_s
    }

    /// Measurements so far.
    pub fn measurements(&self) -> u64 {
        self.measurements
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[allow(clippy::too_many_arguments)]
    fn predict(x: f64, v: f64, f: f64, fr: f64, m: f64, d: f64, h: f64, sub: f64) -> (f64, f64) {
        let (mut p, mut vel) = ([x], [v]);
        predict_state(
            &mut p,
            &mut vel,
            &[f],
            &[fr],
            &[m],
            &[d],
            Integrator::Implicit,
            h,
            sub,
        );
        (p[0], vel[0])
    }

    #[test]
    fn zero_horizon_is_the_identity() {
        assert_eq!(predict(0.3, 0.1, 5.0, 1.0, 10.0, 800.0, 0.0, 0.001), (0.3, 0.1));
        assert_eq!(predict(0.3, 0.1, 5.0, 1.0, 10.0, 800.0, -1.0, 0.001), (0.3, 0.1));
    }

    #[test]
    fn steady_velocity_moves_the_pose_forward() {
        // f - f_r = D v: the implicit integrator keeps v exactly, x moves by v * h.
        let (m, d, v) = (10.0, 800.0, 0.02);
        let (x, vh) = predict(0.5, v, d * v + 2.0, 2.0, m, d, 0.013, 0.001);
        assert!((vh - v).abs() < 1e-15);
        assert!((x - (0.5 + v * 0.013)).abs() < 1e-12, "{x}");
    }

    #[test]
    fn free_decay_approaches_the_continuous_solution() {
        // No force: v(t) = v0 exp(-D t / M), x(t) = x0 + v0 M / D (1 - exp(-D t / M)).
        let (m, d, v0, h): (f64, f64, f64, f64) = (10.0, 200.0, 0.1, 0.05);
        let k = d / m;
        let v_exact = v0 * (-k * h).exp();
        let x_exact = v0 / k * (1.0 - (-k * h).exp());
        let (x, v) = predict(0.0, v0, 0.0, 0.0, m, d, h, 1e-5);
        assert!((v - v_exact).abs() < 1e-4 * v0, "{v} vs {v_exact}");
        assert!((x - x_exact).abs() < 1e-4 * x_exact, "{x} vs {x_exact}");
        // Coarser substeps are still close (first order) and never overshoot into negative velocity.
        let (_, v_coarse) = predict(0.0, v0, 0.0, 0.0, m, d, h, 0.01);
        assert!(v_coarse > 0.0 && (v_coarse - v_exact).abs() < 0.1 * v0);
    }

    #[test]
    fn a_force_accelerates_towards_its_steady_velocity() {
        // From rest with 20 N on 1000 Ns/m: v -> 0.02 m/s, monotonically.
        let (m, d) = (10.0, 1000.0);
        let mut last = 0.0;
        for h in [0.001, 0.005, 0.02, 0.1] {
            let (_, v) = predict(0.0, 0.0, 20.0, 0.0, m, d, h, 0.001);
            assert!(v > last && v < 0.02 + 1e-12, "{h}: {v}");
            last = v;
        }
        assert!((last - 0.02).abs() < 1e-4);
    }

    #[test]
    fn axes_are_independent() {
        let mut p = [0.0, 1.0, 2.0];
        let mut v = [0.1, 0.0, -0.1];
        let f = [0.0, 10.0, 0.0];
        predict_state(
            &mut p,
            &mut v,
            &f,
            &[0.0; 3],
            &[10.0; 3],
            &[500.0, 500.0, 1000.0],
            Integrator::Implicit,
            0.01,
            0.001,
        );
        assert!(p[0] > 0.0 && v[0] > 0.0 && v[0] < 0.1);
        assert!(p[1] > 1.0 && v[1] > 0.0);
        assert!(p[2] < 2.0 && v[2] < 0.0 && v[2] > -0.1);
    }

    #[test]
    fn latency_estimate_tracks_and_is_bounded() {
        let mut l = LatencyEstimator::new(0.002, 0.2, 0.1);
        assert_eq!(l.estimate_s(), 0.002);
        for _ in 0..100 {
            l.observe(0.010);
        }
        assert!((l.estimate_s() - 0.010).abs() < 1e-9);
        // One outlier moves it by the smoothing only.
        l.observe(0.060);
        assert!((l.estimate_s() - 0.020).abs() < 1e-9);
        // Bounded, and nonsense is ignored.
        for _ in 0..100 {
            l.observe(5.0);
        }
        assert!((l.estimate_s() - 0.1).abs() < 1e-9);
        let n = l.measurements();
        l.observe(-0.01);
        l.observe(f64::NAN);
        assert_eq!(l.measurements(), n);
    }
}
