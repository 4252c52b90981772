//! Fitting the GPs of section 3.1.1 from demonstrations: subsampling to M points, then per force dimension
//! minimising the negative log-likelihood plus weak log-normal priors over the kernel hyperparameters
//! (several deterministic starts, L-BFGS with analytic gradients), and for a hinge mean (eq. 3) a robust
//! 1-D search over the kink `c3` (grid, then golden-section refinement) with `c1, c2` profiled out.

use serde::{Deserialize, Serialize};

use super::error::{GpError, invalid};
use super::lbfgs;
use super::mean::{HingeSide, Hyperparameters, MeanFunction};
use super::model::GpForceModel;
use super::nll::{NllData, negative_log_likelihood, negative_log_likelihood_profiled};
use super::scalar::{MAX_TRAINING_POINTS, ScalarGp};
use super::synthetic::SplitMix64;
use crate::MAX_DIM;

/// One demonstration: poses and measured forces sampled along the path, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    input_dim: usize,
    output_dim: usize,
    poses: Vec<f64>,
    forces: Vec<f64>,
}

impl Demonstration {
    /// An empty demonstration for poses of `input_dim` and forces of `output_dim` values.
    pub fn new(input_dim: usize, output_dim: usize) -> Result<Self, GpError> {
        if !(1..=MAX_DIM).contains(&input_dim) {
            return Err(invalid("demonstration.input_dim", input_dim, "1..=6"));
        }
        if !(1..=MAX_DIM).contains(&output_dim) {
            return Err(invalid("demonstration.output_dim", output_dim, "1..=6"));
        }
        Ok(Self {
            input_dim,
            output_dim,
            poses: Vec::new(),
            forces: Vec::new(),
        })
    }

    /// Appends one sample `{x_i, f_i}` of eq. 2's dataset: pose (m, rad) and the force ON the tool (N, N m),
    /// both in the model's frame.
    pub fn push(&mut self, pose: &[f64], force: &[f64]) -> Result<(), GpError> {
        if pose.len() != self.input_dim {
            return Err(GpError::ShapeMismatch {
                what: "demonstration pose".into(),
                expected: self.input_dim,
                found: pose.len(),
            });
        }
        if force.len() != self.output_dim {
            return Err(GpError::ShapeMismatch {
                what: "demonstration force".into(),
                expected: self.output_dim,
                found: force.len(),
            });
        }
        if pose.iter().chain(force).any(|v| !v.is_finite()) {
            return Err(invalid(
                "demonstration sample",
                format!("{pose:?} {force:?}"),
                "finite values",
            ));
        }
        self.poses.extend_from_slice(pose);
        self.forces.extend_from_slice(force);
        Ok(())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.poses.len() / self.input_dim
    }
    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
    /// Pose of sample `i`.
    pub fn pose(&self, i: usize) -> &[f64] {
        &self.poses[i * self.input_dim..(i + 1) * self.input_dim]
    }
    /// Force of sample `i`.
    pub fn force(&self, i: usize) -> &[f64] {
        &self.forces[i * self.output_dim..(i + 1) * self.output_dim]
    }
    /// Pose dimension.
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }
    /// Force dimension.
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }
}

/// How the demonstrations are reduced to the M training points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Subsampling {
    /// Evenly spaced in sample index over the concatenated demonstrations (what the authors did: at a
    /// constant sampling rate this is evenly in time along each path).
    Even,
    /// Greedy by posterior variance: repeatedly take the sample where the GP built on the points chosen so far
    /// is least certain, i.e. a pivoted Cholesky of `K`. It uses the prior's length scales and signal variance
    /// and a small nugget (1e-3 of the signal variance) instead of the prior noise: with the typical noise
    /// (13 N^2 against 1 N^2 signal) a repeated pose would still look informative and the greedy choice would
    /// degrade to arbitrary. Covers the visited poses evenly in space rather than in time, so long pauses
    /// (holding in contact) do not eat the budget, at the price of fewer points where the force varies fast
    /// over a small distance (a stiff contact).
    GreedyVariance,
}

