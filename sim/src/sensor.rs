//! The F/T sensor: the wrench the tool puts on the flange (contact + person + disturbance +
//! payload weight) in the sensor frame, plus bias, linear drift and white noise.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::math::{Quat, V3, rotate_inv};
use crate::scenario::SensorConfig;

#[derive(Debug, Clone)]
pub(crate) struct FtSensor {
    cfg: SensorConfig,
    rng: ChaCha8Rng,
}

impl FtSensor {
    pub(crate) fn new(cfg: &SensorConfig, rng: ChaCha8Rng) -> Self {
        Self {
            cfg: cfg.clone(),
            rng,
        }
    }

    /// Offset (bias plus drift) at time `t`, sensor frame.
    pub(crate) fn offset(&self, t: f64) -> [f64; 6] {
        let mut o = self.cfg.bias;
        for (o, d) in o.iter_mut().zip(self.cfg.drift_per_s) {
            *o += d * t;
        }
        o
    }

    /// Reading for the true external wrench (world frame, torque about the sensor origin).
    pub(crate) fn read(&mut self, t: f64, orientation: Quat, force: V3, torque: V3) -> [f64; 6] {
        let f = rotate_inv(orientation, force);
        let m = rotate_inv(orientation, torque);
        let offset = self.offset(t);
        let mut out = [f[0], f[1], f[2], m[0], m[1], m[2]];
        for (i, v) in out.iter_mut().enumerate() {
            let sigma = if i < 3 {
                self.cfg.noise_force_n
            } else {
                self.cfg.noise_torque_nm
            };
            let w: f64 = self.rng.sample(StandardNormal);
            *v += offset[i] + sigma * w;
        }
        out
    }
}
