//! `teach`: the simulated person demonstrates each goal with the driver at a fixed low impedance, recorded;
//! `fit`: the recordings become one GP force model per goal (eqs. 1-3).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use comanip_bus::{Bus, Shutdown};
use comanip_models::{
    Demonstration, FitSettings, ForceModel, ForcePrediction, GpForceModel, MeanFunction, MeanSpec, ModelSet,
    fit_mode,
};
use comanip_protocol::msgs::RobotState;
use comanip_protocol::ros::WrenchStamped;
use comanip_protocol::{decode, streams};
use comanip_sim::{Behaviour, GoalSwitch, Scenario};
use serde::Serialize;

use crate::cell::{CellError, CellOptions, run_cell};

/// One recorded demonstration.
#[derive(Debug, Clone, Serialize)]
pub struct DemoFile {
    /// The goal demonstrated.
    pub goal: String,
    /// Its number among that goal's demonstrations.
    pub index: usize,
    /// The MCAP file.
    pub path: PathBuf,
    /// Messages recorded.
    pub messages: u64,
}

/// What `teach` recorded.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TeachReport {
    /// One entry per demonstration.
    pub files: Vec<DemoFile>,
}

fn err(service: &'static str, e: impl std::fmt::Display) -> CellError {
    CellError::Service {
        service,
        message: e.to_string(),
    }
}

/// The scenario of demonstration `index` of goal `goal`: the person guides the tool to that goal only, from a
/// start varied by the seed. The person behaves as in the scenario itself (so the forces the models learn are
/// the forces the belief will see); `demonstrate` makes them lead the tool along a minimum-jerk path instead.
pub fn demo_scenario(
    base: &Scenario,
    goal: &str,
    index: usize,
    duration_s: f64,
    demonstrate: bool,
) -> Scenario {
    let mut s = base.clone();
    if demonstrate {
        s.person.behaviour = Behaviour::Demonstrate;
    }
    s.person.schedule = vec![GoalSwitch {
        at_s: 0.0,
        goal: goal.to_owned(),
    }];
    s.seed = base
        .seed
        .wrapping_mul(1_000_003)
        .wrapping_add(index as u64 * 7919 + goal.len() as u64);
    if s.robot.initial_position_variation_m == [0.0; 3] {
        s.robot.initial_position_variation_m = [0.03, 0.03, 0.01];
    }
    s.duration_s = duration_s.min(base.duration_s);
    s
}

/// One pose (x, y, z) and the force (x, y, z) measured there.
pub type PoseForce = ([f64; 3], [f64; 3]);

/// How many demonstrations `teach` records, how long each is, and where they go.
#[derive(Debug, Clone)]
pub struct TeachSettings {
    /// Demonstrations per goal.
    pub demos: usize,
    /// Simulated seconds per demonstration (at most the scenario's duration).
    pub duration_s: f64,
    /// Directory for the `<goal>-<k>.mcap` recordings.
    pub out_dir: PathBuf,
}

/// Records `settings.demos` demonstrations of every goal of `scenario` as `<goal>-<k>.mcap`.
///
/// The driver renders a fixed low impedance (`driver`'s safe impedance; no planner runs), as a person
/// teaching the robot by hand would have it.
pub fn teach(
    bus: &Bus,
    scenario: &Scenario,
    settings: &TeachSettings,
    base: &CellOptions,
    shutdown: &Shutdown,
    progress: &mut dyn FnMut(&str),
) -> Result<TeachReport, CellError> {
    let (demos, duration_s, out_dir) = (settings.demos, settings.duration_s, settings.out_dir.as_path());
    std::fs::create_dir_all(out_dir).map_err(|e| err("teach", format!("{}: {e}", out_dir.display())))?;
    let mut report = TeachReport::default();
    let goals: Vec<String> = scenario.person.goals.iter().map(|g| g.name.clone()).collect();
    let total = goals.len() * demos;
    for goal in &goals {
        for index in 0..demos {
            if shutdown.is_triggered() {
                return Ok(report);
            }
            let path = out_dir.join(format!("{goal}-{index}.mcap"));
            progress(&format!(
                "[{}/{total}] demonstrating `{goal}` -> {}",
                report.files.len() + 1,
                path.display()
            ));
            let mut options = base.clone();
            options.scenario = Some(demo_scenario(scenario, goal, index, duration_s, false));
            options.intent = None;
            options.ergonomics = None;
            options.planner = None;
            options.record = Some(path.clone());
            let run = run_cell(bus, &options, shutdown, &mut |_| {})?;
            let messages = run.record.as_ref().map_or(0, |r| r.written);
            report.files.push(DemoFile {
                goal: goal.clone(),
                index,
                path,
                messages,
            });
        }
    }
    Ok(report)
}

