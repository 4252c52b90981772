//! `comanip experiment`: the paper's section 6 experiments as seeded, repeated trials of the whole workflow.
//!
//! For every trial of every variant (a scenario), the simulated person demonstrates each goal ([`crate::teach`],
//! seeded by the trial), [`crate::fit`] fits one GP per goal, and the cell runs ([`crate::run_cell`], recorded to
//! MCAP) once per condition (a shipped planner configuration) on that trial's fitted model and run seed. The
//! conditions of one trial share its demonstrations and model, as in the paper, where "only the MPC parameters
//! ... are changed" (section 6.1): the comparison between conditions is paired. Every trial's recording is read
//! back into [`TrialData`]; the experiment's [`Metric`]s are pure functions of it; [`Table`] aggregates them per
//! condition and variant (mean and sample standard deviation over trials); the [`Effect`]s, the paper's claims,
//! are evaluated on the table; the [`Figure`]s are drawn from the trials; `report.md` and `report.json` are
//! written under the output directory.
//!
//! # Adding an experiment
//!
//! 1. Ship each condition as a planner configuration `experiments/<name>/<condition>.toml` (the planner
//!    service's format, `services/planner/planner.toml`; leave `model` out, the run sets it to the fitted model),
//!    documented key by key.
//! 2. Add `cell/src/experiment/<name>.rs` with `pub(crate) fn definition() -> Result<Definition,
//!    ExperimentError>` that returns a [`Definition`]:
//!    - `conditions`: [`Condition::from_toml`] on `include_str!("../../../experiments/<name>/<c>.toml")`;
//!    - `variants`: [`Variant`]s, usually [`Variant::builtin`] of a bundled scenario, and what `--scenario FILE`
//!      does ([`ScenarioMode`]);
//!    - `teach`: how the person demonstrates and how the GPs are fitted ([`TeachPlan`]);
//!    - `metrics`: [`Metric`]s, each a key that names its unit (`peak_contact_force_n`) and a pure
//!      `fn(&TrialData) -> Option<f64>` (`None`: undefined in that trial, e.g. no contact);
//!    - `effects`: [`Effect`]s, each the paper's claim, a pure `fn(&Table) -> Check` over the aggregated rows
//!      (use [`Table::mean`], [`Table::sd`]; say the numbers in [`Check::detail`]) and the figures that show it;
//!    - `figures`: [`Figure`]s, each a `fn(&FigureInput, &Path) -> Result<(), ExperimentError>` writing one PNG
//!      (the [`plot`] module has the paper-style panels: mean and band over trials, values along a path);
//!    - `paper`: the paper's numbers for the report's comparison table ([`PaperValue`]).
//! 3. Register it: `mod <name>;` below and one line in [`definitions`]'s list.
//! 4. A test in `tests/tests/experiment_<name>.rs` runs it at 1-2 trials with [`run`] and asserts each effect's
//!    `holds`.

mod contact;
pub mod data;
mod peg_in_hole;
pub mod plot;
mod polishing;
mod rail;
mod report;
pub mod stats;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use comanip_bus::{Bus, Shutdown};
use comanip_sim::Scenario;
use serde::Serialize;
use thiserror::Error;

use crate::cell::{CellError, CellOptions, run_cell};
use crate::teach::{FitReport, TeachSettings, fit, teach};

pub use data::{BeliefSample, DriverSample, PlanSample, StateSample, TrialData, TruthSample};
pub use report::{EffectResult, ExperimentReport, TrialRecord};
pub use stats::{Stat, mean_sd};

