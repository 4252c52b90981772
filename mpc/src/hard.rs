//! The hard problem set of the planner benchmark: GPs fitted from clean demonstrations of stiff contact (noise
//! variance well below 1 N^2), a replay that dwells past the kink of the hinge for many steps, wide bounds and
//! rate limits, constraints on every axis, the authors' integrator, both impedance schedules, H = 5 / 0.045 s
//! and H = 20 / 0.02 s, on the exact hinge.
use comanip_models::{Demonstration, FitSettings, HingeSide, MeanSpec, ModelSet, SyntheticContact, fit_mode};

use crate::problem::{ModelSpec, PROBLEM_FILE_VERSION, ProblemError, ProblemFile, ReplayRecord};
use crate::settings::{ImpedanceSchedule, PlannerSettings};

/// Contact stiffnesses of the hard set (N/m): the paper's contact experiments (section 6.1).
pub const HARD_STIFFNESSES: [f64; 3] = [15_000.0, 45_000.0, 126_000.0];

/// Surface of mode 0 (m, z); mode 1's surface lies 1 mm lower.
const SURFACE_A: f64 = -0.34;
const SURFACE_B: f64 = -0.341;
/// How far past mode 0's surface the replay dwells (m).
pub const HARD_DWELL_DEPTH: f64 = 0.00036;
/// Replay records: 141 approaching from 2 cm above the surface, then 60 dwelling past the kink.
pub const HARD_RECORDS: usize = 201;
const APPROACH_RECORDS: usize = 141;

/// The two GP modes of one stiffness: fitted from synthetic demonstrations with 0.35 N force noise (a noise
/// variance near 0.1 N^2, against 12.5-15 N^2 for the built-in problem's), hinge mean on z.
pub fn hard_gp_models(stiffness: f64) -> Result<ModelSet, ProblemError> {
    let mut fit = FitSettings::new(3, 3);
    fit.means[2] = MeanSpec::Hinge {
        input: 2,
        side: Some(HingeSide::Below),
    };
    fit.priors.noise_variance = 0.13;
    fit.starts = 1;
    fit.max_iterations = 60;
    let mut modes = Vec::new();
    for (name, surface, seed) in [("surface_a", SURFACE_A, 11), ("surface_b", SURFACE_B, 12)] {
        let spec = SyntheticContact {
            surface_z: surface,
            stiffness,
            noise_std: 0.35,
            seed,
            samples: 600,
            ..SyntheticContact::default()
        };
        let demos: Vec<Demonstration> = spec.demonstrations()?;
        modes.push(fit_mode(name, &demos, &fit)?);
    }
    Ok(ModelSet::new("base", "m", "N", modes)?)
}

/// The hard replay at record period `period` (s): from 2 cm above mode 0's surface down to
/// [`HARD_DWELL_DEPTH`] past it over the first 141 records, then 60 records dwelling there (a 20 um
/// oscillation), drifting along x, the belief moving from 0.5 to 0.9 towards mode 0.
pub fn hard_replay(period: f64, modes: usize) -> Vec<ReplayRecord> {
    let z_dwell = SURFACE_A - HARD_DWELL_DEPTH;
    let z_start = SURFACE_A + 0.02;
    let pos = |r: f64| -> [f64; 3] {
        let z = if r < (APPROACH_RECORDS - 1) as f64 {
            let s = r / (APPROACH_RECORDS - 1) as f64;
            z_start + (z_dwell - z_start) * 0.5 * (1.0 - (std::f64::consts::PI * s).cos())
        } else {
            z_dwell + 2e-5 * (0.7 * (r - (APPROACH_RECORDS - 1) as f64)).sin()
        };
        [0.45 + 0.0002 * r, 0.002 * (0.05 * r).sin(), z]
    };
    (0..HARD_RECORDS)
        .map(|r| {
            let (p, q) = (pos(r as f64), pos(r as f64 + 1.0));
            let velocity = (0..3).map(|i| (q[i] - p[i]) / period).collect();
            let mut belief = vec![0.0; modes];
            let t = r as f64 / (HARD_RECORDS - 1) as f64;
            if modes == 1 {
                belief[0] = 1.0;
            } else {
                belief[0] = 0.5 + 0.4 * t;
                for b in belief.iter_mut().skip(1) {
                    *b = (0.5 - 0.4 * t) / (modes - 1) as f64;
                }
            }
            ReplayRecord {
                pose: p.to_vec(),
                velocity,
                belief,
            }
        })
        .collect()
}

