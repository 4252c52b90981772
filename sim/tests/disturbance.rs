//! Polishing vibration is mostly above 15 Hz and scales with the configured amplitude.

use comanip_sim::{Scenario, Sim};

/// Share of the signal's power above `cutoff_hz` (DFT at 1 kHz).
fn power_above(signal: &[f64], cutoff_hz: f64) -> f64 {
    let n = signal.len();
    let mean = signal.iter().sum::<f64>() / n as f64;
    let (mut low, mut total) = (0.0, 0.0);
    for k in 1..n / 2 {
        let (mut re, mut im) = (0.0, 0.0);
        for (i, x) in signal.iter().enumerate() {
            let a = std::f64::consts::TAU * (k * i) as f64 / n as f64;
            re += (x - mean) * a.cos();
            im -= (x - mean) * a.sin();
        }
        let p = re * re + im * im;
        total += p;
        if (k as f64) * 1000.0 / n as f64 <= cutoff_hz {
            low += p;
        }
    }
    1.0 - low / total
}

fn disturbance_series(scenario: Scenario, axis: usize) -> Vec<f64> {
    let mut sim = Sim::new(scenario).expect("sim");
    let hold = sim.initial_command();
    let mut out = Vec::new();
    for i in 0..3000 {
        let o = sim.step(&hold);
        if i >= 1000 {
            out.push(o.truth.disturbance_force[axis]);
        }
    }
    out
}

#[test]
fn polishing_vibration_is_mostly_above_15_hz() {
    let scenario = Scenario::builtin("polishing").expect("builtin");
    for axis in 0..3 {
        let x = disturbance_series(scenario.clone(), axis);
        let share = power_above(&x, 15.0);
        let rms = (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
        println!(
            "axis {axis}: rms {rms:.2} N, power above 15 Hz {:.1} %",
            share * 100.0
        );
        assert!(share > 0.9, "axis {axis}: only {share} above 15 Hz");
        assert!(rms > 0.2);
    }
}

#[test]
fn amplitude_is_configurable_and_none_means_none() {
    let base = Scenario::builtin("polishing").expect("builtin");
    let mut double = base.clone();
    if let Some(d) = double.disturbance.as_mut() {
        d.unbalance_n *= 2.0;
        d.broadband_n *= 2.0;
    }
    let a = disturbance_series(base.clone(), 0);
    let b = disturbance_series(double, 0);
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (2.0 * x - y).abs() < 1e-9,
            "twice the amplitude, same phase and noise"
        );
    }
    let mut none = base;
    none.disturbance = None;
    assert!(disturbance_series(none, 0).iter().all(|v| *v == 0.0));
}
