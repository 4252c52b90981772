//! The ROS 2 mode against a plain zenoh session that plays an rmw_zenoh node: it finds the cell's node,
//! publishers and subscriptions in the graph, receives every sample on rmw_zenoh's key with the 33-byte
//! attachment, and its own samples (with or without the attachment) reach comanip's typed subscribers.
#![allow(clippy::unwrap_used)]

use std::net::TcpListener;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use comanip_bus::{ATTACHMENT_LEN, Bus, ConnectArgs, Mode, SourceInfo, wall_clock_ns};
use comanip_protocol::rmw::{self, EndpointKind};
use comanip_protocol::ros::{Clock, Time, WrenchStamped};
use comanip_protocol::{encode, streams};
use zenoh::Wait;
use zenoh::sample::SampleKind;

const DOMAIN: u32 = 42;

/// What a callback collects, shared with the test.
type Collected<T> = Arc<Mutex<Vec<T>>>;

/// A comanip bus in ROS mode listening on a fresh port, and a plain zenoh peer connected to it.
fn cell_and_ros_node(cell: &str) -> (Bus, zenoh::Session) {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let comanip = Bus::open(&ConnectArgs {
        cell: cell.into(),
        ros_domain: Some(DOMAIN),
        cfg: vec![
            format!("listen/endpoints:[\"{endpoint}\"]"),
            "connect/endpoints:[]".into(),
        ],
        ..Default::default()
    })
    .unwrap();
    let plain = ConnectArgs {
        connect: vec![endpoint],
        cfg: vec!["listen/endpoints:[]".into()],
        ..Default::default()
    };
    let ros = zenoh::open(plain.zenoh_config(Mode::Peer).unwrap())
        .wait()
        .unwrap();
    (comanip, ros)
}

fn wrench(z: f64) -> WrenchStamped {
    let mut w = WrenchStamped::default();
    w.header.frame_id = "ft".into();
    w.wrench.force.z = z;
    w
}

