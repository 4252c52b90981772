//! `comanip mcap recover IN [--out OUT]`: tools on MCAP files.

use std::path::PathBuf;

use anyhow::Result;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    which: Which,
}

#[derive(Debug, clap::Subcommand)]
enum Which {
    /// Rewrite a file cut short (a killed recorder) as a whole one: every complete chunk, with summary and index.
    Recover {
        /// The damaged file.
        input: PathBuf,
        /// Where to write (default: IN with .recovered.mcap).
        #[arg(long, short = 'o')]
        out: Option<PathBuf>,
        /// Print the report as JSON on stdout.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: &Args) -> Result<()> {
    match &args.which {
        Which::Recover { input, out, json } => {
            let out = out
                .clone()
                .unwrap_or_else(|| comanip_recorder::recovered_path(input));
            let report = comanip_recorder::recover(input, &out)?;
            if *json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(())
        }
    }
}
