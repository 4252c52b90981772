//! `comanip services`: the cell's running services, from their liveliness tokens.

use std::time::Duration;

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs, ServiceEvent};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Keep running and print each service that appears or vanishes, one JSON line each.
    #[arg(long)]
    watch: bool,
    /// How long to wait for answers, s (also the time routes need to come up after connecting).
    #[arg(long, default_value_t = 1.0)]
    wait: f64,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let bus = Bus::open(connect).context("opening the bus")?;
    if args.watch {
        let _watcher = bus.watch_services(|event| {
            let (event, service) = match event {
                ServiceEvent::Appeared(s) => ("appeared", s),
                ServiceEvent::Vanished(s) => ("vanished", s),
            };
            println!("{}", serde_json::json!({ "event": event, "service": service }));
        })?;
        super::park_forever()
    }
    // Routes to freshly connected sessions take up to ~120 ms to appear; wait before asking.
    std::thread::sleep(Duration::from_secs_f64(args.wait / 2.0));
    for service in bus.alive_services(Duration::from_secs_f64(args.wait / 2.0))? {
        println!("{service}");
    }
    Ok(())
}