/// An experiment could not run or write its results.
#[derive(Debug, Error)]
pub enum ExperimentError {
    /// No experiment of that name.
    #[error("unknown experiment `{name}`: expected one of {available}")]
    UnknownExperiment {
        /// The name asked for.
        name: String,
        /// The experiments there are.
        available: String,
    },
    /// `--conditions` named a condition the experiment does not have.
    #[error("experiment `{experiment}` has no condition `{name}`: expected one of {available}")]
    UnknownCondition {
        /// The experiment.
        experiment: String,
        /// The condition asked for.
        name: String,
        /// Its conditions.
        available: String,
    },
    /// `--variants` named a variant the experiment does not have.
    #[error("experiment `{experiment}` has no variant `{name}`: expected one of {available}")]
    UnknownVariant {
        /// The experiment.
        experiment: String,
        /// The variant asked for.
        name: String,
        /// Its variants.
        available: String,
    },
    /// A setting of the run is out of range.
    #[error("experiment option `{key}` = {value}: {allowed}")]
    Invalid {
        /// The option.
        key: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A shipped planner configuration does not load.
    #[error("planner configuration `{file}`: {source}")]
    Config {
        /// The file.
        file: String,
        /// Why.
        source: comanip_planner::ConfigError,
    },
    /// A scenario does not load.
    #[error("scenario: {0}")]
    Scenario(#[from] comanip_sim::ScenarioError),
    /// Teaching, fitting or running the cell failed.
    #[error(transparent)]
    Cell(#[from] CellError),
    /// A file could not be read or written.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A recording could not be read back.
    #[error("reading {path}: {reason}")]
    Recording {
        /// The MCAP file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A figure could not be drawn.
    #[error("figure {path}: {reason}")]
    Plot {
        /// The PNG file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

pub(crate) fn io_error(path: &Path, e: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Io {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

/// One condition: a shipped planner configuration.
#[derive(Debug, Clone)]
pub struct Condition {
    /// Short name (`well-damped`), the file's stem.
    pub name: &'static str,
    /// What it changes against the others, in the paper's words.
    pub description: &'static str,
    /// The file it was loaded from: the shipped one, relative to the repository
    /// (`experiments/contact/well-damped.toml`), or the one `--conditions-dir` named.
    pub file: String,
    /// Its planner settings (the `model` key is replaced by each trial's fitted model).
    pub planner: comanip_planner::Config,
}

impl Condition {
    /// Parses and validates a shipped planner configuration (`text` is the file's content, from `include_str!`).
    pub fn from_toml(
        name: &'static str,
        description: &'static str,
        file: &'static str,
        text: &str,
    ) -> Result<Self, ExperimentError> {
        let planner =
            comanip_planner::Config::from_toml_str(text).map_err(|source| ExperimentError::Config {
                file: file.to_owned(),
                source,
            })?;
        Ok(Self {
            name,
            description,
            file: file.to_owned(),
            planner,
        })
    }
}

/// One variant: a scenario the conditions run on.
#[derive(Debug, Clone)]
pub struct Variant {
    /// Short name (`stiff`).
    pub name: String,
    /// The role it plays in the effects (`stiff`, `variance`, `soft`): a bundled variant's class is its name;
    /// a variant added with `--scenario` gets the class [`Definition::classify`] gives its scenario, so the
    /// effects of that class are evaluated on it too.
    pub class: String,
    /// What it is (`126 N/mm`).
    pub description: String,
    /// The scenario; each trial runs it with its own seed.
    pub scenario: Scenario,
}

impl Variant {
    /// A variant on a bundled scenario.
    pub fn builtin(name: &str, description: &str, scenario: &str) -> Result<Self, ExperimentError> {
        Ok(Self {
            name: name.to_owned(),
            class: name.to_owned(),
            description: description.to_owned(),
            scenario: Scenario::builtin(scenario)?,
        })
    }
}

/// What `--scenario FILE` does to an experiment's variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioMode {
    /// The file replaces the experiment's (single) scenario; the variant keeps its name.
    Replace,
    /// The file is one more variant, named after the scenario.
    AddVariant,
}

/// How the person demonstrates and how the GP models are fitted, per trial.
#[derive(Debug, Clone, Serialize)]
pub struct TeachPlan {
    /// Demonstrations per goal.
    pub demos_per_goal: usize,
    /// Simulated seconds per demonstration (at most the scenario's duration).
    pub duration_s: f64,
    /// Training points per GP mode.
    pub points: usize,
    /// Pose axis of the hinge mean (2 = z, the contact axis), or none.
    pub hinge_axis: Option<usize>,
    /// Floor on every GP length scale, m (0: none).
    pub length_scale_min: f64,
    /// The driver's fixed impedance while the person teaches (kg, Ns/m).
    pub teach_mass_kg: f64,
    /// See `teach_mass_kg`.
    pub teach_damping_ns_per_m: f64,
    /// How the person's demonstrations vary, applied to the taught scenario only (the validation runs keep the
    /// scenario's person).
    pub person: DemoPerson,
}

/// How the simulated person's demonstrations differ from one another, as a person's do (paper section 5.4: the
/// models are fitted from human-guided demonstrations): force noise of a few newtons and, per demonstration, its
/// own arm impedance, push and speed. Each demonstration draws its factors from its own seed
/// ([`comanip_sim::PersonVariation`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DemoPerson {
    /// Standard deviation of the hand-force noise while demonstrating, N (`None`: the scenario's `noise_n`).
    pub noise_n: Option<f64>,
    /// Relative +- of the arm stiffness and damping per demonstration (`person.variation.stiffness`).
    pub stiffness: f64,
    /// Relative +- of the push the person settles at (`person.variation.max_force`).
    pub max_force: f64,
    /// Relative +- of the demonstrating speed (`person.variation.speed`).
    pub speed: f64,
    /// +- shift of every waypoint but the last, m per axis (`person.variation.path_m`).
    pub path_m: [f64; 3],
}

impl DemoPerson {
    /// A person's demonstrations as the experiments teach them: 3 N of force noise and, per demonstration,
    /// +-20 % arm impedance, push and speed.
    pub fn person_like() -> Self {
        Self {
            noise_n: Some(3.0),
            stiffness: 0.2,
            max_force: 0.2,
            speed: 0.2,
            path_m: [0.0; 3],
        }
    }

    /// The scenario with this person's demonstrating variation (fields left at 0 keep the scenario's).
    pub fn apply(&self, mut scenario: Scenario) -> Scenario {
        if let Some(n) = self.noise_n {
            scenario.person.noise_n = n;
        }
        let v = &mut scenario.person.variation;
        for (to, from) in [
            (&mut v.stiffness, self.stiffness),
            (&mut v.max_force, self.max_force),
            (&mut v.speed, self.speed),
        ] {
            if from > 0.0 {
                *to = from;
            }
        }
        for (to, from) in v.path_m.iter_mut().zip(self.path_m) {
            if from > 0.0 {
                *to = from;
            }
        }
        scenario
    }
}

impl Default for TeachPlan {
    /// `comanip teach` and `comanip fit` defaults: 3 demonstrations of 8 s per goal, 50 points, hinge on z,
    /// taught at 5 kg and 300 Ns/m.
    fn default() -> Self {
        Self {
            demos_per_goal: 3,
            duration_s: 8.0,
            points: 50,
            hinge_axis: Some(2),
            length_scale_min: 0.0,
            teach_mass_kg: 5.0,
            teach_damping_ns_per_m: 300.0,
            person: DemoPerson::default(),
        }
    }
}

/// How a metric is aggregated over a row's trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// Mean and sample standard deviation: keys `<key>_mean` and `<key>_sd`.
    MeanSd,
    /// The share of trials where the metric is 1 (a yes/no metric): key `<key>` (e.g. `inserted_share`).
    Share,
}

/// One metric: a pure function over a trial's recorded data.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// Key with its unit (`peak_contact_force_n`, `damping_y_ns_per_m`, `contact_losses`, `inserted_share`).
    pub key: &'static str,
    /// What it measures and how.
    pub description: &'static str,
    /// How it is aggregated.
    pub aggregate: Aggregate,
    /// Its value in one trial; `None` where it is undefined (no contact, say).
    pub compute: fn(&TrialData) -> Option<f64>,
}

/// The outcome of one effect.
#[derive(Debug, Clone, Serialize)]
pub struct Check {
    /// Whether the claim holds on the measured rows.
    pub holds: bool,
    /// The numbers it was decided on.
    pub detail: String,
}

impl Check {
    /// A check: `holds` and the numbers behind it.
    pub fn new(holds: bool, detail: impl Into<String>) -> Self {
        Self {
            holds,
            detail: detail.into(),
        }
    }
}

/// One effect: a claim of the paper, evaluated on the aggregated rows.
#[derive(Debug, Clone, Copy)]
pub struct Effect {
    /// The claim, as a sentence.
    pub claim: &'static str,
    /// Ids of the [`Figure`]s that show it.
    pub figures: &'static [&'static str],
    /// Whether it holds, and on what numbers. A missing row or metric does not hold.
    pub check: fn(&Table) -> Check,
}

/// What a figure is drawn from.
#[derive(Debug)]
pub struct FigureInput<'a> {
    /// The experiment.
    pub definition: &'a Definition,
    /// The variants run, in order.
    pub variants: &'a [Variant],
    /// The conditions run, in order.
    pub conditions: &'a [Condition],
    /// Every finished trial, with its recorded data.
    pub trials: &'a [Trial],
    /// The aggregated rows.
    pub table: &'a Table,
}

impl FigureInput<'_> {
    /// The trials of one condition on one variant.
    pub fn trials_of(&self, condition: &str, variant: &str) -> Vec<&Trial> {
        self.trials
            .iter()
            .filter(|t| t.condition == condition && t.variant == variant)
            .collect()
    }
}

/// One figure: a PNG file drawn from the trials.
#[derive(Debug, Clone, Copy)]
pub struct Figure {
    /// Id that effects name (`fig7`).
    pub id: &'static str,
    /// File name under the output directory (`fig7_contact_force.png`).
    pub file: &'static str,
    /// Caption in the report.
    pub caption: &'static str,
    /// Draws it to the given path.
    pub draw: fn(&FigureInput<'_>, &Path) -> Result<(), ExperimentError>,
}

/// One of the paper's numbers, set beside ours in the report.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PaperValue {
    /// What it is (`peak contact force, stiff, low impedance`).
    pub quantity: &'static str,
    /// Our condition.
    pub condition: &'static str,
    /// Our variant.
    pub variant: &'static str,
    /// Our metric key (without `_mean`).
    pub metric: &'static str,
    /// The paper's value, as the paper gives it (read off a figure: say so).
    pub paper: &'static str,
}

/// One experiment: its conditions, variants, demonstrations, metrics, effects, figures and the paper's numbers.
#[derive(Debug, Clone)]
pub struct Definition {
    /// Command-line name (`contact`).
    pub name: &'static str,
    /// Title with the paper's section and figures.
    pub title: &'static str,
    /// What the paper did and what we do, a paragraph for the report.
    pub description: &'static str,
    /// Trials per condition and variant by default.
    pub default_trials: usize,
    /// Conditions, in the order of the report.
    pub conditions: Vec<Condition>,
    /// Variants, in the order of the report.
    pub variants: Vec<Variant>,
    /// What `--scenario FILE` does.
    pub scenario_mode: ScenarioMode,
    /// With [`ScenarioMode::AddVariant`]: the class of an added scenario (which effects apply to it); none: its
    /// own name (no effect names it).
    pub classify: Option<fn(&Scenario) -> String>,
    /// Demonstrations and fit.
    pub teach: TeachPlan,
    /// Simulated seconds per run (default: the scenario's duration).
    pub run_duration_s: Option<f64>,
    /// Metrics.
    pub metrics: Vec<Metric>,
    /// The paper's claims.
    pub effects: Vec<Effect>,
    /// Figures.
    pub figures: Vec<Figure>,
    /// The paper's numbers.
    pub paper: Vec<PaperValue>,
    /// Notes for the report: where and why ours differ from the paper, what a configuration's bound is for.
    pub notes: Vec<String>,
}

/// Builds one experiment's definition.
pub type DefinitionFn = fn() -> Result<Definition, ExperimentError>;

/// Every experiment, by name.
pub fn definitions() -> Vec<(&'static str, DefinitionFn)> {
    vec![
        ("contact", contact::definition),
        ("rail", rail::definition),
        ("polishing", polishing::definition),
        ("peg-in-hole", peg_in_hole::definition),
    ]
}

/// The experiment called `name`.
pub fn definition(name: &str) -> Result<Definition, ExperimentError> {
    let all = definitions();
    match all.iter().find(|(n, _)| *n == name) {
        Some((_, make)) => make(),
        None => Err(ExperimentError::UnknownExperiment {
            name: name.to_owned(),
            available: all.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
        }),
    }
}

/// One row of the aggregated table: a condition on a variant.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The condition.
    pub condition: String,
    /// The variant.
    pub variant: String,
    /// The variant's class ([`Variant::class`]).
    pub class: String,
    /// Trials aggregated.
    pub trials: usize,
    /// Per metric key.
    pub metrics: BTreeMap<String, Stat>,
}

