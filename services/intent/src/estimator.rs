//! The belief estimator (paper section 3.4, eq. 12 corrected): plain data in, belief out, no I/O.

use comanip_models::{
    Belief, BeliefError, BeliefSettings, ForceModel, ForcePrediction, GpForceModel, MAX_DIM, ModelSet,
    log_likelihood,
};
use comanip_protocol::ros::Pose;

/// Why a wrench sample did not update the belief.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Skip {
    /// No robot state has arrived yet: the pose of the sample is unknown.
    NoState,
    /// The latest robot state is older than the configured age at the sample's stamp.
    StaleState,
    /// The linear force is below the gate (no intent in it); the log-likelihoods are still reported.
    BelowGate,
    /// A model predicted a non-finite mean or variance (a malformed model); the sample is ignored.
    BadPrediction,
}

/// What one wrench sample did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateOutcome {
    /// The belief includes the sample.
    Updated,
    /// The belief was carried over.
    Skipped(Skip),
}

impl UpdateOutcome {
    /// Whether the belief was updated.
    pub fn updated(self) -> bool {
        self == UpdateOutcome::Updated
    }
}

/// The estimator cannot be built from these models.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// The belief settings are out of range, or there is no mode.
    #[error(transparent)]
    Belief(#[from] BeliefError),
    /// Modes, names and noise lists disagree, or a model's dimensions are unusable.
    #[error("{what}: expected {expected}, found {found}")]
    Shape {
        /// What has the wrong size.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Size given.
        found: usize,
    },
}

/// Robot states kept to find the pose a force sample was measured at: 64 states, 64 ms at 1 kHz.
pub const POSE_HISTORY: usize = 64;

/// The pose as a force model takes it: position (m) then the rotation vector (axis times angle, rad) of the
/// orientation, the shorter way round. A 3-D model reads the first three entries.
pub fn pose_vector(pose: &Pose) -> [f64; MAX_DIM] {
    let p = pose.position;
    let q = pose.orientation;
    // q and -q are the same rotation; take w >= 0 so the angle is in [0, pi].
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    let (x, y, z, w) = (s * q.x, s * q.y, s * q.z, s * q.w);
    let n = (x * x + y * y + z * z).sqrt();
    // angle / sin(angle / 2); near zero its limit 2 (first-order series) avoids 0/0.
    let k = if n < 1e-9 { 2.0 } else { 2.0 * n.atan2(w) / n };
    [p.x, p.y, p.z, k * x, k * y, k * z]
}

/// The recursive belief over the modes of a set of force models.
///
/// Feed it [`IntentEstimator::observe_state`] with every robot state and [`IntentEstimator::observe_wrench`]
/// with every force sample. Each sample predicts every mode at the latest pose and applies the corrected eq. 12
/// through [`Belief::update`]. No allocation after construction.
#[derive(Debug, Clone)]
pub struct IntentEstimator<M: ForceModel> {
    modes: Vec<M>,
    names: Vec<String>,
    /// Extra variance per mode and force dimension added to the latent variance (the GP's sigma_n^2 or 0).
    model_noise: Vec<[f64; MAX_DIM]>,
    belief: Belief,
    predictions: Vec<ForcePrediction>,
    log_likelihoods: Vec<f64>,
    /// Recent poses, a ring of `(stamp, pose)`, newest at `(head + len - 1) % POSE_HISTORY`.
    poses: [(u64, [f64; MAX_DIM]); POSE_HISTORY],
    poses_len: usize,
    poses_head: usize,
    max_state_age_ns: u64,
    input_dim: usize,
    output_dim: usize,
}

