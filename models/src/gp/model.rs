//! The per-mode GP force model (one GP per force dimension, section 3.1.1) and the set of all modes,
//! with its versioned JSON file.

use std::collections::HashSet;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use super::error::{GpError, invalid};
use super::mean::{Hyperparameters, MeanFunction};
use super::scalar::ScalarGp;
use crate::{ForceModel, ForcePrediction, MAX_DIM};

/// The GP force model of one mode n (human goal): an independent GP per force dimension over the same
/// training poses, so the covariance `Sigma_f` is diagonal (section 3.1.1).
#[derive(Debug, Clone)]
pub struct GpForceModel {
    name: String,
    input_dim: usize,
    dims: Vec<ScalarGp>,
}

impl GpForceModel {
    /// A mode from its per-force-dimension GPs (all with the same training poses and input dimension).
    pub fn new(name: &str, dims: Vec<ScalarGp>) -> Result<Self, GpError> {
        if name.is_empty() {
            return Err(invalid("mode.name", "\"\"", "a non-empty name"));
        }
        let first = dims
            .first()
            .ok_or_else(|| invalid(format!("mode `{name}`.dims"), "[]", "1..=6 GPs"))?;
        if dims.len() > MAX_DIM {
            return Err(invalid(format!("mode `{name}`.dims"), dims.len(), "1..=6 GPs"));
        }
        let input_dim = first.input_dim();
        for (j, gp) in dims.iter().enumerate() {
            if gp.input_dim() != input_dim {
                return Err(GpError::ShapeMismatch {
                    what: format!("mode `{name}` dims[{j}] input dimension"),
                    expected: input_dim,
                    found: gp.input_dim(),
                });
            }
            if gp.inputs() != first.inputs() {
                return Err(invalid(
                    format!("mode `{name}` dims[{j}].inputs"),
                    "different training poses",
                    "the same training poses for every force dimension",
                ));
            }
        }
        Ok(Self {
            name: name.to_string(),
            input_dim,
            dims,
        })
    }

    /// The mode's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The GP of each force dimension.
    pub fn dims(&self) -> &[ScalarGp] {
        &self.dims
    }
    /// Number of training points M.
    pub fn training_points(&self) -> usize {
        self.dims[0].len()
    }

