//! `comanip echo STREAM`: subscribe and print each decoded message as one JSON line.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, mpsc};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use comanip_bus::{Bus, ConnectArgs};
use comanip_protocol::streams;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Stream name (`ft/raw`, `planner/plan`, ...) or full key `comanip/<cell>/<stream>`.
    stream: String,
    /// Exit after this many messages.
    #[arg(short = 'n', long)]
    count: Option<u64>,
    /// Exit after this many seconds.
    #[arg(long)]
    timeout: Option<f64>,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let Some(info) = streams::find(&args.stream) else {
        let names: Vec<&str> = streams::ALL.iter().map(|s| s.name).collect();
        bail!(
            "unknown stream `{}`; the streams are: {}",
            args.stream,
            names.join(", ")
        );
    };
    let bus = Bus::open(connect).context("opening the bus")?;
    let key = info.key(bus.cell())?;
    let (tx, rx) = mpsc::sync_channel::<String>(4096);
    let rejected = Arc::new(AtomicU64::new(0));
    let r = rejected.clone();
    let decode = info.decode_json;
    let _sub = bus.subscribe_raw(&key, move |sample| match decode(&sample.payload) {
        Ok(json) => {
            let _ = tx.try_send(json.to_string());
        }
        Err(e) => {
            r.fetch_add(1, Ordering::Relaxed);
            eprintln!("comanip echo: dropped a sample on {}: {e}", sample.key);
        }
    })?;
    eprintln!("comanip echo: {} ({})", key, info.type_name());
    let deadline = args
        .timeout
        .map(|s| std::time::Instant::now() + Duration::from_secs_f64(s));
    let mut printed = 0u64;
    while args.count.is_none_or(|n| printed < n) {
        let wait = match deadline {
            Some(d) => match d.checked_duration_since(std::time::Instant::now()) {
                Some(left) => left,
                None => break,
            },
            None => Duration::from_secs(3600),
        };
        if let Ok(line) = rx.recv_timeout(wait) {
            println!("{line}");
            printed += 1;
        }
    }
    let rejected = rejected.load(Ordering::Relaxed);
    if rejected > 0 {
        eprintln!("comanip echo: {rejected} samples dropped as malformed or invalid");
    }
    Ok(())
}