/// Hyperparameters and mean of one force dimension.
#[derive(Debug, Clone, Serialize)]
pub struct FitDimReport {
    /// Length scale per pose dimension, m.
    pub length_scales: Vec<f64>,
    /// Signal variance, N^2.
    pub signal_variance: f64,
    /// Noise variance, N^2.
    pub noise_variance: f64,
    /// The mean function.
    pub mean: String,
}

/// The fit of one goal.
#[derive(Debug, Clone, Serialize)]
pub struct FitModeReport {
    /// The goal (mode) name.
    pub goal: String,
    /// Demonstrations used.
    pub demos: usize,
    /// Pose/force samples in them.
    pub samples: usize,
    /// Per force dimension (x, y, z).
    pub dims: Vec<FitDimReport>,
    /// RMS error of the mean on the held-out demonstration (fit on the others), N, per dimension; empty with a
    /// single demonstration.
    pub held_out_rmse_n: Vec<f64>,
    /// Mean negative log predictive density of the held-out samples (with the noise variance), nats per sample.
    pub held_out_nlpd: Option<f64>,
}

/// What `fit` did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FitReport {
    /// One entry per goal.
    pub modes: Vec<FitModeReport>,
}

impl std::fmt::Display for FitReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for m in &self.modes {
            writeln!(
                f,
                "mode `{}`: {} demonstrations, {} samples",
                m.goal, m.demos, m.samples
            )?;
            for (axis, d) in ["fx", "fy", "fz"].iter().zip(&m.dims) {
                let l: Vec<String> = d.length_scales.iter().map(|l| format!("{l:.3}")).collect();
                writeln!(
                    f,
                    "  {axis}: length scales [{}] m, signal var {:.2} N^2, noise var {:.2} N^2, mean {}",
                    l.join(", "),
                    d.signal_variance,
                    d.noise_variance,
                    d.mean
                )?;
            }
            if !m.held_out_rmse_n.is_empty() {
                let r: Vec<String> = m.held_out_rmse_n.iter().map(|r| format!("{r:.2}")).collect();
                writeln!(
                    f,
                    "  held-out demonstration: RMSE [{}] N, NLPD {:.2} nats/sample",
                    r.join(", "),
                    m.held_out_nlpd.unwrap_or(f64::NAN)
                )?;
            }
        }
        Ok(())
    }
}

