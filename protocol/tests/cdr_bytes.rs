//! CDR byte vectors written out by hand from the CDR rules (little endian, alignment relative to the byte after
//! the 4-byte encapsulation header), checked against what `encode` produces and `decode` accepts.

use comanip_protocol::msgs::{Belief, CommandMode, RobotCommand};
use comanip_protocol::ros::{Header, Time, Vector3, Wrench, WrenchStamped};
use comanip_protocol::{decode, encode};

fn f64le(v: f64) -> [u8; 8] {
    v.to_le_bytes()
}

#[test]
fn wrench_stamped_bytes_match_the_cdr_rules() {
    let msg = WrenchStamped {
        header: Header::new(Time { sec: 1, nanosec: 2 }, "ft"),
        wrench: Wrench {
            force: Vector3::new(1.0, -2.0, 0.5),
            torque: Vector3::new(0.0, 0.25, -0.125),
        },
    };
    let mut expected = vec![0x00, 0x01, 0x00, 0x00]; // CDR_LE, no options
    expected.extend([1, 0, 0, 0]); // stamp.sec: i32 at 0
    expected.extend([2, 0, 0, 0]); // stamp.nanosec: u32 at 4
    expected.extend([3, 0, 0, 0]); // frame_id length including the NUL, at 8
    expected.extend(b"ft\0"); // 12..15
    expected.push(0); // pad 15 -> 16 for the first f64
    for v in [1.0, -2.0, 0.5, 0.0, 0.25, -0.125] {
        expected.extend(f64le(v));
    }
    assert_eq!(expected.len(), 4 + 16 + 48);
    assert_eq!(encode(&msg).unwrap(), expected);
    assert_eq!(decode::<WrenchStamped>(&expected).unwrap(), msg);
}

#[test]
fn belief_with_strings_and_sequences_matches_the_cdr_rules() {
    let msg = Belief {
        header: Header::new(Time { sec: 7, nanosec: 500 }, "b"),
        modes: vec!["a".into(), "bc".into()],
        probabilities: vec![0.25, 0.75],
        log_likelihoods: vec![-1.0, -0.5],
        updated: true,
    };
    let mut e = vec![0x00, 0x01, 0x00, 0x00];
    e.extend([7, 0, 0, 0]); // 0: sec
    e.extend(500u32.to_le_bytes()); // 4: nanosec
    e.extend([2, 0, 0, 0]); // 8: frame_id length 2
    e.extend(b"b\0"); // 12..14
    e.extend([0, 0]); // pad to 16
    e.extend([2, 0, 0, 0]); // 16: modes count
    e.extend([2, 0, 0, 0]); // 20: "a" length 2
    e.extend(b"a\0"); // 24..26
    e.extend([0, 0]); // pad to 28
    e.extend([3, 0, 0, 0]); // 28: "bc" length 3
    e.extend(b"bc\0"); // 32..35
    e.push(0); // pad to 36
    e.extend([2, 0, 0, 0]); // 36: probabilities count; 40 is 8-aligned
    e.extend(f64le(0.25)); // 40
    e.extend(f64le(0.75)); // 48
    e.extend([2, 0, 0, 0]); // 56: log_likelihoods count
    e.extend([0, 0, 0, 0]); // pad to 64
    e.extend(f64le(-1.0)); // 64
    e.extend(f64le(-0.5)); // 72
    e.push(1); // 80: updated
    assert_eq!(e.len(), 4 + 81);
    assert_eq!(encode(&msg).unwrap(), e);
    assert_eq!(decode::<Belief>(&e).unwrap(), msg);
    // ROS 2 senders may pad the body to a multiple of 4; that is accepted.
    let mut padded = e.clone();
    padded.extend([0, 0, 0]);
    assert_eq!(decode::<Belief>(&padded).unwrap(), msg);
}

#[test]
fn enums_are_one_octet_and_unknown_values_are_refused() {
    let msg = RobotCommand {
        mode: CommandMode::Hold,
        sequence: 9,
        ..Default::default()
    };
    let bytes = encode(&msg).unwrap();
    // header: 8 (stamp) + 4 (len 1) + 1 (NUL) = 13, pad to 16; pose 7 f64 + twist 6 f64 = 104 -> mode at 120.
    let mode_at = 4 + 16 + 104;
    assert_eq!(bytes[mode_at], 1);
    // sequence u64 aligned to 8: 121 -> 128.
    assert_eq!(&bytes[4 + 128..4 + 136], &9u64.to_le_bytes());
    let mut bad = bytes.clone();
    bad[mode_at] = 7;
    assert!(decode::<RobotCommand>(&bad).is_err());
}

#[test]
fn big_endian_payloads_decode_too() {
    let mut be = vec![0x00, 0x00, 0x00, 0x00];
    be.extend(1i32.to_be_bytes());
    be.extend(2u32.to_be_bytes());
    be.extend(1u32.to_be_bytes());
    be.push(0);
    be.extend([0, 0, 0]);
    for v in [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0] {
        be.extend(v.to_be_bytes());
    }
    let msg: WrenchStamped = decode(&be).unwrap();
    assert_eq!(msg.wrench.to_array(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(msg.header.stamp, Time { sec: 1, nanosec: 2 });
}
