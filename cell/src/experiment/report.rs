//! The experiment's results: effects evaluated, figures drawn, `report.md` and `report.json` written.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;
use serde_json::{Map, Value, json};

use super::{
    Aggregate, Condition, Definition, ExperimentError, FigureInput, FitRecord, PaperValue, Table, TeachPlan,
    Trial, Variant, io_error,
};

/// How the run went, for the report.
#[derive(Debug, Clone)]
pub(crate) struct RunInfo {
    pub trials: usize,
    pub seed: u64,
    pub interrupted: bool,
    pub out_dir: PathBuf,
    pub wall_s: f64,
    pub scenario: Option<String>,
}

/// One effect as evaluated.
#[derive(Debug, Clone, Serialize)]
pub struct EffectResult {
    /// The claim.
    pub claim: String,
    /// Whether it holds.
    pub holds: bool,
    /// The numbers it was decided on.
    pub detail: String,
    /// Figure id -> PNG file (relative to the output directory).
    pub figures: BTreeMap<String, String>,
}

/// One finished trial, for `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRecord {
    /// The condition.
    pub condition: String,
    /// The variant.
    pub variant: String,
    /// Trial number.
    pub trial: usize,
    /// Trial seed (demonstrations).
    pub seed: u64,
    /// Run seed (the scenario of the run).
    pub run_seed: u64,
    /// The MCAP log.
    pub mcap: PathBuf,
    /// Metric values.
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Plans by solver status: converged, iteration limit, softened, failed.
    pub plan_status: [u64; 4],
    /// Wall seconds.
    pub wall_s: f64,
}

/// Conditions and variants as run, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct Described {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// The shipped planner configuration (conditions only).
    pub file: Option<String>,
}

/// One paper number beside ours.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// The paper's value and where it is from.
    pub paper: PaperValue,
    /// Our mean.
    pub ours_mean: Option<f64>,
    /// Our standard deviation.
    pub ours_sd: Option<f64>,
}

/// What an experiment found: everything `report.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentReport {
    /// The experiment.
    pub experiment: String,
    /// Its title.
    pub title: String,
    /// Trials per condition and variant asked for.
    pub trials: usize,
    /// Seed of trial 0 (trial k: seed + k).
    pub seed: u64,
    /// The run was interrupted; the rows cover the trials that finished.
    pub interrupted: bool,
    /// `--scenario` file, if given.
    pub scenario: Option<String>,
    /// Conditions.
    pub conditions: Vec<Described>,
    /// Variants.
    pub variants: Vec<Described>,
    /// How the person demonstrated and the GPs were fitted.
    pub teach: TeachPlan,
    /// Metric key -> description.
    pub metrics: BTreeMap<String, String>,
    /// The aggregated rows.
    pub table: Table,
    /// The effects.
    pub effects: Vec<EffectResult>,
    /// The paper's numbers beside ours.
    pub paper: Vec<Comparison>,
    /// The GP fits (hyperparameters per trial).
    pub fits: Vec<FitRecord>,
    /// Every finished trial.
    pub runs: Vec<TrialRecord>,
    /// Figure files (relative to the output directory).
    pub figures: Vec<String>,
    /// Figures that could not be drawn, with why.
    pub figure_errors: Vec<String>,
    /// Notes: where ours differ from the paper and why.
    pub notes: Vec<String>,
    /// The output directory.
    pub out_dir: PathBuf,
    /// Wall seconds of the whole run.
    pub wall_s: f64,
    /// Which metrics are shares (key without `_mean`/`_sd`).
    #[serde(skip)]
    shares: Vec<String>,
}

fn fmt_num(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(0.0) => "0".into(),
        Some(v) if v.abs() >= 1e4 || v.abs() < 1e-2 => format!("{v:.2e}"),
        Some(v) if v.abs() >= 100.0 => format!("{v:.0}"),
        Some(v) => format!("{v:.2}"),
    }
}

impl ExperimentReport {
    /// The object `comanip experiment --json` prints: `experiment`, `trials`, `rows` (condition, variant,
    /// `<metric>_mean` and `<metric>_sd`, or `<metric>` for shares) and `effects` (claim, holds, figures).
    pub fn summary_json(&self) -> Value {
        let rows: Vec<Value> = self
            .table
            .rows
            .iter()
            .map(|r| {
                let mut o = Map::new();
                o.insert("condition".into(), json!(r.condition));
                o.insert("variant".into(), json!(r.variant));
                for (k, s) in &r.metrics {
                    if self.shares.contains(k) {
                        o.insert(k.clone(), json!(s.mean));
                    } else {
                        o.insert(format!("{k}_mean"), json!(s.mean));
                        o.insert(format!("{k}_sd"), json!(s.sd));
                    }
                }
                Value::Object(o)
            })
            .collect();
        let effects: Vec<Value> = self
            .effects
            .iter()
            .map(|e| json!({"claim": e.claim, "holds": e.holds, "figures": e.figures}))
            .collect();
        json!({"experiment": self.experiment, "trials": self.trials, "rows": rows, "effects": effects})
    }

