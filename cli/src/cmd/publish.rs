//! `comanip pub STREAM JSON`: publish a message given as JSON (like `ros2 topic pub`).

use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use comanip_bus::{Bus, ConnectArgs};
use comanip_protocol::streams;
use zenoh::Wait;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Stream name (`ft/raw`, ...) or full key.
    stream: String,
    /// The message as JSON, every field given (see `comanip echo` for the shape).
    message: String,
    /// Messages per second (0: publish once).
    #[arg(long, default_value_t = 0.0)]
    rate: f64,
    /// Stop after this many messages (with --rate).
    #[arg(short = 'n', long)]
    count: Option<u64>,
    /// Service name of this publisher's liveliness token.
    #[arg(long, default_value = "pub")]
    name: String,
    /// Seconds to wait before the first message, for routes to come up.
    #[arg(long, default_value_t = 0.5)]
    wait: f64,
    /// Publish only when the session is connected to a router after --wait; fail otherwise. The routers
    /// connected are printed either way, so a test knows whether its puts could reach anyone.
    #[arg(long)]
    require_router: bool,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    if !(args.wait.is_finite() && (0.0..=3600.0).contains(&args.wait)) {
        bail!("--wait {} is outside [0, 3600] s", args.wait);
    }
    let info = streams::find(&args.stream).ok_or_else(|| anyhow!("unknown stream `{}`", args.stream))?;
    let json: serde_json::Value = serde_json::from_str(&args.message).context("the message is not JSON")?;
    let payload = (info.encode_json)(&json).map_err(|e| anyhow!("not a valid {}: {e}", info.type_name()))?;
    let bus = Bus::open(connect).context("opening the bus")?;
    let _alive = bus.declare_alive(&args.name)?;
    let publisher = bus.raw_publisher(info)?;
    let waited = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(args.wait));
    let routers: Vec<String> = bus
        .session()
        .info()
        .routers_zid()
        .wait()
        .map(|z| z.to_string())
        .collect();
    eprintln!(
        "comanip pub: connected to {} router(s) {routers:?} after {:.2} s",
        routers.len(),
        waited.elapsed().as_secs_f64()
    );
    if args.require_router && routers.is_empty() {
        bail!(
            "no router connected within --wait {} s (--require-router): nothing put",
            args.wait
        );
    }
    if args.rate <= 0.0 {
        publisher.put(&payload)?;
        // Give zenoh a moment to flush before the session closes.
        std::thread::sleep(Duration::from_millis(100));
        eprintln!("comanip pub: 1 message put on {}", info.name);
        return Ok(());
    }
    if !(args.rate.is_finite() && args.rate <= 10_000.0) {
        bail!("--rate {} is outside (0, 10000]", args.rate);
    }
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut next = Instant::now();
    let mut sent = 0u64;
    while args.count.is_none_or(|n| sent < n) {
        publisher.put(&payload)?;
        sent += 1;
        next += period;
        match next.checked_duration_since(Instant::now()) {
            Some(wait) => std::thread::sleep(wait),
            // Late (the machine stalled): go on from now at the rate instead of bursting the missed messages,
            // which a stream that drops under congestion would lose.
            None => next = Instant::now(),
        }
    }
    // Give zenoh a moment to flush before the session closes.
    std::thread::sleep(Duration::from_millis(100));
    // The count a test compares with what subscribers received (e.g. a refused publisher's).
    eprintln!("comanip pub: {sent} messages put on {}", info.name);
    Ok(())
}
