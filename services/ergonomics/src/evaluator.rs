//! The arm at the tool (eqs. 10, 11, 15) and the stamp-based decimation: plain functions, no I/O.

use comanip_models::HumanArm;

/// The arm holding the tool at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSnapshot {
    /// Shoulder rotations q1..q3 (q3 = 0) and elbow q4, rad.
    pub joint_angles: [f64; 4],
    /// `tau = J^T f` (eq. 11), N m.
    pub joint_torques: [f64; 4],
    /// `sqrt(det(J J^T))`, m^3.
    pub manipulability: f64,
    /// `tau^T Q tau` (eq. 15).
    pub cost: f64,
    /// Shoulder position, m.
    pub shoulder: [f64; 3],
    /// Elbow position, m.
    pub elbow: [f64; 3],
    /// Hand position of the arm drawn (FK of the joint angles, eq. 10): the tool point when reachable, the
    /// nearest reachable point on the shoulder-tool line when not.
    pub hand: [f64; 3],
    /// Whether the tool point is within reach.
    pub reachable: bool,
}

/// Evaluates the arm model of the models crate at the tool.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmEvaluator {
    arm: HumanArm,
    weights: [f64; 4],
}

impl ArmEvaluator {
    /// An evaluator for `arm` with the diagonal torque weights `weights` of eq. 15.
    pub fn new(arm: HumanArm, weights: [f64; 4]) -> Self {
        Self { arm, weights }
    }

    /// The arm model.
    pub fn arm(&self) -> &HumanArm {
        &self.arm
    }

    /// The arm with its hand at `tool` (m, base frame) pushing the tool with `force` (N): inverse kinematics
    /// with `q3 = 0` (clamped onto the reachable shell when out of reach), joint torques, manipulability and
    /// cost. Non-finite inputs give the arm at rest (q = 0), zero torques and `reachable = false`: never NaN.
    pub fn evaluate(&self, tool: &[f64; 3], force: &[f64; 3]) -> ArmSnapshot {
        let finite_tool = tool.iter().all(|v| v.is_finite());
        let (q, clamped) = if finite_tool {
            self.arm.inverse_kinematics_clamped(tool)
        } else {
            ([0.0; 4], true)
        };
        let f = if force.iter().all(|v| v.is_finite()) {
            *force
        } else {
            [0.0; 3]
        };
        let joint_torques = self.arm.joint_torques(&q, &f);
        // Eq. 15 with diagonal Q.
        let cost = joint_torques
            .iter()
            .zip(&self.weights)
            .map(|(t, w)| w * t * t)
            .sum();
        ArmSnapshot {
            joint_angles: q,
            joint_torques,
            manipulability: self.arm.manipulability(&q),
            cost,
            shoulder: self.arm.shoulder,
            elbow: self.elbow(&q),
            hand: self.arm.forward_kinematics(&q),
            reachable: finite_tool && !clamped,
        }
    }

    /// The elbow: the shoulder plus the upper arm `Rz(q1) Ry(q2) Rx(q3) l1 e_x` (the first segment of eq. 10 as
    /// the models crate writes it; `Rx(q3)` leaves `e_x` as it is).
    fn elbow(&self, q: &[f64; 4]) -> [f64; 3] {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let l1 = self.arm.upper_arm;
        let s = self.arm.shoulder;
        [s[0] + l1 * c1 * c2, s[1] + l1 * s1 * c2, s[2] - l1 * s2]
    }
}

/// Picks the samples to publish at a rate, by their stamps (so it runs the same under the sim's clock).
///
/// The first sample passes; then a sample passes when its stamp reaches the next slot `last + period`. A gap
/// longer than one period restarts the slots at the sample, and a stamp going backwards (a replay or a restarted
/// sim) restarts the decimation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decimator {
    period_ns: u64,
    next_ns: Option<u64>,
    last_ns: u64,
}

impl Decimator {
    /// A decimator to `rate_hz` (> 0).
    pub fn new(rate_hz: f64) -> Self {
        Self {
            period_ns: (1e9 / rate_hz).round().max(1.0) as u64,
            next_ns: None,
            last_ns: 0,
        }
    }

    /// Whether the sample stamped `stamp_ns` is to be published.
    pub fn due(&mut self, stamp_ns: u64) -> bool {
        if stamp_ns < self.last_ns {
            self.next_ns = None;
        }
        self.last_ns = stamp_ns;
        match self.next_ns {
            Some(next) if stamp_ns < next => false,
            Some(next) if stamp_ns - next < self.period_ns => {
                self.next_ns = Some(next + self.period_ns);
                true
            }
            _ => {
                self.next_ns = Some(stamp_ns + self.period_ns);
                true
            }
        }
    }
}

