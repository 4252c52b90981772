//! `protocol/ros2/comanip_msgs`, the ROS 2 package of comanip's messages, cannot drift from the definitions
//! comanip compiles in: the same `.msg` files, every one in `CMakeLists.txt`, every package they use declared,
//! and names rosidl accepts.
#![allow(clippy::unwrap_used)] // the helpers outside #[test] functions unwrap too

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use comanip_protocol::{DEFINITIONS, type_hash};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn msg_files(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".msg"))
        .collect()
}

#[test]
fn the_package_msg_files_are_the_protocols() {
    let ours = root().join("msg/comanip_msgs");
    let package = root().join("ros2/comanip_msgs/msg");
    let files = msg_files(&ours);
    assert_eq!(
        files,
        msg_files(&package),
        "protocol/ros2/comanip_msgs/msg lists other files than protocol/msg/comanip_msgs: \
         cp protocol/msg/comanip_msgs/*.msg protocol/ros2/comanip_msgs/msg/"
    );
    for file in &files {
        let a = std::fs::read_to_string(ours.join(file)).unwrap();
        let b = std::fs::read_to_string(package.join(file)).unwrap();
        assert_eq!(
            a, b,
            "protocol/ros2/comanip_msgs/msg/{file} differs from protocol/msg/comanip_msgs/{file}: \
             cp protocol/msg/comanip_msgs/*.msg protocol/ros2/comanip_msgs/msg/"
        );
    }
    let cmake = std::fs::read_to_string(root().join("ros2/comanip_msgs/CMakeLists.txt")).unwrap();
    let listed: BTreeSet<String> = cmake
        .lines()
        .filter_map(|l| l.trim().strip_prefix("\"msg/"))
        .filter_map(|l| l.strip_suffix('"'))
        .map(str::to_owned)
        .collect();
    assert_eq!(listed, files, "CMakeLists.txt's rosidl_generate_interfaces");
}

#[test]
fn the_package_declares_every_package_its_messages_use() {
    let mut used = BTreeSet::new();
    for def in DEFINITIONS.iter().filter(|d| d.name.starts_with("comanip_msgs/")) {
        for field in type_hash::fields(def).unwrap() {
            if let Some((pkg, _)) = field.nested_type_name.split_once('/')
                && pkg != "comanip_msgs"
            {
                used.insert(pkg.to_owned());
            }
        }
    }
    assert_eq!(
        used,
        BTreeSet::from(["geometry_msgs".to_owned(), "std_msgs".to_owned()])
    );
    let xml = std::fs::read_to_string(root().join("ros2/comanip_msgs/package.xml")).unwrap();
    let cmake = std::fs::read_to_string(root().join("ros2/comanip_msgs/CMakeLists.txt")).unwrap();
    let dependencies = cmake
        .lines()
        .find_map(|l| l.trim().strip_prefix("DEPENDENCIES "))
        .unwrap();
    for pkg in &used {
        assert!(
            xml.contains(&format!("<depend>{pkg}</depend>")),
            "package.xml: {pkg}"
        );
        assert!(
            cmake.contains(&format!("find_package({pkg} REQUIRED)")),
            "CMakeLists.txt: {pkg}"
        );
        assert!(
            dependencies.split_whitespace().any(|d| d == pkg),
            "DEPENDENCIES: {pkg}"
        );
    }
    assert!(xml.contains("<name>comanip_msgs</name>"));
    assert!(xml.contains("<member_of_group>rosidl_interface_packages</member_of_group>"));
}

/// rosidl's rules for names (rosidl_adapter): fields `[a-z][a-z0-9_]*` without `__` or a trailing `_`,
/// constants `[A-Z][A-Z0-9_]*`, message types `[A-Z][A-Za-z0-9]*`.
#[test]
fn every_name_is_one_rosidl_accepts() {
    let field_ok = |n: &str| {
        n.starts_with(|c: char| c.is_ascii_lowercase())
            && n.bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
            && !n.contains("__")
            && !n.ends_with('_')
    };
    let constant_ok = |n: &str| {
        n.starts_with(|c: char| c.is_ascii_uppercase())
            && n.bytes()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_')
    };
    for def in DEFINITIONS {
        let ty = def.name.rsplit('/').next().unwrap();
        assert!(
            ty.starts_with(|c: char| c.is_ascii_uppercase()) && ty.bytes().all(|b| b.is_ascii_alphanumeric()),
            "{}",
            def.name
        );
        for line in def.text.lines() {
            let line = line.split('#').next().unwrap().trim();
            let Some((_, rest)) = line.split_once(' ') else {
                continue;
            };
            let rest = rest.trim_start();
            match rest.split_once('=') {
                Some((name, _)) => assert!(constant_ok(name.trim()), "{}: constant {name}", def.name),
                None => {
                    let name = rest.split_whitespace().next().unwrap();
                    assert!(field_ok(name), "{}: field {name}", def.name);
                }
            }
        }
    }
}
