//! The GP benchmark behind `comanip bench gp`: prediction cost against M and fit cost per mode.

use std::fmt;
use std::hint::black_box;
use std::time::Instant;

use serde::Serialize;

use super::error::GpError;
use super::fit::{FitSettings, MeanSpec, fit_mode, subsample_even};
use super::mean::{HingeSide, Hyperparameters, MeanFunction};
use super::model::GpForceModel;
use super::scalar::ScalarGp;
use super::synthetic::{SplitMix64, SyntheticContact};
use crate::{ForceModel, ForcePrediction};

/// How long to run.
#[derive(Debug, Clone, PartialEq)]
pub struct GpBenchSettings {
    /// Prediction queries per M (timed in batches of 100). Default 20000.
    pub queries: usize,
    /// Fits timed (one mode each). Default 5.
    pub fit_repeats: usize,
}

impl Default for GpBenchSettings {
    fn default() -> Self {
        Self {
            queries: 20_000,
            fit_repeats: 5,
        }
    }
}

/// Results. Predictions: one query = mean, variance, their pose gradients and the mean Hessian for all three
/// force dimensions of a 3-D-input mode (`ForceModel::predict_into`); medians over batches of 100 queries.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GpBenchReport {
    /// Median time of one query at M = 25, microseconds.
    pub predict_m25_us: f64,
    /// Same at M = 50 (the paper's M).
    pub predict_m50_us: f64,
    /// Same at M = 100.
    pub predict_m100_us: f64,
    /// Same at M = 200.
    pub predict_m200_us: f64,
    /// Median wall time of fitting one mode (subsample to 50 points, 3 force dimensions, hinge on z),
    /// from 3 demonstrations of 1500 samples each, seconds.
    pub fit_per_mode_s: f64,
    /// Samples the fit starts from.
    pub fit_samples: usize,
    /// Queries timed per M.
    pub queries: usize,
}

impl fmt::Display for GpBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "GP force model benchmark (3-D pose, 3 force dims, mean+variance+gradients+Hessian)"
        )?;
        writeln!(f, "{:<34} {:>12}", "figure", "median")?;
        for (m, v) in [
            (25, self.predict_m25_us),
            (50, self.predict_m50_us),
            (100, self.predict_m100_us),
            (200, self.predict_m200_us),
        ] {
            writeln!(f, "{:<34} {:>9.3} us", format!("predict, M = {m}"), v)?;
        }
        writeln!(
            f,
            "{:<34} {:>9.3} s",
            format!("fit one mode ({} samples, M = 50)", self.fit_samples),
            self.fit_per_mode_s
        )?;
        writeln!(
            f,
            "cost growth: mean and gradient O(M d), mean Hessian O(M d^2), variance and gradient O(M^2) (dense K_y^-1 k)"
        )
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A contact mode with M points and typical hyperparameters (prediction cost does not depend on the fit).
fn model_with_points(m: usize) -> Result<GpForceModel, GpError> {
    let demos = SyntheticContact::default().demonstrations()?;
    let mut poses = Vec::new();
    let mut forces = Vec::new();
    for d in &demos {
        for i in 0..d.len() {
            poses.extend_from_slice(d.pose(i));
            forces.extend_from_slice(d.force(i));
        }
    }
    let idx = subsample_even(poses.len() / 3, m);
    let inputs: Vec<f64> = idx
        .iter()
        .flat_map(|&i| poses[3 * i..3 * i + 3].iter().copied())
        .collect();
    let mut gps = Vec::new();
    for j in 0..3 {
        let mean = if j == 2 {
            MeanFunction::Hinge {
                input: 2,
                side: HingeSide::Below,
                c1: 0.0,
                c2: 45_000.0,
                c3: -0.34,
                smoothing: 0.0,
            }
        } else {
            MeanFunction::Zero
        };
        let targets = idx.iter().map(|&i| forces[3 * i + j]).collect();
        gps.push(ScalarGp::new(
            3,
            inputs.clone(),
            targets,
            Hyperparameters::typical(3),
            mean,
        )?);
    }
    GpForceModel::new("bench", gps)
}

fn time_predictions(model: &GpForceModel, queries: usize) -> f64 {
    const BATCH: usize = 100;
    let mut rng = SplitMix64::new(7);
    let poses: Vec<[f64; 3]> = (0..BATCH)
        .map(|_| {
            [
                0.45 + 0.07 * rng.next_f64(),
                -0.03 + 0.05 * rng.next_f64(),
                -0.345 + 0.045 * rng.next_f64(),
            ]
        })
        .collect();
    let mut out = ForcePrediction::zeros(3, 3);
    let batches = queries.div_ceil(BATCH).max(1);
    let mut per_query = Vec::with_capacity(batches);
    for _ in 0..batches {
        let t = Instant::now();
        for p in &poses {
            model.predict_into(black_box(p), &mut out);
            black_box(&out);
        }
        per_query.push(t.elapsed().as_secs_f64() * 1e6 / BATCH as f64);
    }
    median(&mut per_query)
}

/// Runs the benchmark: prediction at M = 25, 50, 100, 200 and the fit of one contact mode.
pub fn run_gp_benchmark(settings: &GpBenchSettings) -> Result<GpBenchReport, GpError> {
    let mut predict = [0.0; 4];
    for (slot, m) in predict.iter_mut().zip([25, 50, 100, 200]) {
        let model = model_with_points(m)?;
        time_predictions(&model, settings.queries / 10); // warm-up
        *slot = time_predictions(&model, settings.queries);
    }
    let spec = SyntheticContact::default();
    let demos = spec.demonstrations()?;
    let mut fit = FitSettings::new(3, 3);
    fit.means[2] = MeanSpec::Hinge {
        input: 2,
        side: Some(HingeSide::Below),
    };
    let mut times = Vec::with_capacity(settings.fit_repeats);
    for _ in 0..settings.fit_repeats.max(1) {
        let t = Instant::now();
        black_box(fit_mode("contact", &demos, &fit)?);
        times.push(t.elapsed().as_secs_f64());
    }
    Ok(GpBenchReport {
        predict_m25_us: predict[0],
        predict_m50_us: predict[1],
        predict_m100_us: predict[2],
        predict_m200_us: predict[3],
        fit_per_mode_s: median(&mut times),
        fit_samples: spec.demos * spec.samples,
        queries: settings.queries,
    })
}
