//! Prints the simulator benchmark: `cargo run --release -p comanip-sim --example sim_bench`.

fn main() -> Result<(), comanip_sim::SimError> {
    let report = comanip_sim::run_bench(&comanip_sim::BenchConfig::default())?;
    println!("{report}");
    println!("{}", serde_json::to_string_pretty(&report).unwrap_or_default());
    Ok(())
}