/// The settings of the hard set: the authors' integrator, the exact hinge, mass 1-50 kg, damping
/// 100-3000 Ns/m, force reference +-40 N, rate limits as wide as the box, velocity weight 1, the chance and
/// well-damped constraints (when a row enables them) on every axis.
pub fn hard_settings(horizon: usize, dt: f64, schedule: ImpedanceSchedule) -> PlannerSettings {
    let mut s = PlannerSettings {
        horizon,
        dt,
        integrator: comanip_models::Integrator::Authors,
        impedance_schedule: schedule,
        hinge_smoothing: 0.0,
        ..PlannerSettings::default()
    };
    s.bounds.force_reference = vec![40.0; 3];
    s.bounds.mass_min = 1.0;
    s.bounds.mass_max = 50.0;
    s.bounds.damping_min = 100.0;
    s.bounds.damping_max = 3000.0;
    s.bounds.mass_rate = 49.0;
    s.bounds.damping_rate = 2900.0;
    s.costs.velocity = vec![1.0; 3];
    s.chance.axes = vec![true; 3];
    s.chance.bound = vec![11.8; 3];
    s.well_damped.axes = vec![true; 3];
    s.costs.joint_torque.arm.shoulder = [1.05, 0.15, 0.0];
    s
}

/// The hard problem set: for each stiffness of [`HARD_STIFFNESSES`], the held and the per-step schedule at
/// H = 5 / 0.045 s and H = 20 / 0.02 s (12 problems, each with its own H, dt and replay).
pub fn hard_problems() -> Result<Vec<ProblemFile>, ProblemError> {
    let mut out = Vec::new();
    for &k in &HARD_STIFFNESSES {
        let set = hard_gp_models(k)?;
        let noise: Vec<String> = set
            .modes()
            .iter()
            .map(|m| format!("{:.3}", m.dims()[2].hyperparameters().noise_variance))
            .collect();
        let model_set: serde_json::Value = serde_json::from_str(&set.to_json()?)?;
        for schedule in [ImpedanceSchedule::Held, ImpedanceSchedule::PerStep] {
            for (h, dt) in [(5, 0.045), (20, 0.02)] {
                let sched = schedule_name(schedule);
                out.push(ProblemFile {
                    version: PROBLEM_FILE_VERSION,
                    description: format!(
                        "{}: hard, {:.0} N/mm hinge, {sched} impedance, H = {h}, dt = {dt} s, dwell {:.2} mm \
                         past the kink from record {APPROACH_RECORDS}, GP z noise variance {} N^2",
                        hard_problem_name(k, schedule, h),
                        k / 1000.0,
                        HARD_DWELL_DEPTH * 1e3,
                        noise.join("/")
                    ),
                    model: ModelSpec::GpInline {
                        model_set: model_set.clone(),
                    },
                    settings: hard_settings(h, dt, schedule),
                    initial_mass: vec![10.0; 3],
                    initial_damping: vec![800.0; 3],
                    replay: hard_replay(dt, 2),
                });
            }
        }
    }
    Ok(out)
}

/// A short name of a hard problem for tables and file names, e.g. `k45-per_step-h20`.
pub fn hard_problem_name(stiffness: f64, schedule: ImpedanceSchedule, horizon: usize) -> String {
    format!(
        "k{:.0}-{}-h{horizon}",
        stiffness / 1000.0,
        schedule_name(schedule)
    )
}

fn schedule_name(schedule: ImpedanceSchedule) -> &'static str {
    match schedule {
        ImpedanceSchedule::Held => "held",
        ImpedanceSchedule::PerStep => "per_step",
    }
}
