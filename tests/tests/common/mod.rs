//! Shared by the experiment tests: runs `comanip experiment NAME --trials N --json` in its own cell and output
//! directory and returns what it printed and wrote.

use std::process::{Command, Stdio};

use comanip_tests::comanip_bin;

/// What one `comanip experiment` run printed (`--json`), and its output directory (with `report.json`).
pub struct ExperimentRun {
    /// The `--json` object: experiment, trials, rows, effects.
    pub report: serde_json::Value,
    /// The `--out` directory (removed when this is dropped).
    pub out: tempfile::TempDir,
}

/// Runs `comanip experiment name --trials trials --json` to the end; panics with its stderr if it fails. Every
/// effect is printed with its numbers, so a failing assertion shows why.
pub fn run_experiment(name: &str, trials: usize) -> ExperimentRun {
    let out = tempfile::tempdir().expect("a temporary output directory");
    let cell = format!("exp-{name}-{}", std::process::id());
    let result = Command::new(comanip_bin())
        .args([
            "--cell",
            &cell,
            "experiment",
            name,
            "--trials",
            &trials.to_string(),
            "--json",
            "--out",
        ])
        .arg(out.path())
        .env_remove("COMANIP_CONNECT")
        .stdin(Stdio::null())
        .output()
        .expect("run comanip experiment");
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&result.stdout).expect("one JSON object");
    let written = std::fs::read(out.path().join("report.json")).expect("report.json written");
    let full: serde_json::Value = serde_json::from_slice(&written).expect("report.json is JSON");
    for e in full["effects"].as_array().expect("report.json has effects") {
        eprintln!("{}: {} ({})", e["holds"], e["claim"], e["detail"]);
    }
    assert_eq!(report["experiment"], name);
    assert_eq!(report["trials"], trials);
    ExperimentRun { report, out }
}
