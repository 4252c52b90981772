//! `comanip dashboard [--save FILE.rrd | --connect URL]`: draw the cell live in Rerun.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs};
use comanip_dashboard::Config;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Write the recording to this .rrd file instead of streaming to a viewer.
    #[arg(long, conflicts_with = "connect")]
    save: Option<PathBuf>,
    /// The viewer's gRPC proxy URL (start one with `rerun`).
    #[arg(long)]
    connect: Option<String>,
    /// Highest rate of any stream sent to the viewer, Hz (1 kHz streams are decimated to it).
    #[arg(long, default_value_t = 100.0)]
    max_rate: f64,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let mut config = Config {
        max_rate_hz: args.max_rate,
        ..Config::default()
    };
    if let Some(path) = &args.save {
        config.save = path.to_string_lossy().into_owned();
    }
    if let Some(url) = &args.connect {
        config.connect = url.clone();
    }
    config.validate()?;
    let duration = args
        .duration
        .filter(|s| *s > 0.0 && s.is_finite())
        .map(Duration::from_secs_f64);
    let shutdown = super::run::shutdown_on_signals()?;
    let bus = Bus::open(connect).context("opening the bus")?;
    let report = comanip_dashboard::dashboard(&bus, &config, &shutdown, duration)?;
    eprint!("{report}");
    Ok(())
}