/// Prior mean function of one force dimension, to be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MeanSpec {
    /// Zero mean.
    Zero,
    /// Hinge of eq. 3 on pose dimension `input`; `side: None` tries both sides and keeps the likelier.
    Hinge {
        /// Pose dimension of the contact axis.
        input: usize,
        /// Active side, or `None` to choose by likelihood.
        side: Option<HingeSide>,
    },
}

/// Weak log-normal priors on the kernel hyperparameters: `-log p = 1/2 ((ln theta - ln median) / log_std)^2`.
///
/// The paper notes the fits need regularising; the medians default to the authors' typical fits
/// in their published configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Priors {
    /// Median length scale per input dimension (m, rad). Default 0.1 each.
    pub length_scale: Vec<f64>,
    /// Std of ln(length scale). Default 1.0 (a factor e either way costs 1/2 nat).
    pub length_scale_log_std: f64,
    /// Median signal variance, N^2. Default 1.0.
    pub signal_variance: f64,
    /// Std of ln(signal variance). Default 2.0.
    pub signal_variance_log_std: f64,
    /// Median noise variance, N^2. Default 13.0.
    pub noise_variance: f64,
    /// Std of ln(noise variance). Default 1.5.
    pub noise_variance_log_std: f64,
    /// Hard floor on every length scale (m, rad), `[0, length_scale)`; 0 (the default) turns it off.
    ///
    /// Demonstrations along one path let the likelihood shrink a length scale to millimetres (a force that
    /// changes where the path turns): the model is then sure of its force only on that exact path and
    /// reverts to its prior a few millimetres beside it, where a run under another impedance goes. The
    /// optimiser works on `ln(l - floor)`, so the floor is never crossed.
    #[serde(default)]
    pub length_scale_min: f64,
}

impl Priors {
    /// Defaults for `input_dim` pose dimensions.
    pub fn typical(input_dim: usize) -> Self {
        Self {
            length_scale: vec![0.1; input_dim],
            length_scale_log_std: 1.0,
            signal_variance: 1.0,
            signal_variance_log_std: 2.0,
            noise_variance: 13.0,
            noise_variance_log_std: 1.5,
            length_scale_min: 0.0,
        }
    }

    fn centre(&self) -> Vec<f64> {
        let mut c: Vec<f64> = self.length_scale.iter().map(|l| l.ln()).collect();
        c.push(self.signal_variance.ln());
        c.push(self.noise_variance.ln());
        c
    }

    fn stds(&self) -> Vec<f64> {
        let mut s = vec![self.length_scale_log_std; self.length_scale.len()];
        s.push(self.signal_variance_log_std);
        s.push(self.noise_variance_log_std);
        s
    }
}

/// Settings of a fit. Validated in one place, [`FitSettings::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSettings {
    /// Pose dimensions: 3 (position) or 6 (position and rotation vector). Default 3.
    pub input_dim: usize,
    /// Force dimensions. Default 3.
    pub output_dim: usize,
    /// Training points M per mode, 2..=[`MAX_TRAINING_POINTS`]. Default 50 (the paper's).
    pub points: usize,
    /// Subsampling method. Default [`Subsampling::Even`].
    pub subsampling: Subsampling,
    /// Mean function per force dimension (length `output_dim`). Default all zero.
    pub means: Vec<MeanSpec>,
    /// Hyperparameter priors.
    pub priors: Priors,
    /// Optimiser starts per fit, >= 1 (deterministic: prior centre, data-scaled, then seeded jitter). Default 3.
    pub starts: usize,
    /// Seed of the jittered starts. Default 0.
    pub seed: u64,
    /// L-BFGS iterations per start, >= 1. Default 100.
    pub max_iterations: usize,
    /// Grid points of the hinge kink search, >= 3. Default 40.
    pub hinge_grid: usize,
    /// Golden-section iterations refining the kink around the best grid point. Default 20.
    pub hinge_refine_iterations: usize,
}

