//! `comanip experiment NAME`: one of the paper's section 6 experiments as seeded trials (comanip-cell's
//! `experiment` module does the work); a progress bar, then the effects, or one JSON object with `--json`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs};
use comanip_cell::experiment::{self, RunOptions};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The experiment: contact (section 6.1, Fig. 7), rail (6.2, Fig. 9), polishing (6.3), peg-in-hole (6.4).
    name: String,
    /// Trials per condition and variant (default: the experiment's, as in the paper).
    #[arg(long)]
    trials: Option<usize>,
    /// Seed of trial 0; trial k uses seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A scenario TOML file: replaces the experiment's scenario (for `contact`: one more variant).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Only these conditions, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    conditions: Option<Vec<String>>,
    /// Only these variants, comma-separated (default: all, and the `--scenario` one).
    #[arg(long, value_delimiter = ',')]
    variants: Option<Vec<String>>,
    /// Load each condition from DIR/<condition>.toml instead of the shipped file (tuning without a rebuild).
    #[arg(long, value_name = "DIR")]
    conditions_dir: Option<PathBuf>,
    /// Output directory (default `out/experiment/NAME`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// In lockstep, at most this many times real time, so the MPC (which solves on the wall clock) keeps up.
    #[arg(long, default_value_t = 2.0)]
    max_speed: f64,
    /// Print one JSON object (experiment, trials, rows, effects) instead of the summary.
    #[arg(long)]
    json: bool,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let def = experiment::definition(&args.name)?;
    let mut options = RunOptions::new(def.name);
    options.trials = args.trials;
    options.seed = args.seed;
    options.conditions = args.conditions.clone();
    options.variants = args.variants.clone();
    options.conditions_dir = args.conditions_dir.clone();
    options.max_speed = args.max_speed;
    if let Some(out) = &args.out {
        options.out_dir = out.clone();
    }
    if let Some(path) = &args.scenario {
        let scenario = comanip_sim::Scenario::from_path(path)?;
        options.scenario = Some((path.display().to_string(), scenario));
    }
    // Check the selection before opening the bus.
    experiment::select(&def, &options)?;
    let shutdown = super::run::shutdown_on_signals()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} runs  {msg}")
            .context("progress bar template")?,
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(250));
    let report = experiment::run(&bus, &def, &options, &shutdown, &mut |p| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        bar.set_message(format!(
            "variant {} trial {}/{}: {}",
            p.variant,
            p.trial + 1,
            p.trials,
            p.stage
        ));
    })?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string(&report.summary_json())?);
        return Ok(());
    }
    println!(
        "== comanip experiment {}: {} ({} trial(s){}) ==",
        report.experiment,
        report.title,
        report.trials,
        if report.interrupted {
            ", interrupted: the report covers the runs that finished"
        } else {
            ""
        }
    );
    for e in &report.effects {
        println!(
            "{}  {}\n      {}",
            if e.holds { "holds  " } else { "FAILS  " },
            e.claim,
            e.detail
        );
    }
    println!(
        "{} runs; report {} and {}; figures {}",
        report.runs.len(),
        report.out_dir.join("report.md").display(),
        report.out_dir.join("report.json").display(),
        report.figures.join(", ")
    );
    for f in &report.figure_errors {
        eprintln!("figure not drawn: {f}");
    }
    Ok(())
}
