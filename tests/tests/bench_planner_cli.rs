//! `comanip bench planner`: the solver overrides reach every row's planner, a value out of range is refused with
//! the setting's name, and `--solve-mode` picks the solve mode (the global `--mode` is the zenoh session's).

use std::process::{Command, Stdio};

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(comanip_tests::comanip_bin())
        .env_remove("COMANIP_CONNECT")
        .env_remove("COMANIP_MODE")
        .args([
            "bench",
            "planner",
            "--solves",
            "3",
            "--rows",
            "baseline",
            "--horizon",
            "5",
        ])
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run comanip bench planner")
}

#[test]
fn max_iterations_and_solve_mode_reach_every_row() {
    let out = bench(&[
        "--solve-mode",
        "converge",
        "--max-iterations",
        "2",
        "--kink-width",
        "0",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let rows = report["rows"].as_array().expect("rows");
    assert!(!rows.is_empty(), "{report}");
    for row in rows {
        assert_eq!(row["mode"], "converge", "{row}");
        // Two SQP iterations are too few to converge from the replay's states: every solve hits the limit.
        assert_eq!(row["sqp_iterations_median"].as_f64(), Some(2.0), "{row}");
        assert_eq!(row["iteration_limit_share"].as_f64(), Some(1.0), "{row}");
    }
}

#[test]
fn out_of_range_overrides_name_the_setting() {
    let out = bench(&["--max-iterations", "0"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("solver.max_iterations") && err.contains("1..=1000"),
        "{err}"
    );
    let out = bench(&["--kink-width", "0.5"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("solver.kink_width"), "{err}");
}
