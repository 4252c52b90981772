//! The sensing node on an in-process bus: outputs carry the raw stamps, a silent sensor is reported stale, a
//! tare request replaces the bias, a NaN sample is rejected and reported.

use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_protocol::msgs::{RobotState, SensingFault, SensingStatus, TareRequest};
use comanip_protocol::ros::{Header, Time, Wrench, WrenchStamped};
use comanip_protocol::streams;

fn raw(k: u64, w: [f64; 6]) -> WrenchStamped {
    WrenchStamped {
        header: Header::new(Time::from_nanos(k * 1_000_000), "sensor"),
        wrench: Wrench::from_array(w),
    }
}

fn wait_status(
    rx: &comanip_bus::Receiver<SensingStatus>,
    what: impl Fn(&SensingStatus) -> bool,
) -> SensingStatus {
    let deadline = Instant::now() + Duration::from_secs(3);
    while let Some(s) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        if what(&s.message) {
            return s.message;
        }
    }
    panic!("no matching status within 3 s");
}

#[test]
fn node_forwards_with_raw_stamps_reports_stale_and_tares_on_request() {
    let bus = Bus::open(&ConnectArgs::in_process()).expect("bus");
    let shutdown = Shutdown::new();
    let node = {
        let (bus, shutdown) = (bus.clone(), shutdown.clone());
        std::thread::spawn(move || {
            comanip_sensing::run(&bus, &comanip_sensing::Config::default(), &shutdown).expect("runs")
        })
    };
    let wrenches = bus.channel(&streams::SENSING_WRENCH, 10_000).expect("sub");
    let statuses = bus.channel(&streams::SENSING_STATUS, 1000).expect("sub");
    let mut ft = bus.publisher(&streams::FT_RAW).expect("pub");
    let mut state = bus.publisher(&streams::ROBOT_STATE).expect("pub");
    let mut tare = bus.publisher(&streams::SENSING_TARE).expect("pub");
    let raw_pub = bus.raw_publisher(&streams::FT_RAW.info()).expect("pub");
    std::thread::sleep(Duration::from_millis(300));

    state.put(&RobotState::default()).expect("put");
    std::thread::sleep(Duration::from_millis(20));
    // Upright tool: the raw reading is bias + weight (0, 0, -9.81) N.
    let bias = [0.5, -0.2, 1.0, 0.0, 0.0, 0.0];
    let at_rest = [bias[0], bias[1], bias[2] - 9.81, 0.0, 0.0, 0.0];
    for k in 1..=400 {
        ft.put(&raw(k, at_rest)).expect("put");
        std::thread::sleep(Duration::from_micros(200));
    }
    let mut outputs = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(2);
    while outputs.len() < 201 {
        let Some(w) = wrenches.recv_timeout(deadline.saturating_duration_since(Instant::now())) else {
            break;
        };
        outputs.push(w.message);
    }
    // The 200th sample completes the start-up tare and is the first output.
    assert_eq!(outputs.len(), 201, "one output per sample from the tare's last");
    assert_eq!(
        outputs[0].header.stamp.as_nanos(),
        200_000_000,
        "stamped with the raw sample's stamp"
    );
    assert!(wrenches.recv_timeout(Duration::from_millis(50)).is_none());
    assert_eq!(outputs[0].header.frame_id, "base");
    for w in &outputs {
        assert!(w.wrench.force.z.abs() < 1e-9, "{:?}", w.wrench);
    }
    let tared = wait_status(&statuses, |s| !s.has_fault(SensingFault::NotTared));
    assert!((tared.bias.force.z - 1.0).abs() < 1e-9, "{:?}", tared.bias);

    // Silent sensor: stale after 10 ms of wall clock.
    std::thread::sleep(Duration::from_millis(50));
    wait_status(&statuses, |s| s.has_fault(SensingFault::Stale));

    // A tare request: the next 50 samples at a new offset become the bias.
    tare.put(&TareRequest {
        header: Header::new(Time::from_nanos(401_000_000), "sensor"),
        samples: 50,
    })
    .expect("put");
    std::thread::sleep(Duration::from_millis(20));
    let shifted = [at_rest[0] + 2.0, at_rest[1], at_rest[2], 0.0, 0.0, 0.0];
    // Keep the sensor streaming while waiting for the report: it must be tared anew and not stale.
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut k = 401;
    let retared = loop {
        assert!(Instant::now() < deadline, "no status with the new bias");
        ft.put(&raw(k, shifted)).expect("put");
        k += 1;
        std::thread::sleep(Duration::from_micros(500));
        if let Some(s) = statuses.try_recv()
            && (s.message.bias.force.x - 2.5).abs() < 1e-9
        {
            break s.message;
        }
    };
    assert!(!retared.has_fault(SensingFault::Stale), "{:?}", retared.faults);
    // The status reports the old and the new bias.
    assert_eq!(retared.tares, 2);
    assert!(
        (retared.previous_bias.force.x - tared.bias.force.x).abs() < 1e-9,
        "{retared:?}"
    );

    // A NaN sample: dropped by the bus, counted and reported by sensing.
    let mut bytes = comanip_protocol::encode(&raw(461, [777.25, 0.0, 0.0, 0.0, 0.0, 0.0])).expect("valid");
    let at = bytes
        .windows(8)
        .position(|w| w == 777.25f64.to_le_bytes())
        .expect("sentinel");
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    raw_pub.put(&bytes).expect("put");
    let rejected = wait_status(&statuses, |s| s.has_fault(SensingFault::DecodeRejected));
    assert_eq!(rejected.rejected, 1);

    shutdown.trigger();
    node.join().expect("node");
}
