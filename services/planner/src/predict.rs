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

/// Most measurements the latency estimate is taken over.
pub const MAX_LATENCY_WINDOW: usize = 64;

/// The planner's latency in robot time: from a state's stamp to the publication of the plan made from it
/// (waiting for the state, predicting, solving, building the message). The interquartile mean of the last
/// `window` measurements (the middle half of them, averaged): one slow solve does not move it, so the next plans
/// are not stamped far ahead of the robot clock (which a driver refuses) after a single outlier; a lasting change
/// is followed within about half a window; and measurements that come in two values (the robot clock advances in
/// whole cycles) average out rather than flip between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyEstimator {
    ring: [f64; MAX_LATENCY_WINDOW],
    window: usize,
    filled: usize,
    next: usize,
    estimate_s: f64,
    max_s: f64,
    measurements: u64,
}

impl LatencyEstimator {
    /// Starts at `initial_s`; the estimate is the interquartile mean of the last `window`
    /// (1..=[`MAX_LATENCY_WINDOW`]) measurements, within `[0, max_s]`.
    pub fn new(initial_s: f64, window: usize, max_s: f64) -> Self {
        let max_s = max_s.max(0.0);
        Self {
            ring: [0.0; MAX_LATENCY_WINDOW],
            window: window.clamp(1, MAX_LATENCY_WINDOW),
            filled: 0,
            next: 0,
            estimate_s: initial_s.clamp(0.0, max_s),
            max_s,
            measurements: 0,
        }
    }

    /// Adds a measured latency (s). Non-finite or negative measurements (a clock going backwards) are ignored.
    /// Allocation-free (it sorts a copy of the window on the stack).
    pub fn observe(&mut self, latency_s: f64) {
        if !latency_s.is_finite() || latency_s < 0.0 {
            return;
        }
        self.ring[self.next] = latency_s.min(self.max_s);
        self.next = (self.next + 1) % self.window;
        self.filled = (self.filled + 1).min(self.window);
        self.measurements += 1;
        let mut sorted = self.ring;
        let v = &mut sorted[..self.filled];
        v.sort_unstable_by(f64::total_cmp);
        // The interquartile mean: the middle half of the sorted window, averaged.
        let n = v.len();
        let cut = n / 4;
        let mid = &v[cut..n - cut];
        self.estimate_s = mid.iter().sum::<f64>() / mid.len() as f64;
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

/// The robot clock as seen from this machine: the newest robot state's stamp, advanced by the wall time since
/// it was received times the robot's rate (robot seconds per wall second: 1 on a real robot, the speed-up of a
/// simulation running faster than real time). It lets the planner tell how much robot time its work took even
/// when no new state has arrived since, instead of rounding the latency down to whole state periods.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotClock {
    anchor: Option<(u64, u64)>,
    rate: f64,
}

/// Wall time between two readings the rate is measured over, ns.
const RATE_BASELINE_NS: u64 = 20_000_000;

impl Default for RobotClock {
    fn default() -> Self {
        Self {
            anchor: None,
            rate: 1.0,
        }
    }
}

impl RobotClock {
    /// A clock at rate 1 until measured.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records a state stamped `stamp_ns` (robot clock) received at `received_ns` (wall clock).
    pub fn observe(&mut self, stamp_ns: u64, received_ns: u64) {
        match self.anchor {
            Some((s0, w0)) if received_ns >= w0 + RATE_BASELINE_NS && stamp_ns >= s0 => {
                let rate = (stamp_ns - s0) as f64 / (received_ns - w0) as f64;
                // Smoothed, and within sane bounds: a stalled or restarted stream must not stop or race the clock.
                self.rate += 0.2 * (rate.clamp(0.01, 1000.0) - self.rate);
                self.anchor = Some((stamp_ns, received_ns));
            }
            Some((s0, w0)) if stamp_ns < s0 || received_ns < w0 => {
                self.anchor = Some((stamp_ns, received_ns))
            }
            Some(_) => {}
            None => self.anchor = Some((stamp_ns, received_ns)),
        }
    }

    /// Robot seconds per wall second.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The robot time at wall time `wall_ns`, from the newest state (`stamp_ns`, received at `received_ns`),
    /// extrapolating at most `max_extrapolation_ns` of robot time (a silent stream does not run the clock away).
    pub fn now(&self, stamp_ns: u64, received_ns: u64, wall_ns: u64, max_extrapolation_ns: u64) -> u64 {
        let since = wall_ns.saturating_sub(received_ns) as f64 * self.rate;
        stamp_ns + (since as u64).min(max_extrapolation_ns)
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
    fn latency_estimate_is_robust_and_bounded() {
        let mut l = LatencyEstimator::new(0.002, 8, 0.1);
        assert_eq!(l.estimate_s(), 0.002);
        l.observe(0.010);
        assert_eq!(l.estimate_s(), 0.010);
        for _ in 0..20 {
            l.observe(0.010);
        }
        // One slow solve does not move it; a lasting change does, within about half the window.
        l.observe(0.080);
        assert!((l.estimate_s() - 0.010).abs() < 1e-15);
        for _ in 0..6 {
            l.observe(0.004);
        }
        assert!((l.estimate_s() - 0.004).abs() < 1e-15, "{}", l.estimate_s());
        // Two alternating values average out.
        for i in 0..8 {
            l.observe(if i % 2 == 0 { 0.0 } else { 0.010 });
        }
        assert!((l.estimate_s() - 0.005).abs() < 1e-15, "{}", l.estimate_s());
        // Bounded, and nonsense is ignored.
        for _ in 0..8 {
            l.observe(5.0);
        }
        assert_eq!(l.estimate_s(), 0.1);
        let n = l.measurements();
        l.observe(-0.01);
        l.observe(f64::NAN);
        assert_eq!(l.measurements(), n);
    }

    #[test]
    fn robot_clock_measures_its_rate_and_extrapolates() {
        let mut c = RobotClock::new();
        assert_eq!(c.rate(), 1.0);
        // A simulation at 10x: 1 ms of robot time every 100 us of wall time.
        for i in 0..20_000u64 {
            c.observe(5_000_000_000 + i * 1_000_000, 1_000 + i * 100_000);
        }
        assert!((c.rate() - 10.0).abs() < 1e-6, "{}", c.rate());
        // 300 us of wall time after the newest state: 3 ms of robot time, capped by the extrapolation limit.
        assert!(
            c.now(7_000_000_000, 0, 300_000, 100_000_000)
                .abs_diff(7_003_000_000)
                < 1_000
        );
        assert_eq!(c.now(7_000_000_000, 0, 300_000, 1_000_000), 7_001_000_000);
        // A restarted stream (time going backwards) re-anchors instead of measuring a negative rate.
        c.observe(1_000, 1_000_000_000);
        c.observe(21_000_000, 1_020_000_000);
        assert!(c.rate() > 1.0 && c.rate() < 10.0);
    }
}
