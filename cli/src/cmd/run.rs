//! `comanip run SERVICE... [--config FILE]` and `comanip sim`: services in this process, until SIGINT/SIGTERM.
//!
//! Several services named together share one zenoh session, each on its own thread: their streams to each
//! other are delivered inside the process (no network hop), as for sensing and driver on the cell's PC.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use comanip_bus::{Bus, ConnectArgs, Shutdown};

/// The services `comanip run` starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Service {
    /// The simulated robot, environment and person.
    Sim,
    /// The robot backend of `robot.toml` (`backend = "sim" | "franka"`); `recover` on stdin asks a stopped Franka
    /// for error recovery.
    Robot,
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

impl Service {
    fn name(self) -> String {
        use clap::ValueEnum;
        // The same name clap parses (`comanip run driver`), so the two can never disagree.
        self.to_possible_value()
            .map_or_else(|| "service".into(), |v| v.get_name().to_owned())
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which services: one, or several to share this process and its zenoh session (for example
    /// `sensing driver`, so the compensated wrench reaches the driver without a network hop).
    #[arg(required = true, num_args = 1..)]
    services: Vec<Service>,
    /// The TOML config: `FILE` for a single service, `SERVICE=FILE` (repeatable) for several. A service without
    /// one runs on its documented defaults.
    // Its own id: the global `--zenoh-config` flag's field is also named `config`, and clap would otherwise
    // hand this file to zenoh.
    #[arg(long, id = "service_config", value_name = "[SERVICE=]FILE")]
    config: Vec<String>,
}

impl Args {
    /// Each named service with its config file, checked: no service twice, every config names one of them.
    fn plan(&self) -> Result<Vec<(Service, Option<PathBuf>)>> {
        let mut plan: Vec<(Service, Option<PathBuf>)> = Vec::new();
        for &service in &self.services {
            if plan.iter().any(|(s, _)| *s == service) {
                bail!("service `{}` named twice", service.name());
            }
            plan.push((service, None));
        }
        for config in &self.config {
            let (service, path) = match config.split_once('=') {
                Some((name, path)) => {
                    let Some(entry) = plan.iter_mut().find(|(s, _)| s.name() == name) else {
                        bail!("--config {config}: `{name}` is not one of the services named");
                    };
                    (entry, path)
                }
                None if plan.len() == 1 => (&mut plan[0], config.as_str()),
                None => bail!("--config {config}: with several services, write SERVICE=FILE"),
            };
            if service.1.is_some() {
                bail!("--config: two files for `{}`", service.0.name());
            }
            service.1 = Some(PathBuf::from(path));
        }
        Ok(plan)
    }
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
    let plan = args.plan()?;
    // Named together, the planner's bounds must lie within the driver's envelope.
    let config_of = |which: Service| plan.iter().find(|(s, _)| *s == which).map(|(_, c)| c);
    if let (Some(p), Some(d)) = (config_of(Service::Planner), config_of(Service::Driver)) {
        let planner = load(p, comanip_planner::Config::load)?;
        let driver = load(d, comanip_driver::Config::load)?;
        planner.check_driver(&driver)?;
    }
    let shutdown = shutdown_on_signals()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    if let [(service, config)] = plan.as_slice() {
        return run_one(&bus, *service, config, &shutdown);
    }
    // Several: one thread each; the first to end (an error, or a sim that finished) ends them all.
    std::thread::scope(|scope| {
        let handles: Vec<_> = plan
            .iter()
            .map(|(service, config)| {
                let (bus, shutdown) = (&bus, &shutdown);
                let handle = std::thread::Builder::new()
                    .name(service.name())
                    .spawn_scoped(scope, move || {
                        let result = run_one(bus, *service, config, shutdown);
                        shutdown.trigger();
                        result.with_context(|| format!("service {}", service.name()))
                    })
                    .context("starting a service thread");
                if handle.is_err() {
                    // The threads already started run until shutdown, and the scope waits for them.
                    shutdown.trigger();
                }
                handle
            })
            .collect::<Result<_>>()?;
        // The first error is returned (and reported once, by main); any later ones are only printed.
        let mut first_error = None;
        for handle in handles {
            let result = handle
                .join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("a service thread panicked")));
            if let Err(e) = result {
                match first_error {
                    None => first_error = Some(e),
                    Some(_) => eprintln!("comanip run: also: {e:#}"),
                }
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}

fn run_one(bus: &Bus, service: Service, config: &Option<PathBuf>, shutdown: &Shutdown) -> Result<()> {
    match service {
        Service::Sim => {
            let config = load(config, comanip_sim_node::Config::load)?;
            sim_report(comanip_sim_node::run(bus, &config, shutdown)?)?
        }
        Service::Robot => {
            let config = load(config, comanip_robots::Config::load)?;
            let operator = operator_on_stdin();
            let report = comanip_robots::run(bus, &config, shutdown, &operator)?;
            eprintln!("{}", comanip_robots::summary(&report));
            eprintln!("robot report {}", serde_json::to_string(&report)?);
        }
        Service::Sensing => {
            comanip_sensing::run(bus, &load(config, comanip_sensing::Config::load)?, shutdown)?
        }
        Service::Intent => comanip_intent::run(bus, &load(config, comanip_intent::Config::load)?, shutdown)?,
        Service::Ergonomics => {
            comanip_ergonomics::run(bus, &load(config, comanip_ergonomics::Config::load)?, shutdown)?
        }
        Service::Planner => {
            comanip_planner::run(bus, &load(config, comanip_planner::Config::load)?, shutdown)?
        }
        Service::Driver => comanip_driver::run(bus, &load(config, comanip_driver::Config::load)?, shutdown)?,
        Service::Recorder => {
            comanip_recorder::run(bus, &load(config, comanip_recorder::Config::load)?, shutdown)?
        }
        Service::Dashboard => {
            comanip_dashboard::run(bus, &load(config, comanip_dashboard::Config::load)?, shutdown)?
        }
    }
    Ok(())
}

/// Operator requests for the robot service from this process's standard input: a line `recover` asks for error
/// recovery (the robot service logs it and acts only while an error has stopped the arm).
fn operator_on_stdin() -> std::sync::Arc<comanip_robots::Operator> {
    let operator = std::sync::Arc::new(comanip_robots::Operator::new());
    let o = std::sync::Arc::clone(&operator);
    // Detached: it ends with the process (a read on stdin cannot be interrupted).
    let _ = std::thread::Builder::new()
        .name("robot-operator".into())
        .spawn(move || {
            for line in std::io::stdin().lines() {
                match line.as_deref().map(str::trim) {
                    Ok("recover") => o.request_recovery(),
                    Ok("") => {}
                    Ok(other) => eprintln!("robot: unknown operator request `{other}` (known: recover)"),
                    Err(_) => break,
                }
            }
        });
    operator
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
