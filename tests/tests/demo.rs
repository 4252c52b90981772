//! `comanip demo` as the README runs it: the whole cell in one process on the bundled peg-in-hole model.

use std::process::{Command, Stdio};

use comanip_tests::comanip_bin;

#[test]
fn demo_runs_the_cell_and_infers_both_goals() {
    let out = tempfile::tempdir().unwrap();
    let result = Command::new(comanip_bin())
        .args(["demo", "-q", "--json", "--out"])
        .arg(out.path())
        .env_remove("COMANIP_CONNECT")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&result.stdout).expect("one JSON report");
    let summary = &report["summary"];
    eprintln!(
        "demo: {} plans, segments {}, tool at {}, peak contact {} N",
        summary["plans"], summary["segments"], summary["tool_position"], summary["peak_contact_force_n"]
    );
    let segments = summary["segments"].as_array().unwrap();
    let goals: Vec<&str> = segments.iter().map(|s| s["goal"].as_str().unwrap()).collect();
    assert_eq!(goals, ["left", "right"]);
    for s in segments {
        let t = s["time_to_belief_90_s"].as_f64().unwrap_or(f64::INFINITY);
        assert!(t <= 3.0, "belief in {} reached 0.9 after {t} s", s["goal"]);
    }
    assert!(summary["plans"].as_u64().unwrap() > 100, "the MPC planned");
    assert_eq!(summary["plan_status"][3], 0, "no failed solves");
    // The loop timing summarises the run's status windows (about 50 per simulated second), not the last one.
    let windows = summary["loop_windows"].as_u64().unwrap();
    let sim_s = summary["sim_time_s"].as_f64().unwrap();
    assert!(
        windows as f64 > 20.0 * sim_s,
        "{windows} status windows in {sim_s} s"
    );
    let timing = &summary["loop_timing"];
    let (p50, p99) = (
        timing["period_p50_us"].as_f64().unwrap(),
        timing["period_p99_us"].as_f64().unwrap(),
    );
    assert!(p50 > 0.0 && p50 <= p99, "period p50 {p50} p99 {p99}");
    assert!(summary["loop_period_p99_worst_us"].as_f64().unwrap() >= p99);
    // The log was written with every message it received.
    assert_eq!(report["record"]["dropped"], 0);
    assert!(out.path().join("peg-in-hole.mcap").exists());
}