/// Pose (x, y, z) and force (x, y, z) pairs of one recording: each compensated wrench with the latest robot
/// state at or before its stamp, while the person is acting (force above 1 N or the tool moving).
pub fn load_demonstration(path: &Path) -> Result<Vec<PoseForce>, CellError> {
    let log = comanip_recorder::Log::open(path).map_err(|e| err("fit", e))?;
    let mut states: Vec<(u64, RobotState)> = Vec::new();
    let mut wrenches: Vec<(u64, WrenchStamped)> = Vec::new();
    let wrench_suffix = format!("/{}", streams::SENSING_WRENCH.name);
    let state_suffix = format!("/{}", streams::ROBOT_STATE.name);
    log.for_each(|m| {
        let topic = &m.channel.topic;
        if topic.ends_with(&wrench_suffix) {
            if let Ok(w) = decode::<WrenchStamped>(&m.data) {
                wrenches.push((w.header.stamp.as_nanos(), w));
            }
        } else if topic.ends_with(&state_suffix)
            && let Ok(s) = decode::<RobotState>(&m.data)
        {
            states.push((s.header.stamp.as_nanos(), s));
        }
        Ok(())
    })
    .map_err(|e| err("fit", e))?;
    states.sort_by_key(|s| s.0);
    wrenches.sort_by_key(|w| w.0);
    let mut out = Vec::with_capacity(wrenches.len());
    let mut j = 0;
    for (t, w) in &wrenches {
        while j + 1 < states.len() && states[j + 1].0 <= *t {
            j += 1;
        }
        let Some((ts, s)) = states.get(j) else { continue };
        if ts > t {
            continue;
        }
        let f = w.wrench.force.to_array();
        let speed = s
            .twist
            .linear
            .to_array()
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        if (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() > 1.0 || speed > 0.005 {
            out.push((s.pose.position.to_array(), f));
        }
    }
    if out.is_empty() {
        return Err(err(
            "fit",
            format!("{}: no pose/force samples with the person acting", path.display()),
        ));
    }
    Ok(out)
}

fn to_demo(samples: &[PoseForce]) -> Result<Demonstration, CellError> {
    let mut d = Demonstration::new(3, 3).map_err(|e| err("fit", e))?;
    for (x, f) in samples {
        d.push(x, f).map_err(|e| err("fit", e))?;
    }
    Ok(d)
}

fn settings(points: usize, hinge_axis: Option<usize>, length_scale_min: f64) -> FitSettings {
    let mut s = FitSettings::new(3, 3);
    s.points = points;
    s.priors.length_scale_min = length_scale_min;
    if let Some(axis) = hinge_axis {
        s.means[axis] = MeanSpec::Hinge {
            input: axis,
            side: None,
        };
    }
    s
}

fn describe(mean: &MeanFunction) -> String {
    match mean {
        MeanFunction::Zero => "zero".into(),
        other => format!("{other:?}"),
    }
}

/// Fits one GP mode per goal from the `<goal>-<k>.mcap` recordings in `dir` (eqs. 1-3): `points` training
/// points per mode, a hinge mean on pose axis `hinge_axis` (2 = z, the contact axis) and zero means elsewhere,
/// length scales at least `length_scale_min` m (0: no floor, see [`comanip_models::Priors::length_scale_min`]).
pub fn fit(
    dir: &Path,
    points: usize,
    hinge_axis: Option<usize>,
    length_scale_min: f64,
    progress: &mut dyn FnMut(&str),
) -> Result<(ModelSet, FitReport), CellError> {
    let mut by_goal: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    let entries = std::fs::read_dir(dir).map_err(|e| err("fit", format!("{}: {e}", dir.display())))?;
    for entry in entries.flatten() {
        let path = entry.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let Some(stem) = name.strip_suffix(".mcap") else {
            continue;
        };
        if let Some((goal, k)) = stem.rsplit_once('-')
            && k.parse::<usize>().is_ok()
        {
            by_goal.entry(goal.to_owned()).or_default().push(path.clone());
        }
    }
    if by_goal.is_empty() {
        return Err(err(
            "fit",
            format!("{}: no <goal>-<k>.mcap demonstrations", dir.display()),
        ));
    }
    let settings = settings(points, hinge_axis, length_scale_min);
    settings.validate().map_err(|e| err("fit", e))?;
    let mut models = Vec::new();
    let mut report = FitReport::default();
    let total = by_goal.len();
    for (i, (goal, mut files)) in by_goal.into_iter().enumerate() {
        files.sort();
        progress(&format!(
            "[{}/{total}] fitting `{goal}` from {} demonstrations",
            i + 1,
            files.len()
        ));
        let loaded: Vec<_> = files
            .iter()
            .map(|p| load_demonstration(p))
            .collect::<Result<_, _>>()?;
        let demos: Vec<Demonstration> = loaded.iter().map(|s| to_demo(s)).collect::<Result<_, _>>()?;
        let (mut rmse, mut nlpd) = (Vec::new(), None);
        if demos.len() >= 2 {
            let held = fit_mode(&goal, &demos[..demos.len() - 1], &settings).map_err(|e| err("fit", e))?;
            let (r, n) = held_out(&held, &loaded[loaded.len() - 1]);
            rmse = r;
            nlpd = Some(n);
        }
        let model = fit_mode(&goal, &demos, &settings).map_err(|e| err("fit", e))?;
        let dims = model
            .dims()
            .iter()
            .map(|d| {
                let h = d.hyperparameters();
                FitDimReport {
                    length_scales: h.length_scales.clone(),
                    signal_variance: h.signal_variance,
                    noise_variance: h.noise_variance,
                    mean: describe(d.mean_function()),
                }
            })
            .collect();
        report.modes.push(FitModeReport {
            goal: goal.clone(),
            demos: demos.len(),
            samples: loaded.iter().map(Vec::len).sum(),
            dims,
            held_out_rmse_n: rmse,
            held_out_nlpd: nlpd,
        });
        models.push(model);
    }
    let set = ModelSet::new("base", "m", "N", models).map_err(|e| err("fit", e))?;
    Ok((set, report))
}

fn held_out(model: &GpForceModel, samples: &[PoseForce]) -> (Vec<f64>, f64) {
    let mut p = ForcePrediction::zeros(3, 3);
    let (mut sq, mut nlpd, mut n) = ([0.0; 3], 0.0, 0usize);
    let noise: Vec<f64> = model
        .dims()
        .iter()
        .map(|d| d.hyperparameters().noise_variance)
        .collect();
    for (x, f) in samples.iter().step_by(10) {
        model.predict_into(x, &mut p);
        for k in 0..3 {
            let e = f[k] - p.mean[k];
            sq[k] += e * e;
            let var = p.variance[k] + noise[k];
            nlpd += 0.5 * (2.0 * std::f64::consts::PI * var).ln() + e * e / (2.0 * var);
        }
        n += 1;
    }
    let n = n.max(1) as f64;
    (sq.iter().map(|s| (s / n).sqrt()).collect(), nlpd / n)
}
