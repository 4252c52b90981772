//! Loop timing statistics over a reporting window: fixed-size histograms, so recording and reading allocate
//! nothing and cost O(1) and O(bins).

/// A histogram of durations with `N` bins of `bin_ns` each; longer durations land in the last bin (and the
/// maximum is kept exactly).
#[derive(Debug, Clone)]
pub struct Histogram<const N: usize> {
    bin_ns: u64,
    bins: [u32; N],
    count: u64,
    max_ns: u64,
}

impl<const N: usize> Histogram<N> {
    /// An empty histogram with bins `bin_ns` wide.
    pub fn new(bin_ns: u64) -> Self {
        Self {
            bin_ns: bin_ns.max(1),
            bins: [0; N],
            count: 0,
            max_ns: 0,
        }
    }

    /// Records one duration.
    pub fn record(&mut self, ns: u64) {
        let i = usize::try_from(ns / self.bin_ns).unwrap_or(usize::MAX).min(N - 1);
        self.bins[i] = self.bins[i].saturating_add(1);
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Samples recorded since the last reset.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Longest duration recorded, ns.
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The `q`-quantile (0..=1), ns: the centre of the bin holding it (at most half a bin off), 0 when empty.
    pub fn quantile_ns(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                if i == N - 1 {
                    return self.max_ns as f64;
                }
                let centre = (i as f64 + 0.5) * self.bin_ns as f64;
                return centre.min(self.max_ns as f64);
            }
        }
        self.max_ns as f64
    }

    /// Empties the histogram for the next window.
    pub fn reset(&mut self) {
        self.bins = [0; N];
        self.count = 0;
        self.max_ns = 0;
    }
}

/// Period and compute-time statistics of a loop, reset per reporting window.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Wall-clock interval between tick starts: 10 us bins up to 20 ms.
    pub period: Histogram<2000>,
    /// Compute time per tick: 50 ns bins up to 100 us.
    pub compute: Histogram<2000>,
    /// Ticks whose compute time exceeded the budget, since start.
    pub overruns: u64,
}

impl Default for LoopStats {
    fn default() -> Self {
        Self {
            period: Histogram::new(10_000),
            compute: Histogram::new(50),
            overruns: 0,
        }
    }
}

impl LoopStats {
    /// The window's figures as the protocol's `LoopTiming`, in microseconds.
    pub fn report(&self) -> comanip_protocol::msgs::LoopTiming {
        comanip_protocol::msgs::LoopTiming {
            period_p50_us: self.period.quantile_ns(0.5) / 1e3,
            period_p99_us: self.period.quantile_ns(0.99) / 1e3,
            period_max_us: self.period.max_ns() as f64 / 1e3,
            overruns: self.overruns,
            compute_p50_us: self.compute.quantile_ns(0.5) / 1e3,
            compute_p99_us: self.compute.quantile_ns(0.99) / 1e3,
        }
    }

    /// Starts a new window (the overrun count keeps running).
    pub fn reset_window(&mut self) {
        self.period.reset();
        self.compute.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_within_half_a_bin() {
        let mut h: Histogram<100> = Histogram::new(10);
        for ns in 1..=1000u64 {
            h.record(ns % 500);
        }
        assert!(
            (h.quantile_ns(0.5) - 250.0).abs() <= 10.0,
            "{}",
            h.quantile_ns(0.5)
        );
        assert_eq!(h.max_ns(), 499);
        h.record(10_000);
        assert_eq!(h.quantile_ns(1.0), 10_000.0);
        h.reset();
        assert_eq!(h.quantile_ns(0.5), 0.0);
    }
}
