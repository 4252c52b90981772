//! The ergonomics service over an in-process bus: decimation, FK consistency, out of reach.
// Helpers outside #[test] functions unwrap too: a failed setup is a failed test.
#![allow(clippy::unwrap_used)]

use std::thread;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_ergonomics::{Config, run_counted};
use comanip_protocol::msgs::{Ergonomics, RobotState};
use comanip_protocol::ros::{Header, Point, Pose, Time, Wrench, WrenchStamped};
use comanip_protocol::streams;

fn state(t_ns: u64, p: [f64; 3]) -> RobotState {
    RobotState {
        header: Header::new(Time::from_nanos(t_ns), "base"),
        pose: Pose {
            position: Point::from_array(p),
            ..Pose::default()
        },
        ..RobotState::default()
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn publishes_the_arm_at_the_tool_at_the_configured_rate() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let config = Config {
        rate_hz: 50.0,
        shoulder: [1.4, 0.2, 0.5],
        ..Config::default()
    };
    let arm = config.arm();
    let shutdown = Shutdown::new();
    let node = {
        let (bus, config, shutdown) = (bus.clone(), config.clone(), shutdown.clone());
        thread::spawn(move || run_counted(&bus, &config, &shutdown).unwrap())
    };
    let out = bus.channel(&streams::ERGONOMICS_STATE, 4096).unwrap();
    let mut states = bus.publisher(&streams::ROBOT_STATE).unwrap();
    let mut wrenches = bus.publisher(&streams::SENSING_WRENCH).unwrap();

    // Wait for the node's subscriptions (it declares them on its own thread) to see both streams.
    let mut t = 1_000_000_000u64;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        t += 100_000_000;
        let stamp = Time::from_nanos(t);
        wrenches
            .put(&WrenchStamped {
                header: Header::new(stamp, "control"),
                wrench: Wrench::from_array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]),
            })
            .unwrap();
        states.put(&state(t, [1.0, 0.0, 0.4])).unwrap();
        if out
            .recv_timeout(Duration::from_millis(50))
            .is_some_and(|m| m.message.joint_torques.iter().any(|&v| v != 0.0))
        {
            break;
        }
        assert!(Instant::now() < deadline, "the ergonomics node never answered");
    }
    while out.try_recv().is_some() {}

    // One second of 1 kHz states along a path within reach, with a force the person applies.
    let force = [3.0, -4.0, 12.0];
    let t0 = t + 100_000_000;
    let path = |i: u64| {
        let s = i as f64 / 1000.0;
        [0.95 + 0.1 * s, -0.1 + 0.3 * s, 0.3 + 0.2 * s]
    };
    for i in 0..1000u64 {
        let ti = t0 + i * 1_000_000;
        wrenches
            .put(&WrenchStamped {
                header: Header::new(Time::from_nanos(ti), "control"),
                wrench: Wrench::from_array([force[0], force[1], force[2], 0.0, 0.0, 0.0]),
            })
            .unwrap();
        states.put(&state(ti, path(i))).unwrap();
    }
    let mut got: Vec<Ergonomics> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while got.len() < 50 && Instant::now() < deadline {
        if let Some(m) = out.recv_timeout(Duration::from_millis(100)) {
            got.push(m.message);
        }
    }
    // 50 Hz over one second of stamps: exactly every 20th state.
    assert_eq!(got.len(), 50, "published {}", got.len());
    for (k, m) in got.iter().enumerate() {
        let i = 20 * k as u64;
        assert_eq!(m.header.stamp, Time::from_nanos(t0 + i * 1_000_000));
        assert!(m.reachable);
        let q = m.joint_angles;
        let fk = arm.forward_kinematics(&q);
        assert!(dist(fk, path(i)) < 1e-9, "FK {fk:?} vs tool {:?}", path(i));
        assert!(dist(m.hand.to_array(), path(i)) < 1e-9);
        assert!((dist(m.shoulder.to_array(), m.elbow.to_array()) - arm.upper_arm).abs() < 1e-9);
        let tau = arm.joint_torques(&q, &force);
        assert_eq!(m.joint_torques, tau);
        assert!((m.cost - tau.iter().map(|t| t * t).sum::<f64>()).abs() < 1e-9);
        assert!((m.manipulability - arm.manipulability(&q)).abs() < 1e-12);
    }

    // Out of reach: flagged, finite, the arm stretched towards the tool.
    let far = [0.0, 0.0, 0.0];
    let tf = t0 + 2_000_000_000;
    states.put(&state(tf, far)).unwrap();
    let m = loop {
        let m = out
            .recv_timeout(Duration::from_secs(5))
            .expect("no message")
            .message;
        if m.header.stamp == Time::from_nanos(tf) {
            break m;
        }
    };
    assert!(!m.reachable);
    let reach = arm.upper_arm + arm.forearm;
    let r = dist(m.hand.to_array(), arm.shoulder);
    assert!(r < reach && r > reach - 0.01, "{r}");
    assert!(
        m.joint_angles
            .iter()
            .chain(&m.joint_torques)
            .all(|v| v.is_finite())
    );

    shutdown.trigger();
    let counters = node.join().unwrap();
    assert_eq!(counters.out_of_reach, 1, "{counters:?}");
    assert_eq!(counters.publish_failures, 0);
    // Only warm-up states can have come without a wrench; the last state (out of reach) is 2 s after the last one.
    assert!(
        counters.stale_wrench >= 1 && counters.stale_wrench < 200,
        "{counters:?}"
    );
}
