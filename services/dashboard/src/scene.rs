//! The pure parts of the dashboard: decimation by header time, colours by belief, ellipsoid sizes.

/// Lets through at most one sample per period of the header clock (the stamps, not the wall clock, so a
/// lockstep sim faster than real time is thinned the same way).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decimator {
    period_ns: u64,
    last_ns: Option<u64>,
}

impl Decimator {
    /// At most `rate_hz` samples per second; a rate of 0 or less lets everything through.
    pub fn new(rate_hz: f64) -> Self {
        let period_ns = if rate_hz > 0.0 { (1e9 / rate_hz) as u64 } else { 0 };
        Self {
            period_ns,
            last_ns: None,
        }
    }

    /// Whether the sample stamped `stamp_ns` is to be shown. A stamp earlier than the last shown one (a sim
    /// restarted, a replay looped) starts over.
    pub fn accept(&mut self, stamp_ns: u64) -> bool {
        match self.last_ns {
            Some(last) if stamp_ns >= last && stamp_ns - last < self.period_ns => false,
            _ => {
                self.last_ns = Some(stamp_ns);
                true
            }
        }
    }
}

/// Colour of mode `index` (a fixed palette), `[r, g, b, a]`.
pub fn mode_colour(index: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 6] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
    ];
    PALETTE[index % PALETTE.len()]
}

/// A mode's colour with opacity from its belief: a mode the person surely wants is opaque, an unlikely one
/// fades to 15 % (never invisible, so every mode's prediction stays on screen).
pub fn belief_colour(index: usize, belief: f64) -> [u8; 4] {
    let [r, g, b] = mode_colour(index);
    let b01 = if belief.is_finite() {
        belief.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let alpha = (0.15 + 0.85 * b01) * 255.0;
    [r, g, b, alpha.round() as u8]
}

/// Half-sizes of a covariance ellipsoid: `sigma` standard deviations per axis from the variances (a negative or
/// non-finite variance gives 0).
pub fn ellipsoid_half_size(variance: [f64; 3], sigma: f64) -> [f32; 3] {
    variance.map(|v| {
        if v.is_finite() && v > 0.0 {
            (sigma * v.sqrt()) as f32
        } else {
            0.0
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimates_1khz_to_100hz_by_stamp() {
        let mut d = Decimator::new(100.0);
        let shown = (0..1000u64).filter(|k| d.accept(k * 1_000_000)).count();
        assert_eq!(shown, 100);
        // Time going back (a restarted sim) shows at once.
        assert!(d.accept(0));
        let mut all = Decimator::new(0.0);
        assert!((0..10).all(|k| all.accept(k)));
    }

    #[test]
    fn colours_fade_with_belief_and_ellipsoids_scale_with_sigma() {
        assert_eq!(belief_colour(0, 1.0)[3], 255);
        assert_eq!(belief_colour(0, 0.0)[3], 38);
        assert_eq!(belief_colour(1, f64::NAN)[3], 38);
        assert_eq!(belief_colour(7, 0.5)[..3], mode_colour(1));
        assert_eq!(ellipsoid_half_size([0.04, 0.0, -1.0], 2.0), [0.4, 0.0, 0.0]);
    }
}
