//! The rosbag2 metadata record (as rosbag2 writes it): `rosbag2` / `serialized_metadata`, the YAML that
//! `ros2 bag info` prints and `ros2 bag play` reads, listing every topic with its type and message count.

use std::fmt::Write as _;

/// One topic of the bag, as the metadata lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicCount {
    /// Topic name, `/comanip/<cell>/<stream>`.
    pub name: String,
    /// ROS 2 type, `pkg/msg/Type`.
    pub type_name: String,
    /// Messages on the topic.
    pub messages: u64,
}

/// The metadata record's name.
pub const RECORD_NAME: &str = "rosbag2";
/// The key of the YAML inside it.
pub const KEY: &str = "serialized_metadata";

/// The rosbag2 `metadata.yaml` text (format version 5) for one MCAP file.
pub fn serialized_metadata(file_name: &str, topics: &[TopicCount], start_ns: u64, end_ns: u64) -> String {
    let total: u64 = topics.iter().map(|t| t.messages).sum();
    let duration = end_ns.saturating_sub(start_ns);
    let mut y = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(y, "rosbag2_bagfile_information:");
    let _ = writeln!(y, "  version: 5");
    let _ = writeln!(y, "  storage_identifier: mcap");
    let _ = writeln!(y, "  duration:\n    nanoseconds: {duration}");
    let _ = writeln!(y, "  starting_time:\n    nanoseconds_since_epoch: {start_ns}");
    let _ = writeln!(y, "  message_count: {total}");
    if topics.is_empty() {
        let _ = writeln!(y, "  topics_with_message_count: []");
    } else {
        let _ = writeln!(y, "  topics_with_message_count:");
    }
    for t in topics {
        let _ = writeln!(y, "    - topic_metadata:");
        let _ = writeln!(y, "        name: {}", quote(&t.name));
        let _ = writeln!(y, "        type: {}", quote(&t.type_name));
        let _ = writeln!(y, "        serialization_format: cdr");
        let _ = writeln!(y, "        offered_qos_profiles: \"\"");
        let _ = writeln!(y, "      message_count: {}", t.messages);
    }
    let _ = writeln!(y, "  compression_format: \"\"");
    let _ = writeln!(y, "  compression_mode: \"\"");
    let _ = writeln!(y, "  relative_file_paths:\n    - {}", quote(file_name));
    let _ = writeln!(y, "  files:");
    let _ = writeln!(y, "    - path: {}", quote(file_name));
    let _ = writeln!(
        y,
        "      starting_time:\n        nanoseconds_since_epoch: {start_ns}"
    );
    let _ = writeln!(y, "      duration:\n        nanoseconds: {duration}");
    let _ = writeln!(y, "      message_count: {total}");
    y
}

/// A YAML double-quoted scalar (topic and file names may hold `:` or `#`).
fn quote(s: &str) -> String {
    format!("{s:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_topics_with_counts() {
        let topics = [
            TopicCount {
                name: "/comanip/cell1/ft/raw".into(),
                type_name: "geometry_msgs/msg/WrenchStamped".into(),
                messages: 1000,
            },
            TopicCount {
                name: "/comanip/cell1/sim/clock".into(),
                type_name: "rosgraph_msgs/msg/Clock".into(),
                messages: 5,
            },
        ];
        let y = serialized_metadata("a.mcap", &topics, 1_000, 3_500);
        assert!(y.contains("  message_count: 1005\n"), "{y}");
        assert!(y.contains("    nanoseconds: 2500\n"), "{y}");
        assert!(
            y.contains("name: \"/comanip/cell1/ft/raw\"\n        type: \"geometry_msgs/msg/WrenchStamped\"")
        );
        assert!(y.contains("      message_count: 1000\n"));
        assert_eq!(y.matches("topic_metadata").count(), 2);
    }
}
