//! `cargo bench -p comanip-models --bench gp`: the GP benchmark (also `comanip bench gp --json`).
//! Prints the table, then the JSON report.

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let settings = comanip_models::GpBenchSettings {
        queries: if quick { 2_000 } else { 20_000 },
        fit_repeats: if quick { 1 } else { 5 },
    };
    match comanip_models::run_gp_benchmark(&settings) {
        Ok(report) => {
            print!("{report}");
            match serde_json::to_string(&report) {
                Ok(json) => println!("{json}"),
                Err(e) => eprintln!("cannot serialise the report: {e}"),
            }
        }
        Err(e) => {
            eprintln!("gp benchmark failed: {e}");
            std::process::exit(1);
        }
    }
}
