//! `plot` draws every figure from a recording that has their streams, and measures the velocity spectrum.

use comanip_protocol::msgs::{Belief, DriverMode, DriverStatus, RobotState};
use comanip_protocol::ros::{Header, Time, Twist, Wrench, WrenchStamped};
use comanip_protocol::{encode, streams};
use comanip_recorder::{Config, Recording, plot};

#[test]
fn draws_the_four_figures_and_splits_the_velocity_power_at_15_hz() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let mut rec = Recording::create(&path, &Config::default()).unwrap();
    let fs = 1000.0;
    for k in 0..8000u64 {
        let t = k as f64 / fs;
        let stamp = Time::from_nanos(k * 1_000_000);
        let log_time = 1_000 + k * 1_000_000;
        let tau = std::f64::consts::TAU;
        let force = Wrench::from_array([10.0 * (tau * 0.5 * t).sin(), 2.0, -5.0 + t, 0.0, 0.0, 0.0]);
        let wrench = WrenchStamped {
            header: Header::new(stamp, "tool"),
            wrench: force,
        };
        rec.write(
            "comanip/cell1/sensing/wrench",
            &encode(&wrench).unwrap(),
            log_time,
        )
        .unwrap();
        // Vibration: 0.1 m/s at 3 Hz (below the split) and 0.02 m/s at 40 Hz (above).
        let vx = 0.1 * (tau * 3.0 * t).sin() + 0.02 * (tau * 40.0 * t).sin();
        let state = RobotState {
            header: Header::new(stamp, "base"),
            twist: Twist::from_array([vx, 0.0, 0.0, 0.0, 0.0, 0.0]),
            sequence: k,
            ..Default::default()
        };
        rec.write("comanip/cell1/robot/state", &encode(&state).unwrap(), log_time)
            .unwrap();
        if k % 20 == 0 {
            let m = if t < 4.0 { 10.0 } else { 4.0 };
            let status = DriverStatus {
                header: Header::new(stamp, "base"),
                mode: DriverMode::Mpc,
                mass: [m, m, m, 1.0, 1.0, 1.0],
                damping: [200.0 * m / 10.0, 100.0, 80.0, 5.0, 5.0, 5.0],
                ..Default::default()
            };
            rec.write("comanip/cell1/driver/status", &encode(&status).unwrap(), log_time)
                .unwrap();
        }
        if k % 10 == 0 {
            let p = 1.0 / (1.0 + (-(t - 4.0) * 2.0).exp());
            let belief = Belief {
                header: Header::new(stamp, ""),
                modes: vec!["free".into(), "contact".into()],
                probabilities: vec![1.0 - p, p],
                log_likelihoods: vec![-1.0, -1.0],
                updated: true,
            };
            rec.write("comanip/cell1/intent/belief", &encode(&belief).unwrap(), log_time)
                .unwrap();
        }
    }
    rec.finish().unwrap();

    let out = dir.path().join("figures");
    let report = plot(&path, &out).unwrap();
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!(report.files.len(), 4);
    for f in &report.files {
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
        assert!(bytes.len() > 10_000, "{} is {} bytes", f.display(), bytes.len());
    }
    // Mean squares: 0.1^2/2 = 5e-3 below 15 Hz, 0.02^2/2 = 2e-4 above.
    assert!((report.velocity_power_below_15hz - 5e-3).abs() < 5e-4, "{report}");
    assert!((report.velocity_power_above_15hz - 2e-4).abs() < 2e-5, "{report}");
    if let Ok(keep) = std::env::var("COMANIP_KEEP_PLOTS") {
        for f in &report.files {
            std::fs::copy(f, std::path::Path::new(&keep).join(f.file_name().unwrap())).unwrap();
        }
    }

    // A file without those streams draws nothing and says why.
    let empty = dir.path().join("clock.mcap");
    let mut rec = Recording::create(&empty, &Config::default()).unwrap();
    let clock = comanip_protocol::ros::Clock {
        clock: Time::from_nanos(5),
    };
    rec.write(
        &streams::SIM_CLOCK.key("cell1").unwrap(),
        &encode(&clock).unwrap(),
        1,
    )
    .unwrap();
    rec.finish().unwrap();
    let report = plot(&empty, &dir.path().join("none")).unwrap();
    assert!(report.files.is_empty());
    assert_eq!(report.skipped.len(), 4);
}
