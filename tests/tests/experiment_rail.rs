//! `comanip experiment rail` at two validation trials (section 6.2, Fig. 9): the damping along the rail stays
//! below the repeatable axes' near the rail, because of the model-variance terms, and the task completes.

use std::process::{Command, Stdio};

use comanip_tests::comanip_bin;

#[test]
fn rail_experiment_holds_the_papers_effects() {
    let out = tempfile::tempdir().unwrap();
    let cell = format!("exp-rail-{}", std::process::id());
    let result = Command::new(comanip_bin())
        .args([
            "--cell",
            &cell,
            "experiment",
            "rail",
            "--trials",
            "2",
            "--json",
            "--out",
        ])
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
    let report: serde_json::Value = serde_json::from_slice(&result.stdout).expect("one JSON object");
    let full: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("report.json")).unwrap()).unwrap();
    for e in full["effects"].as_array().unwrap() {
        eprintln!("{}: {} ({})", e["holds"], e["claim"], e["detail"]);
    }
    assert_eq!(report["experiment"], "rail");
    let rows = report["rows"].as_array().unwrap();
    assert!(!rows.is_empty());
    for r in rows {
        for key in [
            "damping_x_ns_per_m_mean",
            "damping_y_ns_per_m_mean",
            "damping_z_ns_per_m_mean",
        ] {
            assert!(r[key].as_f64().is_some(), "row {r}: no {key}");
        }
        assert!(r.get("completed_share").is_some(), "{r}");
    }
    let effects = report["effects"].as_array().unwrap();
    assert_eq!(effects.len(), 3);
    for e in effects {
        assert_eq!(e["holds"], true, "effect does not hold: {}", e["claim"]);
    }
    assert!(out.path().join("fig9_rail_impedance.png").exists());
}