/// The aggregated rows, one per condition and variant.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Table {
    /// The rows.
    pub rows: Vec<Row>,
}

impl Table {
    /// Aggregates the trials' metrics per condition and variant (in the order given).
    pub fn aggregate(
        trials: &[Trial],
        conditions: &[Condition],
        variants: &[Variant],
        metrics: &[Metric],
    ) -> Self {
        let mut rows = Vec::new();
        for v in variants {
            for c in conditions {
                let of: Vec<&Trial> = trials
                    .iter()
                    .filter(|t| t.condition == c.name && t.variant == v.name)
                    .collect();
                if of.is_empty() {
                    continue;
                }
                let mut m = BTreeMap::new();
                for metric in metrics {
                    let values: Vec<f64> = of
                        .iter()
                        .filter_map(|t| t.metrics.get(metric.key).copied().flatten())
                        .collect();
                    m.insert(metric.key.to_owned(), mean_sd(&values));
                }
                rows.push(Row {
                    condition: c.name.to_owned(),
                    variant: v.name.clone(),
                    class: v.class.clone(),
                    trials: of.len(),
                    metrics: m,
                });
            }
        }
        Self { rows }
    }

    /// The statistic of `metric` for `condition` on `variant`, if that row was run.
    pub fn stat(&self, condition: &str, variant: &str, metric: &str) -> Option<&Stat> {
        self.rows
            .iter()
            .find(|r| r.condition == condition && r.variant == variant)
            .and_then(|r| r.metrics.get(metric))
    }