impl IntentEstimator<GpForceModel> {
    /// An estimator over every mode of `set`, with a uniform prior. With `include_model_noise` each GP's
    /// fitted observation noise variance is added to its latent variance (the predictive variance of a new
    /// measurement); the belief settings add the sensor noise on top.
    pub fn from_model_set(
        set: &ModelSet,
        settings: BeliefSettings,
        include_model_noise: bool,
        max_state_age_s: f64,
    ) -> Result<Self, EstimatorError> {
        let modes: Vec<GpForceModel> = set.modes().to_vec();
        let names = modes.iter().map(|m| m.name().to_string()).collect();
        let noise = modes
            .iter()
            .map(|m| {
                let mut n = [0.0; MAX_DIM];
                if include_model_noise {
                    for (ni, gp) in n.iter_mut().zip(m.dims()) {
                        *ni = gp.hyperparameters().noise_variance;
                    }
                }
                n
            })
            .collect();
        Self::new(modes, names, noise, settings, max_state_age_s)
    }
}

impl<M: ForceModel> IntentEstimator<M> {
    /// An estimator over `modes` (all with the same dimensions) named `names`, with extra variance
    /// `model_noise[n][i]` (N^2) per mode and force dimension, and a uniform prior. `max_state_age_s` is the
    /// largest gap between a force sample's stamp and the latest pose's for the sample to be used.
    pub fn new(
        modes: Vec<M>,
        names: Vec<String>,
        model_noise: Vec<[f64; MAX_DIM]>,
        settings: BeliefSettings,
        max_state_age_s: f64,
    ) -> Result<Self, EstimatorError> {
        let belief = Belief::uniform(modes.len(), settings)?;
        let n = modes.len();
        for (what, found) in [
            ("mode names", names.len()),
            ("model noise entries", model_noise.len()),
        ] {
            if found != n {
                return Err(EstimatorError::Shape {
                    what,
                    expected: n,
                    found,
                });
            }
        }
        let input_dim = modes[0].input_dim();
        let output_dim = modes[0].output_dim();
        for m in &modes {
            if m.input_dim() != input_dim || !(1..=MAX_DIM).contains(&input_dim) {
                return Err(EstimatorError::Shape {
                    what: "model input dimension",
                    expected: input_dim,
                    found: m.input_dim(),
                });
            }
            // The gate and the likelihood need at least the three linear forces.
            if m.output_dim() != output_dim || !(3..=MAX_DIM).contains(&output_dim) {
                return Err(EstimatorError::Shape {
                    what: "model output dimension (3..=6, all modes equal)",
                    expected: output_dim.max(3),
                    found: m.output_dim(),
                });
            }
        }
        let max_state_age_ns = (max_state_age_s.max(0.0) * 1e9) as u64;
        Ok(Self {
            predictions: vec![ForcePrediction::zeros(input_dim, output_dim); n],
            log_likelihoods: vec![0.0; n],
            modes,
            names,
            model_noise,
            belief,
            poses: [(0, [0.0; MAX_DIM]); POSE_HISTORY],
            poses_len: 0,
            poses_head: 0,
            max_state_age_ns,
            input_dim,
            output_dim,
        })
    }

    /// Mode names, in the belief's order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of modes.
    pub fn modes(&self) -> usize {
        self.modes.len()
    }

    /// The belief.
    pub fn belief(&self) -> &Belief {
        &self.belief
    }

    /// Log-likelihood of the latest force sample per mode (0 where no prediction could be made).
    pub fn log_likelihoods(&self) -> &[f64] {
        &self.log_likelihoods
    }

    /// The belief probabilities into `out` (up to its length).
    pub fn probabilities_into(&self, out: &mut [f64]) {
        self.belief.probabilities_into(out);
    }

    /// Back to the uniform prior (allocates: not for the per-sample path).
    pub fn reset(&mut self) {
        if let Ok(b) = Belief::uniform(self.modes.len(), *self.belief.settings()) {
            self.belief = b;
        }
    }

