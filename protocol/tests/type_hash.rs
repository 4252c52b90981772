//! RIHS01 type hashes: the standard types' against the values ROS 2 publishes, every definition of
//! `protocol/msg/` hashed, and the definitions list matching the files.

use std::collections::BTreeSet;
use std::path::Path;

use comanip_protocol::ros::WrenchStamped;
use comanip_protocol::{DEFINITIONS, Message, TypeHash, msgs, ros, streams, type_hash};

/// The RIHS01 hashes of ROS 2 Jazzy's standard types, as rosidl generates them into each package's
/// `<pkg>/msg/detail/<type>__description.c` (`<pkg>__msg__<Type>__get_type_hash`, and the `EXPECTED_HASH` of
/// every package that uses the type): builtin_interfaces and rosgraph_msgs (ros2/rcl_interfaces), std_msgs and
/// geometry_msgs (ros2/common_interfaces), tf2_msgs (ros2/geometry2; also in every rmw_zenoh `/tf` key).
const PUBLISHED: &[(&str, &str)] = &[
    (
        "builtin_interfaces/msg/Time",
        "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    ),
    (
        "std_msgs/msg/Header",
        "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    ),
    (
        "geometry_msgs/msg/Vector3",
        "cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
    ),
    (
        "geometry_msgs/msg/Point",
        "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
    ),
    (
        "geometry_msgs/msg/Quaternion",
        "8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
    ),
    (
        "geometry_msgs/msg/Pose",
        "d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    ),
    (
        "geometry_msgs/msg/Twist",
        "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    ),
    (
        "geometry_msgs/msg/TwistStamped",
        "5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    ),
    (
        "geometry_msgs/msg/Wrench",
        "018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52",
    ),
    (
        "geometry_msgs/msg/WrenchStamped",
        "8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
    ),
    (
        "geometry_msgs/msg/Transform",
        "beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc",
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        "0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206",
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    ),
    (
        "rosgraph_msgs/msg/Clock",
        "692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    ),
];

#[test]
fn the_standard_types_hash_to_the_published_values() {
    for (name, hex) in PUBLISHED {
        let def = DEFINITIONS
            .iter()
            .find(|d| d.name == *name)
            .unwrap_or_else(|| panic!("{name} is not among the definitions"));
        assert_eq!(
            def.type_hash().unwrap().to_string(),
            format!("RIHS01_{hex}"),
            "{name}: {}",
            type_hash::type_description_json(def).unwrap()
        );
    }
    // Every standard type comanip uses is checked against a published value.
    let standard = DEFINITIONS
        .iter()
        .filter(|d| !d.name.starts_with("comanip_msgs/"))
        .count();
    assert_eq!(standard, PUBLISHED.len());
    assert_eq!(
        WrenchStamped::type_hash().unwrap(),
        TypeHash::parse(&format!("RIHS01_{}", PUBLISHED[10].1)).unwrap()
    );
}

#[test]
fn every_definition_is_a_file_of_protocol_msg_and_has_a_distinct_hash() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("msg");
    let mut files = BTreeSet::new();
    for package in std::fs::read_dir(&root).unwrap() {
        let package = package.unwrap().path();
        for file in std::fs::read_dir(&package).unwrap() {
            let file = file.unwrap().path();
            let pkg = package.file_name().unwrap().to_str().unwrap().to_owned();
            let ty = file.file_stem().unwrap().to_str().unwrap().to_owned();
            files.insert(format!("{pkg}/msg/{ty}"));
        }
    }
    let defined: BTreeSet<String> = DEFINITIONS.iter().map(|d| d.name.to_owned()).collect();
    assert_eq!(defined, files, "DEFINITIONS and protocol/msg/ differ");
    let mut hashes = BTreeSet::new();
    for def in DEFINITIONS {
        let (pkg, ty) = def.name.split_once("/msg/").unwrap();
        let text = std::fs::read_to_string(root.join(pkg).join(format!("{ty}.msg"))).unwrap();
        assert_eq!(def.text, text, "{} is not its file", def.name);
        let hash = def.type_hash().unwrap_or_else(|e| panic!("{}: {e}", def.name));
        assert!(hashes.insert(hash), "{} shares its hash", def.name);
    }
    // And every stream's message is one of them.
    for info in streams::ALL {
        assert!(defined.contains(info.def.name), "{}", info.name);
    }
}

#[test]
fn a_comanip_description_lists_every_referenced_type_once_sorted() {
    let json = type_hash::type_description_json(&msgs::IMPEDANCE_PLAN).unwrap();
    let referenced = json.split("\"referenced_type_descriptions\": [").nth(1).unwrap();
    let names: Vec<&str> = referenced
        .match_indices("{\"type_name\": \"")
        .map(|(i, m)| {
            let rest = &referenced[i + m.len()..];
            &rest[..rest.find('"').unwrap()]
        })
        .collect();
    assert_eq!(
        names,
        [
            "builtin_interfaces/msg/Time",
            "comanip_msgs/msg/ImpedanceStep",
            "comanip_msgs/msg/PlannedTrajectory",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Vector3",
            "geometry_msgs/msg/Wrench",
            "std_msgs/msg/Header",
        ]
    );
    // Constants take no part: DriverStatus's MODE_* are not fields.
    let fields = type_hash::fields(&msgs::DRIVER_STATUS).unwrap();
    assert!(fields.iter().all(|f| !f.name.starts_with("MODE")));
    assert_eq!(fields[0].name, "header");
    assert_eq!(fields[0].nested_type_name, "std_msgs/msg/Header");
    let mass = fields.iter().find(|f| f.name == "mass").unwrap();
    assert_eq!((mass.type_id, mass.capacity), (59, 6));
    let faults = fields.iter().find(|f| f.name == "faults").unwrap();
    assert_eq!((faults.type_id, faults.capacity), (161, 0));
    // Quaternion's default values do not change its hash (the published value above holds with them).
    assert!(ros::QUATERNION.text.contains("float64 w 1"));
}

#[test]
fn the_tf_stream_is_ros_tf_with_the_published_tfmessage_hash() {
    let key = streams::TF.info().ros_alias_key(0).unwrap().unwrap();
    assert_eq!(
        key,
        "0/tf/tf2_msgs::msg::dds_::TFMessage_/RIHS01_\
         e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
    );
    let tf = ros::TfMessage {
        transforms: vec![ros::TransformStamped::default(); ros::TfMessage::MAX_TRANSFORMS + 1],
    };
    let err = comanip_protocol::Validate::validate(&tf).unwrap_err();
    assert!(err.to_string().contains("transforms"), "{err}");
}