impl FitSettings {
    /// Defaults for the given dimensions (zero means everywhere).
    pub fn new(input_dim: usize, output_dim: usize) -> Self {
        Self {
            input_dim,
            output_dim,
            points: 50,
            subsampling: Subsampling::Even,
            means: vec![MeanSpec::Zero; output_dim],
            priors: Priors::typical(input_dim),
            starts: 3,
            seed: 0,
            max_iterations: 100,
            hinge_grid: 40,
            hinge_refine_iterations: 20,
        }
    }

    /// Checks every field; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), GpError> {
        if !(1..=MAX_DIM).contains(&self.input_dim) {
            return Err(invalid(
                "fit.input_dim",
                self.input_dim,
                "1..=6 (3 or 6 for a pose)",
            ));
        }
        if !(1..=MAX_DIM).contains(&self.output_dim) {
            return Err(invalid("fit.output_dim", self.output_dim, "1..=6"));
        }
        if !(2..=MAX_TRAINING_POINTS).contains(&self.points) {
            return Err(invalid(
                "fit.points",
                self.points,
                &format!("2..={MAX_TRAINING_POINTS}"),
            ));
        }
        if self.means.len() != self.output_dim {
            return Err(GpError::ShapeMismatch {
                what: "fit.means".into(),
                expected: self.output_dim,
                found: self.means.len(),
            });
        }
        for (i, m) in self.means.iter().enumerate() {
            if let MeanSpec::Hinge { input, .. } = m
                && *input >= self.input_dim
            {
                return Err(invalid(
                    format!("fit.means[{i}].input"),
                    input,
                    &format!("0..{}", self.input_dim),
                ));
            }
        }
        let p = &self.priors;
        if p.length_scale.len() != self.input_dim {
            return Err(GpError::ShapeMismatch {
                what: "fit.priors.length_scale".into(),
                expected: self.input_dim,
                found: p.length_scale.len(),
            });
        }
        for (i, l) in p.length_scale.iter().enumerate() {
            if !(l.is_finite() && *l > 0.0) {
                return Err(invalid(
                    format!("fit.priors.length_scale[{i}]"),
                    l,
                    "finite and > 0",
                ));
            }
        }
        for (name, v) in [
            ("length_scale_log_std", p.length_scale_log_std),
            ("signal_variance", p.signal_variance),
            ("signal_variance_log_std", p.signal_variance_log_std),
            ("noise_variance", p.noise_variance),
            ("noise_variance_log_std", p.noise_variance_log_std),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(format!("fit.priors.{name}"), v, "finite and > 0"));
            }
        }
        let floor = p.length_scale_min;
        let smallest = p.length_scale.iter().copied().fold(f64::INFINITY, f64::min);
        if !(floor.is_finite() && floor >= 0.0 && floor < smallest) {
            return Err(invalid(
                "fit.priors.length_scale_min",
                floor,
                &format!("finite, >= 0 and below the smallest prior length scale ({smallest})"),
            ));
        }
        if self.starts == 0 {
            return Err(invalid("fit.starts", 0, ">= 1"));
        }
        if self.max_iterations == 0 {
            return Err(invalid("fit.max_iterations", 0, ">= 1"));
        }
        if self.hinge_grid < 3 {
            return Err(invalid("fit.hinge_grid", self.hinge_grid, ">= 3"));
        }
        Ok(())
    }
}

/// Indices of `m` samples out of `n`, evenly spaced (first and last included): the dataset D of eq. 2 as
/// the authors built it (50 points per model).
pub fn subsample_even(n: usize, m: usize) -> Vec<usize> {
    if m >= n {
        return (0..n).collect();
    }
    if m <= 1 {
        return vec![0; m.min(n)];
    }
    (0..m)
        .map(|i| ((i as f64) * (n - 1) as f64 / (m - 1) as f64).round() as usize)
        .collect()
}

