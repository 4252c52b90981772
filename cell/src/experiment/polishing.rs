//! `polishing` (paper section 6.3, Figs. 10, 11, Table 3): the person guides a polishing spindle along a
//! cornered path on a table, setting the speed, while the spindle shakes the tool above 15 Hz. High impedance,
//! the baseline GP-MPC, + the frequency-domain disturbance cost (eqs. 16-17), + the human joint torque cost
//! (eq. 15): the velocity below and above 15 Hz (Table 3) and the impedance across and along the path and far
//! from the person (Fig. 10).

use std::path::Path;

use comanip_models::HumanArm;
use comanip_sim::Scenario;

use super::plot::{Line, Panel, draw};
use super::stats::{grid, mean_band, rms};
use super::{
    Aggregate, Check, Condition, Definition, DemoPerson, Effect, ExperimentError, Figure, FigureInput,
    Metric, PaperValue, ScenarioMode, Table, TeachPlan, TrialData, Variant,
};

const HIGH: &str = "high-impedance";
const BASE: &str = "baseline";
const DIST: &str = "disturbance";
const JT: &str = "disturbance-joint-torque";
const HF: &str = "hf_velocity_rms_m_s";
const LF: &str = "lf_velocity_rms_m_s";
const ACROSS: &str = "damping_across_ns_per_m";
const ALONG: &str = "damping_along_ns_per_m";
const FAR: &str = "damping_far_ns_per_m";
/// Where Table 3 splits the velocity spectrum, Hz.
pub const SPLIT_HZ: f64 = 15.0;
/// The tool counts as on the path within this distance of it (in the table's plane), m.
const ON_PATH_M: f64 = 0.03;
/// The metrics start this long after the first touch (the approach and the first impact are not polishing), s.
const SETTLE_S: f64 = 0.5;