    /// The mean of `metric` over the trials of `condition` on `variant` (None: not run, or undefined in every
    /// trial).
    pub fn mean(&self, condition: &str, variant: &str, metric: &str) -> Option<f64> {
        self.stat(condition, variant, metric).and_then(|s| s.mean)
    }

    /// The sample standard deviation (0 with one trial).
    pub fn sd(&self, condition: &str, variant: &str, metric: &str) -> Option<f64> {
        self.stat(condition, variant, metric).and_then(|s| s.sd)
    }

    /// The variants of class `class` that have rows, in order (the bundled one first, then any added).
    pub fn variants_of(&self, class: &str) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for r in self.rows.iter().filter(|r| r.class == class) {
            if !v.contains(&r.variant) {
                v.push(r.variant.clone());
            }
        }
        v
    }

    /// The variants that have rows, in order.
    pub fn variants(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for r in &self.rows {
            if !v.contains(&r.variant) {
                v.push(r.variant.clone());
            }
        }
        v
    }
}

/// One finished trial: a condition on a variant with one seed.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The condition.
    pub condition: String,
    /// The variant.
    pub variant: String,
    /// Trial number, from 0.
    pub index: usize,
    /// The trial's seed (demonstrations are seeded by it).
    pub seed: u64,
    /// The run's scenario seed (noise, goal variation, surface shift, start).
    pub run_seed: u64,
    /// The trial's recording.
    pub mcap: PathBuf,
    /// What it recorded.
    pub data: TrialData,
    /// Metric values by key.
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Wall seconds of the run.
    pub wall_s: f64,
}

