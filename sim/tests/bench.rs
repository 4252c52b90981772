//! The benchmark runs every scenario and reports finite real-time factors.

use comanip_sim::{BenchConfig, run_bench};

#[test]
fn bench_reports_every_scenario() {
    let report = run_bench(&BenchConfig {
        simulated_s: 0.5,
        repeats: 1,
    })
    .expect("bench");
    println!("{report}");
    let json = serde_json::to_value(&report).expect("json");
    for key in [
        "contact_soft_realtime_factor",
        "contact_variance_realtime_factor",
        "contact_stiff_realtime_factor",
        "rail_realtime_factor",
        "polishing_realtime_factor",
        "peg_in_hole_realtime_factor",
    ] {
        let v = json[key].as_f64().expect(key);
        assert!(v.is_finite() && v > 1.0, "{key} = {v}");
    }
    assert!(report.min_realtime_factor <= report.peg_in_hole_realtime_factor);
}