#[cfg(test)]
// Index loops mirror the formulas of eqs. 11 and 15.
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    fn evaluator() -> ArmEvaluator {
        ArmEvaluator::new(HumanArm::default(), [1.0, 2.0, 3.0, 4.0])
    }

    fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    #[test]
    fn reachable_tool_is_reproduced_by_fk_and_segments_have_their_lengths() {
        let e = evaluator();
        let arm = *e.arm();
        for tool in [[1.0, 0.0, 0.4], [1.2, 0.4, 0.7], [0.9, 0.3, 0.2]] {
            let s = e.evaluate(&tool, &[5.0, -3.0, 10.0]);
            assert!(s.reachable, "{tool:?}");
            assert_eq!(s.joint_angles[2], 0.0);
            assert!(dist(&arm.forward_kinematics(&s.joint_angles), &tool) < 1e-9);
            assert!(dist(&s.hand, &tool) < 1e-9);
            assert!((dist(&s.shoulder, &s.elbow) - arm.upper_arm).abs() < 1e-12);
            assert!((dist(&s.elbow, &s.hand) - arm.forearm).abs() < 1e-9);
        }
    }

    #[test]
    fn torques_and_cost_are_eqs_11_and_15() {
        let e = evaluator();
        let tool = [1.1, 0.1, 0.3];
        let f = [4.0, -2.0, 7.0];
        let s = e.evaluate(&tool, &f);
        let j = e.arm().jacobian(&s.joint_angles);
        for k in 0..4 {
            let t = j[0][k] * f[0] + j[1][k] * f[1] + j[2][k] * f[2];
            assert!((s.joint_torques[k] - t).abs() < 1e-12);
        }
        let cost: f64 = (0..4).map(|k| (k + 1) as f64 * s.joint_torques[k].powi(2)).sum();
        assert!((s.cost - cost).abs() < 1e-9);
        // The same as the models crate's eq. 15 with its gradients.
        let m = e.arm().ergonomic_cost(&tool, &f, &[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert!((m.value - s.cost).abs() < 1e-9);
        assert!(s.manipulability > 0.0);
    }

    #[test]
    fn out_of_reach_is_flagged_and_finite() {
        let e = evaluator();
        let sh = e.arm().shoulder;
        let far = [sh[0] - 2.0, sh[1], sh[2] + 0.5];
        let at_shoulder = sh;
        for tool in [far, at_shoulder, [f64::NAN, 0.0, 0.0], [f64::INFINITY, 1.0, 1.0]] {
            let s = e.evaluate(&tool, &[1.0, 2.0, f64::NAN]);
            assert!(!s.reachable, "{tool:?}");
            let all = s
                .joint_angles
                .iter()
                .chain(&s.joint_torques)
                .chain(&s.elbow)
                .chain(&s.hand)
                .chain([&s.cost, &s.manipulability]);
            for v in all {
                assert!(v.is_finite(), "{tool:?}: {s:?}");
            }
        }
        // The clamped arm points at the tool, almost straight.
        let s = e.evaluate(&far, &[0.0; 3]);
        let d = [far[0] - sh[0], far[1] - sh[1], far[2] - sh[2]];
        let h = [s.hand[0] - sh[0], s.hand[1] - sh[1], s.hand[2] - sh[2]];
        let cos = (d[0] * h[0] + d[1] * h[1] + d[2] * h[2]) / (dist(&far, &sh) * dist(&s.hand, &sh));
        assert!(cos > 1.0 - 1e-9, "{cos}");
        assert!(dist(&s.hand, &sh) > 0.89);
    }

    #[test]
    fn decimates_by_stamps() {
        let mut d = Decimator::new(100.0);
        let ms = 1_000_000;
        let passed: Vec<u64> = (0..100).map(|i| i * ms).filter(|&t| d.due(t)).collect();
        assert_eq!(passed, (0..10).map(|i| i * 10 * ms).collect::<Vec<_>>());
        // Jittered stamps keep the slots: 10.4 ms passes, 19.9 ms does not, 20.1 ms does.
        let mut d = Decimator::new(100.0);
        assert!(d.due(0));
        assert!(!d.due(9_999_999));
        assert!(d.due(10_400_000));
        assert!(!d.due(19_900_000));
        assert!(d.due(20_100_000));
        // A gap restarts the slots; time going backwards restarts the decimation.
        assert!(d.due(100 * ms));
        assert!(!d.due(105 * ms));
        assert!(d.due(110 * ms));
        assert!(d.due(5 * ms));
        assert!(!d.due(6 * ms));
    }
}
