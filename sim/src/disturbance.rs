//! Polishing vibration: a rotating unbalance at the spindle frequency plus broadband noise
//! through a second-order Butterworth high-pass, so the force is mostly above ~15 Hz.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::math::{V3, add, cross, norm, scale};
use crate::person::envelope;
use crate::scenario::{DT, DisturbanceConfig};

/// Direct-form I biquad (one per axis).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl Biquad {
    /// Second-order Butterworth high-pass at `cutoff_hz` (bilinear transform, 1 kHz).
    pub(crate) fn highpass(cutoff_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz * DT).tan();
        let r2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + r2 * k + k * k);
        Self {
            b: [norm, -2.0 * norm, norm],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - r2 * k + k * k) * norm],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    pub(crate) fn filter(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

#[derive(Debug, Clone)]
pub(crate) struct Polishing {
    cfg: DisturbanceConfig,
    e1: V3,
    e2: V3,
    phase: f64,
    filters: [Biquad; 3],
    rng: ChaCha8Rng,
}

impl Polishing {
    pub(crate) fn new(cfg: &DisturbanceConfig, mut rng: ChaCha8Rng) -> Self {
        let axis = cfg.axis;
        // Any vector not parallel to the axis gives the plane of rotation.
        let helper = if axis[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let e1 = cross(axis, helper);
        let e1 = scale(e1, 1.0 / norm(e1));
        let e2 = cross(axis, e1);
        let phase = rng.random_range(0.0..std::f64::consts::TAU);
        Self {
            cfg: cfg.clone(),
            e1,
            e2,
            phase,
            filters: [Biquad::highpass(cfg.highpass_hz); 3],
            rng,
        }
    }

    /// Disturbance force at time `t` (world frame), applied at the tool tip.
    pub(crate) fn step(&mut self, t: f64) -> V3 {
        let angle = self.phase + std::f64::consts::TAU * self.cfg.spindle_hz * t;
        let unbalance = add(
            scale(self.e1, self.cfg.unbalance_n * angle.cos()),
            scale(self.e2, self.cfg.unbalance_n * angle.sin()),
        );
        let mut noise = [0.0; 3];
        for (n, f) in noise.iter_mut().zip(&mut self.filters) {
            let w: f64 = self.rng.sample(StandardNormal);
            *n = f.filter(w * self.cfg.broadband_n);
        }
        let tangential = add(scale(self.e1, noise[0]), scale(self.e2, noise[1]));
        let axial = scale(self.cfg.axis, noise[2] * self.cfg.axial_fraction);
        let gate = envelope(t, self.cfg.start_s, 0.2, None);
        scale(add(unbalance, add(tangential, axial)), gate)
    }
}
