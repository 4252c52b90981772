//! Reading the header stamp of a CDR payload without decoding the message.

/// The stamp of a CDR payload, ns since its epoch: every comanip message starts with `std_msgs/Header`, whose
/// first field is `builtin_interfaces/Time`, and `rosgraph_msgs/Clock` is that Time alone, so in every case the
/// 8 bytes after the 4-byte encapsulation are `sec: i32, nanosec: u32` (aligned, no padding).
///
/// `None` for a payload too short, of an unknown encapsulation, or with an invalid time (negative seconds or
/// nanoseconds not below 1e9): the recorder then uses the receive time as publish time.
pub fn header_stamp_ns(payload: &[u8]) -> Option<u64> {
    time_at(payload, 4)
}

/// The stamp of a CDR payload of the ROS type `type_name`: [`header_stamp_ns`], except for
/// `tf2_msgs/msg/TFMessage`, which starts with its sequence of stamped transforms: there the first transform's
/// stamp (after the 4-byte element count), `None` for an empty message.
pub fn stamp_ns(payload: &[u8], type_name: &str) -> Option<u64> {
    if type_name != "tf2_msgs/msg/TFMessage" {
        return header_stamp_ns(payload);
    }
    let count = payload.get(4..8)?;
    if count == [0; 4] {
        return None;
    }
    time_at(payload, 8)
}

/// The `builtin_interfaces/Time` (`sec: i32, nanosec: u32`) at byte `offset` of a CDR payload, ns.
fn time_at(payload: &[u8], offset: usize) -> Option<u64> {
    let body = payload.get(offset..offset + 8)?;
    let (sec_bytes, nsec_bytes) = (
        [body[0], body[1], body[2], body[3]],
        [body[4], body[5], body[6], body[7]],
    );
    let (sec, nanosec) = match [payload[0], payload[1]] {
        // CDR_LE and PL_CDR_LE.
        [0x00, 0x01] | [0x00, 0x03] => (i32::from_le_bytes(sec_bytes), u32::from_le_bytes(nsec_bytes)),
        [0x00, 0x00] | [0x00, 0x02] => (i32::from_be_bytes(sec_bytes), u32::from_be_bytes(nsec_bytes)),
        _ => return None,
    };
    if sec < 0 || nanosec >= 1_000_000_000 {
        return None;
    }
    Some(sec as u64 * 1_000_000_000 + u64::from(nanosec))
}

#[cfg(test)]
mod tests {
    use super::*;
    use comanip_protocol::encode;
    use comanip_protocol::msgs::{Belief, RobotState};
    use comanip_protocol::ros::{Clock, Header, Time, WrenchStamped};

    #[test]
    fn reads_a_tf_message_by_its_first_transform() {
        use comanip_protocol::ros::{TfMessage, TransformStamped};
        let stamp = Time { sec: 7, nanosec: 5 };
        let one = |frame: &str| TransformStamped {
            header: Header::new(stamp, frame),
            child_frame_id: "flange".into(),
            ..TransformStamped::default()
        };
        let tf = TfMessage {
            transforms: vec![one("base"), one("flange")],
        };
        let bytes = encode(&tf).unwrap();
        assert_eq!(stamp_ns(&bytes, "tf2_msgs/msg/TFMessage"), Some(7_000_000_005));
        assert_ne!(
            header_stamp_ns(&bytes),
            Some(7_000_000_005),
            "the count is not a time"
        );
        let empty = encode(&TfMessage::default()).unwrap();
        assert_eq!(stamp_ns(&empty, "tf2_msgs/msg/TFMessage"), None);
        let clock = encode(&Clock { clock: stamp }).unwrap();
        assert_eq!(stamp_ns(&clock, "rosgraph_msgs/msg/Clock"), Some(7_000_000_005));
    }

    #[test]
    fn reads_the_stamp_of_every_kind_of_message() {
        let stamp = Time {
            sec: 12,
            nanosec: 345_678_901,
        };
        let expected = 12_345_678_901;
        let wrench = WrenchStamped {
            header: Header::new(stamp, "ft_sensor"),
            ..Default::default()
        };
        let state = RobotState {
            header: Header::new(stamp, "base"),
            sequence: 7,
            ..Default::default()
        };
        let belief = Belief {
            header: Header::new(stamp, ""),
            ..Default::default()
        };
        let clock = Clock { clock: stamp };
        for bytes in [
            encode(&wrench).unwrap(),
            encode(&state).unwrap(),
            encode(&belief).unwrap(),
            encode(&clock).unwrap(),
        ] {
            assert_eq!(header_stamp_ns(&bytes), Some(expected));
        }
    }

    #[test]
    fn big_endian_and_bad_payloads() {
        let mut be = vec![0x00, 0x00, 0x00, 0x00];
        be.extend_from_slice(&3i32.to_be_bytes());
        be.extend_from_slice(&5u32.to_be_bytes());
        assert_eq!(header_stamp_ns(&be), Some(3_000_000_005));
        assert_eq!(header_stamp_ns(&[0, 1, 0, 0, 1, 2]), None);
        assert_eq!(header_stamp_ns(&[]), None);
        let mut bad = vec![0x00, 0x01, 0x00, 0x00];
        bad.extend_from_slice(&(-1i32).to_le_bytes());
        bad.extend_from_slice(&0u32.to_le_bytes());
        assert_eq!(header_stamp_ns(&bad), None);
        let mut unknown = bad.clone();
        unknown[1] = 0x09;
        assert_eq!(header_stamp_ns(&unknown), None);
    }
}
