//! Small vector and quaternion helpers (quaternions as `[x, y, z, w]`, Hamilton convention).

pub(crate) type V3 = [f64; 3];
pub(crate) type Quat = [f64; 4];

pub(crate) const IDENTITY: Quat = [0.0, 0.0, 0.0, 1.0];

pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// `a` scaled down so its norm is at most `limit` (direction kept).
pub(crate) fn clamp_norm(a: V3, limit: f64) -> V3 {
    let n = norm(a);
    if n > limit && n > 0.0 {
        scale(a, limit / n)
    } else {
        a
    }
}

pub(crate) fn q_mul(a: Quat, b: Quat) -> Quat {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

pub(crate) fn q_conj(q: Quat) -> Quat {
    [-q[0], -q[1], -q[2], q[3]]
}

pub(crate) fn q_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        IDENTITY
    }
}

/// Rotates `v` by the unit quaternion `q`.
pub(crate) fn rotate(q: Quat, v: V3) -> V3 {
    let u = [q[0], q[1], q[2]];
    let t = scale(cross(u, v), 2.0);
    add(add(v, scale(t, q[3])), cross(u, t))
}

/// Rotates `v` by the inverse of `q` (world to body frame).
pub(crate) fn rotate_inv(q: Quat, v: V3) -> V3 {
    rotate(q_conj(q), v)
}

/// Rotation vector (axis times angle, shortest way) of the unit quaternion `q`.
pub(crate) fn q_log(q: Quat) -> V3 {
    let q = if q[3] < 0.0 {
        [-q[0], -q[1], -q[2], -q[3]]
    } else {
        q
    };
    let s = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
    if s < 1e-12 {
        return [2.0 * q[0], 2.0 * q[1], 2.0 * q[2]];
    }
    let angle = 2.0 * s.atan2(q[3]);
    scale([q[0], q[1], q[2]], angle / s)
}

/// Unit quaternion of the rotation vector `r`.
pub(crate) fn q_exp(r: V3) -> Quat {
    let angle = norm(r);
    if angle < 1e-12 {
        return q_normalize([r[0] * 0.5, r[1] * 0.5, r[2] * 0.5, 1.0]);
    }
    let s = (angle * 0.5).sin() / angle;
    [r[0] * s, r[1] * s, r[2] * s, (angle * 0.5).cos()]
}

/// Quaternion turning the +z axis onto the unit vector `n`.
pub(crate) fn q_from_z_to(n: V3) -> Quat {
    let z = [0.0, 0.0, 1.0];
    let c = dot(z, n);
    if c < -1.0 + 1e-12 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let axis = cross(z, n);
    q_normalize([axis[0], axis[1], axis[2], 1.0 + c])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_exp_round_trip_and_rotation() {
        let r = [0.3, -0.2, 0.5];
        let q = q_exp(r);
        let back = q_log(q);
        for i in 0..3 {
            assert!((back[i] - r[i]).abs() < 1e-12);
        }
        let qz = q_exp([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let v = rotate(qz, [1.0, 0.0, 0.0]);
        assert!((v[1] - 1.0).abs() < 1e-12 && v[0].abs() < 1e-12);
        let n = [0.0, 1.0, 0.0];
        let q = q_from_z_to(n);
        let v = rotate(q, [0.0, 0.0, 1.0]);
        assert!((v[1] - 1.0).abs() < 1e-12);
        let w = rotate_inv(q, v);
        assert!((w[2] - 1.0).abs() < 1e-12);
    }
}
