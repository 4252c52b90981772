//! `comanip services`: the cell's running services, from their liveliness tokens.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use comanip_bus::{Bus, ConnectArgs, ServiceEvent};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Keep running and print each service that appears or vanishes, one JSON line each.
    #[arg(long)]
    watch: bool,
    /// How long to wait for answers, s (also the time routes need to come up after connecting). With
    /// `--expect`: the longest time to wait for the expected services.
    #[arg(long, default_value_t = 1.0)]
    wait: f64,
    /// Exit with status 1 unless this service is alive (repeatable, or comma-separated): a health check, e.g.
    /// `comanip services --expect driver`.
    #[arg(long, value_name = "SERVICE", value_delimiter = ',')]
    expect: Vec<String>,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    if !(args.wait.is_finite() && args.wait > 0.0 && args.wait <= 3600.0) {
        bail!("--wait {} is outside (0, 3600] s", args.wait);
    }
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
    let wait = Duration::from_secs_f64(args.wait);
    if args.expect.is_empty() {
        // Routes to freshly connected sessions take up to ~120 ms to appear; wait before asking.
        std::thread::sleep(wait / 2);
        for service in bus.alive_services(wait / 2)? {
            println!("{service}");
        }
        return Ok(());
    }
    // Ask again until every expected service answered or the time is up.
    let deadline = Instant::now() + wait;
    let query_timeout = (wait / 4).clamp(Duration::from_millis(100), Duration::from_millis(500));
    loop {
        let alive = bus.alive_services(query_timeout)?;
        let missing: Vec<&str> = args
            .expect
            .iter()
            .filter(|e| !alive.contains(e))
            .map(String::as_str)
            .collect();
        if missing.is_empty() {
            for service in &alive {
                println!("{service}");
            }
            return Ok(());
        }
        if Instant::now() >= deadline {
            bail!(
                "not alive after {:.1} s: {} (alive: {})",
                args.wait,
                missing.join(", "),
                if alive.is_empty() {
                    "none".to_owned()
                } else {
                    alive.join(", ")
                }
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
