//! `comanip plot FILE.mcap --out DIR`: the paper's figures of a recording, as PNG.

use std::path::PathBuf;

use anyhow::Result;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP file.
    file: PathBuf,
    /// Folder for the PNG files (created if missing).
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &Args) -> Result<()> {
    let report = comanip_recorder::plot(&args.file, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(())
}