    /// Whether every effect holds.
    pub fn all_hold(&self) -> bool {
        !self.effects.is_empty() && self.effects.iter().all(|e| e.holds)
    }

    /// `report.md`.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# `comanip experiment {}`: {}\n", self.experiment, self.title);
        let _ = writeln!(
            s,
            "{} trial(s) per condition and variant, seeds {}..{} (trial k: seed {} + k; each run's scenario seed is \
             derived from its trial's), {:.0} s wall{}{}.\n",
            self.trials,
            self.seed,
            self.seed + self.trials as u64 - 1,
            self.seed,
            self.wall_s,
            self.scenario
                .as_ref()
                .map_or(String::new(), |f| format!(", `--scenario {f}`")),
            if self.interrupted {
                "; **interrupted**: the tables cover the trials that finished"
            } else {
                ""
            }
        );
        let _ = writeln!(s, "## Effects\n");
        for e in &self.effects {
            let figs: Vec<String> = e.figures.values().map(|f| format!("[{f}]({f})")).collect();
            let _ = writeln!(
                s,
                "- **{}** {} ({}) {}",
                if e.holds { "holds:" } else { "does NOT hold:" },
                e.claim,
                e.detail,
                figs.join(", ")
            );
        }
        if !self.paper.is_empty() {
            let _ = writeln!(s, "\n## The paper's numbers beside ours\n");
            let _ = writeln!(
                s,
                "| quantity | condition | variant | paper | ours (mean +- sd) |"
            );
            let _ = writeln!(s, "|---|---|---|---|---|");
            for c in &self.paper {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} +- {} |",
                    c.paper.quantity,
                    c.paper.condition,
                    c.paper.variant,
                    c.paper.paper,
                    fmt_num(c.ours_mean),
                    fmt_num(c.ours_sd)
                );
            }
        }
        let _ = writeln!(s, "\n## Rows (mean +- sample sd over trials)\n");
        let keys: Vec<&String> = self.metrics.keys().collect();
        let _ = writeln!(
            s,
            "| condition | variant | trials | {} |",
            keys.iter()
                .map(|k| format!("`{k}`"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(s, "|---|---|---|{}", "---|".repeat(keys.len()));
        for r in &self.table.rows {
            let cells: Vec<String> = keys
                .iter()
                .map(|k| match r.metrics.get(*k) {
                    Some(st) if self.shares.contains(*k) => fmt_num(st.mean),
                    Some(st) => format!("{} +- {}", fmt_num(st.mean), fmt_num(st.sd)),
                    None => "-".into(),
                })
                .collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                r.condition,
                r.variant,
                r.trials,
                cells.join(" | ")
            );
        }
        let _ = writeln!(s, "\nMetrics:\n");
        for (k, d) in &self.metrics {
            let _ = writeln!(s, "- `{k}`: {d}");
        }
        let _ = writeln!(s, "\n## Figures\n");
        for f in &self.figures {
            let _ = writeln!(s, "![{f}]({f})\n");
        }
        for f in &self.figure_errors {
            let _ = writeln!(s, "- not drawn: {f}");
        }
        let _ = writeln!(s, "\n## Conditions (planner configurations)\n");
        for c in &self.conditions {
            let _ = writeln!(
                s,
                "- `{}` (`{}`): {}",
                c.name,
                c.file.as_deref().unwrap_or("-"),
                c.description
            );
        }
        let _ = writeln!(s, "\n## Variants (scenarios)\n");
        for v in &self.variants {
            let _ = writeln!(s, "- `{}`: {}", v.name, v.description);
        }
        let t = &self.teach;
        let _ = writeln!(
            s,
            "\n## Demonstrations and GP fits\n\nPer variant and trial: {} demonstration(s) per goal of {} s, taught at \
             {} kg and {} Ns/m; {} GP points per goal, hinge mean on {}, length-scale floor {} m. The person's demonstrations vary: \
             force noise {}, and per demonstration +-{} % arm impedance, +-{} % push, +-{} % speed, path +-{:?} m. \
             The conditions of a trial share its model.\n",
            t.demos_per_goal,
            t.duration_s,
            t.teach_mass_kg,
            t.teach_damping_ns_per_m,
            t.points,
            t.hinge_axis
                .map_or("no axis".to_owned(), |a| ["x", "y", "z"][a.min(2)].to_owned()),
            t.length_scale_min,
            t.person
                .noise_n
                .map_or("as the scenario's".to_owned(), |n| format!("{n} N sd")),
            t.person.stiffness * 100.0,
            t.person.max_force * 100.0,
            t.person.speed * 100.0,
            t.person.path_m
        );
        let _ = writeln!(
            s,
            "| variant | trial | seed | goal | axis | length scales x, y, z (m) | signal var (N^2) | noise var (N^2) | mean |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        for f in &self.fits {
            for m in &f.report.modes {
                for (axis, d) in ["fx", "fy", "fz"].iter().zip(&m.dims) {
                    let l: Vec<String> = d.length_scales.iter().map(|l| format!("{l:.3}")).collect();
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {axis} | {} | {:.2} | {:.2} | {} |",
                        f.variant,
                        f.trial,
                        f.seed,
                        m.goal,
                        l.join(", "),
                        d.signal_variance,
                        d.noise_variance,
                        d.mean
                    );
                }
            }
        }
        let _ = writeln!(s, "\n## Runs\n");
        let _ = writeln!(
            s,
            "| condition | variant | trial | run seed | plans converged/limit/softened/failed | wall (s) | log |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for r in &self.runs {
            let log = r
                .mcap
                .strip_prefix(&self.out_dir)
                .unwrap_or(r.mcap.as_path())
                .display()
                .to_string();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {:?} | {:.1} | [{log}]({log}) |",
                r.condition, r.variant, r.trial, r.run_seed, r.plan_status, r.wall_s
            );
        }
        if !self.notes.is_empty() {
            let _ = writeln!(s, "\n## Notes\n");
            for n in &self.notes {
                let _ = writeln!(s, "- {n}");
            }
        }
        s
    }
}

