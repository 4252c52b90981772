//! hiroz (ZettaScale's native Rust ROS 2 on Zenoh, rmw_zenoh-compatible) as a plain ROS 2 node beside a comanip
//! cell in ROS 2 mode. Its message types are declared here from the ROS definitions alone, so the type hashes and
//! key expressions it uses are its own: it lists the cell's node and topics with their types through the graph,
//! receives and decodes every sample of `sensing/wrench`, `robot/state` and `/clock`, and publishes a wrench on
//! `ft/raw` that comanip's subscriber accepts.
#![allow(clippy::unwrap_used)]

use std::net::TcpListener;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, ConnectArgs};
use comanip_protocol::{msgs, ros, streams};
use hiroz::context::ZContextBuilder;
use hiroz::{Builder, MessageTypeInfo};
use serde::{Deserialize, Serialize};

const DOMAIN: u32 = 11;
const CELL: &str = "hiroz_cell";

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "builtin_interfaces/msg/Time")]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "std_msgs/msg/Header")]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/Vector3")]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/Point")]
struct Point {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/Quaternion")]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/Pose")]
struct Pose {
    position: Point,
    orientation: Quaternion,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/Twist")]
struct Twist {
    linear: Vector3,
    angular: Vector3,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/Wrench")]
struct Wrench {
    force: Vector3,
    torque: Vector3,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "geometry_msgs/msg/WrenchStamped")]
struct WrenchStamped {
    header: Header,
    wrench: Wrench,
}

impl hiroz::msg::ZMessage for WrenchStamped {
    type Serdes = hiroz::msg::SerdeCdrSerdes<WrenchStamped>;
}

/// `comanip_msgs/msg/RobotState`, from its `.msg` file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "comanip_msgs/msg/RobotState")]
struct RobotState {
    header: Header,
    pose: Pose,
    twist: Twist,
    sequence: u64,
}

impl hiroz::msg::ZMessage for RobotState {
    type Serdes = hiroz::msg::SerdeCdrSerdes<RobotState>;
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, MessageTypeInfo)]
#[ros_msg(type_name = "rosgraph_msgs/msg/Clock")]
struct Clock {
    clock: Time,
}

impl hiroz::msg::ZMessage for Clock {
    type Serdes = hiroz::msg::SerdeCdrSerdes<Clock>;
}

fn comanip_wrench(z: f64) -> ros::WrenchStamped {
    let mut w = ros::WrenchStamped::default();
    w.header.frame_id = "tool".into();
    w.header.stamp = ros::Time::from_nanos(7_000_000_123);
    w.wrench.force.z = z;
    w
}