pub(crate) fn definition() -> Result<Definition, ExperimentError> {
    Ok(Definition {
        name: "polishing",
        title: "polishing (paper section 6.3, Figs. 10, 11, Table 3)",
        description: "Each trial the person demonstrates the cornered path 3 times (pressing the spindle onto the \
                      table, setting the speed, their force, speed and path varying), one GP is fitted with a hinge \
                      mean on z, and the four conditions run on that model with the spindle on (40 Hz unbalance \
                      and broadband vibration above 15 Hz). The paper compares the four conditions in one run \
                      each; here 3 seeded trials, each taught afresh.",
        default_trials: 3,
        conditions: vec![
            Condition::from_toml(
                HIGH,
                "high impedance: mass and damping held high (no impedance to plan)",
                "experiments/polishing/high-impedance.toml",
                include_str!("../../../experiments/polishing/high-impedance.toml"),
            )?,
            Condition::from_toml(
                BASE,
                "the baseline GP-MPC (eq. 14 costs, no disturbance or joint torque term)",
                "experiments/polishing/baseline.toml",
                include_str!("../../../experiments/polishing/baseline.toml"),
            )?,
            Condition::from_toml(
                DIST,
                "+ the frequency-domain disturbance cost (eqs. 16-17)",
                "experiments/polishing/disturbance.toml",
                include_str!("../../../experiments/polishing/disturbance.toml"),
            )?,
            Condition::from_toml(
                JT,
                "+ the disturbance cost and the human joint torque cost (eq. 15, f_H = D v)",
                "experiments/polishing/disturbance-joint-torque.toml",
                include_str!("../../../experiments/polishing/disturbance-joint-torque.toml"),
            )?,
        ],
        variants: vec![Variant::builtin(
            "table",
            "flat table, path x then y, spindle at 40 Hz (`polishing`)",
            "polishing",
        )?],
        scenario_mode: ScenarioMode::Replace,
        classify: None,
        teach: TeachPlan {
            duration_s: 22.0,
            // As in contact and rail: a person's demonstrations and length scales of at least 5 cm.
            length_scale_min: 0.05,
            person: DemoPerson::person_like(),
            ..TeachPlan::default()
        },
        run_duration_s: None,
        metrics: vec![
            Metric {
                key: HF,
                description: "RMS of the tool's velocity (norm over x, y, z) above 15 Hz, from 0.5 s after the \
                              first touch to the end, by FFT (Table 3's high-frequency RMS), m/s",
                aggregate: Aggregate::MeanSd,
                compute: |d| velocity_bands(d).map(|b| b.1),
            },
            Metric {
                key: LF,
                description: "RMS of the tool's velocity below 15 Hz (the intentional motion, Table 3's \
                              low-frequency RMS), same window, m/s",
                aggregate: Aggregate::MeanSd,
                compute: |d| velocity_bands(d).map(|b| b.0),
            },
            Metric {
                key: ACROSS,
                description: "mean damping rendered across the path (in the table's plane, normal to the path \
                              segment the tool is on), on the path in contact, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| directional(d, Direction::Across, |s| s.damping),
            },
            Metric {
                key: ALONG,
                description: "mean damping rendered along the path, on the path in contact, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| directional(d, Direction::Along, |s| s.damping),
            },
            Metric {
                key: "mass_across_kg",
                description: "mean mass rendered across the path, on the path in contact, kg",
                aggregate: Aggregate::MeanSd,
                compute: |d| directional(d, Direction::Across, |s| s.mass),
            },
            Metric {
                key: "mass_along_kg",
                description: "mean mass rendered along the path, on the path in contact, kg",
                aggregate: Aggregate::MeanSd,
                compute: |d| directional(d, Direction::Along, |s| s.mass),
            },
            Metric {
                key: FAR,
                description: "mean in-plane damping ((D_x + D_y) / 2) on the path's far half from the person's \
                              shoulder (farther than the middle of the path's nearest and farthest points), Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| by_distance(d, true),
            },
            Metric {
                key: "damping_near_ns_per_m",
                description: "mean in-plane damping on the path's near half, Ns/m",
                aggregate: Aggregate::MeanSd,
                compute: |d| by_distance(d, false),
            },
            Metric {
                key: "joint_torque_rms_nm",
                description: "RMS of the person's shoulder and elbow torques (norm of eq. 11's tau_H = J_H^T f_h, \
                              the arm of the scenario, the hand at the handle), in contact, N m",
                aggregate: Aggregate::MeanSd,
                compute: joint_torque_rms,
            },
            Metric {
                key: "path_progress_share",
                description: "share of the path's length the tool covered by the end",
                aggregate: Aggregate::MeanSd,
                compute: path_progress,
            },
            Metric {
                key: "mpc_rate_hz",
                description: "plans per simulated second",
                aggregate: Aggregate::MeanSd,
                compute: |d| {
                    let span = d.end_s() - d.truth.first()?.t_s;
                    (span > 0.0).then(|| d.plans.len() as f64 / span)
                },
            },
        ],
        effects: vec![
            Effect {
                claim: "the disturbance cost and high impedance lower the high-frequency (> 15 Hz) velocity RMS \
                        against the baseline (Table 3)",
                figures: &["fig11"],
                check: hf_effect,
            },
            Effect {
                claim: "high impedance also lowers the low-frequency (intentional) motion, the other conditions do \
                        not (within 20 % of the baseline's; Table 3)",
                figures: &["fig11"],
                check: lf_effect,
            },
            Effect {
                claim: "the disturbance cost raises the damping across the path more than along it (Fig. 10(b))",
                figures: &["fig10"],
                check: directional_effect,
            },
            Effect {
                claim: "the joint torque cost lowers the damping far from the person (Fig. 10(c))",
                figures: &["fig10"],
                check: far_effect,
            },
        ],
        figures: vec![
            Figure {
                id: "fig10",
                file: "fig10_polishing_impedance.png",
                caption: "Damping and mass rendered along x (solid) and y (dashed) over time, mean and +-1 sd over \
                          trials, one row per condition (Fig. 10(d)); the corner of the path is where x and y swap",
                draw: fig10,
            },
            Figure {
                id: "fig11",
                file: "fig11_polishing_velocity.png",
                caption: "The tool's velocity over one second of polishing, first trial, per condition (Fig. 11)",
                draw: fig11,
            },
        ],
        paper: vec![
            PaperValue {
                quantity: "high-frequency velocity RMS (Table 3)",
                condition: HIGH,
                variant: "table",
                metric: HF,
                paper: "5.4e-6",
            },
            PaperValue {
                quantity: "high-frequency velocity RMS (Table 3)",
                condition: BASE,
                variant: "table",
                metric: HF,
                paper: "7.3e-6",
            },
            PaperValue {
                quantity: "high-frequency velocity RMS (Table 3)",
                condition: DIST,
                variant: "table",
                metric: HF,
                paper: "6.5e-6",
            },
            PaperValue {
                quantity: "high-frequency velocity RMS (Table 3)",
                condition: JT,
                variant: "table",
                metric: HF,
                paper: "7.6e-6",
            },
            PaperValue {
                quantity: "low-frequency velocity RMS (Table 3)",
                condition: HIGH,
                variant: "table",
                metric: LF,
                paper: "0.8e-4",
            },
            PaperValue {
                quantity: "low-frequency velocity RMS (Table 3)",
                condition: BASE,
                variant: "table",
                metric: LF,
                paper: "4.2e-4",
            },
            PaperValue {
                quantity: "low-frequency velocity RMS (Table 3)",
                condition: DIST,
                variant: "table",
                metric: LF,
                paper: "4.2e-4",
            },
            PaperValue {
                quantity: "low-frequency velocity RMS (Table 3)",
                condition: JT,
                variant: "table",
                metric: LF,
                paper: "4.1e-4",
            },
        ],
        notes: vec![
            "Table 3's units are not stated; its low-frequency RMS (4.2e-4) is far below the speed of guiding a \
             spindle along a path, so it is likely not m/s of the raw velocity. Ours are m/s of the simulated \
             tool's velocity: compare the ratios between conditions, not the values."
                .into(),
        ],
    })
}

