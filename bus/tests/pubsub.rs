//! Two sessions on loopback exchange typed messages; bad samples are counted and dropped, and the subscriber
//! goes on receiving; liveliness tokens come and go.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use std::net::TcpListener;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs, ServiceEvent};
use comanip_protocol::msgs::Belief;
use comanip_protocol::ros::{Header, Time, WrenchStamped};
use comanip_protocol::{encode, streams};

fn free_endpoint() -> String {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// Two peers: one listening on a fresh port, one connecting to it, in their own cell.
fn pair(cell: &str) -> (Bus, Bus) {
    let endpoint = free_endpoint();
    let a = ConnectArgs {
        listen: vec![endpoint.clone()],
        connect: vec![],
        cell: cell.into(),
        ..Default::default()
    };
    let b = ConnectArgs {
        connect: vec![endpoint],
        cfg: vec!["listen/endpoints:[]".into()],
        cell: cell.into(),
        ..Default::default()
    };
    (Bus::open(&a).unwrap(), Bus::open(&b).unwrap())
}

fn wrench(z: f64, seq: i32) -> WrenchStamped {
    let mut w = WrenchStamped {
        header: Header::new(Time { sec: seq, nanosec: 0 }, "ft"),
        ..Default::default()
    };
    w.wrench.force.z = z;
    w
}

/// Publishes `msg` until the receiver sees something (routes take 7-120 ms to come up), at most 10 s.
fn until<F: Fn() -> bool>(mut publish: impl FnMut(), done: F) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !done() {
        assert!(Instant::now() < deadline, "nothing arrived within 10 s");
        publish();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn typed_messages_cross_between_two_sessions() {
    let (a, b) = pair("pubsub1");
    let rx = b.channel(&streams::FT_RAW, 1024).unwrap();
    let mut publisher = a.publisher(&streams::FT_RAW).unwrap();
    until(
        || publisher.put(&wrench(1.0, 0)).unwrap(),
        || rx.stats().accepted > 0,
    );
    while rx.try_recv().is_some() {}
    for i in 0..100 {
        publisher.put(&wrench(-(i as f64), i)).unwrap();
    }
    let mut got = Vec::new();
    while got.len() < 100 {
        let r = rx
            .recv_timeout(Duration::from_secs(5))
            .expect("message within 5 s");
        got.push(r.message);
    }
    for (i, m) in got.iter().enumerate() {
        assert_eq!(m, &wrench(-(i as f64), i as i32), "in order and intact");
    }
    // A different stream of the same cell is not seen by this subscriber.
    let mut other = a.publisher(&streams::SENSING_WRENCH).unwrap();
    other.put(&wrench(5.0, 0)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    assert!(rx.try_recv().is_none());
}

#[test]
fn bad_samples_are_counted_dropped_and_the_subscriber_goes_on() {
    let (a, b) = pair("pubsub2");
    let rx = b.channel(&streams::INTENT_BELIEF, 64).unwrap();
    let raw = a.raw_publisher(&streams::INTENT_BELIEF.info()).unwrap();
    let good = encode(&Belief {
        modes: vec!["left".into(), "right".into()],
        probabilities: vec![0.3, 0.7],
        log_likelihoods: vec![-2.0, -1.0],
        ..Default::default()
    })
    .unwrap();
    until(|| raw.put(&good).unwrap(), || rx.stats().accepted > 0);
    while rx.try_recv().is_some() {}
    let before = rx.stats();

    raw.put(&good[..3]).unwrap(); // truncated header
    raw.put(&good[..good.len() - 9]).unwrap(); // truncated body
    raw.put(b"\x00\x07\x00\x00garbage").unwrap(); // unknown encapsulation
    let mut nan = good.clone();
    let at = nan.len() - 1 - 8; // last log-likelihood... then `updated`
    nan[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    raw.put(&nan).unwrap(); // NaN
    let mut typed = a.publisher(&streams::INTENT_BELIEF).unwrap();
    let bad = Belief {
        probabilities: vec![f64::NAN],
        modes: vec!["x".into()],
        ..Default::default()
    };
    assert!(typed.put(&bad).is_err(), "an invalid message is never sent");
    raw.put(&good).unwrap(); // and a good one after all that

    let r = rx
        .recv_timeout(Duration::from_secs(5))
        .expect("the good message still arrives");
    assert_eq!(r.message.probabilities, vec![0.3, 0.7]);
    let deadline = Instant::now() + Duration::from_secs(5);
    while rx.stats().rejected - before.rejected < 4 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let after = rx.stats();
    assert_eq!(after.rejected - before.rejected, 4, "{after:?}");
    assert_eq!(after.truncated - before.truncated, 1);
    assert_eq!(after.encapsulation - before.encapsulation, 1);
    assert_eq!(after.malformed - before.malformed, 1);
    assert_eq!(after.invalid - before.invalid, 1);
    assert_eq!(after.accepted - before.accepted, 1);
}

#[test]
fn latest_keeps_the_newest_message() {
    let (a, b) = pair("pubsub3");
    let latest = b.latest(&streams::FT_RAW).unwrap();
    let mut publisher = a.publisher(&streams::FT_RAW).unwrap();
    until(
        || publisher.put(&wrench(0.0, 0)).unwrap(),
        || latest.get().is_some(),
    );
    for i in 1..=50 {
        publisher.put(&wrench(i as f64, i)).unwrap();
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    while latest.get().unwrap().message.wrench.force.z != 50.0 {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn liveliness_tokens_appear_and_vanish() {
    let (a, b) = pair("pubsub4");
    let (tx, rx) = std::sync::mpsc::channel();
    let _watcher = b.watch_services(move |e| tx.send(e).unwrap()).unwrap();
    let token = a.declare_alive("planner").unwrap();
    assert_eq!(token.key(), "comanip/pubsub4/@alive/planner");
    assert_eq!(
        rx.recv_timeout(Duration::from_secs(10)).unwrap(),
        ServiceEvent::Appeared("planner".into())
    );
    assert_eq!(
        b.alive_services(Duration::from_secs(1)).unwrap(),
        vec!["planner".to_string()]
    );
    drop(token);
    assert_eq!(
        rx.recv_timeout(Duration::from_secs(10)).unwrap(),
        ServiceEvent::Vanished("planner".into())
    );
    // The cell-wide pattern a recorder uses does not match liveliness tokens (a verbatim chunk).
    assert!(!streams::cell_pattern("pubsub4").unwrap().contains('@'));
}

#[test]
fn bad_cell_names_and_configs_are_clear_errors() {
    let err = Bus::open(&ConnectArgs {
        cell: "a/b".into(),
        ..ConnectArgs::in_process()
    })
    .unwrap_err();
    assert!(err.to_string().contains("a/b"), "{err}");
    let err = Bus::open(&ConnectArgs {
        cfg: vec!["nonsense".into()],
        ..ConnectArgs::in_process()
    })
    .unwrap_err();
    assert!(err.to_string().contains("KEY:VALUE"), "{err}");
    let err = Bus::open(&ConnectArgs {
        cfg: vec!["mode:\"bogus\"".into()],
        ..ConnectArgs::in_process()
    })
    .unwrap_err();
    assert!(err.to_string().contains("mode"), "{err}");
}
