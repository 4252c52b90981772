//! `comanip`: one command for the whole cell. It only parses arguments and wires the libraries that do the work.

use anyhow::Result;
use clap::{Parser, Subcommand};
use comanip_bus::ConnectArgs;

mod cmd;

/// Model predictive impedance control for human-robot co-manipulation.
#[derive(Debug, Parser)]
#[command(name = "comanip", version, about, propagate_version = true)]
struct Cli {
    #[command(flatten)]
    connect: ConnectArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the cell's zenoh router (no zenohd needed); listens on tcp/127.0.0.1:7447 unless -l says otherwise.
    Router,
    /// List every stream: key, message type, rate and QoS.
    Topics(cmd::topics::Args),
    /// Print each message of a stream as one JSON line (like `ros2 topic echo`).
    Echo(cmd::echo::Args),
    /// Publish a message given as JSON on a stream (like `ros2 topic pub`).
    #[command(name = "pub")]
    Pub(cmd::publish::Args),
    /// Show the cell's running services (liveliness tokens).
    Services(cmd::services::Args),
    /// Run a benchmark and print a table, or one JSON object with --json.
    Bench(cmd::bench::Args),
    /// Checks to run before a robot is put in the loop: `comanip check faults [--json]`, the fault matrix.
    Check(cmd::check::Args),
    /// Run one service in this process until SIGINT/SIGTERM: `comanip run sim --config sim.toml`.
    Run(cmd::run::Args),
    /// Run the simulated robot, environment and person (the `sim` service with flags instead of a file).
    Sim(cmd::run::SimArgs),
    /// Run the whole cell with the simulated robot in one process (embedded zenoh, no router needed).
    Demo(cmd::demo::DemoArgs),
    /// Record demonstrations: the simulated person guides the tool to each goal at a fixed low impedance.
    Teach(cmd::demo::TeachArgs),
    /// Fit the GP model set from recorded demonstrations.
    Fit(cmd::demo::FitArgs),
    /// Run one of the paper's experiments (contact, rail, polishing, peg-in-hole): seeded trials of teach, fit
    /// and run per condition, with a report, figures and the paper's effects checked.
    Experiment(cmd::experiment::Args),
    /// Record the cell's streams into an MCAP file (ros2 profile).
    Record(cmd::record::Args),
    /// Publish a recording back onto the bus with its original timing.
    Replay(cmd::replay::Args),
    /// Channels, types, counts, rates and duration of a recording.
    Info(cmd::info::Args),
    /// Tools on MCAP files: `comanip mcap recover IN`.
    Mcap(cmd::mcap::Args),
    /// PNG figures of a recording: force, mass and damping, belief, velocity spectrum.
    Plot(cmd::plot::Args),
    /// Draw the cell live in Rerun, or into an .rrd file.
    Dashboard(cmd::dashboard::Args),
}

/// Errors are reported once, here: the message with its chain of causes and exit status 1, without a backtrace
/// (which `RUST_BACKTRACE=1` would otherwise print after a user error such as a bad config key).
fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The message and its chain of causes, each cause once: most library errors already name their source in
/// their own message, so a cause whose text the message so far contains is not repeated.
fn report(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Router => cmd::router::run(&cli.connect),
        Command::Topics(args) => cmd::topics::run(&cli.connect, &args),
        Command::Echo(args) => cmd::echo::run(&cli.connect, &args),
        Command::Pub(args) => cmd::publish::run(&cli.connect, &args),
        Command::Services(args) => cmd::services::run(&cli.connect, &args),
        Command::Bench(args) => cmd::bench::run(&cli.connect, args),
        Command::Check(args) => cmd::check::run(&args),
        Command::Run(args) => cmd::run::run(&cli.connect, &args),
        Command::Sim(args) => cmd::run::sim(&cli.connect, &args),
        Command::Record(args) => cmd::record::run(&cli.connect, &args),
        Command::Replay(args) => cmd::replay::run(&cli.connect, &args),
        Command::Info(args) => cmd::info::run(&args),
        Command::Mcap(args) => cmd::mcap::run(&args),
        Command::Plot(args) => cmd::plot::run(&args),
        Command::Dashboard(args) => cmd::dashboard::run(&cli.connect, &args),
        Command::Demo(args) => cmd::demo::demo(&cli.connect, &args),
        Command::Teach(args) => cmd::demo::teach_cmd(&cli.connect, &args),
        Command::Fit(args) => cmd::demo::fit_cmd(&args),
        Command::Experiment(args) => cmd::experiment::run(&cli.connect, &args),
    }
}