/// RMS of `signal` (sampled every `dt` s) below and above `split_hz`, by Parseval on its zero-padded FFT: the
/// two squares sum to the signal's mean square (the DC part is in the lower band).
pub fn band_rms(signal: &[f64], dt: f64, split_hz: f64) -> (f64, f64) {
    let n = signal.len();
    if n < 2 || dt.is_nan() || dt <= 0.0 {
        return (0.0, 0.0);
    }
    let len = n.next_power_of_two();
    let mut re = vec![0.0; len];
    let mut im = vec![0.0; len];
    re[..n].copy_from_slice(signal);
    if !comanip_recorder::spectrum::fft(&mut re, &mut im) {
        return (0.0, 0.0);
    }
    let (mut low, mut high) = (0.0, 0.0);
    for k in 0..len {
        // Bin k of a two-sided spectrum: frequency min(k, len - k) / (len dt).
        let f = k.min(len - k) as f64 / (len as f64 * dt);
        let p = re[k] * re[k] + im[k] * im[k];
        if f < split_hz {
            low += p;
        } else {
            high += p;
        }
    }
    // sum |X_k|^2 = len * sum x^2 (Parseval); the mean square is over the n samples.
    let scale = 1.0 / (len as f64 * n as f64);
    ((low * scale).sqrt(), (high * scale).sqrt())
}

/// Start of the polishing window: 0.5 s after the first touch.
fn window_start(d: &TrialData) -> Option<f64> {
    d.first_contact_s().map(|t| t + SETTLE_S)
}

/// Velocity RMS (norm over the axes) below and above [`SPLIT_HZ`] in the polishing window.
fn velocity_bands(d: &TrialData) -> Option<(f64, f64)> {
    let from = window_start(d)?;
    let states: Vec<_> = d.states.iter().filter(|s| s.t_s >= from).collect();
    if states.len() < 256 {
        return None;
    }
    let dt = (states[states.len() - 1].t_s - states[0].t_s) / (states.len() - 1) as f64;
    let (mut low, mut high) = (0.0, 0.0);
    for k in 0..3 {
        let v: Vec<f64> = states.iter().map(|s| s.velocity[k]).collect();
        let (l, h) = band_rms(&v, dt, SPLIT_HZ);
        low += l * l;
        high += h * h;
    }
    Some((low.sqrt(), high.sqrt()))
}

/// The path: the first goal's waypoints in the table's plane (x, y).
fn path(s: &Scenario) -> Vec<[f64; 2]> {
    s.person
        .goals
        .first()
        .map(|g| g.waypoints_m.iter().map(|w| [w[0], w[1]]).collect())
        .unwrap_or_default()
}