/// How to run an experiment.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Trials per condition and variant (default: the experiment's).
    pub trials: Option<usize>,
    /// Seed of trial 0; trial k uses `seed + k`.
    pub seed: u64,
    /// Run only these conditions (default: all).
    pub conditions: Option<Vec<String>>,
    /// Run only these variants (default: all, and the `--scenario` one).
    pub variants: Option<Vec<String>>,
    /// `--conditions-dir DIR`: load each condition from `DIR/<condition>.toml` instead of the shipped file (to
    /// tune a condition without rebuilding; the report names the file used).
    pub conditions_dir: Option<PathBuf>,
    /// `--scenario FILE`: replaces the scenario or adds a variant ([`ScenarioMode`]).
    pub scenario: Option<(String, Scenario)>,
    /// Output directory.
    pub out_dir: PathBuf,
    /// Lockstep cap on the simulation speed (times real time), so the planner keeps up.
    pub max_speed: f64,
}

impl RunOptions {
    /// Defaults: the experiment's trials, seed 1, every condition, `out/experiment/<name>`, 2x real time.
    pub fn new(name: &str) -> Self {
        Self {
            trials: None,
            seed: 1,
            conditions: None,
            variants: None,
            conditions_dir: None,
            scenario: None,
            out_dir: PathBuf::from("out/experiment").join(name),
            max_speed: 2.0,
        }
    }
}

/// Where a run is, for a progress bar.
#[derive(Debug, Clone, Serialize)]
pub struct Progress {
    /// Runs finished (a run: one condition on one variant in one trial).
    pub done: usize,
    /// Runs in all.
    pub total: usize,
    /// The variant.
    pub variant: String,
    /// The trial, from 0.
    pub trial: usize,
    /// Trials per row.
    pub trials: usize,
    /// What is happening: `teaching`, `fitting`, `running <condition>`, `finished <condition>`.
    pub stage: String,
}

