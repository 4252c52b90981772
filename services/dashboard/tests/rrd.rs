//! The dashboard writes an .rrd file of the whole cell (checked further by `rerun rrd verify`, see
//! scripts/verify_rrd.sh).

use std::time::Duration;

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_dashboard::{Config, dashboard};
use comanip_protocol::msgs::{
    Belief, DriverMode, DriverStatus, Ergonomics, ImpedancePlan, ImpedanceStep, PlannedTrajectory,
    RobotState, SimTruth,
};
use comanip_protocol::ros::{Header, Point, Time, Vector3, Wrench, WrenchStamped};
use comanip_protocol::streams;

#[test]
fn writes_an_rrd_of_every_stream_decimated() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cell.rrd");
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let config = Config {
        save: path.to_string_lossy().into_owned(),
        ..Config::default()
    };
    let shutdown = Shutdown::new();
    let handle = {
        let (bus, config, shutdown) = (bus.clone(), config.clone(), shutdown.clone());
        std::thread::spawn(move || dashboard(&bus, &config, &shutdown, None))
    };
    std::thread::sleep(Duration::from_millis(300));
    let mut state = bus.publisher(&streams::ROBOT_STATE).unwrap();
    let mut wrench = bus.publisher(&streams::SENSING_WRENCH).unwrap();
    let mut status = bus.publisher(&streams::DRIVER_STATUS).unwrap();
    let mut belief = bus.publisher(&streams::INTENT_BELIEF).unwrap();
    let mut ergo = bus.publisher(&streams::ERGONOMICS_STATE).unwrap();
    let mut plan = bus.publisher(&streams::PLANNER_PLAN).unwrap();
    let mut truth = bus.publisher(&streams::SIM_TRUTH).unwrap();
    let steps = 2000u64;
    for k in 0..steps {
        let stamp = Time::from_nanos(k * 1_000_000);
        let t = k as f64 * 1e-3;
        let h = Header::new(stamp, "base");
        let mut s = RobotState {
            header: h.clone(),
            sequence: k,
            ..Default::default()
        };
        s.pose.position = Point::new(0.4 + 0.1 * t, 0.0, 0.3);
        state.put(&s).unwrap();
        wrench
            .put(&WrenchStamped {
                header: h.clone(),
                wrench: Wrench::from_array([t, -t, 5.0, 0.0, 0.0, 0.0]),
            })
            .unwrap();
        let p = (t / 2.0).min(1.0);
        belief
            .put(&Belief {
                header: h.clone(),
                modes: vec!["left".into(), "right goal".into()],
                probabilities: vec![p, 1.0 - p],
                log_likelihoods: vec![-1.0, -2.0],
                updated: true,
            })
            .unwrap();
        truth
            .put(&SimTruth {
                header: h.clone(),
                in_contact: k > 1000,
                goal: "left".into(),
                ..Default::default()
            })
            .unwrap();
        if k % 10 == 0 {
            ergo.put(&Ergonomics {
                header: h.clone(),
                shoulder: Point::new(0.0, 0.5, 1.4),
                elbow: Point::new(0.2, 0.4, 1.1),
                hand: Point::new(0.4 + 0.1 * t, 0.0, 0.3),
                reachable: true,
                ..Default::default()
            })
            .unwrap();
            let trajectory = |mode: &str, b: f64, dy: f64| PlannedTrajectory {
                mode: mode.into(),
                belief: b,
                position: (0..20)
                    .map(|i| Point::new(0.4 + 0.01 * i as f64, dy * i as f64, 0.3))
                    .collect(),
                position_variance: (0..20)
                    .map(|i| Vector3::new(1e-5 * i as f64, 1e-5, 4e-6))
                    .collect(),
            };
            plan.put(&ImpedancePlan {
                header: h.clone(),
                plan_id: k,
                step_dt: 0.05,
                valid_for: 0.2,
                solve_time: 0.004,
                steps: vec![ImpedanceStep {
                    mass: [10.0; 6],
                    damping: [100.0; 6],
                    ..Default::default()
                }],
                trajectories: vec![
                    trajectory("left", p, 0.01),
                    trajectory("right goal", 1.0 - p, -0.01),
                ],
                ..Default::default()
            })
            .unwrap();
        }
        if k % 20 == 0 {
            status
                .put(&DriverStatus {
                    header: h,
                    mode: if k < 1000 {
                        DriverMode::Fallback
                    } else {
                        DriverMode::Mpc
                    },
                    mass: [10.0; 6],
                    damping: [100.0 + t; 6],
                    ..Default::default()
                })
                .unwrap();
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    shutdown.trigger();
    let report = handle.join().unwrap().unwrap();
    eprint!("{report}");
    // 2 s of header time: 1 kHz streams thinned to 100 Hz (200 each), 100 Hz ergonomics kept (200), plans at
    // 10 Hz (20), driver status at 50 Hz (100).
    let expected_received = 4 * steps + steps / 10 * 2 + steps / 20;
    assert_eq!(report.received, expected_received);
    assert_eq!(report.shown, 4 * 200 + 200 + 20 + 100, "{report:?}");
    assert_eq!(report.log_errors, 0);
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    if let Ok(keep) = std::env::var("COMANIP_KEEP_RRD") {
        std::fs::copy(&path, keep).unwrap();
    }
}