/// Indices of `m` of the `n` row-major `poses` chosen greedily by the posterior variance of eq. 2 under `hyper`
/// (pivoted Cholesky of `K + sigma_n^2 I`, O(n m^2)). Ties go to the earliest sample, so it is deterministic.
pub fn subsample_greedy_variance(
    poses: &[f64],
    input_dim: usize,
    m: usize,
    hyper: &Hyperparameters,
) -> Vec<usize> {
    let n = poses.len() / input_dim.max(1);
    if m >= n {
        return (0..n).collect();
    }
    let row = |i: usize| &poses[i * input_dim..(i + 1) * input_dim];
    let mut resid = vec![hyper.signal_variance; n];
    let mut chosen = vec![false; n];
    let mut lcols: Vec<Vec<f64>> = Vec::with_capacity(m);
    let mut picks = Vec::with_capacity(m);
    for _ in 0..m {
        let mut p = usize::MAX;
        let mut best = f64::NEG_INFINITY;
        for (i, r) in resid.iter().enumerate() {
            if !chosen[i] && *r > best {
                best = *r;
                p = i;
            }
        }
        if p == usize::MAX {
            break;
        }
        chosen[p] = true;
        picks.push(p);
        let pivot = (resid[p] + hyper.noise_variance).sqrt();
        let col: Vec<f64> = (0..n)
            .map(|i| {
                let mut v = super::scalar::se_ard_kernel(row(i), row(p), hyper);
                for l in &lcols {
                    v -= l[i] * l[p];
                }
                v / pivot
            })
            .collect();
        for (r, c) in resid.iter_mut().zip(&col) {
            *r -= c * c;
        }
        lcols.push(col);
    }
    picks
}

/// Fits one mode n (section 3.1.1): subsamples the demonstrations to `settings.points` and fits every force
/// dimension independently (eqs. 1-3, hyperparameters by penalised negative log-likelihood).
///
/// ```
/// use comanip_models::{FitSettings, ForceModel, ForcePrediction, HingeSide, MeanSpec, ModelSet, SyntheticContact, fit_mode};
///
/// let demos = SyntheticContact::default().demonstrations()?; // a press into a surface at z = -0.34 m
/// let mut settings = FitSettings::new(3, 3);
/// settings.means[2] = MeanSpec::Hinge { input: 2, side: Some(HingeSide::Below) }; // eq. 3 on z
/// let mode = fit_mode("press", &demos, &settings)?;
/// let mut out = ForcePrediction::zeros(3, 3);
/// mode.predict_into(&[0.47, 0.0, -0.341], &mut out); // 1 mm into the surface
/// assert!(out.mean[2] > 20.0 && out.mean_grad[2][2] < -30_000.0); // pushes back, stiffness about 45 N/mm
/// let json = ModelSet::new("base", "m", "N", vec![mode])?.to_json()?;
/// assert!(ModelSet::from_json(&json).is_ok());
/// # Ok::<(), comanip_models::GpError>(())
/// ```
pub fn fit_mode(
    name: &str,
    demos: &[Demonstration],
    settings: &FitSettings,
) -> Result<GpForceModel, GpError> {
    settings.validate()?;
    let (d, o) = (settings.input_dim, settings.output_dim);
    let mut poses = Vec::new();
    let mut forces = Vec::new();
    for (i, demo) in demos.iter().enumerate() {
        if demo.input_dim != d {
            return Err(GpError::ShapeMismatch {
                what: format!("demonstration {i} pose dimension"),
                expected: d,
                found: demo.input_dim,
            });
        }
        if demo.output_dim != o {
            return Err(GpError::ShapeMismatch {
                what: format!("demonstration {i} force dimension"),
                expected: o,
                found: demo.output_dim,
            });
        }
        poses.extend_from_slice(&demo.poses);
        forces.extend_from_slice(&demo.forces);
    }
    let n = poses.len() / d;
    if n < 2 {
        return Err(GpError::NotEnoughData {
            what: format!("mode `{name}`"),
            found: n,
            needed: 2,
        });
    }
    let idx = match settings.subsampling {
        Subsampling::Even => subsample_even(n, settings.points),
        Subsampling::GreedyVariance => {
            let p = &settings.priors;
            let hyper = Hyperparameters {
                length_scales: p.length_scale.clone(),
                signal_variance: p.signal_variance,
                noise_variance: 1e-3 * p.signal_variance,
            };
            subsample_greedy_variance(&poses, d, settings.points, &hyper)
        }
    };
    let inputs: Vec<f64> = idx
        .iter()
        .flat_map(|&i| poses[i * d..(i + 1) * d].iter().copied())
        .collect();
    let mut gps = Vec::with_capacity(o);
    for (j, spec) in settings.means.iter().enumerate() {
        let targets: Vec<f64> = idx.iter().map(|&i| forces[i * o + j]).collect();
        let gp = fit_dimension(d, inputs.clone(), targets, spec, settings)
            .map_err(|e| rename_fit_error(e, &format!("mode `{name}` force dimension {j}")))?;
        gps.push(gp);
    }
    GpForceModel::new(name, gps)
}

