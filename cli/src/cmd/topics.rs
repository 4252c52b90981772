//! `comanip topics`: every stream of the cell.

use anyhow::Result;
use comanip_bus::ConnectArgs;
use comanip_protocol::streams;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print one JSON object per stream instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(connect: &ConnectArgs, args: &Args) -> Result<()> {
    let cell = connect.cell();
    if !args.json {
        println!(
            "{:<34} {:<34} {:>7}  {:<16} {:<7} {:<5}",
            "key", "type", "rate Hz", "priority", "express", "drop"
        );
    }
    for s in streams::ALL {
        let key = s.key(cell)?;
        if args.json {
            let line = serde_json::json!({
                "key": key, "type": s.type_name(), "rate_hz": s.rate_hz, "qos": s.qos, "description": s.description,
            });
            println!("{line}");
        } else {
            let priority = serde_json::to_value(s.qos.priority)?;
            println!(
                "{:<34} {:<34} {:>7}  {:<16} {:<7} {:<5}",
                key,
                s.type_name(),
                s.rate_hz,
                priority.as_str().unwrap_or_default(),
                s.qos.express,
                s.qos.drop_when_congested
            );
        }
    }
    Ok(())
}