fn describe_conditions(conditions: &[Condition]) -> Vec<Described> {
    conditions
        .iter()
        .map(|c| Described {
            name: c.name.to_owned(),
            description: c.description.to_owned(),
            file: Some(c.file.to_owned()),
        })
        .collect()
}

fn describe_variants(variants: &[Variant]) -> Vec<Described> {
    variants
        .iter()
        .map(|v| Described {
            name: v.name.clone(),
            description: v.description.clone(),
            file: None,
        })
        .collect()
}

/// Evaluates the effects, draws the figures, writes `report.md` and `report.json`.
pub(crate) fn finish(
    def: &Definition,
    variants: &[Variant],
    conditions: &[Condition],
    trials: &[Trial],
    table: Table,
    fits: Vec<FitRecord>,
    info: RunInfo,
) -> Result<ExperimentReport, ExperimentError> {
    let out = &info.out_dir;
    let (mut figures, mut figure_errors) = (Vec::new(), Vec::new());
    let mut drawn: BTreeMap<&str, String> = BTreeMap::new();
    if !trials.is_empty() {
        let input = FigureInput {
            definition: def,
            variants,
            conditions,
            trials,
            table: &table,
        };
        for f in &def.figures {
            let path = out.join(f.file);
            match (f.draw)(&input, &path) {
                Ok(()) => {
                    figures.push(f.file.to_owned());
                    drawn.insert(f.id, f.file.to_owned());
                }
                Err(e) => figure_errors.push(format!("{}: {e}", f.file)),
            }
        }
    }
    let effects = def
        .effects
        .iter()
        .map(|e| {
            let c = (e.check)(&table);
            EffectResult {
                claim: e.claim.to_owned(),
                holds: c.holds,
                detail: c.detail,
                figures: e
                    .figures
                    .iter()
                    .filter_map(|id| drawn.get(id).map(|f| ((*id).to_owned(), f.clone())))
                    .collect(),
            }
        })
        .collect();
    let paper = def
        .paper
        .iter()
        .map(|p| Comparison {
            paper: *p,
            ours_mean: table.mean(p.condition, p.variant, p.metric),
            ours_sd: table.sd(p.condition, p.variant, p.metric),
        })
        .collect();
    let runs = trials
        .iter()
        .map(|t| TrialRecord {
            condition: t.condition.clone(),
            variant: t.variant.clone(),
            trial: t.index,
            seed: t.seed,
            run_seed: t.run_seed,
            mcap: t.mcap.clone(),
            metrics: t.metrics.clone(),
            plan_status: t.data.summary.plan_status,
            wall_s: t.wall_s,
        })
        .collect();
    let report = ExperimentReport {
        experiment: def.name.to_owned(),
        title: def.title.to_owned(),
        trials: info.trials,
        seed: info.seed,
        interrupted: info.interrupted,
        scenario: info.scenario,
        conditions: describe_conditions(conditions),
        variants: describe_variants(variants),
        teach: def.teach.clone(),
        metrics: def
            .metrics
            .iter()
            .map(|m| (m.key.to_owned(), m.description.to_owned()))
            .collect(),
        table,
        effects,
        paper,
        fits,
        runs,
        figures,
        figure_errors,
        notes: {
            let mut n = vec![def.description.to_owned()];
            n.extend(def.notes.iter().cloned());
            n
        },
        out_dir: out.clone(),
        wall_s: info.wall_s,
        shares: def
            .metrics
            .iter()
            .filter(|m| m.aggregate == Aggregate::Share)
            .map(|m| m.key.to_owned())
            .collect(),
    };
    let md = out.join("report.md");
    std::fs::write(&md, report.markdown()).map_err(|e| io_error(&md, e))?;
    let js = out.join("report.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| io_error(&js, e))?;
    std::fs::write(&js, text).map_err(|e| io_error(&js, e))?;
    Ok(report)
}
