//! `comanip experiment rail` at two validation trials (section 6.2, Fig. 9): the damping along the rail stays
//! below the repeatable axes' near the rail, because of the model-variance terms, and the task completes.

mod common;

#[test]
fn rail_experiment_holds_the_papers_effects() {
    let run = common::run_experiment("rail", 2);
    let (report, out) = (&run.report, &run.out);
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