    /// Records the tool pose measured at `stamp_ns` (the model input: see [`pose_vector`]) in the recent-pose
    /// history. A stamp older than the newest held is ignored (samples may arrive out of order).
    pub fn observe_state(&mut self, stamp_ns: u64, pose: &[f64]) {
        if self.newest_pose().is_some_and(|(t, _)| stamp_ns < t) {
            return;
        }
        if pose.len() < self.input_dim || pose[..self.input_dim].iter().any(|v| !v.is_finite()) {
            return;
        }
        let mut entry = (stamp_ns, [0.0; MAX_DIM]);
        entry.1[..self.input_dim].copy_from_slice(&pose[..self.input_dim]);
        if self.poses_len < POSE_HISTORY {
            self.poses[(self.poses_head + self.poses_len) % POSE_HISTORY] = entry;
            self.poses_len += 1;
        } else {
            self.poses[self.poses_head] = entry;
            self.poses_head = (self.poses_head + 1) % POSE_HISTORY;
        }
    }

    fn newest_pose(&self) -> Option<(u64, [f64; MAX_DIM])> {
        (self.poses_len > 0).then(|| self.poses[(self.poses_head + self.poses_len - 1) % POSE_HISTORY])
    }

    /// The pose at the force sample's time: the newest state stamped at or before it (states and forces of one
    /// instant carry the same stamp), else the oldest held (all newer: the closest in time).
    fn pose_at(&self, stamp_ns: u64) -> Option<(u64, [f64; MAX_DIM])> {
        (0..self.poses_len)
            .rev()
            .map(|k| self.poses[(self.poses_head + k) % POSE_HISTORY])
            .find(|(t, _)| *t <= stamp_ns)
            .or_else(|| (self.poses_len > 0).then(|| self.poses[self.poses_head]))
    }

