//! The driver benchmark behind `comanip bench cell`: compute time of [`Driver::tick`] and of loading a plan.

use std::time::Instant;

use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::{Time, Wrench};
use serde::Serialize;

use crate::config::{Config, RotationMode};
use crate::driver::{Driver, StateInput, WrenchInput};
use crate::plan::PlanBuffer;

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BenchConfig {
    /// Ticks timed (1 ms apart on the robot clock); a new 5-step plan every 10 ticks.
    pub ticks: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self { ticks: 100_000 }
    }
}

/// Results, in nanoseconds per call (medians and 99th percentiles of individually timed calls; each includes
/// about 20-40 ns of `Instant::now` overhead).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DriverBenchReport {
    /// Ticks timed.
    pub ticks: usize,
    /// Median tick, translational axes only (rotation stiff, the default), ns.
    pub tick_p50_ns: f64,
    /// 99th percentile tick, ns.
    pub tick_p99_ns: f64,
    /// Longest tick, ns.
    pub tick_max_ns: f64,
    /// Median tick with the rotational admittance on, ns.
    pub tick_rot_p50_ns: f64,
    /// 99th percentile tick with rotation, ns.
    pub tick_rot_p99_ns: f64,
    /// Median `PlanBuffer::load` of a 5-step plan (off the real-time thread), ns.
    pub plan_load_p50_ns: f64,
}

impl std::fmt::Display for DriverBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "driver tick ({} ticks, ns per call)", self.ticks)?;
        writeln!(f, "  {:<32} {:>9} {:>9} {:>9}", "", "p50", "p99", "max")?;
        writeln!(
            f,
            "  {:<32} {:>9.0} {:>9.0} {:>9.0}",
            "tick (rotation stiff)", self.tick_p50_ns, self.tick_p99_ns, self.tick_max_ns
        )?;
        writeln!(
            f,
            "  {:<32} {:>9.0} {:>9.0} {:>9}",
            "tick (rotational admittance)", self.tick_rot_p50_ns, self.tick_rot_p99_ns, "-"
        )?;
        writeln!(
            f,
            "  {:<32} {:>9.0} {:>9} {:>9}",
            "plan load (5 steps)", self.plan_load_p50_ns, "-", "-"
        )
    }
}

fn quantile(sorted: &[u64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64
}

fn time_ticks(config: &Config, ticks: usize) -> (Vec<u64>, Vec<u64>) {
    let mut driver = Driver::new(config);
    let mut spare = PlanBuffer::boxed();
    let mut plan = ImpedancePlan {
        step_dt: 0.02,
        valid_for: 0.1,
        steps: vec![
            ImpedanceStep {
                force_reference: Wrench::from_array([2.0, -1.0, 5.0, 0.1, 0.0, 0.0]),
                mass: [15.0, 15.0, 15.0, 0.5, 0.5, 0.5],
                damping: [900.0, 900.0, 900.0, 10.0, 10.0, 10.0],
            };
            5
        ],
        ..ImpedancePlan::default()
    };
    let mut tick_ns = Vec::with_capacity(ticks);
    let mut load_ns = Vec::with_capacity(ticks / 10 + 1);
    let mut position = [0.7, 0.0, 0.5];
    let mut t = 1_000_000_000u64;
    for k in 0..ticks {
        t += 1_000_000;
        if k % 10 == 0 {
            plan.plan_id += 1;
            plan.header.stamp = Time::from_nanos(t);
            let start = Instant::now();
            let loaded = spare.load(&plan, config);
            load_ns.push(start.elapsed().as_nanos() as u64);
            if loaded.is_ok() {
                let _ = driver.offer_plan(&mut spare, t);
            }
        }
        let phase = k as f64 * 0.002;
        let state = StateInput {
            stamp_ns: t,
            position,
            orientation: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
        };
        let wrench = WrenchInput {
            stamp_ns: t,
            wrench: [
                10.0 * phase.sin(),
                5.0 * phase.cos(),
                -4.0,
                0.3 * phase.sin(),
                0.0,
                0.1,
            ],
        };
        let start = Instant::now();
        let command = driver.tick(std::hint::black_box(&state), Some(&wrench));
        tick_ns.push(start.elapsed().as_nanos() as u64);
        if let Some(c) = command {
            position = c.position;
        }
    }
    tick_ns.sort_unstable();
    load_ns.sort_unstable();
    (tick_ns, load_ns)
}

/// Runs the benchmark.
pub fn run_bench(bench: &BenchConfig) -> DriverBenchReport {
    let ticks = bench.ticks.max(1);
    let stiff = Config::default();
    let (tick, load) = time_ticks(&stiff, ticks);
    let rot = Config {
        rotation: RotationMode::Admittance,
        ..Config::default()
    };
    let (tick_rot, _) = time_ticks(&rot, ticks);
    DriverBenchReport {
        ticks,
        tick_p50_ns: quantile(&tick, 0.5),
        tick_p99_ns: quantile(&tick, 0.99),
        tick_max_ns: tick.last().copied().unwrap_or(0) as f64,
        tick_rot_p50_ns: quantile(&tick_rot, 0.5),
        tick_rot_p99_ns: quantile(&tick_rot, 0.99),
        plan_load_p50_ns: quantile(&load, 0.5),
    }
}