/// The cell's options for an experiment run: every service on its defaults, lockstep at `max_speed`.
pub fn base_cell_options(max_speed: f64) -> CellOptions {
    CellOptions {
        sim: comanip_sim_node::Config {
            max_speed: Some(max_speed),
            ..Default::default()
        },
        scenario: None,
        sensing: Default::default(),
        intent: Some(Default::default()),
        ergonomics: Some(Default::default()),
        planner: Some(Default::default()),
        driver: Default::default(),
        record: None,
        recorder: Default::default(),
    }
}

/// The seed of a trial's run scenario, derived from the trial seed (splitmix64), so the run's noise, goal
/// variation and surface shift differ from every demonstration's.
pub fn run_seed(trial_seed: u64) -> u64 {
    let mut z = trial_seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The variants and conditions a run uses, after `--scenario` and `--conditions`.
pub fn select(
    def: &Definition,
    options: &RunOptions,
) -> Result<(Vec<Variant>, Vec<Condition>), ExperimentError> {
    let mut variants = def.variants.clone();
    if let Some((source, scenario)) = &options.scenario {
        match def.scenario_mode {
            ScenarioMode::Replace => {
                for v in &mut variants {
                    v.scenario = scenario.clone();
                    v.description = format!("{} (from {source})", v.description);
                }
            }
            ScenarioMode::AddVariant => {
                let mut name = scenario.name.clone();
                while variants.iter().any(|v| v.name == name) {
                    name.push('+');
                }
                let class = def.classify.map_or_else(|| name.clone(), |f| f(scenario));
                variants.push(Variant {
                    name,
                    class,
                    description: format!("{} (from {source})", scenario.description),
                    scenario: scenario.clone(),
                });
            }
        }
    }
    let conditions = match &options.conditions {
        None => def.conditions.clone(),
        Some(names) => names
            .iter()
            .map(|n| {
                def.conditions
                    .iter()
                    .find(|c| c.name == n.as_str())
                    .cloned()
                    .ok_or_else(|| ExperimentError::UnknownCondition {
                        experiment: def.name.to_owned(),
                        name: n.clone(),
                        available: def
                            .conditions
                            .iter()
                            .map(|c| c.name)
                            .collect::<Vec<_>>()
                            .join(", "),
                    })
            })
            .collect::<Result<_, _>>()?,
    };
    let mut conditions = conditions;
    if let Some(dir) = &options.conditions_dir {
        for c in &mut conditions {
            let path = dir.join(format!("{}.toml", c.name));
            c.planner = comanip_planner::Config::load(&path).map_err(|source| ExperimentError::Config {
                file: path.display().to_string(),
                source,
            })?;
            c.file = path.display().to_string();
        }
    }
    if let Some(names) = &options.variants {
        for n in names {
            if !variants.iter().any(|v| &v.name == n) {
                return Err(ExperimentError::UnknownVariant {
                    experiment: def.name.to_owned(),
                    name: n.clone(),
                    available: variants
                        .iter()
                        .map(|v| v.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            }
        }
        variants.retain(|v| names.contains(&v.name));
    }
    Ok((variants, conditions))
}

/// One fit, for the report: the GP hyperparameters of one variant's trial.
#[derive(Debug, Clone, Serialize)]
pub struct FitRecord {
    /// The variant.
    pub variant: String,
    /// The trial.
    pub trial: usize,
    /// Its seed.
    pub seed: u64,
    /// The model file.
    pub model: PathBuf,
    /// The fit's report (hyperparameters per goal and axis, held-out error).
    pub report: FitReport,
}

/// Runs the experiment: per variant and trial, teach and fit, then each condition's cell run; reads every
/// recording back, computes the metrics, aggregates, evaluates the effects, draws the figures and writes
/// `report.md` and `report.json` under `options.out_dir`. When `shutdown` triggers, the run stops after
/// (or within) the current run and the report covers the trials that finished (`interrupted` is set).
pub fn run(
    bus: &Bus,
    def: &Definition,
    options: &RunOptions,
    shutdown: &Shutdown,
    progress: &mut dyn FnMut(&Progress),
) -> Result<ExperimentReport, ExperimentError> {
    let trials_n = options.trials.unwrap_or(def.default_trials);
    if !(1..=1000).contains(&trials_n) {
        return Err(ExperimentError::Invalid {
            key: "trials",
            value: trials_n.to_string(),
            allowed: "1 ..= 1000",
        });
    }
    if !(options.max_speed > 0.0 && options.max_speed <= 1000.0) {
        return Err(ExperimentError::Invalid {
            key: "max_speed",
            value: options.max_speed.to_string(),
            allowed: "(0, 1000] times real time",
        });
    }
    let (variants, conditions) = select(def, options)?;
    let out = &options.out_dir;
    std::fs::create_dir_all(out).map_err(|e| io_error(out, e))?;
    let started = std::time::Instant::now();
    let total = variants.len() * trials_n * conditions.len();
    let mut done = 0;
    let mut trials: Vec<Trial> = Vec::new();
    let mut fits: Vec<FitRecord> = Vec::new();
    let mut interrupted = false;
    'all: for v in &variants {
        for k in 0..trials_n {
            let seed = options.seed.wrapping_add(k as u64);
            let mut p = Progress {
                done,
                total,
                variant: v.name.clone(),
                trial: k,
                trials: trials_n,
                stage: "teaching".into(),
            };
            if shutdown.is_triggered() {
                interrupted = true;
                break 'all;
            }
            progress(&p);
            let trial_dir = out.join(format!("{}-trial{k}", v.name));
            let demo_dir = trial_dir.join("demos");
            // A fresh directory: fit reads every `<goal>-<k>.mcap` in it.
            if demo_dir.exists() {
                std::fs::remove_dir_all(&demo_dir).map_err(|e| io_error(&demo_dir, e))?;
            }
            let mut teach_base = base_cell_options(options.max_speed);
            teach_base.driver.safe.mass_kg = def.teach.teach_mass_kg;
            teach_base.driver.safe.damping_ns_per_m = def.teach.teach_damping_ns_per_m;
            let taught_scenario = def.teach.person.apply(v.scenario.clone().with_seed(seed));
            let settings = TeachSettings {
                demos: def.teach.demos_per_goal,
                duration_s: def.teach.duration_s,
                out_dir: demo_dir.clone(),
            };
            let taught = teach(
                bus,
                &taught_scenario,
                &settings,
                &teach_base,
                shutdown,
                &mut |_| {},
            )?;
            let goals = v.scenario.person.goals.len();
            if shutdown.is_triggered() || taught.files.len() < goals * def.teach.demos_per_goal {
                interrupted = true;
                break 'all;
            }
            p.stage = "fitting".into();
            progress(&p);
            let (set, fit_report) = fit(
                &demo_dir,
                def.teach.points,
                def.teach.hinge_axis,
                def.teach.length_scale_min,
                &mut |_| {},
            )?;
            let model = trial_dir.join("model.json");
            set.save(&model).map_err(|e| io_error(&model, e))?;
            fits.push(FitRecord {
                variant: v.name.clone(),
                trial: k,
                seed,
                model: model.clone(),
                report: fit_report,
            });
            let rseed = run_seed(seed);
            for c in &conditions {
                if shutdown.is_triggered() {
                    interrupted = true;
                    break 'all;
                }
                p.stage = format!("running {}", c.name);
                progress(&p);
                let mcap = trial_dir.join(format!("{}.mcap", c.name));
                let mut cell = base_cell_options(options.max_speed);
                cell.scenario = Some(v.scenario.clone().with_seed(rseed));
                cell.sim.duration_s = def.run_duration_s;
                if let Some(i) = cell.intent.as_mut() {
                    i.model = model.clone();
                }
                let mut planner = c.planner.clone();
                planner.model = model.clone();
                cell.planner = Some(planner);
                cell.record = Some(mcap.clone());
                let report = run_cell(bus, &cell, shutdown, &mut |_| {})?;
                if shutdown.is_triggered() {
                    // The run was cut short: it is not a trial.
                    interrupted = true;
                    break 'all;
                }
                let data = TrialData::load(&mcap, report.summary.clone(), cell.scenario.clone())?;
                let metrics = def
                    .metrics
                    .iter()
                    .map(|m| (m.key.to_owned(), (m.compute)(&data).filter(|x| x.is_finite())))
                    .collect();
                trials.push(Trial {
                    condition: c.name.to_owned(),
                    variant: v.name.clone(),
                    index: k,
                    seed,
                    run_seed: rseed,
                    mcap,
                    data,
                    metrics,
                    wall_s: report.wall_s,
                });
                done += 1;
                p.done = done;
                p.stage = format!("finished {}", c.name);
                progress(&p);
            }
        }
    }
    let table = Table::aggregate(&trials, &conditions, &variants, &def.metrics);
    report::finish(
        def,
        &variants,
        &conditions,
        &trials,
        table,
        fits,
        report::RunInfo {
            trials: trials_n,
            seed: options.seed,
            interrupted,
            out_dir: out.clone(),
            wall_s: started.elapsed().as_secs_f64(),
            scenario: options.scenario.as_ref().map(|(s, _)| s.clone()),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_experiment_loads_and_ships_each_condition_as_a_file() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        for (name, make) in definitions() {
            let def = make().unwrap();
            assert_eq!(def.name, name);
            assert!(!def.effects.is_empty() && !def.metrics.is_empty() && !def.figures.is_empty());
            for c in &def.conditions {
                // The shipped file is the one embedded, and `comanip run planner --config` loads it.
                let loaded = comanip_planner::Config::load(&root.join(&c.file)).unwrap();
                assert_eq!(loaded, c.planner, "{}", c.file);
            }
            let dir = root.join("experiments").join(name);
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                let stem = path.file_stem().unwrap().to_str().unwrap().to_owned();
                assert!(
                    def.conditions.iter().any(|c| c.name == stem),
                    "{} is not a condition of `{name}`",
                    path.display()
                );
            }
            for m in &def.metrics {
                let units = [
                    "_n",
                    "_s",
                    "_hz",
                    "_kg",
                    "_ns_per_m",
                    "_nm",
                    "_m",
                    "_m_s",
                    "_share",
                    "losses",
                    "_xz",
                    "completed",
                    "inserted",
                    "flips",
                ];
                assert!(
                    units.iter().any(|u| m.key.ends_with(u)),
                    "metric `{}` names no unit",
                    m.key
                );
            }
        }
        assert!(matches!(
            definition("nope"),
            Err(ExperimentError::UnknownExperiment { .. })
        ));
    }

    #[test]
    fn conditions_and_added_scenarios_are_selected() {
        let def = definition("contact").unwrap();
        let mut options = RunOptions::new("contact");
        options.conditions = Some(vec!["well-damped".into()]);
        let mut extra = Scenario::builtin("contact-stiff").unwrap();
        extra.name = "stiffer".into();
        options.scenario = Some(("stiffer.toml".into(), extra));
        let (variants, conditions) = select(&def, &options).unwrap();
        assert_eq!(conditions.len(), 1);
        assert_eq!(variants.len(), 4);
        assert_eq!(
            variants[3].class, "stiff",
            "a 126 N/mm scenario is judged by the stiff effects"
        );
        options.conditions = Some(vec!["nope".into()]);
        assert!(matches!(
            select(&def, &options),
            Err(ExperimentError::UnknownCondition { .. })
        ));
        assert_ne!(run_seed(1), run_seed(2));
    }

    #[test]
    fn variants_are_selected_and_conditions_load_from_a_directory() {
        let def = definition("contact").unwrap();
        let mut options = RunOptions::new("contact");
        options.variants = Some(vec!["stiff".into()]);
        let (variants, _) = select(&def, &options).unwrap();
        assert_eq!(
            variants.iter().map(|v| v.name.as_str()).collect::<Vec<_>>(),
            ["stiff"]
        );
        options.variants = Some(vec!["nope".into()]);
        assert!(matches!(
            select(&def, &options),
            Err(ExperimentError::UnknownVariant { .. })
        ));

        let dir = std::env::temp_dir().join(format!("comanip-conditions-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for name in ["low-impedance", "chance"] {
            std::fs::write(dir.join(format!("{name}.toml")), "[mpc.bounds]\nmass_min = 6.0\n").unwrap();
        }
        options.variants = None;
        options.conditions = Some(vec!["low-impedance".into(), "chance".into()]);
        options.conditions_dir = Some(dir.clone());
        let (_, conditions) = select(&def, &options).unwrap();
        for c in &conditions {
            assert_eq!(c.planner.mpc.bounds.mass_min, 6.0, "{}", c.name);
            assert!(c.file.starts_with(&dir.display().to_string()), "{}", c.file);
        }
        // A condition missing from the directory names the file.
        options.conditions = Some(vec!["well-damped".into()]);
        let e = select(&def, &options).unwrap_err().to_string();
        assert!(e.contains("well-damped.toml"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
