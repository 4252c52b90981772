//! The JSON problem file: force models, settings, initial impedance and a replay of states.
//!
//! ```json
//! {
//!   "version": 1,
//!   "description": "free text",
//!   "model": { "kind": "analytic", "modes": [ ...AnalyticModel... ] }
//!         | { "kind": "gp_file", "path": "models.json" }          (relative to the problem file)
//!         | { "kind": "gp_inline", "model_set": { ...the GP model file's JSON... } },
//!   "settings": { ...PlannerSettings, every field optional (defaults)... },
//!   "initial_mass": [10, 10, 10],          (kg per axis)
//!   "initial_damping": [800, 800, 800],    (Ns/m per axis)
//!   "replay": [ { "pose": [x, y, z], "velocity": [vx, vy, vz], "belief": [b1, ...] }, ... ]
//! }
//! ```
//!
//! [`run_replay`] solves once per replay record in order (warm-started), feeding back the plan's first-step
//! impedance as the impedance rendered at the next record, as the robot would.
use std::path::Path;

use comanip_models::{
    Demonstration, FitSettings, GpError, HingeSide, MeanSpec, ModelSet, SyntheticContact, fit_mode,
};
use serde::{Deserialize, Serialize};

use crate::model::{AnalyticContact, AnalyticModel, PlannerModel};
use crate::planner::{Planner, PlannerError, PlannerInput, SolveStatus};
use crate::settings::PlannerSettings;

/// Version of the problem file format.
pub const PROBLEM_FILE_VERSION: u32 = 1;

/// Errors reading, writing or running a problem.
#[derive(Debug, thiserror::Error)]
pub enum ProblemError {
    /// File I/O.
    #[error("problem file {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// JSON syntax or a field of the wrong type / an unknown field.
    #[error("problem file JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Unsupported version.
    #[error("problem file version {got} is not supported (expected {expected})")]
    Version {
        /// Found.
        got: u32,
        /// Supported.
        expected: u32,
    },
    /// The GP model set.
    #[error("GP model: {0}")]
    Gp(#[from] GpError),
    /// The planner rejected the settings, models or a replay record.
    #[error(transparent)]
    Planner(#[from] PlannerError),
    /// A replay record or the initial impedance has the wrong length.
    #[error("problem file: {0}")]
    Invalid(String),
}

/// Where the force models come from.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// Analytic models, one per mode.
    Analytic {
        /// The modes.
        modes: Vec<AnalyticModel>,
    },
    /// A GP model file, path relative to the problem file.
    GpFile {
        /// Path.
        path: String,
    },
    /// A GP model set inline (the model file's JSON).
    GpInline {
        /// The model file's JSON object.
        model_set: serde_json::Value,
    },
}

/// One replayed state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayRecord {
    /// Tool pose (m).
    pub pose: Vec<f64>,
    /// Tool velocity (m/s).
    pub velocity: Vec<f64>,
    /// Belief over the modes.
    pub belief: Vec<f64>,
}

/// A planner problem.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// Format version, [`PROBLEM_FILE_VERSION`].
    pub version: u32,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The force models.
    pub model: ModelSpec,
    /// Planner settings.
    #[serde(default)]
    pub settings: PlannerSettings,
    /// Mass rendered at the first record (kg per axis).
    pub initial_mass: Vec<f64>,
    /// Damping rendered at the first record (Ns/m per axis).
    pub initial_damping: Vec<f64>,
    /// States to plan from, in order.
    pub replay: Vec<ReplayRecord>,
}

impl ProblemFile {
    /// The force models (`base_dir` resolves a `gp_file` path).
    pub fn planner_model(&self, base_dir: Option<&Path>) -> Result<PlannerModel, ProblemError> {
        Ok(match &self.model {
            ModelSpec::Analytic { modes } => PlannerModel::Analytic(modes.clone()),
            ModelSpec::GpInline { model_set } => {
                PlannerModel::Gp(ModelSet::from_json(&model_set.to_string())?)
            }
            ModelSpec::GpFile { path } => {
                let p = base_dir.map_or_else(|| Path::new(path).to_path_buf(), |b| b.join(path));
                PlannerModel::Gp(ModelSet::load(&p)?)
            }
        })
    }
}

