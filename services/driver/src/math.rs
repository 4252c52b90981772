//! Small vector and quaternion helpers (quaternions as `[x, y, z, w]`, Hamilton convention, as the sim).

pub(crate) type V3 = [f64; 3];
pub(crate) type Quat = [f64; 4];

pub(crate) fn norm(a: V3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

pub(crate) fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a` scaled down so its norm is at most `limit` (direction kept); whether it was scaled.
pub(crate) fn clamp_norm(a: V3, limit: f64) -> (V3, bool) {
    let n = norm(a);
    if n > limit && n > 0.0 {
        (scale(a, limit / n), true)
    } else {
        (a, false)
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

pub(crate) fn q_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 && n.is_finite() {
        [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

/// The unit quaternion of the rotation vector `w` (axis times angle, rad).
pub(crate) fn q_exp(w: V3) -> Quat {
    let angle = norm(w);
    if angle < 1e-12 {
        return q_normalize([w[0] / 2.0, w[1] / 2.0, w[2] / 2.0, 1.0]);
    }
    let s = (angle / 2.0).sin() / angle;
    [w[0] * s, w[1] * s, w[2] * s, (angle / 2.0).cos()]
}
