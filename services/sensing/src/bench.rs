//! The sensing benchmark behind `comanip bench cell`: compute time of [`Sensing::process`] per raw sample.

use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::pipeline::{RawSample, Sensing};

/// Results, ns per sample (each individually timed, including 20-40 ns of `Instant::now` overhead).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensingBenchReport {
    /// Samples timed.
    pub samples: usize,
    /// Median per-sample compute, ns.
    pub process_p50_ns: f64,
    /// 99th percentile, ns.
    pub process_p99_ns: f64,
    /// Longest, ns.
    pub process_max_ns: f64,
}

impl std::fmt::Display for SensingBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "sensing per raw sample ({} samples, ns)", self.samples)?;
        writeln!(f, "  {:<24} {:>9} {:>9} {:>9}", "", "p50", "p99", "max")?;
        writeln!(
            f,
            "  {:<24} {:>9.0} {:>9.0} {:>9.0}",
            "process", self.process_p50_ns, self.process_p99_ns, self.process_max_ns
        )
    }
}

/// Times `samples` calls of [`Sensing::process`] after the start-up tare, the tool slowly rotating.
pub fn run_bench(samples: usize) -> SensingBenchReport {
    let config = Config::default();
    let mut sensing = Sensing::new(&config);
    let samples = samples.max(1);
    let mut times = Vec::with_capacity(samples);
    let total = samples + config.tare_samples as usize;
    for k in 0..total {
        let a = k as f64 * 1e-4;
        sensing.set_pose([0.0, (a / 2.0).sin(), 0.0, (a / 2.0).cos()], 0.0);
        let phase = k as f64 * 0.01;
        let sample = RawSample {
            stamp_ns: k as u64 * 1_000_000,
            wrench: [1.0 + phase.sin(), -0.5, -7.8 + phase.cos(), 0.05, -0.02, 0.01],
        };
        let start = Instant::now();
        std::hint::black_box(sensing.process(std::hint::black_box(&sample)));
        if k >= config.tare_samples as usize {
            times.push(start.elapsed().as_nanos() as u64);
        }
    }
    times.sort_unstable();
    let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize] as f64;
    SensingBenchReport {
        samples,
        process_p50_ns: q(0.5),
        process_p99_ns: q(0.99),
        process_max_ns: q(1.0),
    }
}
