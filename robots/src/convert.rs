//! Pure conversions between Franka's column-major homogeneous matrices and wrenches and the contract's poses,
//! twists and wrenches, and the Jacobian's pseudo-inverse. No I/O, no allocation.

use nalgebra::{SMatrix, SVector};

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

/// `R^T v` for the rotation part of a column-major transform (a base-frame vector in the transform's frame).
pub fn rotate_back(m: &[f64; 16], v: [f64; 3]) -> [f64; 3] {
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

/// The pseudo-inverse `J^+` of the column-major 6x7 zero Jacobian, damped (`J^T (J J^T + l^2 I)^-1`, `l` =
/// 1e-3) so it stays bounded at a singularity. Joint rates from a twist: `dq = J^+ v`. None when `J J^T` cannot be
/// inverted (a non-finite Jacobian).
pub fn pseudo_inverse(zero_jacobian: &[f64; 42]) -> Option<SMatrix<f64, 7, 6>> {
    let j = SMatrix::<f64, 6, 7>::from_column_slice(zero_jacobian);
    let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * 1e-6;
    let inverse = jjt.try_inverse()?;
    let pinv = j.transpose() * inverse;
    pinv.iter().all(|v| v.is_finite()).then_some(pinv)
}

/// The largest row norm over the joints of `J^+`'s translational columns (rad/m) and of its rotational ones
/// (rad/rad): a joint's rate is at most `linear |v| + angular |w|`.
pub fn joint_gains(pinv: &SMatrix<f64, 7, 6>) -> (f64, f64) {
    let mut gains = (0.0f64, 0.0f64);
    for row in pinv.row_iter() {
        let lin = (row[0] * row[0] + row[1] * row[1] + row[2] * row[2]).sqrt();
        let ang = (row[3] * row[3] + row[4] * row[4] + row[5] * row[5]).sqrt();
        gains = (gains.0.max(lin), gains.1.max(ang));
    }
    gains
}

/// `J^+ x` for a Cartesian rate `x` (linear then angular): the largest joint rate's magnitude and its joint
/// (1..7).
pub fn largest_joint_rate(pinv: &SMatrix<f64, 7, 6>, x: &[f64; 6]) -> (f64, u8) {
    let q = pinv * SVector::<f64, 6>::from_column_slice(x);
    q.iter().enumerate().fold((0.0, 0), |(m, j), (i, v)| {
        if v.abs() > m {
            (v.abs(), i as u8 + 1)
        } else {
            (m, j)
        }
    })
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

    #[test]
    fn the_pseudo_inverse_maps_a_twist_back_to_the_joint_rates() {
        // A redundant arm's Jacobian: the minimum-norm joint rates realise the twist exactly.
        let mut j = [0.0; 42];
        for (k, v) in j.iter_mut().enumerate() {
            *v = ((k * 7919) % 13) as f64 / 13.0 - 0.5 + if k % 7 == 0 { 1.0 } else { 0.0 };
        }
        let pinv = pseudo_inverse(&j).expect("full rank");
        let x = [0.1, -0.2, 0.05, 0.3, 0.0, -0.1];
        let q: [f64; 7] = std::array::from_fn(|r| (0..6).map(|c| pinv[(r, c)] * x[c]).sum());
        let back = twist(&j, &q);
        assert!(close(&back, &x, 1e-5), "{back:?}");
        let (largest, joint) = largest_joint_rate(&pinv, &x);
        let abs_max = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((largest - abs_max).abs() < 1e-12 && (1..=7).contains(&joint));
        let (lin, ang) = joint_gains(&pinv);
        let lin_norm = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
        let ang_norm = (x[3] * x[3] + x[4] * x[4] + x[5] * x[5]).sqrt();
        assert!(
            largest <= lin * lin_norm + ang * ang_norm + 1e-12,
            "the gains bound every joint"
        );
        assert!(pseudo_inverse(&[f64::NAN; 42]).is_none());
    }
}
