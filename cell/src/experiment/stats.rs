//! Statistics over trials: mean and sample standard deviation, series on a common time grid, mean and band.

use serde::Serialize;

/// Mean and sample standard deviation of one metric over a row's trials.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// Mean (None: no trial defined the metric).
    pub mean: Option<f64>,
    /// Sample standard deviation (n - 1; 0 with one value).
    pub sd: Option<f64>,
    /// Trials that defined the metric.
    pub n: usize,
}

/// Mean and sample standard deviation of `values`.
pub fn mean_sd(values: &[f64]) -> Stat {
    let n = values.len();
    if n == 0 {
        return Stat {
            mean: None,
            sd: None,
            n,
        };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let sd = if n > 1 {
        (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Stat {
        mean: Some(mean),
        sd: Some(sd),
        n,
    }
}

/// `series` (time-sorted `(t, value)`) sampled on `grid` by holding the last value at or before each instant
/// (None before the first sample).
pub fn sample_hold(series: &[(f64, f64)], grid: &[f64]) -> Vec<Option<f64>> {
    let mut out = Vec::with_capacity(grid.len());
    let mut j = 0;
    for &t in grid {
        while j < series.len() && series[j].0 <= t {
            j += 1;
        }
        out.push(j.checked_sub(1).map(|i| series[i].1));
    }
    out
}

/// Per instant of `grid`: mean and sample standard deviation over the trials' series (each sampled with
/// [`sample_hold`]); instants where no trial has a value are left out.
pub fn mean_band(series: &[Vec<(f64, f64)>], grid: &[f64]) -> Vec<(f64, f64, f64)> {
    let sampled: Vec<Vec<Option<f64>>> = series.iter().map(|s| sample_hold(s, grid)).collect();
    let mut out = Vec::with_capacity(grid.len());
    for (i, &t) in grid.iter().enumerate() {
        let values: Vec<f64> = sampled.iter().filter_map(|s| s[i]).collect();
        let s = mean_sd(&values);
        if let (Some(m), Some(sd)) = (s.mean, s.sd) {
            out.push((t, m, sd));
        }
    }
    out
}

/// An evenly spaced grid from `start` to `end` with step `dt`.
pub fn grid(start: f64, end: f64, dt: f64) -> Vec<f64> {
    if dt.is_nan() || dt <= 0.0 || end.is_nan() || start.is_nan() || end < start {
        return Vec::new();
    }
    let n = ((end - start) / dt).floor() as usize + 1;
    (0..n).map(|i| start + i as f64 * dt).collect()
}

/// Root mean square of `values` (0 for none).
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (mut sq, mut n) = (0.0, 0usize);
    for v in values {
        sq += v * v;
        n += 1;
    }
    if n == 0 { 0.0 } else { (sq / n as f64).sqrt() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_sd() {
        let s = mean_sd(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.mean, Some(2.5));
        assert!((s.sd.unwrap() - 1.290_994_448_735_805_6).abs() < 1e-12);
        assert_eq!(mean_sd(&[5.0]).sd, Some(0.0));
        assert_eq!(mean_sd(&[]).mean, None);
    }

    #[test]
    fn band_over_two_series() {
        let a = vec![(0.0, 1.0), (1.0, 3.0)];
        let b = vec![(0.5, 5.0)];
        let band = mean_band(&[a, b], &[0.0, 0.5, 1.0]);
        assert_eq!(band[0], (0.0, 1.0, 0.0));
        assert_eq!(band[1].1, 3.0);
        assert_eq!(band[2].1, 4.0);
        assert_eq!(grid(0.0, 1.0, 0.25).len(), 5);
        assert!((rms([3.0, 4.0].into_iter()) - 12.5f64.sqrt()).abs() < 1e-12);
    }
}
