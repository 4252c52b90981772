//! The force models the planner uses: the GP [`ModelSet`] or an analytic model per mode.
// Index loops mirror the matrix formulas (rows, columns, steps); iterator chains would hide them.
#![allow(clippy::needless_range_loop)]
use comanip_models::{ForceModel, ForcePrediction, MAX_DIM, ModelSet};
use serde::{Deserialize, Serialize};

/// A smooth contact on one axis: the surface pushes back with stiffness `stiffness` once penetrated.
///
/// With `side = +1` the surface lies below (penetration `surface - x > 0`, force `+k * penetration`), with
/// `side = -1` above. The hinge is smoothed by a softplus of sharpness `sharpness` (1/m) so the model has the
/// derivatives the planner needs, like a GP fitted to contact data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyticContact {
    /// Surface position along the axis (m).
    pub surface: f64,
    /// Contact stiffness (N/m).
    pub stiffness: f64,
    /// +1: surface below the tool, -1: above.
    pub side: f64,
    /// Softplus sharpness (1/m); 2000 smooths over about a millimetre.
    pub sharpness: f64,
}

/// An analytic force model of one mode: per axis a constant push, a spring towards a goal, an optional contact;
/// the variance is a base level plus a Gaussian bump in space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyticModel {
    /// Mode name.
    pub name: String,
    /// Constant force per axis (N).
    pub offset: Vec<f64>,
    /// Goal per axis (m) of the spring term.
    pub goal: Vec<f64>,
    /// Spring gain towards the goal per axis (N/m); 0 disables.
    pub gain: Vec<f64>,
    /// Optional contact per axis.
    pub contact: Vec<Option<AnalyticContact>>,
    /// Base variance per axis (N^2).
    pub variance: Vec<f64>,
    /// Extra variance at the bump's centre per axis (N^2).
    pub variance_bump: Vec<f64>,
    /// Centre of the variance bump (m).
    pub bump_center: Vec<f64>,
    /// Width (standard deviation) of the bump (m).
    pub bump_width: f64,
}

fn softplus(u: f64) -> f64 {
    if u > 30.0 { u } else { u.exp().ln_1p() }
}

fn sigmoid(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

impl AnalyticModel {
    /// A model with no force, unit variance, on `dim` axes.
    pub fn free(name: &str, dim: usize) -> Self {
        Self {
            name: name.to_string(),
            offset: vec![0.0; dim],
            goal: vec![0.0; dim],
            gain: vec![0.0; dim],
            contact: vec![None; dim],
            variance: vec![1.0; dim],
            variance_bump: vec![0.0; dim],
            bump_center: vec![0.0; dim],
            bump_width: 0.1,
        }
    }

    fn dim(&self) -> usize {
        self.offset.len()
    }

    /// Checks the lengths and values; `what` names the model in the error.
    pub fn validate(&self, dim: usize) -> Result<(), String> {
        let lens = [
            ("offset", self.offset.len()),
            ("goal", self.goal.len()),
            ("gain", self.gain.len()),
            ("contact", self.contact.len()),
            ("variance", self.variance.len()),
            ("variance_bump", self.variance_bump.len()),
            ("bump_center", self.bump_center.len()),
        ];
        for (f, l) in lens {
            if l != dim {
                return Err(format!(
                    "model `{}`: `{f}` has {l} entries, expected {dim}",
                    self.name
                ));
            }
        }
        if !(self.bump_width > 0.0 && self.bump_width.is_finite()) {
            return Err(format!("model `{}`: `bump_width` must be > 0", self.name));
        }
        for i in 0..dim {
            if !(self.variance[i] > 0.0 && self.variance_bump[i] >= 0.0) {
                return Err(format!(
                    "model `{}`: variances must be > 0 (bump >= 0) on axis {i}",
                    self.name
                ));
            }
            if let Some(c) = self.contact[i]
                && !(c.stiffness >= 0.0 && c.sharpness > 0.0 && (c.side == 1.0 || c.side == -1.0))
            {
                return Err(format!(
                    "model `{}`: contact on axis {i} needs stiffness >= 0, sharpness > 0, side +-1",
                    self.name
                ));
            }
        }
        Ok(())
    }
}

impl ForceModel for AnalyticModel {
    fn input_dim(&self) -> usize {
        self.dim()
    }
    fn output_dim(&self) -> usize {
        self.dim()
    }
    fn predict_into(&self, x: &[f64], out: &mut ForcePrediction) {
        let n = self.dim().min(MAX_DIM).min(x.len());
        *out = ForcePrediction::zeros(n, n);
        let w2 = self.bump_width * self.bump_width;
        let mut r2 = 0.0;
        for j in 0..n {
            r2 += (x[j] - self.bump_center[j]).powi(2);
        }
        let bump = (-0.5 * r2 / w2).exp();
        for i in 0..n {
            let mut m = self.offset[i] - self.gain[i] * (x[i] - self.goal[i]);
            let mut g = -self.gain[i];
            let mut h = 0.0;
            if let Some(c) = self.contact[i] {
                let u = c.sharpness * c.side * (c.surface - x[i]);
                let s = sigmoid(u);
                m += c.side * c.stiffness * softplus(u) / c.sharpness;
                g -= c.stiffness * s;
                h += c.stiffness * c.sharpness * c.side * s * (1.0 - s);
            }
            out.mean[i] = m;
            out.mean_grad[i][i] = g;
            out.mean_hessian[i][i][i] = h;
            let vb = self.variance_bump[i] * bump;
            out.variance[i] = self.variance[i] + vb;
            for j in 0..n {
                out.variance_grad[i][j] = -vb * (x[j] - self.bump_center[j]) / w2;
            }
        }
    }
}

/// Any force model implementation, shared (test doubles, models from other crates).
pub type SharedForceModel = std::sync::Arc<dyn ForceModel + Send + Sync>;

/// The planner's force models, one per mode.
#[derive(Clone)]
pub enum PlannerModel {
    /// The GP models of a model file.
    Gp(ModelSet),
    /// Analytic models (tests, benchmarks without a model file).
    Analytic(Vec<AnalyticModel>),
    /// Other implementations of [`ForceModel`], one per mode.
    Dyn(Vec<SharedForceModel>),
}

impl std::fmt::Debug for PlannerModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlannerModel::Gp(m) => f.debug_tuple("Gp").field(&m.modes().len()).finish(),
            PlannerModel::Analytic(m) => f.debug_tuple("Analytic").field(m).finish(),
            PlannerModel::Dyn(m) => f.debug_tuple("Dyn").field(&m.len()).finish(),
        }
    }
}

