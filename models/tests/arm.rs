//! Human arm (eqs. 10, 11, 15): IK/FK round trip, Jacobian and cost gradients vs finite differences.
#![allow(clippy::needless_range_loop)]
use comanip_models::{ArmError, HumanArm};

fn arm() -> HumanArm {
    HumanArm::new([1.5, 0.15, 0.5], 0.45, 0.45).expect("valid arm")
}

/// Points on a grid of the reachable workspace (distance 0.1..0.88 m, all directions).
fn grid() -> Vec<[f64; 3]> {
    let a = arm();
    let mut pts = Vec::new();
    for ir in 0..8 {
        let r = 0.1 + 0.78 * ir as f64 / 7.0;
        for ia in 0..12 {
            let az = std::f64::consts::TAU * ia as f64 / 12.0;
            for ie in 0..7 {
                let el = -1.4 + 2.8 * ie as f64 / 6.0;
                pts.push([
                    a.shoulder[0] + r * el.cos() * az.cos(),
                    a.shoulder[1] + r * el.cos() * az.sin(),
                    a.shoulder[2] + r * el.sin(),
                ]);
            }
        }
    }
    pts
}

#[test]
fn ik_then_fk_returns_the_point_over_the_workspace() {
    let a = arm();
    for p in grid() {
        let q = a.inverse_kinematics(&p).expect("reachable");
        assert_eq!(q[2], 0.0);
        let x = a.forward_kinematics(&q);
        for k in 0..3 {
            assert!((x[k] - p[k]).abs() < 1e-12, "{p:?} -> {x:?}");
        }
    }
    // The straight-down hand (on the shoulder's vertical) also works.
    let below = [a.shoulder[0], a.shoulder[1], a.shoulder[2] - 0.6];
    let x = a.forward_kinematics(&a.inverse_kinematics(&below).expect("reachable"));
    assert!((x[2] - below[2]).abs() < 1e-12 && (x[0] - below[0]).abs() < 1e-12);
}

#[test]
fn out_of_reach_is_an_error_or_a_clamp_never_nan() {
    let a = arm();
    let far = [a.shoulder[0] + 2.0, a.shoulder[1], a.shoulder[2]];
    match a.inverse_kinematics(&far) {
        Err(ArmError::OutOfReach { distance, max, .. }) => {
            assert!((distance - 2.0).abs() < 1e-12 && (max - 0.9).abs() < 1e-12)
        }
        other => panic!("expected OutOfReach, got {other:?}"),
    }
    assert!(a.inverse_kinematics(&[f64::NAN, 0.0, 0.0]).is_err());
    let (q, clamped) = a.inverse_kinematics_clamped(&far);
    assert!(clamped && q.iter().all(|v| v.is_finite()));
    let x = a.forward_kinematics(&q);
    let r =
        ((x[0] - a.shoulder[0]).powi(2) + (x[1] - a.shoulder[1]).powi(2) + (x[2] - a.shoulder[2]).powi(2))
            .sqrt();
    assert!((r - 0.899).abs() < 1e-9, "{r}");
    assert!(x[1] - a.shoulder[1] < 1e-9 && x[0] > a.shoulder[0]);
    let (q0, c0) = a.inverse_kinematics_clamped(&a.shoulder);
    assert!(c0 && q0.iter().all(|v| v.is_finite()));
    assert!(HumanArm::new([0.0; 3], -1.0, 0.4).is_err());
}

#[test]
fn jacobian_matches_finite_differences() {
    let a = arm();
    let h = 1e-7;
    for q in [
        [0.3, -0.4, 0.2, 1.1],
        [2.0, 0.7, -0.5, 0.4],
        [-1.0, 0.1, 0.0, 2.5],
    ] {
        let j = a.jacobian(&q);
        for k in 0..4 {
            let mut qp = q;
            qp[k] += h;
            let (x0, x1) = (a.forward_kinematics(&q), a.forward_kinematics(&qp));
            for r in 0..3 {
                let fd = (x1[r] - x0[r]) / h;
                assert!(
                    (fd - j[r][k]).abs() < 1e-6,
                    "q {q:?} r {r} k {k}: {fd} vs {}",
                    j[r][k]
                );
            }
        }
    }
}

