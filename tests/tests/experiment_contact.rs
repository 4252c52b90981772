//! `comanip experiment contact` at one trial per condition and variant (section 6.1, Fig. 7): every effect the
//! paper claims holds on the measured rows, and the report, figure and logs are written.

mod common;

#[test]
fn contact_experiment_holds_the_papers_effects() {
    let run = common::run_experiment("contact", 1);
    let (report, out) = (&run.report, &run.out);
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 9, "3 conditions x 3 variants");
    for r in rows {
        for key in [
            "peak_contact_force_n_mean",
            "peak_contact_force_n_sd",
            "contact_losses_mean",
            "damping_z_at_contact_ns_per_m_mean",
        ] {
            assert!(r.get(key).is_some(), "row {r} has no {key}");
        }
        assert!(
            r["peak_contact_force_n_mean"].as_f64().unwrap() > 1.0,
            "every run touched the table: {r}"
        );
    }
    let effects = report["effects"].as_array().unwrap();
    assert_eq!(effects.len(), 4);
    for e in effects {
        assert_eq!(e["holds"], true, "effect does not hold: {}", e["claim"]);
        assert!(e["figures"]["fig7"].is_string(), "{e}");
    }
    assert!(out.path().join("fig7_contact_force.png").exists());
    assert!(out.path().join("report.md").exists());
    assert!(out.path().join("stiff-trial0/well-damped.mcap").exists());
}
