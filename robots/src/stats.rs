//! A fixed-size latency histogram: recording allocates nothing.

/// Durations in 1 us bins up to `N` us; longer ones land in the last bin, the maximum is kept exactly.
#[derive(Debug, Clone)]
pub struct Histogram<const N: usize> {
    bins: [u32; N],
    count: u64,
    max_ns: u64,
}

impl<const N: usize> Default for Histogram<N> {
    fn default() -> Self {
        Self {
            bins: [0; N],
            count: 0,
            max_ns: 0,
        }
    }
}

impl<const N: usize> Histogram<N> {
    /// Records one duration, ns.
    pub fn record(&mut self, ns: u64) {
        let i = usize::try_from(ns / 1000).unwrap_or(usize::MAX).min(N - 1);
        self.bins[i] = self.bins[i].saturating_add(1);
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The `q`-quantile, us (the centre of its bin; the maximum for the last bin), 0 when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                if i == N - 1 {
                    break;
                }
                return (i as f64 + 0.5).min(self.max_ns as f64 * 1e-3);
            }
        }
        self.max_ns as f64 * 1e-3
    }

    /// Durations recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The longest duration, us.
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 * 1e-3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_come_from_the_bins() {
        let mut h = Histogram::<100>::default();
        for us in 0..100u64 {
            h.record(us * 1000 + 200);
        }
        assert_eq!(h.count, 100);
        assert!((h.quantile_us(0.5) - 49.5).abs() < 1e-9);
        assert!((h.quantile_us(0.99) - 98.5).abs() < 1e-9);
        h.record(5_000_000);
        assert!((h.max_us() - 5000.0).abs() < 1e-9 && (h.quantile_us(1.0) - 5000.0).abs() < 1e-9);
    }
}