    /// Checked prediction of eq. 2 (see [`ForceModel::predict_into`]): an error if `x` has the wrong length or
    /// is not finite.
    pub fn try_predict(&self, x: &[f64]) -> Result<ForcePrediction, GpError> {
        if x.len() != self.input_dim {
            return Err(GpError::ShapeMismatch {
                what: "pose".into(),
                expected: self.input_dim,
                found: x.len(),
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(invalid("pose", format!("{x:?}"), "finite values"));
        }
        let mut out = ForcePrediction::zeros(self.input_dim, self.dims.len());
        self.predict_into(x, &mut out);
        Ok(out)
    }
}

impl ForceModel for GpForceModel {
    fn input_dim(&self) -> usize {
        self.input_dim
    }
    fn output_dim(&self) -> usize {
        self.dims.len()
    }
    /// Eq. 2 for every force dimension with analytic gradients and mean Hessian; allocation-free.
    /// A pose of the wrong length gives NaN means and variances rather than a panic.
    fn predict_into(&self, x: &[f64], out: &mut ForcePrediction) {
        out.input_dim = self.input_dim;
        out.output_dim = self.dims.len();
        if x.len() != self.input_dim {
            for i in 0..self.dims.len() {
                out.mean[i] = f64::NAN;
                out.variance[i] = f64::NAN;
            }
            return;
        }
        for (i, gp) in self.dims.iter().enumerate() {
            gp.predict_row_into(x, out, i);
        }
    }
}

/// Newest model file format version this build writes and reads.
pub const MODEL_FILE_VERSION: u64 = 1;
const MODEL_FILE_FORMAT: &str = "comanip-gp-force-models";

/// All modes' GP force models, with the frame and units they are expressed in.
///
/// The model file (JSON, [`ModelSet::save`] / [`ModelSet::load`]) stores what is needed to rebuild every GP,
/// never derived matrices:
///
/// ```text
/// { "format": "comanip-gp-force-models", "version": 1, "frame": "base", "pose_units": "m",
///   "force_units": "N", "input_dim": 3, "output_dim": 3,
///   "modes": [ { "name": "press",
///                "inputs": [[x, y, z], ...],                       // M training poses
///                "dims": [ { "hyperparameters": { "length_scales": [..], "signal_variance": s,
///                                                 "noise_variance": n },
///                            "mean": { "kind": "zero" }            // or { "kind": "hinge", "input": 2,
///                                                                  //   "side": "below", "c1", "c2", "c3",
///                                                                  //   "smoothing" (m, optional, 0) }
///                            "targets": [f, ...] }, ... ] } ] }   // M forces per dimension
/// ```
///
/// A reader refuses a larger `version` ([`GpError::NewerFormatVersion`]) before parsing the rest, and any
/// inconsistent size with a [`GpError::ShapeMismatch`] that names the field (`modes[1].dims[2].targets`).
#[derive(Debug, Clone)]
pub struct ModelSet {
    frame: String,
    pose_units: String,
    force_units: String,
    modes: Vec<GpForceModel>,
}

impl ModelSet {
    /// A set of modes with the same input and output dimensions and distinct names.
    /// `frame` names the frame of poses and forces (e.g. `base`), the units are free text (`m, rad`; `N, Nm`).
    pub fn new(
        frame: &str,
        pose_units: &str,
        force_units: &str,
        modes: Vec<GpForceModel>,
    ) -> Result<Self, GpError> {
        let first = modes
            .first()
            .ok_or_else(|| invalid("modes", "[]", "at least one mode"))?;
        let (d, o) = (first.input_dim, first.dims.len());
        let mut names = HashSet::new();
        for (n, mode) in modes.iter().enumerate() {
            if mode.input_dim != d {
                return Err(GpError::ShapeMismatch {
                    what: format!("modes[{n}] (`{}`) input dimension", mode.name),
                    expected: d,
                    found: mode.input_dim,
                });
            }
            if mode.dims.len() != o {
                return Err(GpError::ShapeMismatch {
                    what: format!("modes[{n}] (`{}`) force dimensions", mode.name),
                    expected: o,
                    found: mode.dims.len(),
                });
            }
            if !names.insert(mode.name.as_str()) {
                return Err(invalid(
                    format!("modes[{n}].name"),
                    &mode.name,
                    "a name not used by another mode",
                ));
            }
        }
        Ok(Self {
            frame: frame.to_string(),
            pose_units: pose_units.to_string(),
            force_units: force_units.to_string(),
            modes,
        })
    }

    /// The modes, in order (the belief of eq. 12 indexes them).
    pub fn modes(&self) -> &[GpForceModel] {
        &self.modes
    }
    /// The mode with this name.
    pub fn mode(&self, name: &str) -> Option<&GpForceModel> {
        self.modes.iter().find(|m| m.name == name)
    }
    /// Frame of poses and forces.
    pub fn frame(&self) -> &str {
        &self.frame
    }
    /// Units of the pose.
    pub fn pose_units(&self) -> &str {
        &self.pose_units
    }
    /// Units of the force.
    pub fn force_units(&self) -> &str {
        &self.force_units
    }
    /// Pose dimension of every mode.
    pub fn input_dim(&self) -> usize {
        self.modes[0].input_dim
    }
    /// Force dimension of every mode.
    pub fn output_dim(&self) -> usize {
        self.modes[0].dims.len()
    }

    /// The same models with every hinge mean's kink smoothed over `width` (m, see [`MeanFunction`]; 0 = the
    /// exact hinge). Each GP with a hinge is rebuilt from its training data, hyperparameters and the smoothed
    /// prior mean (so `alpha = K_y^-1 (y - m(X))` matches the new mean); GPs with a zero mean are kept.
    pub fn with_hinge_smoothing(&self, width: f64) -> Result<Self, GpError> {
        if !(width.is_finite() && width >= 0.0) {
            return Err(invalid("hinge smoothing", width, "finite and >= 0"));
        }
        let mut modes = Vec::with_capacity(self.modes.len());
        for mode in &self.modes {
            let mut dims = Vec::with_capacity(mode.dims.len());
            for gp in &mode.dims {
                match gp.mean_function() {
                    MeanFunction::Zero => dims.push(gp.clone()),
                    m @ MeanFunction::Hinge { .. } => dims.push(
                        ScalarGp::new(
                            gp.input_dim(),
                            gp.inputs().to_vec(),
                            gp.targets().to_vec(),
                            gp.hyperparameters().clone(),
                            m.with_smoothing(width),
                        )?
                        .with_predictive_variance(gp.predictive_variance()),
                    ),
                }
            }
            modes.push(GpForceModel::new(&mode.name, dims)?);
        }
        Self::new(&self.frame, &self.pose_units, &self.force_units, modes)
    }

    /// The same models predicting the variance of a new measurement, `sigma_n^2 + sigma_f^2 - k_*^T K_y^-1
    /// k_*` (each GP's fitted noise variance added), when `on`, or the latent variance of eq. 2 when not
    /// (see [`ScalarGp::with_predictive_variance`]). The planner's `predictive_variance` setting uses it; the
    /// flag is not part of the model file.
    pub fn with_predictive_variance(&self, on: bool) -> Self {
        let modes = self
            .modes
            .iter()
            .map(|m| GpForceModel {
                name: m.name.clone(),
                input_dim: m.input_dim,
                dims: m
                    .dims
                    .iter()
                    .map(|gp| gp.clone().with_predictive_variance(on))
                    .collect(),
            })
            .collect();
        Self {
            frame: self.frame.clone(),
            pose_units: self.pose_units.clone(),
            force_units: self.force_units.clone(),
            modes,
        }
    }

    /// The model file as JSON text (format version [`MODEL_FILE_VERSION`]).
    pub fn to_json(&self) -> Result<String, GpError> {
        let file = ModelFile {
            format: MODEL_FILE_FORMAT.to_string(),
            version: MODEL_FILE_VERSION,
            frame: self.frame.clone(),
            pose_units: self.pose_units.clone(),
            force_units: self.force_units.clone(),
            input_dim: self.input_dim(),
            output_dim: self.output_dim(),
            modes: self
                .modes
                .iter()
                .map(|m| ModeFile {
                    name: m.name.clone(),
                    inputs: m.dims[0]
                        .inputs()
                        .chunks_exact(m.input_dim)
                        .map(<[f64]>::to_vec)
                        .collect(),
                    dims: m
                        .dims
                        .iter()
                        .map(|gp| DimFile {
                            hyperparameters: gp.hyperparameters().clone(),
                            mean: *gp.mean_function(),
                            targets: gp.targets().to_vec(),
                        })
                        .collect(),
                })
                .collect(),
        };
        Ok(serde_json::to_string_pretty(&file)?)
    }

    /// Reads a model file's JSON text: refuses a newer format version and any inconsistent shape, then
    /// rebuilds every GP (Cholesky, `alpha`, `K_y^-1`) from the stored hyperparameters and points.
    pub fn from_json(text: &str) -> Result<Self, GpError> {
        let value: serde_json::Value = serde_json::from_str(text)?;
        let format = value.get("format").and_then(|v| v.as_str());
        if format != Some(MODEL_FILE_FORMAT) {
            return Err(GpError::NotAModelFile {
                reason: format!("field `format` is {format:?}, expected \"{MODEL_FILE_FORMAT}\""),
            });
        }
        let version =
            value
                .get("version")
                .and_then(|v| v.as_u64())
                .ok_or_else(|| GpError::NotAModelFile {
                    reason: "field `version` is missing or not a non-negative integer".into(),
                })?;
        // Check the version before the schema: a newer file may have fields this build cannot parse.
        if version > MODEL_FILE_VERSION {
            return Err(GpError::NewerFormatVersion {
                found: version,
                supported: MODEL_FILE_VERSION,
            });
        }
        let file: ModelFile = serde_json::from_value(value)?;
        file.build()
    }

    /// Writes the model file atomically: the text goes to a temporary file beside `path`, which is then
    /// renamed over it, so a service loading the file while `comanip fit` rewrites it reads either the old
    /// set or the new one, never half a file.
    pub fn save(&self, path: &Path) -> Result<(), GpError> {
        static WRITES: AtomicU64 = AtomicU64::new(0);
        let text = self.to_json()?;
        let io = |source| GpError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut tmp_name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
        tmp_name.push(format!(
            ".tmp-{}-{}",
            std::process::id(),
            WRITES.fetch_add(1, Ordering::Relaxed)
        ));
        let tmp = path.with_file_name(tmp_name);
        // Flushed to disk before the rename, so a crash cannot leave the new name on an empty file.
        let write = |tmp: &Path| -> std::io::Result<()> {
            use std::io::Write;
            let mut file = std::fs::File::create(tmp)?;
            file.write_all(text.as_bytes())?;
            file.sync_all()
        };
        write(&tmp)
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|e| {
                std::fs::remove_file(&tmp).ok();
                io(e)
            })
    }

    /// Reads a model file, see [`ModelSet::from_json`].
    pub fn load(path: &Path) -> Result<Self, GpError> {
        let text = std::fs::read_to_string(path).map_err(|source| GpError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text)
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    version: u64,
    frame: String,
    pose_units: String,
    force_units: String,
    input_dim: usize,
    output_dim: usize,
    modes: Vec<ModeFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModeFile {
    name: String,
    /// Training poses, M rows of `input_dim`.
    inputs: Vec<Vec<f64>>,
    /// One entry per force dimension.
    dims: Vec<DimFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DimFile {
    hyperparameters: Hyperparameters,
    mean: MeanFunction,
    /// Training forces, M values.
    targets: Vec<f64>,
}

impl ModelFile {
    fn build(self) -> Result<ModelSet, GpError> {
        let (d, o) = (self.input_dim, self.output_dim);
        if !(1..=MAX_DIM).contains(&d) {
            return Err(invalid("input_dim", d, "1..=6"));
        }
        if !(1..=MAX_DIM).contains(&o) {
            return Err(invalid("output_dim", o, "1..=6"));
        }
        let mut modes = Vec::with_capacity(self.modes.len());
        for (n, mode) in self.modes.into_iter().enumerate() {
            let at = format!("modes[{n}]");
            if mode.dims.len() != o {
                return Err(GpError::ShapeMismatch {
                    what: format!("{at}.dims (output_dim)"),
                    expected: o,
                    found: mode.dims.len(),
                });
            }
            let m = mode.inputs.len();
            for (i, row) in mode.inputs.iter().enumerate() {
                if row.len() != d {
                    return Err(GpError::ShapeMismatch {
                        what: format!("{at}.inputs[{i}] (input_dim)"),
                        expected: d,
                        found: row.len(),
                    });
                }
            }
            let inputs: Vec<f64> = mode.inputs.concat();
            let mut gps = Vec::with_capacity(o);
            for (j, dim) in mode.dims.into_iter().enumerate() {
                let at = format!("{at}.dims[{j}]");
                if dim.targets.len() != m {
                    return Err(GpError::ShapeMismatch {
                        what: format!("{at}.targets (one per training input)"),
                        expected: m,
                        found: dim.targets.len(),
                    });
                }
                dim.hyperparameters
                    .validate(d, &format!("{at}.hyperparameters"))?;
                dim.mean.validate(d, &at)?;
                let gp = ScalarGp::new(d, inputs.clone(), dim.targets, dim.hyperparameters, dim.mean)
                    .map_err(|e| match e {
                        GpError::NotPositiveDefinite { .. } => {
                            GpError::NotPositiveDefinite { what: at.clone() }
                        }
                        GpError::TooManyPoints { found, max, .. } => GpError::TooManyPoints {
                            what: at.clone(),
                            found,
                            max,
                        },
                        other => other,
                    })?;
                gps.push(gp);
            }
            modes.push(GpForceModel::new(&mode.name, gps)?);
        }
        ModelSet::new(&self.frame, &self.pose_units, &self.force_units, modes)
    }
}