/// Repeats `step` every 20 ms until `done`, at most 20 s.
fn until(what: &str, mut step: impl FnMut(), mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while !done() {
        assert!(Instant::now() < deadline, "{what}: not within 20 s");
        step();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn hiroz_sees_the_cell_as_ros_2_nodes_do() {
    // hiroz listens on a fresh port; the cell connects to it.
    let free = TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", free.local_addr().unwrap());
    drop(free);
    let ctx = ZContextBuilder::default()
        .with_domain_id(DOMAIN as usize)
        .disable_multicast_scouting()
        .with_mode("peer")
        .with_listen_endpoints([endpoint.clone()])
        .with_connect_endpoints(Vec::<String>::new())
        .build()
        .unwrap();
    let mut args = ConnectArgs::in_process();
    args.cfg.push(format!("connect/endpoints:[\"{endpoint}\"]"));
    args.cell = CELL.into();
    args.ros_domain = Some(DOMAIN);
    let bus = Bus::open(&args).unwrap();
    let mut wrench_pub = bus.publisher(&streams::SENSING_WRENCH).unwrap();
    let mut state_pub = bus.publisher(&streams::ROBOT_STATE).unwrap();
    let mut clock_pub = bus.publisher(&streams::SIM_CLOCK).unwrap();
    let _plan_pub = bus.publisher(&streams::PLANNER_PLAN).unwrap();
    let ft_rx = bus.channel(&streams::FT_RAW, 64).unwrap();
    let node = ctx.create_node("hiroz_listener").build().unwrap();

    // The graph: comanip's node and its topics with their ROS types.
    let ours = bus.ros_node().unwrap().clone();
    until(
        "comanip's node in hiroz's graph",
        || {},
        || {
            ctx.graph()
                .get_node_names()
                .iter()
                .any(|(name, ns)| *name == ours.name && *ns == ours.namespace)
        },
    );
    let expected = [
        (
            "/comanip/hiroz_cell/sensing/wrench",
            "geometry_msgs/msg/WrenchStamped",
        ),
        ("/comanip/hiroz_cell/robot/state", "comanip_msgs/msg/RobotState"),
        (
            "/comanip/hiroz_cell/planner/plan",
            "comanip_msgs/msg/ImpedancePlan",
        ),
        ("/comanip/hiroz_cell/sim/clock", "rosgraph_msgs/msg/Clock"),
        ("/comanip/hiroz_cell/ft/raw", "geometry_msgs/msg/WrenchStamped"),
        ("/clock", "rosgraph_msgs/msg/Clock"),
    ];
    let listed = |topic: &str, ty: &str| {
        ctx.graph().get_topic_names_and_types().iter().any(|(t, dds)| {
            t == topic
                && comanip_protocol::rmw::ros_type_name(dds)
                    .as_deref()
                    .unwrap_or(dds)
                    == ty
        })
    };
    for (topic, ty) in expected {
        until(
            &format!("{topic} ({ty}) in hiroz's graph"),
            || {},
            || listed(topic, ty),
        );
    }

    // Every sample comanip publishes, decoded by hiroz with the type hash it computes itself.
    let wrench_sub = node
        .create_sub::<WrenchStamped>("/comanip/hiroz_cell/sensing/wrench")
        .build()
        .unwrap();
    let state_sub = node
        .create_sub::<RobotState>("/comanip/hiroz_cell/robot/state")
        .build()
        .unwrap();
    let clock_sub = node.create_sub::<Clock>("/clock").build().unwrap();
    until(
        "a first wrench at hiroz",
        || wrench_pub.put(&comanip_wrench(0.0)).unwrap(),
        || wrench_sub.recv_timeout(Duration::from_millis(1)).is_ok(),
    );
    while wrench_sub.recv_timeout(Duration::from_millis(200)).is_ok() {}
    // One at a time: hiroz's subscription keeps the last 10 (ROS's default QoS).
    for i in 1..=100 {
        wrench_pub.put(&comanip_wrench(f64::from(i))).unwrap();
        let w = wrench_sub.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(w.wrench.force.z, f64::from(i), "in order, none lost");
        assert_eq!(w.header.frame_id, "tool");
        assert_eq!((w.header.stamp.sec, w.header.stamp.nanosec), (7, 123));
    }

    let mut state = msgs::RobotState::default();
    state.pose.position.x = 0.45;
    let mut got_state = None;
    until(
        "a robot state at hiroz",
        || {
            state.sequence += 1;
            state_pub.put(&state).unwrap();
        },
        || {
            got_state = state_sub.recv_timeout(Duration::from_millis(1)).ok();
            got_state.is_some()
        },
    );
    let got_state = got_state.unwrap();
    assert_eq!(got_state.pose.position.x, 0.45);
    assert_eq!(got_state.pose.orientation.w, 1.0);

    let mut got_clock = None;
    until(
        "/clock at hiroz",
        || {
            clock_pub
                .put(&ros::Clock {
                    clock: ros::Time::from_nanos(3_000_000_000),
                })
                .unwrap()
        },
        || {
            got_clock = clock_sub.recv_timeout(Duration::from_millis(1)).ok();
            got_clock.is_some()
        },
    );
    assert_eq!(got_clock.unwrap().clock.sec, 3);

    // A wrench from hiroz (as an F/T sensor's ROS driver would publish it) reaches comanip, valid.
    let ft_pub = node
        .create_pub::<WrenchStamped>("/comanip/hiroz_cell/ft/raw")
        .build()
        .unwrap();
    let from_ros = WrenchStamped {
        header: Header {
            stamp: Time { sec: 1, nanosec: 5 },
            frame_id: "ft_sensor".into(),
        },
        wrench: Wrench {
            force: Vector3 {
                x: 1.0,
                y: -2.0,
                z: 3.5,
            },
            torque: Vector3::default(),
        },
    };
    until(
        "hiroz's wrench at comanip",
        || ft_pub.publish(&from_ros).unwrap(),
        || ft_rx.stats().accepted > 0,
    );
    let received = ft_rx.recv_timeout(Duration::from_secs(5)).unwrap().message;
    assert_eq!(received.header.frame_id, "ft_sensor");
    assert_eq!(received.wrench.force.to_array(), [1.0, -2.0, 3.5]);
    assert_eq!(ft_rx.stats().rejected, 0);
}