    /// Applies the force sample `wrench` (`[fx, fy, fz, tx, ty, tz]` on the tool, N and N m) measured at
    /// `stamp_ns` (eq. 12 corrected, through [`Belief::update`]), with the models evaluated at the pose of that
    /// instant.
    pub fn observe_wrench(&mut self, stamp_ns: u64, wrench: &[f64; 6]) -> UpdateOutcome {
        let Some((pose_stamp, pose)) = self.pose_at(stamp_ns) else {
            self.log_likelihoods.iter_mut().for_each(|l| *l = 0.0);
            return UpdateOutcome::Skipped(Skip::NoState);
        };
        if stamp_ns.abs_diff(pose_stamp) > self.max_state_age_ns {
            self.log_likelihoods.iter_mut().for_each(|l| *l = 0.0);
            return UpdateOutcome::Skipped(Skip::StaleState);
        }
        let x = &pose[..self.input_dim];
        let force = &wrench[..self.output_dim];
        let noise = self.belief.settings().noise_variance;
        let mut finite = true;
        for (n, model) in self.modes.iter().enumerate() {
            let p = &mut self.predictions[n];
            model.predict_into(x, p);
            for i in 0..self.output_dim {
                p.variance[i] = p.variance[i].max(0.0) + self.model_noise[n][i];
                finite &= p.mean[i].is_finite() && p.variance[i].is_finite();
            }
            self.log_likelihoods[n] = log_likelihood(force, p, noise);
        }
        if !finite {
            self.log_likelihoods.iter_mut().for_each(|l| *l = 0.0);
            return UpdateOutcome::Skipped(Skip::BadPrediction);
        }
        // Gate on the linear force only: torques (N m) are not comparable with the 3 N threshold.
        let linear = (wrench[0] * wrench[0] + wrench[1] * wrench[1] + wrench[2] * wrench[2]).sqrt();
        if linear.is_nan() || linear < self.belief.settings().min_force {
            return UpdateOutcome::Skipped(Skip::BelowGate);
        }
        match self.belief.update(force, &self.predictions) {
            Ok(true) => UpdateOutcome::Updated,
            // The full-wrench norm is at least the linear one, so the models crate's gate passes whenever ours
            // does; a mode-count mismatch cannot happen (the buffers are sized at construction).
            Ok(false) | Err(_) => UpdateOutcome::Skipped(Skip::BelowGate),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use comanip_protocol::ros::{Point, Quaternion};

    /// A mode whose force is a constant push with a constant variance.
    #[derive(Debug, Clone)]
    struct Push {
        mean: [f64; 3],
        variance: f64,
    }

    impl ForceModel for Push {
        fn input_dim(&self) -> usize {
            3
        }
        fn output_dim(&self) -> usize {
            3
        }
        fn predict_into(&self, _x: &[f64], out: &mut ForcePrediction) {
            *out = ForcePrediction::zeros(3, 3);
            out.mean[..3].copy_from_slice(&self.mean);
            out.variance[..3].fill(self.variance);
        }
    }

    fn two_modes() -> IntentEstimator<Push> {
        let a = Push {
            mean: [0.0, 10.0, 0.0],
            variance: 4.0,
        };
        let b = Push {
            mean: [0.0, -10.0, 0.0],
            variance: 4.0,
        };
        IntentEstimator::new(
            vec![a, b],
            vec!["a".into(), "b".into()],
            vec![[0.0; MAX_DIM]; 2],
            BeliefSettings::default(),
            0.05,
        )
        .unwrap()
    }

    #[test]
    fn needs_a_pose_first_and_a_fresh_one() {
        let mut e = two_modes();
        let f = [0.0, 10.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(e.observe_wrench(1_000, &f), UpdateOutcome::Skipped(Skip::NoState));
        e.observe_state(1_000, &[0.0; 3]);
        assert_eq!(e.observe_wrench(2_000, &f), UpdateOutcome::Updated);
        // 60 ms later, with the pose still from t = 1 us: stale.
        assert_eq!(
            e.observe_wrench(60_000_000, &f),
            UpdateOutcome::Skipped(Skip::StaleState)
        );
    }

    /// Pulls +y where x > 0 and -y where x < 0 (mode `sign` +1), or the opposite (-1).
    #[derive(Debug, Clone)]
    struct Side(f64);

    impl ForceModel for Side {
        fn input_dim(&self) -> usize {
            3
        }
        fn output_dim(&self) -> usize {
            3
        }
        fn predict_into(&self, x: &[f64], out: &mut ForcePrediction) {
            *out = ForcePrediction::zeros(3, 3);
            out.mean[1] = 10.0 * self.0 * x[0].signum();
            out.variance[..3].fill(1.0);
        }
    }

    #[test]
    fn the_pose_of_the_force_sample_is_used() {
        let mut e = IntentEstimator::new(
            vec![Side(1.0), Side(-1.0)],
            vec!["a".into(), "b".into()],
            vec![[0.0; MAX_DIM]; 2],
            BeliefSettings::default(),
            0.05,
        )
        .unwrap();
        // The state of t = 1 ms at x > 0, the next one already at x < 0; the force of t = 1 ms pulls +y:
        // evaluated at its own pose it is mode `a`'s.
        e.observe_state(1_000_000, &[0.1, 0.0, 0.0]);
        e.observe_state(2_000_000, &[-0.1, 0.0, 0.0]);
        assert!(
            e.observe_wrench(1_000_000, &[0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
                .updated()
        );
        assert!(e.belief().probability(0) > 0.99, "{:?}", e.belief());
        // A force between two states uses the earlier one; one before every state held uses the oldest.
        assert!(
            e.observe_wrench(1_500_000, &[0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
                .updated()
        );
        assert!(e.log_likelihoods()[0] > e.log_likelihoods()[1]);
        assert!(
            e.observe_wrench(500_000, &[0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
                .updated()
        );
        assert!(e.log_likelihoods()[0] > e.log_likelihoods()[1]);
        assert!(
            e.observe_wrench(2_000_000, &[0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
                .updated()
        );
        assert!(e.log_likelihoods()[1] > e.log_likelihoods()[0]);
        // The ring keeps the newest POSE_HISTORY states.
        for i in 0..200u64 {
            e.observe_state(3_000_000 + i * 1_000_000, &[0.1, 0.0, 0.0]);
        }
        assert_eq!(e.poses_len, POSE_HISTORY);
        assert_eq!(e.newest_pose().unwrap().0, 202_000_000);
        assert_eq!(
            e.pose_at(0).unwrap().0,
            202_000_000 - (POSE_HISTORY as u64 - 1) * 1_000_000
        );
    }

    #[test]
    fn likelihood_is_the_corrected_gaussian() {
        let mut e = two_modes();
        e.observe_state(0, &[0.0; 3]);
        let f = [1.0, 9.0, -2.0, 0.0, 0.0, 0.0];
        assert!(e.observe_wrench(0, &f).updated());
        // S = 4 + 1 N^2 (model variance + default sensor noise) on each axis.
        let s: f64 = 5.0;
        let ll = |mu: [f64; 3]| {
            (0..3)
                .map(|i| -0.5 * ((2.0 * std::f64::consts::PI * s).ln() + (f[i] - mu[i]).powi(2) / s))
                .sum::<f64>()
        };
        assert!((e.log_likelihoods()[0] - ll([0.0, 10.0, 0.0])).abs() < 1e-12);
        assert!((e.log_likelihoods()[1] - ll([0.0, -10.0, 0.0])).abs() < 1e-12);
        // The posterior after one sample from the uniform prior is the normalised likelihood (or its floor).
        let d = e.log_likelihoods()[0] - e.log_likelihoods()[1];
        let lb = e.belief().log_belief();
        assert!((lb[0] - lb[1] - d.min(8.0)).abs() < 1e-9, "{lb:?} vs {d}");
    }

    #[test]
    fn below_gate_keeps_the_belief_but_reports_likelihoods() {
        let mut e = two_modes();
        e.observe_state(0, &[0.0; 3]);
        let before = e.belief().clone();
        let out = e.observe_wrench(0, &[0.0, 2.9, 0.0, 50.0, 0.0, 0.0]);
        assert_eq!(out, UpdateOutcome::Skipped(Skip::BelowGate));
        assert_eq!(e.belief(), &before);
        assert!(e.log_likelihoods()[0] > e.log_likelihoods()[1]);
    }

    #[test]
    fn model_noise_widens_the_likelihood() {
        let mk = |noise: f64| {
            let mut e = IntentEstimator::new(
                vec![Push {
                    mean: [0.0; 3],
                    variance: 1.0,
                }],
                vec!["a".into()],
                vec![[noise; MAX_DIM]],
                BeliefSettings::default(),
                1.0,
            )
            .unwrap();
            e.observe_state(0, &[0.0; 3]);
            e.observe_wrench(0, &[10.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
            e.log_likelihoods()[0]
        };
        // A 10 N residual is far more likely under variance 1 + 13 + 1 than under 1 + 0 + 1.
        assert!(mk(13.0) > mk(0.0) + 10.0);
    }

    #[test]
    fn rotation_vector_of_quaternions() {
        let pose = |q: Quaternion| Pose {
            position: Point::new(1.0, 2.0, 3.0),
            orientation: q,
        };
        let v = pose_vector(&pose(Quaternion::IDENTITY));
        assert_eq!(v, [1.0, 2.0, 3.0, 0.0, 0.0, 0.0]);
        // 90 degrees about z, both signs of the quaternion.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for s in [1.0, -1.0] {
            let v = pose_vector(&pose(Quaternion::from_array([0.0, 0.0, s * h, s * h])));
            assert!((v[5] - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{v:?}");
            assert!(v[3].abs() < 1e-15 && v[4].abs() < 1e-15);
        }
    }

    #[test]
    fn shapes_are_checked() {
        let e = IntentEstimator::new(
            vec![Push {
                mean: [0.0; 3],
                variance: 1.0,
            }],
            vec![],
            vec![[0.0; MAX_DIM]],
            BeliefSettings::default(),
            1.0,
        );
        assert!(matches!(
            e,
            Err(EstimatorError::Shape {
                what: "mode names",
                ..
            })
        ));
        let e = IntentEstimator::<Push>::new(vec![], vec![], vec![], BeliefSettings::default(), 1.0);
        assert!(matches!(e, Err(EstimatorError::Belief(BeliefError::NoModes))));
    }
}
