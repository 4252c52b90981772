//! `comanip dashboard [--save FILE.rrd | --viewer URL]`: draw the cell live in Rerun.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs};
use comanip_dashboard::Config;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Write the recording to this .rrd file instead of streaming to a viewer.
    #[arg(long, conflicts_with = "viewer")]
    save: Option<PathBuf>,
    /// The viewer's gRPC proxy URL (start one with `rerun`). Not `--connect`: that is the global zenoh flag, and
    /// two flags with one clap id overwrite each other.
    #[arg(long, value_name = "URL")]
    viewer: Option<String>,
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
    if let Some(url) = &args.viewer {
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

#[cfg(test)]
mod tests {
    use clap::Parser;

    use crate::{Cli, Command};

    fn parse(argv: &[&str]) -> (Vec<String>, Option<String>) {
        let cli = Cli::try_parse_from(argv).expect("the command line parses");
        let Command::Dashboard(args) = cli.command else {
            panic!("not the dashboard command");
        };
        (cli.connect.connect, args.viewer)
    }

    #[test]
    fn the_viewer_url_and_the_zenoh_endpoint_are_separate_flags() {
        let (zenoh, viewer) = parse(&[
            "comanip",
            "dashboard",
            "--connect",
            "tcp/10.0.0.2:7447",
            "--viewer",
            "rerun+http://10.0.0.3:9876/proxy",
        ]);
        assert_eq!(zenoh, ["tcp/10.0.0.2:7447"]);
        assert_eq!(viewer.as_deref(), Some("rerun+http://10.0.0.3:9876/proxy"));

        let (zenoh, viewer) = parse(&["comanip", "-e", "tcp/10.0.0.2:7447", "dashboard"]);
        assert_eq!(zenoh, ["tcp/10.0.0.2:7447"]);
        assert_eq!(viewer, None);
    }

    #[test]
    fn saving_and_streaming_to_a_viewer_exclude_each_other() {
        let err = Cli::try_parse_from([
            "comanip",
            "dashboard",
            "--save",
            "a.rrd",
            "--viewer",
            "rerun+http://h/proxy",
        ])
        .expect_err("--save with --viewer is refused");
        assert_eq!(err.kind(), clap::error::ErrorKind::ArgumentConflict);
    }
}
