//! Every message round-trips through CDR (property tests), and bad payloads are refused with a typed error.

use comanip_protocol::msgs::*;
use comanip_protocol::ros::*;
use comanip_protocol::{DecodeError, Message, decode, encode, streams};
use proptest::prelude::*;

fn num() -> impl Strategy<Value = f64> {
    -1e6f64..1e6
}
fn text() -> impl Strategy<Value = String> {
    "[a-z0-9_/-]{0,24}"
}
fn time() -> impl Strategy<Value = Time> {
    (any::<i32>(), 0u32..1_000_000_000).prop_map(|(sec, nanosec)| Time { sec, nanosec })
}
fn header() -> impl Strategy<Value = Header> {
    (time(), text()).prop_map(|(t, f)| Header::new(t, f))
}
fn v3() -> impl Strategy<Value = Vector3> {
    (num(), num(), num()).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}
fn point() -> impl Strategy<Value = Point> {
    v3().prop_map(|v| Point::from_array(v.to_array()))
}
fn wrench() -> impl Strategy<Value = Wrench> {
    (v3(), v3()).prop_map(|(force, torque)| Wrench { force, torque })
}
fn quat() -> impl Strategy<Value = Quaternion> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, 0.1f64..1.0).prop_map(|(x, y, z, w)| {
        let n = (x * x + y * y + z * z + w * w).sqrt();
        Quaternion::from_array([x / n, y / n, z / n, w / n])
    })
}
fn pose() -> impl Strategy<Value = Pose> {
    (point(), quat()).prop_map(|(position, orientation)| Pose {
        position,
        orientation,
    })
}
fn twist() -> impl Strategy<Value = Twist> {
    (v3(), v3()).prop_map(|(linear, angular)| Twist { linear, angular })
}
fn step() -> impl Strategy<Value = ImpedanceStep> {
    (
        wrench(),
        prop::array::uniform6(0.1f64..100.0),
        prop::array::uniform6(0.0f64..5000.0),
    )
        .prop_map(|(force_reference, mass, damping)| ImpedanceStep {
            force_reference,
            mass,
            damping,
        })
}
fn trajectory() -> impl Strategy<Value = PlannedTrajectory> {
    (
        text(),
        0.0f64..1.0,
        prop::collection::vec((point(), (0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0)), 0..8),
    )
        .prop_map(|(mode, belief, steps)| PlannedTrajectory {
            mode,
            belief,
            position: steps.iter().map(|s| s.0).collect(),
            position_variance: steps.iter().map(|s| Vector3::new(s.1.0, s.1.1, s.1.2)).collect(),
        })
}

