//! `comanip replay FILE [--rate R] [--loop] [--keys PATTERN]`: publish a recording back with its timing.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs};
use comanip_recorder::ReplayOptions;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP file.
    file: PathBuf,
    /// Speed factor: 2 plays twice as fast.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Start again at the end, until SIGINT.
    #[arg(long = "loop")]
    looped: bool,
    /// Only streams whose key (in this cell) intersects this key expression, e.g. 'comanip/*/ft/**'.
    #[arg(long)]
    keys: Option<String>,
    /// Seconds to wait after declaring the publishers, so routes to other processes are up.
    #[arg(long, default_value_t = 0.5)]
    warmup: f64,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let options = ReplayOptions {
        rate: args.rate,
        looped: args.looped,
        keys: args.keys.clone(),
        warmup: Duration::from_secs_f64(args.warmup.clamp(0.0, 60.0)),
    };
    let shutdown = super::run::shutdown_on_signals()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    let report = comanip_recorder::replay(&bus, &args.file, &options, &shutdown)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        eprint!("{report}");
    }
    Ok(())
}