/// Repeats `step` every 20 ms until `done`, at most 10 s (routes between fresh sessions take a while).
fn repeat_until(mut step: impl FnMut(), done: impl Fn() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !done() {
        assert!(Instant::now() < deadline, "not within 10 s");
        step();
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn ros_key(cell: &str, stream: &str, dds_type: &str, hash: &str) -> String {
    format!("{DOMAIN}/comanip/{cell}/{stream}/{dds_type}/RIHS01_{hash}")
}

const WRENCH_STAMPED_HASH: &str = "8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77";

#[test]
fn a_ros_node_receives_every_sample_on_rmw_zenohs_key_with_the_attachment() {
    let (comanip, ros) = cell_and_ros_node("rosa");
    let key = ros_key(
        "rosa",
        "sensing/wrench",
        "geometry_msgs::msg::dds_::WrenchStamped_",
        WRENCH_STAMPED_HASH,
    );
    let mut publisher = comanip.publisher(&streams::SENSING_WRENCH).unwrap();
    assert_eq!(publisher.key(), key);
    assert_eq!(comanip.key(&streams::SENSING_WRENCH), key);

    let got: Collected<(Vec<u8>, Option<Vec<u8>>)> = Arc::default();
    let sink = got.clone();
    let _sub = ros
        .declare_subscriber(key.as_str())
        .callback(move |s| {
            let attachment = s.attachment().map(|a| a.to_bytes().into_owned());
            sink.lock()
                .unwrap()
                .push((s.payload().to_bytes().into_owned(), attachment));
        })
        .wait()
        .unwrap();
    repeat_until(
        || publisher.put(&wrench(0.0)).unwrap(),
        || !got.lock().unwrap().is_empty(),
    );
    let first = got.lock().unwrap().len();
    let before = wall_clock_ns() as i64;
    for i in 1..=200 {
        publisher.put(&wrench(i as f64)).unwrap();
    }
    repeat_until(|| {}, || got.lock().unwrap().len() >= first + 200);
    let got = got.lock().unwrap();
    let mut last_sequence = None;
    for (payload, attachment) in got.iter() {
        let attachment = attachment.as_ref().expect("every sample has the attachment");
        assert_eq!(attachment.len(), ATTACHMENT_LEN);
        let info = SourceInfo::from_attachment(attachment).unwrap();
        assert_eq!(info.gid, publisher.gid());
        if let Some(last) = last_sequence {
            assert_eq!(
                info.sequence,
                last + 1,
                "one sequence number per sample, none skipped"
            );
        }
        last_sequence = Some(info.sequence);
        assert!(comanip_protocol::decode::<WrenchStamped>(payload).is_ok());
    }
    let (payload, attachment) = got.last().unwrap();
    let info = SourceInfo::from_attachment(attachment.as_ref().unwrap()).unwrap();
    assert!(
        info.source_timestamp_ns >= before,
        "the source time is the wall clock at publication"
    );
    assert_eq!(
        comanip_protocol::decode::<WrenchStamped>(payload).unwrap(),
        wrench(200.0)
    );
}

#[test]
fn samples_from_a_ros_node_reach_comanips_subscribers() {
    let (comanip, ros) = cell_and_ros_node("rosb");
    let rx = comanip.channel(&streams::FT_RAW, 1024).unwrap();
    let key = ros_key(
        "rosb",
        "ft/raw",
        "geometry_msgs::msg::dds_::WrenchStamped_",
        WRENCH_STAMPED_HASH,
    );
    let ros_pub = ros.declare_publisher(key).wait().unwrap();
    let mut sequence = 0;
    let mut put = |z: f64, attach: bool| {
        sequence += 1;
        let payload = encode(&wrench(z)).unwrap();
        let info = SourceInfo {
            gid: [9; 16],
            sequence,
            source_timestamp_ns: 1,
        };
        let put = ros_pub.put(payload);
        let sent = if attach {
            put.attachment(info.to_attachment().to_vec()).wait()
        } else {
            put.wait()
        };
        sent.unwrap();
    };
    repeat_until(|| put(0.0, true), || rx.stats().accepted > 0);
    while rx.try_recv().is_some() {}
    put(1.5, true);
    put(2.5, false);
    let a = rx.recv_timeout(Duration::from_secs(5)).unwrap().message;
    let b = rx.recv_timeout(Duration::from_secs(5)).unwrap().message;
    assert_eq!((a.wrench.force.z, b.wrench.force.z), (1.5, 2.5));
    assert_eq!(rx.stats().rejected, 0);

    // A raw subscription (recorder, echo) sees the plain key and the sender's attachment.
    let raw: Collected<(String, Option<SourceInfo>)> = Arc::default();
    let sink = raw.clone();
    let _sub = comanip
        .subscribe_raw(&streams::cell_pattern("rosb").unwrap(), move |s| {
            sink.lock().unwrap().push((s.key, s.source))
        })
        .unwrap();
    repeat_until(|| put(3.5, true), || !raw.lock().unwrap().is_empty());
    let (key, source) = raw.lock().unwrap()[0].clone();
    assert_eq!(key, "comanip/rosb/ft/raw");
    assert_eq!(source.unwrap().gid, [9; 16]);
}

#[test]
fn the_node_and_its_endpoints_are_in_the_ros_graph_while_they_live() {
    let (comanip, ros) = cell_and_ros_node("rosc");
    let publisher = comanip.publisher(&streams::PLANNER_PLAN).unwrap();
    let subscription = comanip.latest(&streams::ROBOT_STATE).unwrap();
    let tare = comanip.raw_publisher(&streams::SENSING_TARE.info()).unwrap();

    let events: Collected<(SampleKind, String)> = Arc::default();
    let sink = events.clone();
    let _graph = ros
        .liveliness()
        .declare_subscriber(format!("{}/{DOMAIN}/**", rmw::ADMIN_SPACE))
        .history(true)
        .callback(move |s| {
            sink.lock()
                .unwrap()
                .push((s.kind(), s.key_expr().as_str().to_owned()))
        })
        .wait()
        .unwrap();
    repeat_until(|| {}, || events.lock().unwrap().len() >= 4);
    let entities: Vec<_> = events
        .lock()
        .unwrap()
        .iter()
        .map(|(kind, key)| {
            assert_eq!(*kind, SampleKind::Put);
            rmw::parse_token(key).unwrap_or_else(|| panic!("not rmw_zenoh's format: {key}"))
        })
        .collect();
    let node = comanip.ros_node().unwrap().clone();
    assert_eq!(node.namespace, "/comanip/rosc");
    assert_eq!(node.zid, comanip.session().zid().to_string());
    assert!(entities.iter().all(|e| e.node == node), "{entities:?}");
    assert!(
        entities.iter().any(|e| e.endpoint.is_none()),
        "the node's own token"
    );
    let endpoint = |topic: &str| {
        entities
            .iter()
            .filter_map(|e| e.endpoint.clone())
            .find(|e| e.topic == topic)
            .unwrap_or_else(|| panic!("{topic} is not in the graph"))
    };
    let plan = endpoint("/comanip/rosc/planner/plan");
    assert_eq!(plan.kind, EndpointKind::Publisher);
    assert_eq!(plan.dds_type, "comanip_msgs::msg::dds_::ImpedancePlan_");
    assert_eq!(
        plan.type_hash,
        comanip_protocol::msgs::IMPEDANCE_PLAN
            .type_hash()
            .unwrap()
            .to_string()
    );
    assert_eq!(plan.qos, rmw::QOS_DEFAULT);
    let state = endpoint("/comanip/rosc/robot/state");
    assert_eq!(state.kind, EndpointKind::Subscription);
    assert_eq!(
        rmw::ros_type_name(&state.dds_type).unwrap(),
        "comanip_msgs/msg/RobotState"
    );
    let tare_endpoint = endpoint("/comanip/rosc/sensing/tare");
    assert_eq!(
        tare_endpoint.qos,
        rmw::QOS_KEEP_ALL,
        "tare requests block rather than drop"
    );
    let mut ids: Vec<u64> = entities
        .iter()
        .map(|e| e.endpoint.as_ref().map_or(node.id, |p| p.id))
        .collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 4, "distinct entity ids");

    // A dropped publisher leaves the graph; the rest stay.
    let gone = rmw::endpoint_token(&node, &plan);
    drop(publisher);
    repeat_until(
        || {},
        || {
            events
                .lock()
                .unwrap()
                .iter()
                .any(|(k, key)| *k == SampleKind::Delete && *key == gone)
        },
    );
    let deleted = events
        .lock()
        .unwrap()
        .iter()
        .filter(|(k, _)| *k == SampleKind::Delete)
        .count();
    assert_eq!(deleted, 1);
    drop((subscription, tare));
}

#[test]
fn names_rosidl_and_ros_refuse_are_clear_errors() {
    for (cell, domain, expect) in [
        ("cell-1", 0, "cell name `cell-1` is no valid ROS 2 name"),
        ("1cell", 0, "cell name `1cell` is no valid ROS 2 name"),
        ("cell1", 233, "ROS domain id 233 is outside 0..=232"),
    ] {
        let err = Bus::open(&ConnectArgs {
            cell: cell.into(),
            ros_domain: Some(domain),
            ..ConnectArgs::in_process()
        })
        .unwrap_err();
        assert!(err.to_string().contains(expect), "{err}");
    }
    // Outside ROS mode the same cell name is fine, and the keys are comanip's own.
    let plain = Bus::open(&ConnectArgs {
        cell: "cell-1".into(),
        ..ConnectArgs::in_process()
    })
    .unwrap();
    assert_eq!(plain.key(&streams::FT_RAW), "comanip/cell-1/ft/raw");
    assert!(plain.ros_node().is_none());
}

#[test]
fn the_sim_clock_is_also_ros_clock() {
    let (comanip, ros) = cell_and_ros_node("rosd");
    let mut clock = comanip.publisher(&streams::SIM_CLOCK).unwrap();
    let key = format!(
        "{DOMAIN}/clock/rosgraph_msgs::msg::dds_::Clock_/RIHS01_\
         692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"
    );
    let got: Collected<(Clock, usize)> = Arc::default();
    let sink = got.clone();
    let _sub = ros
        .declare_subscriber(key)
        .callback(move |s| {
            let message = comanip_protocol::decode::<Clock>(&s.payload().to_bytes()).unwrap();
            let attached = s.attachment().map_or(0, |a| a.to_bytes().len());
            sink.lock().unwrap().push((message, attached));
        })
        .wait()
        .unwrap();
    let tick = |ns: u64| Clock {
        clock: Time::from_nanos(ns),
    };
    repeat_until(
        || clock.put(&tick(1)).unwrap(),
        || !got.lock().unwrap().is_empty(),
    );
    clock.put(&tick(2_500_000)).unwrap();
    repeat_until(
        || {},
        || {
            got.lock()
                .unwrap()
                .last()
                .is_some_and(|(c, _)| *c == tick(2_500_000))
        },
    );
    assert!(
        got.lock()
            .unwrap()
            .iter()
            .all(|(_, attached)| *attached == ATTACHMENT_LEN)
    );

    // Both topics are in the graph, one publisher token each.
    let replies = ros
        .liveliness()
        .get(format!("{}/{DOMAIN}/**", rmw::ADMIN_SPACE))
        .timeout(Duration::from_secs(2))
        .wait()
        .unwrap();
    let mut topics = Vec::new();
    while let Ok(reply) = replies.recv() {
        let sample = reply.result().unwrap();
        if let Some(endpoint) = rmw::parse_token(sample.key_expr().as_str()).and_then(|e| e.endpoint) {
            assert_eq!(endpoint.kind, EndpointKind::Publisher);
            assert_eq!(endpoint.dds_type, "rosgraph_msgs::msg::dds_::Clock_");
            topics.push(endpoint.topic);
        }
    }
    topics.sort();
    assert_eq!(topics, ["/clock", "/comanip/rosd/sim/clock"]);
}
