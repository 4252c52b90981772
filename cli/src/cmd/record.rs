//! `comanip record --out FILE.mcap [--keys 'comanip/<cell>/**'] [--duration S] [--split-size BYTES]
//! [--split-duration S]`: record the cell into MCAP. Exits non-zero when a write error stopped the recording.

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
    /// Start a new file once this one holds this many bytes (0: never), as rosbag2's --max-bag-size; files
    /// are FILE with _0, _1, ... before the extension.
    #[arg(long, default_value_t = 0)]
    split_size: u64,
    /// Start a new file once this one spans this many seconds (0: never), as rosbag2's --max-bag-duration.
    #[arg(long, default_value_t = 0.0)]
    split_duration: f64,
    /// Print the final report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let config = Config {
        keys: args.keys.clone().unwrap_or_default(),
        flush_interval_s: args.flush_interval,
        queue_capacity: args.queue,
        split_size_bytes: args.split_size,
        split_duration_s: args.split_duration,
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
    let (report, failure) = match comanip_recorder::record(&bus, &config, &args.out, &shutdown, duration) {
        Ok(report) => (report, None),
        Err(comanip_recorder::Error::Recording { path, reason, report }) => {
            (*report, Some(format!("{}: {reason}", path.display())))
        }
        Err(e) => return Err(e.into()),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        eprint!("{report}");
    }
    if let Some(failure) = failure {
        bail!("recording stopped by a write error: {failure}");
    }
    Ok(())
}
