//! A second-order Butterworth low-pass, one biquad per channel, allocation-free.

/// A 2nd-order Butterworth low-pass (bilinear transform with pre-warping), direct form II transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth2 {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
    s1: f64,
    s2: f64,
}

impl Butterworth2 {
    /// A low-pass with cut-off `cutoff_hz` (-3 dB) at sample rate `sample_rate_hz`; `cutoff_hz` must lie in
    /// `(0, sample_rate_hz / 2)` (the config checks it).
    pub fn new(cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz / sample_rate_hz).tan();
        let k2 = k * k;
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k2);
        let b0 = k2 * norm;
        Self {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (k2 - 1.0) * norm,
            a2: (1.0 - sqrt2 * k + k2) * norm,
            s1: 0.0,
            s2: 0.0,
        }
    }

    /// Filters one sample.
    pub fn update(&mut self, x: f64) -> f64 {
        let y = self.b0 * x + self.s1;
        self.s1 = self.b1 * x - self.a1 * y + self.s2;
        self.s2 = self.b2 * x - self.a2 * y;
        y
    }

    /// Sets the state as if the input had been `x` forever (no start-up transient).
    pub fn reset_to(&mut self, x: f64) {
        // Steady state of DF2T with y = x (unit DC gain).
        self.s2 = (self.b2 - self.a2) * x;
        self.s1 = (self.b1 - self.a1) * x + self.s2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn amplitude(f_hz: f64) -> f64 {
        let mut filter = Butterworth2::new(100.0, 1000.0);
        let mut peak = 0.0f64;
        for k in 0..4000 {
            let x = (2.0 * std::f64::consts::PI * f_hz * k as f64 / 1000.0).sin();
            let y = filter.update(x);
            if k > 2000 {
                peak = peak.max(y.abs());
            }
        }
        peak
    }

    #[test]
    fn unit_dc_gain_minus_3db_at_cutoff_and_roll_off() {
        let mut filter = Butterworth2::new(100.0, 1000.0);
        let mut y = 0.0;
        for _ in 0..200 {
            y = filter.update(2.5);
        }
        assert!((y - 2.5).abs() < 1e-9);
        let at_cutoff = amplitude(100.0);
        assert!(
            (at_cutoff - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.01,
            "{at_cutoff}"
        );
        assert!(amplitude(10.0) > 0.99);
        // Two poles: about -40 dB/decade; 400 Hz is near Nyquist where the bilinear zero pulls it lower.
        assert!(amplitude(400.0) < 0.05, "{}", amplitude(400.0));
    }

    #[test]
    fn reset_starts_in_steady_state() {
        let mut filter = Butterworth2::new(30.0, 1000.0);
        filter.reset_to(-4.0);
        for _ in 0..10 {
            assert!((filter.update(-4.0) + 4.0).abs() < 1e-12);
        }
    }
}
