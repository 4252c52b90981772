//! Belief over the discrete modes (human goals), paper section 3.4, eq. 12 corrected.
//!
//! The recursive Bayesian update uses the Gaussian likelihood of the measured force under each mode's force
//! model, `N(f; mu_n, S_n) = det(2 pi S_n)^(-1/2) exp(-1/2 (f - mu_n)^T S_n^-1 (f - mu_n))` (the printed eq. 12
//! drops the exponent -1/2 and the minus sign). `S_n` is the model's posterior variance plus the measurement noise
//! variance (the GP variance of eq. 2 excludes observation noise). The update runs in log space; after each update
//! every log-belief is floored at `floor` below the largest one, so a mode that was ruled out can win again when
//! the person changes their mind; then the belief is normalised. Forces below a minimum norm (3 N, the
//! authors' threshold) carry no intent and are skipped.
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]
use crate::force_model::ForcePrediction;

/// Settings of the belief update.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BeliefSettings {
    /// Minimum force norm (N) for an update; smaller forces leave the belief unchanged. Default 3 N.
    pub min_force: f64,
    /// Floor of the log-belief relative to the largest one (natural log, negative). Default -8.
    pub log_floor: f64,
    /// Measurement noise variance added to each model variance (N^2). Default 1 N^2.
    pub noise_variance: f64,
}

impl Default for BeliefSettings {
    fn default() -> Self {
        Self {
            min_force: 3.0,
            log_floor: -8.0,
            noise_variance: 1.0,
        }
    }
}

/// Error building a [`Belief`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BeliefError {
    /// There must be at least one mode.
    #[error("a belief needs at least one mode")]
    NoModes,
    /// A setting is out of range.
    #[error("belief setting `{field}` = {value} is out of range ({range})")]
    Setting {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        range: &'static str,
    },
    /// The number of predictions does not match the number of modes.
    #[error("expected {expected} mode predictions, got {got}")]
    ModeCount {
        /// Modes of the belief.
        expected: usize,
        /// Predictions given.
        got: usize,
    },
}

/// The normalised belief `b_t[n] = p(n | f_1:t, x_1:t)` over a fixed number of modes, kept in log space.
#[derive(Debug, Clone, PartialEq)]
pub struct Belief {
    log_belief: Vec<f64>,
    settings: BeliefSettings,
}

impl Belief {
    /// A uniform belief over `modes` modes.
    pub fn uniform(modes: usize, settings: BeliefSettings) -> Result<Self, BeliefError> {
        if modes == 0 {
            return Err(BeliefError::NoModes);
        }
        let check = |field, value: f64, ok: bool, range| {
            if ok {
                Ok(())
            } else {
                Err(BeliefError::Setting { field, value, range })
            }
        };
        let s = settings;
        check(
            "min_force",
            s.min_force,
            s.min_force.is_finite() && s.min_force >= 0.0,
            ">= 0 N",
        )?;
        check(
            "log_floor",
            s.log_floor,
            s.log_floor.is_finite() && s.log_floor < 0.0,
            "< 0, finite",
        )?;
        check(
            "noise_variance",
            s.noise_variance,
            s.noise_variance.is_finite() && s.noise_variance > 0.0,
            "> 0 N^2",
        )?;
        let lb = -(modes as f64).ln();
        Ok(Self {
            log_belief: vec![lb; modes],
            settings,
        })
    }

    /// Number of modes.
    pub fn modes(&self) -> usize {
        self.log_belief.len()
    }

    /// The settings.
    pub fn settings(&self) -> &BeliefSettings {
        &self.settings
    }

    /// Log-belief of each mode (normalised: the exponentials sum to 1).
    pub fn log_belief(&self) -> &[f64] {
        &self.log_belief
    }

    /// Probability of mode `n` (0 for an unknown mode).
    pub fn probability(&self, n: usize) -> f64 {
        self.log_belief.get(n).map_or(0.0, |l| l.exp())
    }

    /// Writes the probabilities into `out` (up to its length).
    pub fn probabilities_into(&self, out: &mut [f64]) {
        for (o, l) in out.iter_mut().zip(&self.log_belief) {
            *o = l.exp();
        }
    }

    /// The most probable mode.
    pub fn most_likely(&self) -> usize {
        let mut best = 0;
        for (n, l) in self.log_belief.iter().enumerate() {
            if *l > self.log_belief[best] {
                best = n;
            }
        }
        best
    }

    /// Sets the belief from probabilities (e.g. a replayed belief); they are floored and normalised.
    pub fn set_probabilities(&mut self, p: &[f64]) -> Result<(), BeliefError> {
        if p.len() != self.log_belief.len() {
            return Err(BeliefError::ModeCount {
                expected: self.log_belief.len(),
                got: p.len(),
            });
        }
        for (l, &pi) in self.log_belief.iter_mut().zip(p) {
            *l = if pi > 0.0 && pi.is_finite() {
                pi.ln()
            } else {
                f64::NEG_INFINITY
            };
        }
        self.floor_and_normalise();
        Ok(())
    }

    /// Recursive update with the measured force `force` and each mode's force model prediction at the measured
    /// pose (eq. 12 corrected). Returns `Ok(true)` if the belief was updated, `Ok(false)` if the force was below
    /// the gate. Only the first `min(force.len(), output_dim)` force dimensions are used. Does not allocate.
    pub fn update(&mut self, force: &[f64], predictions: &[ForcePrediction]) -> Result<bool, BeliefError> {
        if predictions.len() != self.log_belief.len() {
            return Err(BeliefError::ModeCount {
                expected: self.log_belief.len(),
                got: predictions.len(),
            });
        }
        let norm = force.iter().map(|f| f * f).sum::<f64>().sqrt();
        if norm.is_nan() || norm < self.settings.min_force {
            return Ok(false);
        }
        for (l, p) in self.log_belief.iter_mut().zip(predictions) {
            *l += log_likelihood(force, p, self.settings.noise_variance);
        }
        self.floor_and_normalise();
        Ok(true)
    }

    fn floor_and_normalise(&mut self) {
        let max = self
            .log_belief
            .iter()
            .copied()
            .filter(|l| !l.is_nan())
            .fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            // Every mode impossible (or NaN input): fall back to uniform rather than poisoning the belief.
            let lb = -(self.log_belief.len() as f64).ln();
            self.log_belief.iter_mut().for_each(|l| *l = lb);
            return;
        }
        let floor = self.settings.log_floor;
        let mut sum = 0.0;
        for l in self.log_belief.iter_mut() {
            let rel = if l.is_nan() { floor } else { (*l - max).max(floor) };
            *l = rel;
            sum += rel.exp();
        }
        let ln_sum = sum.ln();
        self.log_belief.iter_mut().for_each(|l| *l -= ln_sum);
    }
}

/// Log of the corrected eq. 12 likelihood of `force` under a diagonal Gaussian with the prediction's mean and
/// variance plus `noise_variance`: `-1/2 sum_i [ln(2 pi S_i) + (f_i - mu_i)^2 / S_i]`.
pub fn log_likelihood(force: &[f64], prediction: &ForcePrediction, noise_variance: f64) -> f64 {
    let dims = force.len().min(prediction.output_dim);
    let mut ll = 0.0;
    for i in 0..dims {
        let s = prediction.variance[i].max(0.0) + noise_variance;
        let r = force[i] - prediction.mean[i];
        ll -= 0.5 * ((2.0 * std::f64::consts::PI * s).ln() + r * r / s);
    }
    ll
}