#[test]
fn torque_is_jt_f_and_ergonomic_gradients_match_finite_differences() {
    let a = arm();
    let w = [1.0, 2.0, 0.5, 3.0];
    let mut checked = 0;
    for p in grid().into_iter().step_by(7) {
        let r = ((p[0] - a.shoulder[0]).powi(2) + (p[1] - a.shoulder[1]).powi(2)).sqrt();
        if r < 0.05 {
            continue; // hand over the shoulder: q1 singular
        }
        let dist = ((p[0] - a.shoulder[0]).powi(2)
            + (p[1] - a.shoulder[1]).powi(2)
            + (p[2] - a.shoulder[2]).powi(2))
        .sqrt();
        if dist > 0.86 {
            continue; // near the straight arm the IK derivative blows up
        }
        let f = [10.0, -5.0, 20.0];
        let c = a.ergonomic_cost(&p, &f, &w).expect("reachable");
        let q = a.inverse_kinematics(&p).expect("reachable");
        let tj = a.torque_jacobians(&q, &f);
        let jm = a.jacobian(&q);
        for k in 0..4 {
            let t: f64 = (0..3).map(|r| jm[r][k] * f[r]).sum();
            assert!((t - c.torque[k]).abs() < 1e-12);
        }
        let h = 1e-6;
        for d in 0..3 {
            let mut pp = p;
            pp[d] += h;
            let mut pm = p;
            pm[d] -= h;
            let cp = a.ergonomic_cost(&pp, &f, &w).expect("reachable").value;
            let cm = a.ergonomic_cost(&pm, &f, &w).expect("reachable").value;
            let fd = (cp - cm) / (2.0 * h);
            assert!(
                (fd - c.grad_position[d]).abs() < 1e-4 * (1.0 + fd.abs()),
                "p {p:?} d {d}: {fd} vs {}",
                c.grad_position[d]
            );
            // Torque position Jacobian.
            let qp = a.inverse_kinematics(&pp).expect("reachable");
            let qm = a.inverse_kinematics(&pm).expect("reachable");
            let (tp, tm) = (a.joint_torques(&qp, &f), a.joint_torques(&qm, &f));
            for k in 0..4 {
                let fdt = (tp[k] - tm[k]) / (2.0 * h);
                assert!((fdt - tj.wrt_position[k][d]).abs() < 1e-4 * (1.0 + fdt.abs()));
            }
            let mut fp = f;
            fp[d] += 1e-4;
            let cf = a.ergonomic_cost(&p, &fp, &w).expect("reachable").value;
            let fdf = (cf - c.value) / 1e-4;
            assert!((fdf - c.grad_force[d]).abs() < 1e-3 * (1.0 + fdf.abs()));
        }
        checked += 1;
    }
    assert!(checked > 30, "{checked}");
}

#[test]
fn manipulability_and_ellipsoid_agree() {
    let a = arm();
    let q = [0.2, -0.3, 0.0, 1.2];
    let e = a.manipulability_ellipsoid(&q);
    let m = a.manipulability(&q);
    assert!((e.axes[0] * e.axes[1] * e.axes[2] - m).abs() < 1e-10 * m.max(1e-12));
    assert!(e.axes[0] >= e.axes[1] && e.axes[1] >= e.axes[2]);
    // Directions are orthonormal eigenvectors of J J^T.
    let j = a.jacobian(&q);
    for k in 0..3 {
        let d = e.directions[k];
        let mut jjtd = [0.0; 3];
        for r in 0..3 {
            for c in 0..3 {
                let jjt: f64 = (0..4).map(|i| j[r][i] * j[c][i]).sum();
                jjtd[r] += jjt * d[c];
            }
        }
        for r in 0..3 {
            assert!((jjtd[r] - e.axes[k].powi(2) * d[r]).abs() < 1e-10);
        }
    }
    // A straight arm is singular: one axis vanishes.
    let straight = a.manipulability(&[0.3, 0.2, 0.0, 0.0]);
    assert!(straight < 1e-9, "{straight}");
}
