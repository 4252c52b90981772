//! `comanip record --out FILE.mcap [--keys 'comanip/<cell>/**'] [--duration S]`: record the cell into MCAP.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use comanip_bus::{Bus, ConnectArgs};
use comanip_recorder::Config;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Key expression to record (default: the whole cell, comanip/<cell>/**).
    #[arg(long)]
    keys: Option<String>,
    /// The MCAP file to write.
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Longest time a chunk stays open, s (what a SIGKILL loses at most).
    #[arg(long, default_value_t = 1.0)]
    flush_interval: f64,
    /// Messages the writer queue holds before it drops (and reports) new ones.
    #[arg(long, default_value_t = 65_536)]
    queue: usize,
    /// Print the final report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let config = Config {
        keys: args.keys.clone().unwrap_or_default(),
        flush_interval_s: args.flush_interval,
        queue_capacity: args.queue,
        ..Config::default()
    };
    config.validate()?;
    let duration = match args.duration {
        Some(s) if !(s > 0.0 && s.is_finite()) => {
            bail!("--duration {s}: must be a positive number of seconds")
        }
        Some(s) => Some(Duration::from_secs_f64(s)),
        None => None,
    };
    let shutdown = super::run::shutdown_on_signals()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    eprintln!(
        "comanip record: {} -> {}",
        config.pattern(bus.cell()),
        args.out.display()
    );
    let report = comanip_recorder::record(&bus, &config, &args.out, &shutdown, duration)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        eprint!("{report}");
    }
    Ok(())
}
