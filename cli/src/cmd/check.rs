//! `comanip check faults [--json]`: the fault matrix of `comanip_cell::check`, before a robot is put in the loop.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use comanip_cell::check::{CheckOptions, FAULTS, run_fault_matrix};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    which: Which,
}

#[derive(Debug, clap::Subcommand)]
enum Which {
    /// Injects each fault in turn into the driver, sensing and the simulated robot (one process, lockstep,
    /// deterministic) and reports detection, reaction time, peak force, speed and final mode against limits.
    /// Exits non-zero when any fault fails.
    Faults {
        /// The driver configuration under test (default: the built-in defaults).
        #[arg(long)]
        driver: Option<PathBuf>,
        /// The sensing configuration under test.
        #[arg(long)]
        sensing: Option<PathBuf>,
        /// The planner configuration whose bounds must lie within the driver's envelope.
        #[arg(long)]
        planner: Option<PathBuf>,
        /// Run only these faults (repeatable).
        #[arg(long = "only")]
        only: Vec<String>,
        /// List the faults and exit.
        #[arg(long)]
        list: bool,
        /// Print one JSON object `{"faults": [...], ...}` instead of a table.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: &Args) -> Result<()> {
    let Which::Faults {
        driver,
        sensing,
        planner,
        only,
        list,
        json,
    } = &args.which;
    if *list {
        for (name, description) in FAULTS {
            println!("{name:<22} {description}");
        }
        return Ok(());
    }
    let mut options = CheckOptions {
        only: only.clone(),
        ..CheckOptions::default()
    };
    if let Some(p) = driver {
        options.driver =
            comanip_driver::Config::load(p).with_context(|| format!("config {}", p.display()))?;
    }
    if let Some(p) = sensing {
        options.sensing =
            comanip_sensing::Config::load(p).with_context(|| format!("config {}", p.display()))?;
    }
    if let Some(p) = planner {
        options.planner =
            Some(comanip_planner::Config::load(p).with_context(|| format!("config {}", p.display()))?);
    }
    let matrix = run_fault_matrix(&options)?;
    if *json {
        println!("{}", serde_json::to_string_pretty(&matrix)?);
    } else {
        println!("{matrix}");
    }
    if !matrix.passed {
        bail!(
            "{} of {} faults failed",
            matrix.faults.iter().filter(|f| !f.passed).count(),
            matrix.faults.len()
        );
    }
    Ok(())
}
