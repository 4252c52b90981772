//! `comanip experiment peg-in-hole` at one trial (section 6.4, Fig. 12): on GP models the simulated person taught
//! and comanip fitted in the run (not the bundled model), the peg goes in and the belief follows the person's goal
//! switch; the report, figure and log are written.

mod common;

#[test]
fn peg_in_hole_experiment_inserts_on_freshly_fitted_models() {
    let run = common::run_experiment("peg-in-hole", 1);
    let (report, out) = (&run.report, &run.out);
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1, "one condition on one plate: {rows:?}");
    let row = &rows[0];
    assert_eq!(row["inserted_share"].as_f64(), Some(1.0), "{row}");
    let to_belief = row["belief_time_to_0_9_s_mean"]
        .as_f64()
        .expect("the belief passed 0.9");
    assert!(
        to_belief < 2.0,
        "belief in the new goal passed 0.9 after {to_belief} s"
    );
    let effects = report["effects"].as_array().unwrap();
    assert_eq!(effects.len(), 2);
    for e in effects {
        assert_eq!(e["holds"], true, "effect does not hold: {}", e["claim"]);
    }
    assert!(out.path().join("report.md").exists());
    assert!(out.path().join("plate-trial0/modes.mcap").exists());
    // The model the run used is the one fitted in it, from its own demonstrations.
    assert!(out.path().join("plate-trial0/model.json").exists());
    assert!(out.path().join("plate-trial0/demos").read_dir().unwrap().count() >= 6);
}