/// Nearest segment of `path` to `p`: `(distance, unit direction, arc length at the nearest point)`.
fn nearest(path: &[[f64; 2]], p: [f64; 2]) -> Option<(f64, [f64; 2], f64)> {
    let mut best: Option<(f64, [f64; 2], f64)> = None;
    let mut arc = 0.0;
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = d[0].hypot(d[1]);
        if len < 1e-9 {
            continue;
        }
        let u = [d[0] / len, d[1] / len];
        let s = ((p[0] - a[0]) * u[0] + (p[1] - a[1]) * u[1]).clamp(0.0, len);
        let q = [a[0] + s * u[0], a[1] + s * u[1]];
        let dist = (p[0] - q[0]).hypot(p[1] - q[1]);
        if best.is_none_or(|b| dist < b.0) {
            best = Some((dist, u, arc + s));
        }
        arc += len;
    }
    best
}

#[derive(Clone, Copy)]
enum Direction {
    Along,
    Across,
}

/// Driver samples in the polishing window, on the path and in contact, with the path direction there and the
/// tool position.
fn on_path(d: &TrialData) -> Vec<(&super::DriverSample, [f64; 2], [f64; 3])> {
    let (Some(s), Some(from)) = (d.scenario.as_ref(), window_start(d)) else {
        return Vec::new();
    };
    let path = path(s);
    let mut out = Vec::new();
    let mut ti = 0;
    for r in d.driver.iter().filter(|r| r.t_s >= from && r.mpc) {
        while ti + 1 < d.truth.len() && d.truth[ti + 1].t_s <= r.t_s {
            ti += 1;
        }
        if !d.truth.get(ti).is_some_and(|t| t.in_contact) {
            continue;
        }
        let Some(state) = d.state_at(r.t_s) else { continue };
        let p = state.position;
        if let Some((dist, u, _)) = nearest(&path, [p[0], p[1]])
            && dist <= ON_PATH_M
        {
            out.push((r, u, p));
        }
    }
    out
}