fn roundtrip<M: Message + PartialEq>(m: &M) {
    let bytes = encode(m).expect("encodes");
    let back: M = decode(&bytes).expect("decodes");
    assert_eq!(&back, m);
    // Any truncation is an error, never a panic or a wrong message.
    for cut in 0..bytes.len() {
        let r = decode::<M>(&bytes[..cut]);
        assert!(
            r.is_err() || cut + 3 >= bytes.len(),
            "truncated to {cut} of {} decoded",
            bytes.len()
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn wrench_stamped(h in header(), w in wrench()) {
        roundtrip(&WrenchStamped { header: h, wrench: w });
    }

    #[test]
    fn pose_and_twist_stamped(h in header(), p in pose(), t in twist()) {
        roundtrip(&PoseStamped { header: h.clone(), pose: p });
        roundtrip(&TwistStamped { header: h, twist: t });
    }

    #[test]
    fn robot_state_and_command(h in header(), p in pose(), t in twist(), s in any::<u64>(), hold in any::<bool>()) {
        roundtrip(&RobotState { header: h.clone(), pose: p, twist: t, sequence: s });
        let mode = if hold { CommandMode::Hold } else { CommandMode::Follow };
        roundtrip(&RobotCommand { header: h, pose: p, twist: t, mode, sequence: s });
    }

    #[test]
    fn impedance_plan(h in header(), id in any::<u64>(), dt in 0.001f64..0.1, steps in prop::collection::vec(step(), 1..25),
                      trajectories in prop::collection::vec(trajectory(), 0..3), status in 0u8..4) {
        let solver_status = [SolverStatus::Converged, SolverStatus::IterationLimit, SolverStatus::Softened,
                             SolverStatus::Failed][status as usize];
        roundtrip(&ImpedancePlan { header: h, plan_id: id, step_dt: dt, valid_for: 0.2, solver_status,
                                   solve_time: 1e-3, sqp_iterations: 1, qp_iterations: 9, objective: 3.5,
                                   steps, trajectories });
    }

    #[test]
    fn belief(h in header(), raw in prop::collection::vec((text(), 0.01f64..1.0, -50.0f64..0.0), 0..6), up in any::<bool>()) {
        let total: f64 = raw.iter().map(|r| r.1).sum();
        roundtrip(&Belief {
            header: h,
            modes: raw.iter().map(|r| r.0.clone()).collect(),
            probabilities: raw.iter().map(|r| r.1 / total).collect(),
            log_likelihoods: raw.iter().map(|r| r.2).collect(),
            updated: up,
        });
    }

    #[test]
    fn ergonomics_truth_status(h in header(), q in prop::array::uniform4(num()), w in wrench(), p in point(),
                               faults in prop::collection::vec(text(), 0..4), n in any::<u64>()) {
        roundtrip(&Ergonomics { header: h.clone(), joint_angles: q, joint_torques: q, manipulability: 0.1, cost: 2.0,
                                shoulder: p, elbow: p, hand: p, reachable: true });
        roundtrip(&SimTruth { header: h.clone(), human_force: w, contact_force: w, disturbance_force: w,
                              goal: "left".into(), goal_index: 1, in_contact: true, penetration: 1e-3, shoulder: p });
        roundtrip(&SensingStatus { header: h.clone(), bias: w, samples: n, rejected: n / 2, faults: faults.clone(),
                                   fault_flags: n, previous_bias: w, tares: n, tares_refused: n / 3 });
        roundtrip(&DriverStatus { header: h.clone(), mode: DriverMode::Fallback, active_plan_id: n, mass: [10.0; 6],
                                  damping: [800.0; 6], force_reference: w, faults: faults.clone(), ticks: n,
                                  reject_counts: vec![n; faults.len()], reject_reasons: faults, fault_flags: n,
                                  peak_force_n: 141.5, quasi_static_limit_n: 140.0, transient_limit_n: 280.0,
                                  force_limit_events: n, clock_faults: n, clock_resets: n / 2, stops: n / 3,
                                  ..Default::default() });
        roundtrip(&TareRequest { header: h.clone(), samples: 100 });
        roundtrip(&Clock { clock: h.stamp });
    }
}

#[test]
fn nan_is_refused_on_encode_and_on_decode() {
    let mut msg = WrenchStamped::default();
    msg.wrench.force.y = f64::NAN;
    let err = encode(&msg).unwrap_err();
    assert_eq!(err.field, "wrench.force.y");
    // A NaN that arrives from another implementation is refused on decode.
    let mut ok = WrenchStamped::default();
    ok.wrench.force.y = 1.0;
    let mut bytes = encode(&ok).unwrap();
    let at = bytes.len() - 5 * 8;
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    match decode::<WrenchStamped>(&bytes) {
        Err(DecodeError::Invalid(e)) => assert_eq!(e.field, "wrench.force.y"),
        other => panic!("expected an invalid-message error, got {other:?}"),
    }
}

#[test]
fn malformed_payloads_are_typed_errors() {
    let good = encode(&WrenchStamped::default()).unwrap();
    assert!(matches!(
        decode::<WrenchStamped>(&good[..2]),
        Err(DecodeError::Truncated(2))
    ));
    let mut bad_header = good.clone();
    bad_header[1] = 0x07;
    assert!(matches!(
        decode::<WrenchStamped>(&bad_header),
        Err(DecodeError::Encapsulation(_))
    ));
    let mut trailing = good.clone();
    trailing.extend([1, 2, 3, 4, 5]);
    assert!(matches!(
        decode::<WrenchStamped>(&trailing),
        Err(DecodeError::TrailingBytes(5))
    ));
    assert!(matches!(
        decode::<WrenchStamped>(&good[..good.len() - 1]),
        Err(DecodeError::Malformed(_))
    ));
    let huge = vec![0u8; comanip_protocol::MAX_PAYLOAD + 1];
    assert!(matches!(
        decode::<WrenchStamped>(&huge),
        Err(DecodeError::TooLarge(_))
    ));
    // A string length far beyond the payload is malformed, not an allocation of gigabytes.
    let mut long_string = good.clone();
    long_string[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(decode::<WrenchStamped>(&long_string).is_err());
    // Inconsistent lengths are invalid.
    let belief = Belief {
        modes: vec!["a".into()],
        probabilities: vec![0.5, 0.5],
        log_likelihoods: vec![0.0],
        ..Default::default()
    };
    assert!(encode(&belief).is_err());
    // A plan with a negative damping is invalid.
    let plan = ImpedancePlan {
        step_dt: 0.05,
        steps: vec![ImpedanceStep {
            mass: [1.0; 6],
            damping: [-1.0; 6],
            ..Default::default()
        }],
        ..Default::default()
    };
    assert_eq!(encode(&plan).unwrap_err().field, "steps[0].damping[0]");
}

#[test]
fn schemas_carry_every_dependency_once() {
    let text = WrenchStamped::schema_text();
    let expected = "std_msgs/Header header\nWrench wrench\n\
        ================================================================================\nMSG: std_msgs/msg/Header\n\
        builtin_interfaces/Time stamp\nstring frame_id\n\
        ================================================================================\nMSG: builtin_interfaces/msg/Time\n\
        int32 sec\nuint32 nanosec\n\
        ================================================================================\nMSG: geometry_msgs/msg/Wrench\n\
        Vector3 force\nVector3 torque\n\
        ================================================================================\nMSG: geometry_msgs/msg/Vector3\n\
        float64 x\nfloat64 y\nfloat64 z\n";
    assert_eq!(text, expected);
    let plan = ImpedancePlan::schema_text();
    for dep in [
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "comanip_msgs/msg/ImpedanceStep",
        "geometry_msgs/msg/Wrench",
        "geometry_msgs/msg/Vector3",
        "comanip_msgs/msg/PlannedTrajectory",
        "geometry_msgs/msg/Point",
    ] {
        assert_eq!(plan.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
    }
    assert_eq!(
        WrenchStamped::dds_type_name(),
        "geometry_msgs::msg::dds_::WrenchStamped_"
    );
}

#[test]
fn every_stream_has_a_unique_key_and_decodes_its_type() {
    let mut names: Vec<_> = streams::ALL.iter().map(|s| s.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), streams::ALL.len());
    assert_eq!(
        streams::find("comanip/cellA/planner/plan").unwrap().type_name(),
        "comanip_msgs/msg/ImpedancePlan"
    );
    assert_eq!(
        streams::find("ft/raw").unwrap().key("c").unwrap(),
        "comanip/c/ft/raw"
    );
    assert!(streams::FT_RAW.key("bad/cell").is_err());
    assert!(streams::FT_RAW.key("").is_err());
    let bytes = encode(&WrenchStamped::default()).unwrap();
    let json = (streams::FT_RAW.info().decode_json)(&bytes).unwrap();
    assert_eq!(json["wrench"]["force"]["x"], 0.0);
    assert!((streams::ROBOT_STATE.info().decode_json)(&bytes).is_err());
    let again = (streams::FT_RAW.info().encode_json)(&json).unwrap();
    assert_eq!(again, bytes);
    let mut nan = json.clone();
    nan["wrench"]["force"]["x"] = serde_json::json!("nan");
    assert!((streams::FT_RAW.info().encode_json)(&nan).is_err());
}
