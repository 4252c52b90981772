//! The planner's plans against the real consumer: the driver (comanip-driver) on the same in-process bus,
//! with a robot clock 10x faster than the wall clock. The driver refuses plans stamped more than its future
//! tolerance (10 ms) ahead of the robot clock, and expired ones; latency-compensated plans must be accepted.
// Helpers outside #[test] functions unwrap too: a failed setup is a failed test.
#![allow(clippy::unwrap_used)]

use std::thread;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_models::{GpForceModel, Hyperparameters, MeanFunction, ModelSet, ScalarGp};
use comanip_planner::{Config, run_counted};
use comanip_protocol::msgs::{DriverMode, RobotState};
use comanip_protocol::ros::{Header, Point, Pose, Time, Wrench, WrenchStamped};
use comanip_protocol::streams;

const SPEED: u64 = 10;
const T0_NS: u64 = 5_000_000_000;

fn mode(name: &str, fy: f64) -> GpForceModel {
    let mut inputs = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                inputs.extend([0.3 + 0.2 * i as f64, -0.2 + 0.2 * j as f64, 0.2 + 0.2 * k as f64]);
            }
        }
    }
    let m = inputs.len() / 3;
    let hyper = Hyperparameters {
        length_scales: vec![0.25; 3],
        signal_variance: 25.0,
        noise_variance: 2.0,
    };
    let dims = [0.0, fy, 0.0]
        .iter()
        .map(|&f| ScalarGp::new(3, inputs.clone(), vec![f; m], hyper.clone(), MeanFunction::Zero).unwrap())
        .collect();
    GpForceModel::new(name, dims).unwrap()
}

fn robot_time(start: Instant) -> u64 {
    let ms = start.elapsed().as_nanos() as u64 * SPEED / 1_000_000;
    T0_NS + ms * 1_000_000
}

#[test]
fn the_driver_accepts_the_plans() {
    let set = ModelSet::new("base", "m", "N", vec![mode("left", 3.0), mode("right", -3.0)]).unwrap();
    let dir = std::env::temp_dir().join(format!("comanip-planner-driver-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("models.json");
    set.save(&path).unwrap();

    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let shutdown = Shutdown::new();
    let mut config = Config {
        model: path,
        period_s: 0.005,
        ..Config::default()
    };
    config.mpc.horizon = 20;
    config.mpc.dt = 0.02;
    let planner = {
        let (bus, shutdown, config) = (bus.clone(), shutdown.clone(), config.clone());
        thread::spawn(move || run_counted(&bus, &config, &shutdown).unwrap())
    };
    let driver = {
        let (bus, shutdown) = (bus.clone(), shutdown.clone());
        thread::spawn(move || {
            comanip_driver::run(&bus, &comanip_driver::Config::default(), &shutdown).unwrap()
        })
    };
    let status = bus.latest(&streams::DRIVER_STATUS).unwrap();

    let mut states = bus.publisher(&streams::ROBOT_STATE).unwrap();
    let mut wrenches = bus.publisher(&streams::SENSING_WRENCH).unwrap();
    let start = Instant::now();
    let mut last = 0;
    let mut seq = 0;
    while start.elapsed() < Duration::from_millis(2500) {
        thread::sleep(Duration::from_micros(100));
        let t = robot_time(start);
        if t == last {
            continue;
        }
        last = t;
        seq += 1;
        let h = Header::new(Time::from_nanos(t), "base");
        wrenches
            .put(&WrenchStamped {
                header: h.clone(),
                wrench: Wrench::from_array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]),
            })
            .unwrap();
        states
            .put(&RobotState {
                header: h,
                pose: Pose {
                    position: Point::new(0.5, 0.0, 0.4),
                    ..Pose::default()
                },
                sequence: seq,
                ..RobotState::default()
            })
            .unwrap();
    }
    let s = status.get().expect("no driver status").message;
    shutdown.trigger();
    let counters = planner.join().unwrap();
    driver.join().unwrap();

    let rejected = |reason: &str| {
        s.reject_reasons
            .iter()
            .position(|r| r == reason)
            .map_or(0, |i| s.reject_counts[i])
    };
    eprintln!(
        "planner published {}, latency estimate {:.1} ms; driver accepted {}, rejected {} ({:?} {:?}), mode {:?}",
        counters.published,
        counters.latency_estimate_s * 1e3,
        s.plans_accepted,
        s.plans_rejected,
        s.reject_reasons,
        s.reject_counts,
        s.mode
    );
    assert!(counters.published >= 50, "{counters:?}");
    assert!(s.plans_accepted >= 40, "{s:?}");
    assert_eq!(s.mode, DriverMode::Mpc, "{s:?}");
    // Stamped for their application time, not ahead of it: (almost) none refused as being in the future.
    assert!(rejected("stamp_in_future") * 20 <= s.plans_accepted, "{s:?}");
}