/// Writes a problem file (pretty JSON).
pub fn write_problem(path: &Path, problem: &ProblemFile) -> Result<(), ProblemError> {
    let text = serde_json::to_string_pretty(problem)?;
    std::fs::write(path, text).map_err(|source| ProblemError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Reads and checks a problem file.
pub fn read_problem(path: &Path) -> Result<ProblemFile, ProblemError> {
    let text = std::fs::read_to_string(path).map_err(|source| ProblemError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let p: ProblemFile = serde_json::from_str(&text)?;
    if p.version != PROBLEM_FILE_VERSION {
        return Err(ProblemError::Version {
            got: p.version,
            expected: PROBLEM_FILE_VERSION,
        });
    }
    p.settings.validate().map_err(PlannerError::from)?;
    Ok(p)
}

/// The analytic contact model of the built-in problem: a surface below at z = -0.34 m (45 N/mm), the person
/// pressing down with 10 N and pulling along x towards `goal_x`; extra force variance near the contact.
pub fn builtin_analytic_mode(name: &str, goal_x: f64) -> AnalyticModel {
    AnalyticModel {
        name: name.to_string(),
        offset: vec![0.0, 0.0, -10.0],
        goal: vec![goal_x, 0.0, 0.0],
        gain: vec![200.0, 100.0, 0.0],
        contact: vec![
            None,
            None,
            Some(AnalyticContact {
                surface: -0.34,
                stiffness: 45_000.0,
                side: 1.0,
                sharpness: 2000.0,
            }),
        ],
        variance: vec![1.0, 1.0, 2.0],
        variance_bump: vec![0.0, 0.0, 12.0],
        bump_center: vec![0.47, 0.0, -0.34],
        bump_width: 0.01,
    }
}

/// 200 records crossing into contact: from 4 cm above the surface down to 2 mm into it, drifting along x,
/// the belief moving towards mode 0; velocities by finite differences at the record period `period` (s).
pub fn builtin_replay(records: usize, period: f64, modes: usize) -> Vec<ReplayRecord> {
    let pos = |t: f64| -> [f64; 3] {
        let s = (t / 0.75).min(1.0);
        let z = -0.30 + (-0.342 + 0.30) * 0.5 * (1.0 - (std::f64::consts::PI * s).cos());
        [0.45 + 0.04 * t, 0.005 * (3.0 * t).sin(), z]
    };
    (0..records)
        .map(|r| {
            let t = r as f64 / records.max(2) as f64;
            let dt_t = 1.0 / records.max(2) as f64;
            let (p, q) = (pos(t), pos(t + dt_t));
            let velocity = (0..3).map(|i| (q[i] - p[i]) / period).collect();
            let mut belief = vec![0.0; modes];
            if modes == 1 {
                belief[0] = 1.0;
            } else {
                let b0 = 0.5 + 0.4 * t;
                belief[0] = b0;
                for b in belief.iter_mut().skip(1) {
                    *b = (1.0 - b0) / (modes - 1) as f64;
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

/// Fits the two GP modes of the built-in problem from synthetic contact demonstrations (surfaces at -0.34 m
/// and -0.335 m, hinge mean on z), as the GP engineer's pipeline would from recorded demonstrations.
pub fn builtin_gp_models() -> Result<ModelSet, ProblemError> {
    let mut fit = FitSettings::new(3, 3);
    fit.means[2] = MeanSpec::Hinge {
        input: 2,
        side: Some(HingeSide::Below),
    };
    fit.starts = 1;
    fit.max_iterations = 60;
    let mut modes = Vec::new();
    for (name, surface, seed) in [("surface_a", -0.34, 1), ("surface_b", -0.335, 2)] {
        let spec = SyntheticContact {
            surface_z: surface,
            seed,
            samples: 600,
            ..SyntheticContact::default()
        };
        let demos: Vec<Demonstration> = spec.demonstrations()?;
        modes.push(fit_mode(name, &demos, &fit)?);
    }
    Ok(ModelSet::new("base", "m", "N", modes)?)
}

/// The built-in problem: horizon `horizon`, step `dt`, two modes, analytic models or the fitted GPs
/// (`use_gp`), 200 replay records.
pub fn builtin_problem(horizon: usize, dt: f64, use_gp: bool) -> Result<ProblemFile, ProblemError> {
    let mut settings = PlannerSettings {
        horizon,
        dt,
        // The benchmark plans on the GP hinge smoothed over 0.5 mm, the width the README's convergence figures
        // were measured with; the service's default is the exact hinge (0), see the README.
        hinge_smoothing: 5e-4,
        ..PlannerSettings::default()
    };
    settings.chance.bound = vec![11.8; 3];
    // The person stands 0.6 m in front of the work piece, shoulder at table height.
    settings.costs.joint_torque.arm.shoulder = [1.05, 0.15, 0.0];
    let model = if use_gp {
        let set = builtin_gp_models()?;
        ModelSpec::GpInline {
            model_set: serde_json::from_str(&set.to_json()?)?,
        }
    } else {
        ModelSpec::Analytic {
            modes: vec![
                builtin_analytic_mode("goal_a", 0.50),
                builtin_analytic_mode("goal_b", 0.40),
            ],
        }
    };
    Ok(ProblemFile {
        version: PROBLEM_FILE_VERSION,
        description: format!(
            "built-in: approach into a 45 N/mm surface at z = -0.34 m, 2 modes ({}), H = {horizon}, dt = {dt} s",
            if use_gp { "fitted GPs" } else { "analytic" }
        ),
        model,
        settings,
        initial_mass: vec![10.0; 3],
        initial_damping: vec![800.0; 3],
        replay: builtin_replay(200, dt, 2),
    })
}

/// Per-solve results of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    /// Wall time of each solve (s).
    pub solve_time_s: Vec<f64>,
    /// Status of each solve.
    pub status: Vec<SolveStatus>,
    /// SQP iterations of each solve.
    pub sqp_iterations: Vec<usize>,
    /// QP iterations of each solve.
    pub qp_iterations: Vec<usize>,
    /// Objective of each solve.
    pub objective: Vec<f64>,
    /// First-step force reference of each solve (N, `dim` per solve).
    pub force_reference: Vec<Vec<f64>>,
    /// First-step mass of each solve (kg).
    pub mass: Vec<Vec<f64>>,
    /// First-step damping of each solve (Ns/m).
    pub damping: Vec<Vec<f64>>,
}

/// Solves the problem's replay in order with `model` and `settings` (usually the file's), warm-started,
/// feeding back the first-step impedance.
pub fn run_replay(
    problem: &ProblemFile,
    model: PlannerModel,
    settings: PlannerSettings,
) -> Result<ReplaySummary, ProblemError> {
    let dim = settings.dim;
    if problem.initial_mass.len() != dim || problem.initial_damping.len() != dim {
        return Err(ProblemError::Invalid(format!(
            "initial_mass/initial_damping need {dim} entries"
        )));
    }
    let modes = model.modes();
    let mut planner = Planner::new(model, settings)?;
    let mut mass = problem.initial_mass.clone();
    let mut damping = problem.initial_damping.clone();
    let n = problem.replay.len();
    let mut out = ReplaySummary {
        solve_time_s: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
        sqp_iterations: Vec::with_capacity(n),
        qp_iterations: Vec::with_capacity(n),
        objective: Vec::with_capacity(n),
        force_reference: Vec::with_capacity(n),
        mass: Vec::with_capacity(n),
        damping: Vec::with_capacity(n),
    };
    let mut belief = vec![0.0; modes];
    for (i, rec) in problem.replay.iter().enumerate() {
        // A replay recorded with more modes than the model in use keeps the leading modes' belief.
        if rec.belief.len() < modes {
            return Err(ProblemError::Invalid(format!(
                "replay[{i}].belief has {} entries, need {modes}",
                rec.belief.len()
            )));
        }
        belief.copy_from_slice(&rec.belief[..modes]);
        if belief.iter().sum::<f64>() <= 0.0 {
            belief.fill(1.0);
        }
        let plan = planner.solve(&PlannerInput {
            pose: &rec.pose,
            velocity: &rec.velocity,
            belief: &belief,
            mass: &mass,
            damping: &damping,
        })?;
        out.solve_time_s.push(plan.solve_time_s);
        out.status.push(plan.status);
        out.sqp_iterations.push(plan.sqp_iterations);
        out.qp_iterations.push(plan.qp_iterations);
        out.objective.push(plan.objective);
        out.force_reference.push(plan.force_reference_at(0).to_vec());
        mass.copy_from_slice(plan.mass_at(0));
        damping.copy_from_slice(plan.damping_at(0));
        out.mass.push(mass.clone());
        out.damping.push(damping.clone());
    }
    Ok(out)
}
