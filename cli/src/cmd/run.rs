//! `comanip run SERVICE [--config FILE]` and `comanip sim`: one service in this process, until SIGINT/SIGTERM.

use std::path::PathBuf;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs, Shutdown};

/// The services `comanip run` starts.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Service {
    /// The simulated robot, environment and person.
    Sim,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which service.
    service: Service,
    /// The service's TOML config; without one, its documented defaults.
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// A bundled scenario (contact-soft, contact-variance, contact-stiff, rail, polishing, peg-in-hole) or a
    /// scenario TOML file.
    #[arg(long, default_value = "peg-in-hole")]
    scenario: String,
    /// Step at 1 kHz on the wall clock instead of in lockstep.
    #[arg(long)]
    realtime: bool,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated seconds (default: the scenario's duration).
    #[arg(long)]
    duration: Option<f64>,
}

/// A shutdown flag that SIGINT and SIGTERM set.
pub fn shutdown_on_signals() -> Result<Shutdown> {
    let shutdown = Shutdown::new();
    let s = shutdown.clone();
    ctrlc::set_handler(move || s.trigger()).context("installing the signal handler")?;
    Ok(shutdown)
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let shutdown = shutdown_on_signals()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    match args.service {
        Service::Sim => {
            let config = match &args.config {
                Some(path) => comanip_sim_node::Config::load(path)?,
                None => comanip_sim_node::Config::default(),
            };
            sim_report(comanip_sim_node::run(&bus, &config, &shutdown)?)
        }
    }
}

pub fn sim(connect: &ConnectArgs, args: &SimArgs) -> Result<()> {
    let shutdown = shutdown_on_signals()?;
    let config = comanip_sim_node::Config {
        scenario: args.scenario.clone(),
        seed: args.seed,
        realtime: args.realtime,
        duration_s: args.duration,
        ..Default::default()
    };
    config.validate()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    sim_report(comanip_sim_node::run(&bus, &config, &shutdown)?)
}

fn sim_report(report: comanip_sim_node::SimReport) -> Result<()> {
    eprintln!(
        "sim: {} steps, {:.3} s simulated in {:.3} s wall ({:.1}x real time), {} commands, {} late, {} refused",
        report.steps,
        report.simulated_s,
        report.wall_s,
        report.simulated_s / report.wall_s.max(1e-9),
        report.commands,
        report.late_commands,
        report.rejected_commands
    );
    Ok(())
}
