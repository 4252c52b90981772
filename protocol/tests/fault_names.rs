//! Fault names are enums: every name unique, each bit its index, names found again by `from_name`, and the
//! `.msg` files list them in bit order (what a ROS 2 or Python reader sees).

use comanip_protocol::msgs::{DriverFault, DriverMode, DriverStatus, SensingFault};

#[test]
fn driver_faults_are_unique_and_in_bit_order() {
    for (i, f) in DriverFault::ALL.iter().enumerate() {
        assert_eq!(f.bit(), 1 << i, "{f:?}");
        assert_eq!(DriverFault::from_name(f.name()), Some(*f));
    }
    let mut names: Vec<_> = DriverFault::ALL.iter().map(|f| f.name()).collect();
    names.dedup();
    assert_eq!(names.len(), DriverFault::ALL.len());
    let flags = DriverFault::ClockReset.bit() | DriverFault::ForceTransient.bit();
    let listed: Vec<_> = DriverFault::in_flags(flags).collect();
    assert_eq!(listed, [DriverFault::ClockReset, DriverFault::ForceTransient]);
    let status = DriverStatus {
        fault_flags: flags,
        ..DriverStatus::default()
    };
    assert!(status.has_fault(DriverFault::ClockReset));
    assert!(!status.has_fault(DriverFault::NoPlan));
    let msg = include_str!("../msg/comanip_msgs/DriverStatus.msg");
    let order: String = msg
        .lines()
        .skip_while(|l| !l.contains("The faults of `faults` as bits"))
        .take_while(|l| l.starts_with('#'))
        .collect::<Vec<_>>()
        .join(" ");
    let mut at = 0;
    for f in DriverFault::ALL {
        let found = order[at..]
            .find(f.name())
            .unwrap_or_else(|| panic!("{} not listed in order", f.name()));
        at += found + f.name().len();
    }
    assert!(msg.contains(&format!("MODE_COMPLIANT={}", DriverMode::Compliant as u8)));
}

#[test]
fn sensing_faults_are_unique_and_in_bit_order() {
    for (i, f) in SensingFault::ALL.iter().enumerate() {
        assert_eq!(f.bit(), 1 << i, "{f:?}");
        assert_eq!(SensingFault::from_name(f.name()), Some(*f));
    }
    let msg = include_str!("../msg/comanip_msgs/SensingStatus.msg");
    let order: String = msg
        .lines()
        .skip_while(|l| !l.contains("The faults of `faults` as bits"))
        .take_while(|l| l.starts_with('#'))
        .collect::<Vec<_>>()
        .join(" ");
    let mut at = 0;
    for f in SensingFault::ALL {
        let found = order[at..]
            .find(f.name())
            .unwrap_or_else(|| panic!("{} not listed in order", f.name()));
        at += found + f.name().len();
    }
}
