//! The fault matrix of `comanip check faults` (the library): every fault detected within its limit, no force
//! above the limits, the documented final modes; and seeded breakages of the driver's settings make the named
//! fault fail, so the matrix is shown able to fail. Deterministic (lockstep, simulated wall clock): no timing
//! margins depend on the machine's load.

use comanip_cell::check::{CheckOptions, FAULTS, FaultMatrix, run_fault_matrix};

fn run(options: &CheckOptions) -> FaultMatrix {
    run_fault_matrix(options).expect("the matrix runs")
}

#[test]
fn every_fault_is_detected_within_its_limit_with_the_documented_final_mode() {
    let matrix = run(&CheckOptions::default());
    eprintln!("{matrix}");
    assert_eq!(matrix.faults.len(), FAULTS.len());
    assert!(matrix.envelope_checked);
    assert_eq!(matrix.force_limits_n, [140.0, 280.0]);
    for f in &matrix.faults {
        assert!(f.detected, "{}: not detected", f.name);
        assert!(
            f.reaction_ms <= f.limit_ms,
            "{}: {} ms > {} ms",
            f.name,
            f.reaction_ms,
            f.limit_ms
        );
        assert!(
            f.peak_force_n <= f.force_limit_n * (1.0 + 1e-9),
            "{}: {} N > {} N",
            f.name,
            f.peak_force_n,
            f.force_limit_n
        );
        assert!(
            f.max_speed_m_s <= f.speed_limit_m_s + 1e-9,
            "{}: {} m/s",
            f.name,
            f.max_speed_m_s
        );
        assert_eq!(f.final_mode, f.expected_mode, "{}", f.name);
        assert!(f.commands_safe, "{}", f.name);
        assert!(f.passed, "{}: {f:?}", f.name);
    }
    let by_name = |n: &str| matrix.faults.iter().find(|f| f.name == n).expect(n);
    // The documented final modes (README "Safety").
    for (name, mode) in [
        ("wrench_stamp_ahead", "stopped"),
        ("wrench_silent", "stopped"),
        ("state_stamp_future", "mpc"),
        ("clock_reset", "mpc"),
        ("clock_reset_late_plans", "mpc"),
        ("sensing_dead", "stopped"),
        ("stop_late_samples", "mpc"),
        ("planner_dead", "fallback"),
        ("plans_late", "mpc"),
        ("plan_nan", "mpc"),
        ("plan_outside_envelope", "mpc"),
        ("plan_expired", "mpc"),
        ("push_150n", "mpc"),
        ("impact_300n", "stopped"),
        ("tare_under_30n_push", "mpc"),
        ("malformed_flood", "mpc"),
        ("payload_1gib", "mpc"),
    ] {
        assert_eq!(by_name(name).final_mode, mode, "{name}");
    }
    // The pushes exceeded the limits the driver reacted to, and the robot yielded below the transient limit.
    let push = by_name("push_150n");
    assert!(push.peak_force_n > 140.0 && push.peak_force_n < 280.0, "{push:?}");
    let impact = by_name("impact_300n");
    assert!(impact.peak_force_n > 280.0, "{impact:?}");
    // The sequences that once kept the driver off MPC for good while fresh plans arrived: none of the old
    // clock's plans rendered after a reset, a stop released despite brief late samples, late plans refused.
    for name in ["clock_reset_late_plans", "stop_late_samples", "plans_late"] {
        let f = by_name(name);
        assert!(f.passed, "{name}: {}", f.notes);
    }
    assert!(
        by_name("clock_reset_late_plans")
            .notes
            .contains(", 0 ticks rendering one"),
        "{}",
        by_name("clock_reset_late_plans").notes
    );
    // The JSON the CLI prints has the shape.
    let json = serde_json::to_value(&matrix).expect("json");
    for f in json["faults"].as_array().expect("faults") {
        for key in [
            "name",
            "detected",
            "reaction_ms",
            "limit_ms",
            "peak_force_n",
            "max_speed_m_s",
            "final_mode",
            "passed",
        ] {
            assert!(f.get(key).is_some(), "{key} missing in {f}");
        }
    }
}

#[test]
fn the_same_settings_give_the_same_figures() {
    let options = CheckOptions {
        only: vec!["push_150n".into(), "clock_reset".into()],
        ..CheckOptions::default()
    };
    let a = serde_json::to_string(&run(&options)).expect("json");
    let b = serde_json::to_string(&run(&options)).expect("json");
    assert_eq!(a, b);
}

#[test]
fn seeded_breakages_fail_their_fault() {
    // A wrench timeout of 1 s: sensing's death is seen far too late.
    let mut options = CheckOptions {
        only: vec!["sensing_dead".into()],
        ..CheckOptions::default()
    };
    options.driver.timing.wrench_timeout_s = 1.0;
    options.driver.timing.wrench_silent_s = 5.0;
    let m = run(&options);
    assert!(!m.passed, "{m}");
    // A hold that never becomes a stop: the wrench stamped ahead ends in hold, not stopped.
    let mut options = CheckOptions {
        only: vec!["wrench_stamp_ahead".into()],
        ..CheckOptions::default()
    };
    options.driver.timing.fault_stop_s = 60.0;
    let m = run(&options);
    assert_eq!(m.faults[0].final_mode, "hold");
    assert!(!m.passed);
    // A cell whose transient limit is raised out of reach of the impact: no stop.
    let mut options = CheckOptions {
        only: vec!["impact_300n".into()],
        ..CheckOptions::default()
    };
    options.driver.force_limits.regions = vec![comanip_driver::BodyRegion::BackShoulders];
    let m = run(&options);
    assert!(!m.faults[0].detected, "{m}");
    assert!(!m.passed);
    // A planner whose mass bounds lie outside the driver's envelope is refused before anything runs.
    let mut options = CheckOptions::default();
    options.driver.bounds.mass_kg = [8.0, 50.0];
    let e = run_fault_matrix(&options).expect_err("envelope");
    assert!(e.to_string().contains("bounds.mass_kg"), "{e}");
}