fn rename_fit_error(e: GpError, what: &str) -> GpError {
    match e {
        GpError::FitFailed { reason, .. } => GpError::FitFailed {
            what: what.into(),
            reason,
        },
        other => other,
    }
}

/// Fits one force dimension on the given training points (already subsampled): hyperparameters by
/// penalised negative log-likelihood, and for a hinge the kink by 1-D search.
pub fn fit_dimension(
    input_dim: usize,
    inputs: Vec<f64>,
    targets: Vec<f64>,
    spec: &MeanSpec,
    settings: &FitSettings,
) -> Result<ScalarGp, GpError> {
    settings.validate()?;
    let data = NllData::new(input_dim, inputs, targets)?;
    let fitter = Fitter {
        data: &data,
        settings,
        centre: settings.priors.centre(),
        stds: settings.priors.stds(),
    };
    let (theta, mean) = match *spec {
        MeanSpec::Zero => {
            let best = fitter.multistart(&MeanFunction::Zero, &fitter.starts(None))?;
            (best.x, MeanFunction::Zero)
        }
        MeanSpec::Hinge { input, side } => {
            let sides: &[HingeSide] = match side {
                Some(HingeSide::Above) => &[HingeSide::Above],
                Some(HingeSide::Below) => &[HingeSide::Below],
                None => &[HingeSide::Below, HingeSide::Above],
            };
            let mut best: Option<HingeFit> = None;
            for &s in sides {
                let fit = fitter.fit_hinge(input, s)?;
                if best.as_ref().is_none_or(|b| fit.objective < b.objective) {
                    best = Some(fit);
                }
            }
            let b = best.ok_or_else(|| GpError::FitFailed {
                what: "hinge".into(),
                reason: "no side".into(),
            })?;
            (b.theta, b.mean)
        }
    };
    let hyper = Hyperparameters {
        length_scales: theta[..input_dim].iter().map(|v| v.exp()).collect(),
        signal_variance: theta[input_dim].exp(),
        noise_variance: theta[input_dim + 1].exp(),
    };
    let (inputs, targets) = (data.inputs().to_vec(), data.targets().to_vec());
    ScalarGp::new(input_dim, inputs, targets, hyper, mean)
}

struct Fitter<'a> {
    data: &'a NllData,
    settings: &'a FitSettings,
    centre: Vec<f64>,
    stds: Vec<f64>,
}

struct HingeFit {
    objective: f64,
    theta: Vec<f64>,
    mean: MeanFunction,
}

