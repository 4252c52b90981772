//! Power spectra of sampled signals: a radix-2 FFT and Welch's averaged periodogram, for the velocity spectrum
//! of the polishing task (the paper compares vibration power below and above 15 Hz).

/// In-place radix-2 FFT of `(re, im)`; the length must be a power of two (any other length is left unchanged
/// and `false` is returned).
pub fn fft(re: &mut [f64], im: &mut [f64]) -> bool {
    let n = re.len();
    if n != im.len() || !n.is_power_of_two() {
        return false;
    }
    let mut j = 0usize;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let angle = -2.0 * std::f64::consts::PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (s, c) = (angle * k as f64).sin_cos();
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * c - im[b] * s;
                let ti = re[b] * s + im[b] * c;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len <<= 1;
    }
    true
}

/// A one-sided power spectral density: `psd[k]` at `freq_hz[k]`, in signal units squared per Hz.
#[derive(Debug, Clone, PartialEq)]
pub struct Psd {
    /// Bin frequencies, Hz, from 0 to the Nyquist frequency.
    pub freq_hz: Vec<f64>,
    /// Density per bin.
    pub psd: Vec<f64>,
    /// Bin width, Hz.
    pub df: f64,
}

impl Psd {
    /// Power (mean square) in `[lo_hz, hi_hz)`, by summing the density over those bins.
    pub fn band_power(&self, lo_hz: f64, hi_hz: f64) -> f64 {
        self.freq_hz
            .iter()
            .zip(&self.psd)
            .filter(|(f, _)| **f >= lo_hz && **f < hi_hz)
            .map(|(_, p)| p * self.df)
            .sum()
    }
}

/// Welch's PSD of `signal` sampled at `fs_hz`: Hann-windowed segments of `segment` samples (a power of two),
/// half overlapping, each detrended by its mean. `None` when the signal is shorter than one segment.
pub fn welch(signal: &[f64], fs_hz: f64, segment: usize) -> Option<Psd> {
    if !segment.is_power_of_two() || segment < 4 || signal.len() < segment || fs_hz <= 0.0 {
        return None;
    }
    let window: Vec<f64> = (0..segment)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / segment as f64).cos())
        .collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let bins = segment / 2 + 1;
    let mut psd = vec![0.0; bins];
    let mut re = vec![0.0; segment];
    let mut im = vec![0.0; segment];
    let mut count = 0usize;
    let mut start = 0;
    while start + segment <= signal.len() {
        let chunk = &signal[start..start + segment];
        let mean = chunk.iter().sum::<f64>() / segment as f64;
        for i in 0..segment {
            re[i] = (chunk[i] - mean) * window[i];
            im[i] = 0.0;
        }
        fft(&mut re, &mut im);
        for (k, p) in psd.iter_mut().enumerate() {
            *p += re[k] * re[k] + im[k] * im[k];
        }
        count += 1;
        start += segment / 2;
    }
    let scale = 1.0 / (fs_hz * window_power * count as f64);
    for (k, p) in psd.iter_mut().enumerate() {
        // One-sided: double every bin but DC and Nyquist.
        let twice = if k == 0 || k == bins - 1 { 1.0 } else { 2.0 };
        *p *= scale * twice;
    }
    let df = fs_hz / segment as f64;
    Some(Psd {
        freq_hz: (0..bins).map(|k| k as f64 * df).collect(),
        psd,
        df,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_of_an_impulse_and_a_tone() {
        let mut re = vec![0.0; 8];
        let mut im = vec![0.0; 8];
        re[0] = 1.0;
        assert!(fft(&mut re, &mut im));
        assert!(re.iter().all(|&x| (x - 1.0).abs() < 1e-12));
        let n = 64;
        let mut re: Vec<f64> = (0..n)
            .map(|i| (2.0 * std::f64::consts::PI * 5.0 * i as f64 / n as f64).cos())
            .collect();
        let mut im = vec![0.0; n];
        fft(&mut re, &mut im);
        assert!((re[5] - n as f64 / 2.0).abs() < 1e-9);
        assert!(re[6].abs() < 1e-9 && im[5].abs() < 1e-9);
        assert!(!fft(&mut [0.0; 6], &mut [0.0; 6]));
    }

    #[test]
    fn welch_band_powers_match_the_tones() {
        // 0.2 amplitude at 4 Hz below the 15 Hz split, 0.05 at 40 Hz above: mean squares 0.02 and 0.00125.
        let fs = 1000.0;
        let x: Vec<f64> = (0..30_000)
            .map(|i| {
                let t = i as f64 / fs;
                0.2 * (2.0 * std::f64::consts::PI * 4.0 * t).sin()
                    + 0.05 * (2.0 * std::f64::consts::PI * 40.0 * t).sin()
                    + 1.5
            })
            .collect();
        let psd = welch(&x, fs, 1024).unwrap();
        let below = psd.band_power(0.5, 15.0);
        let above = psd.band_power(15.0, 500.0);
        assert!((below - 0.02).abs() / 0.02 < 0.05, "{below}");
        assert!((above - 0.00125).abs() / 0.00125 < 0.05, "{above}");
        assert!(welch(&x[..100], fs, 1024).is_none());
    }
}