impl PlannerModel {
    /// Number of modes.
    pub fn modes(&self) -> usize {
        match self {
            PlannerModel::Gp(m) => m.modes().len(),
            PlannerModel::Analytic(m) => m.len(),
            PlannerModel::Dyn(m) => m.len(),
        }
    }

    /// Pose dimension of the models.
    pub fn input_dim(&self) -> usize {
        match self {
            PlannerModel::Gp(m) => m.input_dim(),
            PlannerModel::Analytic(m) => m.first().map_or(0, |a| a.input_dim()),
            PlannerModel::Dyn(m) => m.first().map_or(0, |a| a.input_dim()),
        }
    }

    /// Force dimension of the models.
    pub fn output_dim(&self) -> usize {
        match self {
            PlannerModel::Gp(m) => m.output_dim(),
            PlannerModel::Analytic(m) => m.first().map_or(0, |a| a.output_dim()),
            PlannerModel::Dyn(m) => m.first().map_or(0, |a| a.output_dim()),
        }
    }

    /// Predicts mode `mode` at pose `x`.
    pub fn predict(&self, mode: usize, x: &[f64], out: &mut ForcePrediction) {
        match self {
            PlannerModel::Gp(m) => m.modes()[mode].predict_into(x, out),
            PlannerModel::Analytic(m) => m[mode].predict_into(x, out),
            PlannerModel::Dyn(m) => m[mode].predict_into(x, out),
        }
    }

    /// Keeps only the first `n` modes (the benchmark's N = 1 rows).
    pub fn truncated(&self, n: usize) -> Self {
        match self {
            PlannerModel::Gp(m) => {
                let modes: Vec<_> = m.modes().iter().take(n).cloned().collect();
                match ModelSet::new(m.frame(), m.pose_units(), m.force_units(), modes) {
                    Ok(s) => PlannerModel::Gp(s),
                    Err(_) => self.clone(),
                }
            }
            PlannerModel::Analytic(m) => PlannerModel::Analytic(m.iter().take(n).cloned().collect()),
            PlannerModel::Dyn(m) => PlannerModel::Dyn(m.iter().take(n).cloned().collect()),
        }
    }
}