impl Fitter<'_> {
    /// Penalised objective: NLL (profiled over c1, c2 for a hinge) + log-normal priors.
    fn objective(&self, mean: &MeanFunction, theta: &[f64], grad: &mut [f64]) -> (f64, [f64; 2]) {
        let v = match mean {
            MeanFunction::Zero => negative_log_likelihood(self.data, theta, mean),
            MeanFunction::Hinge { .. } => negative_log_likelihood_profiled(self.data, theta, mean),
        };
        match v {
            Ok(v) => {
                let mut f = v.nll;
                for i in 0..theta.len() {
                    let z = (theta[i] - self.centre[i]) / self.stds[i];
                    f += 0.5 * z * z;
                    grad[i] = v.grad[i] + z / self.stds[i];
                }
                (f, v.c)
            }
            Err(_) => (f64::INFINITY, [0.0; 2]),
        }
    }

    /// Minimises [`Self::objective`] from `x0`; `x0` and the result are `ln` hyperparameters. With a length
    /// scale floor the optimiser's variable for length scale `l` is `ln(l - floor)`.
    fn minimize(&self, mean: &MeanFunction, x0: &[f64], max_iter: usize) -> Option<lbfgs::Minimum> {
        let floor = self.settings.priors.length_scale_min;
        if floor <= 0.0 {
            return lbfgs::minimize(|x, g| self.objective(mean, x, g).0, x0, max_iter, 1e-6);
        }
        let d = self.data.input_dim();
        let to_theta = |phi: &[f64], theta: &mut [f64]| {
            theta.copy_from_slice(phi);
            for t in &mut theta[..d] {
                *t = (floor + t.exp()).ln();
            }
        };
        let phi0: Vec<f64> = x0
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                if i < d {
                    (t.exp() - floor).max(1e-9 * floor).ln()
                } else {
                    t
                }
            })
            .collect();
        let mut theta = vec![0.0; x0.len()];
        let mut r = lbfgs::minimize(
            |phi, g| {
                to_theta(phi, &mut theta);
                let f = self.objective(mean, &theta, g).0;
                // d theta / d phi = e^phi / (floor + e^phi) for the length scales.
                for i in 0..d {
                    g[i] *= phi[i].exp() / (floor + phi[i].exp());
                }
                f
            },
            &phi0,
            max_iter,
            1e-6,
        )?;
        let mut out = vec![0.0; r.x.len()];
        to_theta(&r.x, &mut out);
        r.x = out;
        Some(r)
    }

    /// Deterministic starts: the prior centre, a data-scaled start, then seeded jitter around the centre.
    fn starts(&self, residual_var: Option<f64>) -> Vec<Vec<f64>> {
        let d = self.data.input_dim();
        let n = self.settings.starts;
        let mut out = vec![self.centre.clone()];
        if n >= 2 {
            let m = self.data.len();
            let mut s = Vec::with_capacity(d + 2);
            for k in 0..d {
                let col = self.data.inputs().iter().skip(k).step_by(d);
                let mean = col.clone().sum::<f64>() / m as f64;
                let var = col.map(|v| (v - mean).powi(2)).sum::<f64>() / m as f64;
                s.push((0.5 * var.sqrt()).max(1e-3).ln());
            }
            let yv = residual_var.unwrap_or_else(|| {
                let t = self.data.targets();
                let mean = t.iter().sum::<f64>() / m as f64;
                t.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / m as f64
            });
            s.push((0.5 * yv).max(1e-6).ln());
            s.push((0.1 * yv).max(1e-3).ln());
            out.push(s);
        }
        let mut rng = SplitMix64::new(self.settings.seed);
        while out.len() < n {
            out.push(
                self.centre
                    .iter()
                    .map(|c| c + 2.0 * rng.next_f64() - 1.0)
                    .collect(),
            );
        }
        out
    }

    fn multistart(&self, mean: &MeanFunction, starts: &[Vec<f64>]) -> Result<lbfgs::Minimum, GpError> {
        let mut best: Option<lbfgs::Minimum> = None;
        for s in starts {
            if let Some(r) = self.minimize(mean, s, self.settings.max_iterations)
                && r.f.is_finite()
                && best.as_ref().is_none_or(|b| r.f < b.f)
            {
                best = Some(r);
            }
        }
        best.ok_or_else(|| GpError::FitFailed {
            what: "force dimension".into(),
            reason: "the likelihood is not finite at any start".into(),
        })
    }

    fn fit_hinge(&self, input: usize, side: HingeSide) -> Result<HingeFit, GpError> {
        const MIN_ACTIVE: usize = 3;
        let d = self.data.input_dim();
        let mut xs: Vec<f64> = self
            .data
            .inputs()
            .iter()
            .skip(input)
            .step_by(d)
            .copied()
            .collect();
        xs.sort_by(f64::total_cmp);
        let m = xs.len();
        if m < MIN_ACTIVE + 2 {
            return Err(GpError::NotEnoughData {
                what: "hinge fit".into(),
                found: m,
                needed: MIN_ACTIVE + 2,
            });
        }
        // Keep at least MIN_ACTIVE points on the hinge's active side, or c2 is not identifiable.
        let (lo, hi) = match side {
            HingeSide::Above => (xs[0], xs[m - MIN_ACTIVE]),
            HingeSide::Below => (xs[MIN_ACTIVE - 1], xs[m - 1]),
        };
        if hi <= lo {
            return Err(GpError::NotEnoughData {
                what: "hinge fit (distinct positions along the contact axis)".into(),
                found: m,
                needed: MIN_ACTIVE + 2,
            });
        }
        let hinge = |c3: f64| MeanFunction::Hinge {
            input,
            side,
            c1: 0.0,
            c2: 0.0,
            c3,
            smoothing: 0.0,
        };
        let quick_iters = 15.min(self.settings.max_iterations);
        let mut grad = vec![0.0; d + 2];

        // Stage 1: coarse grid, a short optimisation of the kernel from the prior centre at each kink.
        let g = self.settings.hinge_grid;
        let grid: Vec<f64> = (0..g)
            .map(|i| lo + (hi - lo) * i as f64 / (g - 1) as f64)
            .collect();
        let mut grid_f = vec![f64::INFINITY; g];
        let mut best_theta = self.centre.clone();
        let mut best_f = f64::INFINITY;
        for (i, &c3) in grid.iter().enumerate() {
            if let Some(r) = self.minimize(&hinge(c3), &self.centre, quick_iters) {
                grid_f[i] = r.f;
                if r.f < best_f {
                    best_f = r.f;
                    best_theta = r.x;
                }
            }
        }
        let ib = (0..g)
            .min_by(|&a, &b| grid_f[a].total_cmp(&grid_f[b]))
            .filter(|&i| grid_f[i].is_finite())
            .ok_or_else(|| GpError::FitFailed {
                what: "hinge".into(),
                reason: "the likelihood is not finite at any kink position".into(),
            })?;

        // Stage 2: golden section between the neighbours of the best grid point, full optimisation each.
        let eval = |c3: f64, warm: &[f64]| -> (f64, Vec<f64>) {
            match self.minimize(&hinge(c3), warm, self.settings.max_iterations) {
                Some(r) => (r.f, r.x),
                None => (f64::INFINITY, warm.to_vec()),
            }
        };
        let (mut a, mut b) = (grid[ib.saturating_sub(1)], grid[(ib + 1).min(g - 1)]);
        let phi = 0.5 * (5f64.sqrt() - 1.0);
        let mut x1 = b - phi * (b - a);
        let mut x2 = a + phi * (b - a);
        let (mut f1, mut t1) = eval(x1, &best_theta);
        let (mut f2, mut t2) = eval(x2, &best_theta);
        let (mut c3_best, mut f_best, mut theta_best) = (grid[ib], f64::INFINITY, best_theta.clone());
        for _ in 0..self.settings.hinge_refine_iterations {
            if f1 < f2 {
                b = x2;
                x2 = x1;
                f2 = f1;
                t2 = t1.clone();
                x1 = b - phi * (b - a);
                (f1, t1) = eval(x1, &t2);
            } else {
                a = x1;
                x1 = x2;
                f1 = f2;
                t1 = t2.clone();
                x2 = a + phi * (b - a);
                (f2, t2) = eval(x2, &t1);
            }
        }
        for (c3, f, t) in [(x1, f1, &t1), (x2, f2, &t2)] {
            if f < f_best {
                (c3_best, f_best, theta_best) = (c3, f, t.clone());
            }
        }

        // Stage 3: multistart at the chosen kink.
        let mut starts = vec![theta_best.clone()];
        starts.extend(self.starts(None));
        let best = self.multistart(&hinge(c3_best), &starts)?;
        let (f, c) = self.objective(&hinge(c3_best), &best.x, &mut grad);
        if !f.is_finite() {
            return Err(GpError::FitFailed {
                what: "hinge".into(),
                reason: "final likelihood not finite".into(),
            });
        }
        Ok(HingeFit {
            objective: f,
            theta: best.x,
            mean: MeanFunction::Hinge {
                input,
                side,
                c1: c[0],
                c2: c[1],
                c3: c3_best,
                smoothing: 0.0,
            },
        })
    }
}
