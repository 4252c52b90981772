//! Pure conversions between Franka's column-major homogeneous matrices and wrenches and the contract's poses,
//! twists and wrenches. No I/O.

/// Position and orientation `[x, y, z, w]` of a column-major 4x4 homogeneous transform (`O_T_EE`).
pub fn pose_from_matrix(m: &[f64; 16]) -> ([f64; 3], [f64; 4]) {
    let r = |row: usize, col: usize| m[col * 4 + row];
    let (m00, m11, m22) = (r(0, 0), r(1, 1), r(2, 2));
    let trace = m00 + m11 + m22;
    // Shepperd's method: the largest of w, x, y, z first, for accuracy near 180 degrees.
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            (r(2, 1) - r(1, 2)) / s,
            (r(0, 2) - r(2, 0)) / s,
            (r(1, 0) - r(0, 1)) / s,
            0.25 * s,
        ]
    } else if m00 > m11 && m00 > m22 {
        let s = (1.0 + m00 - m11 - m22).sqrt() * 2.0;
        [
            0.25 * s,
            (r(0, 1) + r(1, 0)) / s,
            (r(0, 2) + r(2, 0)) / s,
            (r(2, 1) - r(1, 2)) / s,
        ]
    } else if m11 > m22 {
        let s = (1.0 + m11 - m00 - m22).sqrt() * 2.0;
        [
            (r(0, 1) + r(1, 0)) / s,
            0.25 * s,
            (r(1, 2) + r(2, 1)) / s,
            (r(0, 2) - r(2, 0)) / s,
        ]
    } else {
        let s = (1.0 + m22 - m00 - m11).sqrt() * 2.0;
        [
            (r(0, 2) + r(2, 0)) / s,
            (r(1, 2) + r(2, 1)) / s,
            0.25 * s,
            (r(1, 0) - r(0, 1)) / s,
        ]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let q = if n > 0.0 {
        q.map(|v| v / n)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    };
    ([m[12], m[13], m[14]], q)
}

/// The column-major 4x4 homogeneous transform of a position and orientation `[x, y, z, w]` (normalised here).
pub fn matrix_from_pose(position: [f64; 3], orientation: [f64; 4]) -> [f64; 16] {
    let n = orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [x, y, z, w] = if n > 0.0 {
        orientation.map(|v| v / n)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    };
    let rows = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let mut m = [0.0; 16];
    for (row, values) in rows.iter().enumerate() {
        for (col, &v) in values.iter().enumerate() {
            m[col * 4 + row] = v;
        }
    }
    m[12] = position[0];
    m[13] = position[1];
    m[14] = position[2];
    m[15] = 1.0;
    m
}

/// `R^T v` for the rotation part of a column-major transform.
fn rotate_back(m: &[f64; 16], v: [f64; 3]) -> [f64; 3] {
    // Column c of R is m[4c..4c+3]; (R^T v)_c = column_c . v.
    std::array::from_fn(|c| m[c * 4] * v[0] + m[c * 4 + 1] * v[1] + m[c * 4 + 2] * v[2])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Franka's external wrench estimate as `ft/raw` wants it: the wrench the environment applies to the tool, in the
/// end-effector frame `EE` (the frame of `robot/state`'s pose), torque about the EE origin.
///
/// `o_f_ext_hat_k` is `O_F_ext_hat_K`: the wrench at the stiffness frame K, expressed in the base frame O;
/// `sign` turns Franka's convention into the tool's (see `franka.external_wrench_sign`). `o_t_ee` rotates it into
/// EE; `ee_t_k` (column-major, `EE_T_K`) places K in EE, so the torque is moved from K to the EE origin:
/// `t_EE = t_K + p_K x f`.
pub fn wrench_in_ee(o_f_ext_hat_k: &[f64; 6], o_t_ee: &[f64; 16], ee_t_k: &[f64; 16], sign: f64) -> [f64; 6] {
    let f = rotate_back(o_t_ee, [o_f_ext_hat_k[0], o_f_ext_hat_k[1], o_f_ext_hat_k[2]]).map(|v| sign * v);
    let t_k = rotate_back(o_t_ee, [o_f_ext_hat_k[3], o_f_ext_hat_k[4], o_f_ext_hat_k[5]]).map(|v| sign * v);
    let p_k = [ee_t_k[12], ee_t_k[13], ee_t_k[14]];
    let moment = cross(p_k, f);
    [
        f[0],
        f[1],
        f[2],
        t_k[0] + moment[0],
        t_k[1] + moment[1],
        t_k[2] + moment[2],
    ]
}

/// The end-effector twist `J dq` (linear then angular, base frame) from the column-major 6x7 zero Jacobian.
pub fn twist(zero_jacobian: &[f64; 42], dq: &[f64; 7]) -> [f64; 6] {
    std::array::from_fn(|row| (0..7).map(|col| zero_jacobian[col * 6 + row] * dq[col]).sum())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn a_pose_survives_the_matrix_round_trip() {
        for q in [
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0], // 180 degrees about x: the EE of a Franka pointing down
            [0.3, -0.2, 0.9, 0.1],
            [0.0, 0.6, 0.8, 0.0],
        ] {
            let n = q.iter().map(|v: &f64| v * v).sum::<f64>().sqrt();
            let q = q.map(|v| v / n);
            let m = matrix_from_pose([0.3, -0.1, 0.5], q);
            let (p, back) = pose_from_matrix(&m);
            let same = close(&back, &q, 1e-9) || close(&back, &q.map(|v| -v), 1e-9);
            assert!(same && close(&p, &[0.3, -0.1, 0.5], 1e-15), "{q:?} -> {back:?}");
        }
    }

    #[test]
    fn the_wrench_estimate_is_rotated_into_ee_with_the_torque_moved_from_k() {
        // EE pointing down (180 degrees about x): base +z is EE -z, base +y is EE -y.
        let o_t_ee = matrix_from_pose([0.3, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0]);
        let identity = matrix_from_pose([0.0; 3], [0.0, 0.0, 0.0, 1.0]);
        // Franka reports the robot pushing down with 10 N (+z in its convention is the robot's wrench): the
        // environment pushes the tool up, base +z, which is EE -z.
        let w = wrench_in_ee(&[0.0, 0.0, -10.0, 0.0, 0.0, 0.0], &o_t_ee, &identity, -1.0);
        assert!(close(&w, &[0.0, 0.0, -10.0, 0.0, 0.0, 0.0], 1e-12), "{w:?}");
        // K 10 cm out along EE z: a 5 N force along EE x at K is a torque of 0.5 N m about EE y at the EE origin.
        let ee_t_k = matrix_from_pose([0.0, 0.0, 0.1], [0.0, 0.0, 0.0, 1.0]);
        let w = wrench_in_ee(&[5.0, 0.0, 0.0, 0.0, 0.0, 0.0], &identity, &ee_t_k, 1.0);
        assert!(close(&w, &[5.0, 0.0, 0.0, 0.0, 0.5, 0.0], 1e-12), "{w:?}");
    }

    #[test]
    fn the_twist_is_the_jacobian_times_the_joint_velocities() {
        let mut j = [0.0; 42];
        j[0] = 1.0; // joint 1 moves x
        j[6 + 5] = 2.0; // joint 2 turns about z
        let t = twist(&j, &[0.1, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(close(&t, &[0.1, 0.0, 0.0, 0.0, 0.0, 0.4], 1e-15));
    }
}