/// Mean of `u^T diag(value) u` with `u` along the path or across it (in the plane).
fn directional(d: &TrialData, dir: Direction, value: fn(&super::DriverSample) -> [f64; 3]) -> Option<f64> {
    let samples = on_path(d);
    let values: Vec<f64> = samples
        .iter()
        .map(|(r, u, _)| {
            let w = match dir {
                Direction::Along => *u,
                Direction::Across => [-u[1], u[0]],
            };
            let v = value(r);
            w[0] * w[0] * v[0] + w[1] * w[1] * v[1]
        })
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Mean in-plane damping on the far (`far`) or near half of the path, by distance from the shoulder.
fn by_distance(d: &TrialData, far: bool) -> Option<f64> {
    let s = d.scenario.as_ref()?;
    let sh = s.person.shoulder_m;
    let path = path(s);
    let dist = |p: [f64; 2]| (p[0] - sh[0]).hypot(p[1] - sh[1]);
    // The path's nearest and farthest points from the shoulder (sampled along it).
    let mut range = (f64::INFINITY, 0.0f64);
    for w in path.windows(2) {
        for i in 0..=50 {
            let a = i as f64 / 50.0;
            let p = [
                w[0][0] + a * (w[1][0] - w[0][0]),
                w[0][1] + a * (w[1][1] - w[0][1]),
            ];
            range = (range.0.min(dist(p)), range.1.max(dist(p)));
        }
    }
    let mid = 0.5 * (range.0 + range.1);
    let values: Vec<f64> = on_path(d)
        .iter()
        .filter(|(_, _, p)| (dist([p[0], p[1]]) > mid) == far)
        .map(|(r, _, _)| 0.5 * (r.damping[0] + r.damping[1]))
        .collect();
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn joint_torque_rms(d: &TrialData) -> Option<f64> {
    let s = d.scenario.as_ref()?;
    let from = window_start(d)?;
    let arm = HumanArm::new(s.person.shoulder_m, s.person.upper_arm_m, s.person.lower_arm_m).ok()?;
    let h = s.tool.handle_offset_m;
    let values: Vec<f64> = d
        .truth
        .iter()
        .filter(|t| t.t_s >= from && t.in_contact)
        .step_by(10)
        .filter_map(|t| {
            let p = d.state_at(t.t_s)?.position;
            let (q, _) = arm.inverse_kinematics_clamped(&[p[0] + h[0], p[1] + h[1], p[2] + h[2]]);
            let tau = arm.joint_torques(&q, &t.human_force);
            Some(tau.iter().map(|x| x * x).sum::<f64>().sqrt())
        })
        .collect();
    (!values.is_empty()).then(|| rms(values.into_iter()))
}

fn path_progress(d: &TrialData) -> Option<f64> {
    let s = d.scenario.as_ref()?;
    let path = path(s);
    let total: f64 = path
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum();
    let end = d.states.last()?.position;
    let (_, _, arc) = nearest(&path, [end[0], end[1]])?;
    (total > 0.0).then(|| arc / total)
}

fn need(t: &Table, c: &str, m: &str) -> Result<f64, Check> {
    t.mean(c, "table", m)
        .ok_or_else(|| Check::new(false, format!("not measured: {m} of {c}")))
}

fn hf_effect(t: &Table) -> Check {
    let run = || -> Result<Check, Check> {
        let (h, b, d) = (need(t, HIGH, HF)?, need(t, BASE, HF)?, need(t, DIST, HF)?);
        Ok(Check::new(
            d < b && h < b,
            format!("high-frequency RMS: {HIGH} {h:.2e}, {BASE} {b:.2e}, {DIST} {d:.2e} m/s"),
        ))
    };
    run().unwrap_or_else(|c| c)
}

fn lf_effect(t: &Table) -> Check {
    let run = || -> Result<Check, Check> {
        let (h, b, d, j) = (
            need(t, HIGH, LF)?,
            need(t, BASE, LF)?,
            need(t, DIST, LF)?,
            need(t, JT, LF)?,
        );
        let within = |x: f64| (x - b).abs() <= 0.2 * b;
        Ok(Check::new(
            h < 0.8 * b && within(d) && within(j),
            format!(
                "low-frequency RMS: {HIGH} {h:.2e}, {BASE} {b:.2e}, {DIST} {d:.2e}, {JT} {j:.2e} m/s (high below \
                 80 % of the baseline, the others within 20 % of it)"
            ),
        ))
    };
    run().unwrap_or_else(|c| c)
}

fn directional_effect(t: &Table) -> Check {
    let run = || -> Result<Check, Check> {
        let (ba, bl) = (need(t, BASE, ACROSS)?, need(t, BASE, ALONG)?);
        let (da, dl) = (need(t, DIST, ACROSS)?, need(t, DIST, ALONG)?);
        Ok(Check::new(
            da - ba > dl - bl && da > ba,
            format!(
                "damping across / along the path: {BASE} {ba:.0} / {bl:.0}, {DIST} {da:.0} / {dl:.0} Ns/m (across \
                 +{:.0}, along {:+.0})",
                da - ba,
                dl - bl
            ),
        ))
    };
    run().unwrap_or_else(|c| c)
}

fn far_effect(t: &Table) -> Check {
    let run = || -> Result<Check, Check> {
        let (d, j) = (need(t, DIST, FAR)?, need(t, JT, FAR)?);
        let near = |c: &str| {
            t.mean(c, "table", "damping_near_ns_per_m")
                .map_or("-".into(), |x| format!("{x:.0}"))
        };
        Ok(Check::new(
            j < d,
            format!(
                "damping on the far half of the path: {DIST} {d:.0}, {JT} {j:.0} Ns/m (near half: {} and {})",
                near(DIST),
                near(JT)
            ),
        ))
    };
    run().unwrap_or_else(|c| c)
}

fn fig10(input: &FigureInput<'_>, path: &Path) -> Result<(), ExperimentError> {
    let mut panels = Vec::new();
    for v in input.variants {
        for (ci, c) in input.conditions.iter().enumerate() {
            let trials = input.trials_of(c.name, &v.name);
            if trials.is_empty() {
                continue;
            }
            let end = trials.iter().map(|t| t.data.end_s()).fold(0.0, f64::max);
            let g = grid(0.0, end, 0.05);
            let lines = |f: fn(&super::DriverSample) -> [f64; 3]| -> Vec<Line> {
                [(0, "x"), (1, "y")]
                    .iter()
                    .map(|(k, axis)| Line {
                        label: (*axis).to_owned(),
                        colour: ci,
                        dashed: *k == 1,
                        points: mean_band(
                            &trials
                                .iter()
                                .map(|t| t.data.driver.iter().map(|s| (s.t_s, f(s)[*k])).collect())
                                .collect::<Vec<_>>(),
                            &g,
                        ),
                    })
                    .collect()
            };
            panels.push(Panel {
                title: format!("{}: damping", c.name),
                x_desc: "time (s)".into(),
                y_desc: "damping (Ns/m)".into(),
                lines: lines(|s| s.damping),
                ..Panel::default()
            });
            panels.push(Panel {
                title: format!("{}: mass", c.name),
                x_desc: "time (s)".into(),
                y_desc: "mass (kg)".into(),
                lines: lines(|s| s.mass),
                ..Panel::default()
            });
        }
    }
    let rows = panels.len().div_ceil(2);
    draw(
        path,
        "Polishing: impedance over time, x solid, y dashed (Fig. 10(d))",
        (1400, 300 * rows.max(1) as u32 + 40),
        rows,
        2,
        &panels,
    )
}

fn fig11(input: &FigureInput<'_>, path: &Path) -> Result<(), ExperimentError> {
    let mut panels = Vec::new();
    for v in input.variants {
        for c in input.conditions {
            let Some(trial) = input.trials_of(c.name, &v.name).into_iter().next() else {
                continue;
            };
            let d = &trial.data;
            // One second from the middle of the polishing window.
            let Some(from) = window_start(d) else { continue };
            let mid = 0.5 * (from + d.end_s());
            let lines = ["x", "y", "z"]
                .iter()
                .enumerate()
                .map(|(k, axis)| Line {
                    label: format!("v{axis}"),
                    colour: k,
                    dashed: false,
                    points: d
                        .states
                        .iter()
                        .filter(|s| s.t_s >= mid && s.t_s <= mid + 1.0)
                        .map(|s| (s.t_s, s.velocity[k], 0.0))
                        .collect(),
                })
                .collect();
            panels.push(Panel {
                title: format!("{} ({}, trial {})", c.name, v.name, trial.index),
                x_desc: "time (s)".into(),
                y_desc: "velocity (m/s)".into(),
                lines,
                ..Panel::default()
            });
        }
    }
    let rows = panels.len();
    draw(
        path,
        "Polishing: tool velocity (Fig. 11)",
        (1200, 260 * rows.max(1) as u32 + 40),
        rows,
        1,
        &panels,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn band_rms_splits_two_tones_at_15_hz() {
        let dt = 0.001;
        // Tones on FFT bins (16 and 328 of 8192 at 1 kHz: 1.95 and 40.04 Hz), so there is no leakage.
        let tone = |i: usize, bin: f64| (2.0 * std::f64::consts::PI * bin * i as f64 / 8192.0).sin();
        let v: Vec<f64> = (0..8192)
            .map(|i| 0.02 * tone(i, 16.0) + 0.001 * tone(i, 328.0))
            .collect();
        let (low, high) = band_rms(&v, dt, SPLIT_HZ);
        // RMS of a sine is its amplitude / sqrt(2).
        assert!((low - 0.02 / 2f64.sqrt()).abs() < 1e-9, "{low}");
        assert!((high - 0.001 / 2f64.sqrt()).abs() < 1e-9, "{high}");
        // Zero-padded (not a power of two): the two bands still sum to the mean square.
        let w = &v[..5000];
        let (low, high) = band_rms(w, dt, SPLIT_HZ);
        let ms = w.iter().map(|x| x * x).sum::<f64>() / w.len() as f64;
        assert!((low * low + high * high - ms).abs() < 1e-12);
        assert!(high < 0.1 * low && high > 0.0005);
    }

    #[test]
    fn nearest_segment_and_arc_length() {
        let p = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.3]];
        let (d, u, s) = nearest(&p, [0.1, 0.01]).unwrap_or_default();
        assert!((d - 0.01).abs() < 1e-12 && (u[0] - 1.0).abs() < 1e-12 && (s - 0.1).abs() < 1e-12);
        let (_, u, s) = nearest(&p, [0.21, 0.2]).unwrap_or_default();
        assert!((u[1] - 1.0).abs() < 1e-12 && (s - 0.4).abs() < 1e-12);
    }
}
