//! `comanip run SERVICE [--config FILE]` and `comanip sim`: one service in this process, until SIGINT/SIGTERM.

use std::path::PathBuf;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs, Shutdown};

/// The services `comanip run` starts.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Service {
    /// The simulated robot, environment and person.
    Sim,
    /// F/T taring, gravity compensation, filtering, control frame.
    Sensing,
    /// Belief over the human's goals.
    Intent,
    /// Human arm joint torques and manipulability.
    Ergonomics,
    /// The GP-MPC impedance planner.
    Planner,
    /// The 1 kHz admittance driver (the only one that commands the robot).
    Driver,
    /// The MCAP recorder.
    Recorder,
    /// The Rerun dashboard.
    Dashboard,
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
            sim_report(comanip_sim_node::run(&bus, &config, &shutdown)?)?
        }
        Service::Sensing => comanip_sensing::run(
            &bus,
            &load(&args.config, comanip_sensing::Config::load)?,
            &shutdown,
        )?,
        Service::Intent => comanip_intent::run(
            &bus,
            &load(&args.config, comanip_intent::Config::load)?,
            &shutdown,
        )?,
        Service::Ergonomics => comanip_ergonomics::run(
            &bus,
            &load(&args.config, comanip_ergonomics::Config::load)?,
            &shutdown,
        )?,
        Service::Planner => comanip_planner::run(
            &bus,
            &load(&args.config, comanip_planner::Config::load)?,
            &shutdown,
        )?,
        Service::Driver => comanip_driver::run(
            &bus,
            &load(&args.config, comanip_driver::Config::load)?,
            &shutdown,
        )?,
        Service::Recorder => comanip_recorder::run(
            &bus,
            &load(&args.config, comanip_recorder::Config::load)?,
            &shutdown,
        )?,
        Service::Dashboard => comanip_dashboard::run(
            &bus,
            &load(&args.config, comanip_dashboard::Config::load)?,
            &shutdown,
        )?,
    }
    Ok(())
}

/// The config at `path`, or the service's defaults without one.
fn load<C: Default, E: std::error::Error + Send + Sync + 'static>(
    path: &Option<PathBuf>,
    load: fn(&std::path::Path) -> Result<C, E>,
) -> Result<C> {
    match path {
        Some(p) => load(p).with_context(|| format!("config {}", p.display())),
        None => Ok(C::default()),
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
