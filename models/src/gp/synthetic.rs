//! Synthetic demonstrations with a known contact, for tests and the benchmark (no randomness crate needed).

use super::error::GpError;
use super::fit::Demonstration;

/// A small deterministic PRNG (SplitMix64), so fits and synthetic data are reproducible from a seed.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Standard normal (Box-Muller).
    pub fn next_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64();
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// A press into a flat surface under the tool, along z, as in the paper's contact experiments (section 5.4).
///
/// The measured z force is `sign * stiffness * max(0, surface_z - z) + noise`: with `sign = +1` the force
/// the surface exerts on the tool (pushing it back up, the convention of this crate's models), with
/// `sign = -1` the force the tool exerts on the surface.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticContact {
    /// Number of demonstrations. Default 3.
    pub demos: usize,
    /// Samples per demonstration. Default 1500.
    pub samples: usize,
    /// Surface height, m. Default -0.34.
    pub surface_z: f64,
    /// Surface stiffness, N/m. Default 45000 (45 N/mm).
    pub stiffness: f64,
    /// Sign of the recorded force, +1 or -1. Default +1.
    pub sign: f64,
    /// Deepest penetration of the first demonstration, m; later ones go 0.5 mm deeper each. Default 2 mm.
    pub penetration: f64,
    /// Force noise standard deviation, N. Default 3.5.
    pub noise_std: f64,
    /// Seed. Default 1.
    pub seed: u64,
}

impl Default for SyntheticContact {
    fn default() -> Self {
        Self {
            demos: 3,
            samples: 1500,
            surface_z: -0.34,
            stiffness: 45_000.0,
            sign: 1.0,
            penetration: 0.002,
            noise_std: 3.5,
            seed: 1,
        }
    }
}

impl SyntheticContact {
    /// The demonstrations: 3-D poses, 3-D forces. Each path descends fast in free space, presses slowly
    /// into the surface, holds, releases and retracts while drifting in x and y; x and y forces are a small
    /// smooth human force plus noise.
    pub fn demonstrations(&self) -> Result<Vec<Demonstration>, GpError> {
        let mut rng = SplitMix64::new(self.seed);
        let mut out = Vec::with_capacity(self.demos);
        for d in 0..self.demos {
            let mut demo = Demonstration::new(3, 3)?;
            let pen = self.penetration + 0.0005 * d as f64;
            let z_free = self.surface_z + 0.04;
            let z_touch = self.surface_z + 0.005;
            let z_deep = self.surface_z - pen;
            for i in 0..self.samples {
                let t = i as f64 / (self.samples.max(2) - 1) as f64;
                let z = if t < 0.25 {
                    let s = t / 0.25;
                    z_free + (z_touch - z_free) * 0.5 * (1.0 - (std::f64::consts::PI * s).cos())
                } else if t < 0.5 {
                    z_touch + (z_deep - z_touch) * (t - 0.25) / 0.25
                } else if t < 0.7 {
                    z_deep + 0.0002 * (20.0 * t).sin()
                } else if t < 0.85 {
                    z_deep + (z_touch - z_deep) * (t - 0.7) / 0.15
                } else {
                    let s = (t - 0.85) / 0.15;
                    z_touch + (z_free - z_touch) * 0.5 * (1.0 - (std::f64::consts::PI * s).cos())
                };
                let x = 0.45 + 0.05 * t + 0.01 * d as f64;
                let y = 0.02 * (2.0 * std::f64::consts::PI * t).sin() - 0.01 * d as f64;
                let fz = self.sign * self.stiffness * (self.surface_z - z).max(0.0);
                let fx = 3.0 * (2.0 * std::f64::consts::PI * t).sin();
                let fy = -2.0 * (std::f64::consts::PI * t).cos();
                let f = [
                    fx + self.noise_std * rng.next_normal(),
                    fy + self.noise_std * rng.next_normal(),
                    fz + self.noise_std * rng.next_normal(),
                ];
                demo.push(&[x, y, z], &f)?;
            }
            out.push(demo);
        }
        Ok(out)
    }
}
