//! Human arm kinematics and the ergonomic cost (paper section 3.3 and 4.2.2, eqs. 10, 11, 15).
//!
//! A 4-DOF arm: three shoulder rotations `q1..q3` and the elbow `q4`, upper arm `l1`, forearm `l2`, shoulder at
//! `x_sh`. Forward kinematics (eq. 10):
//!
//! ```text
//! x_H = x_sh + Rz(q1) Ry(q2) Rx(q3) (l1 e_x + l2 Ry(q4) e_x)
//! ```
//!
//! `q1` is the azimuth about the vertical, `q2` the elevation (positive lowers the arm), `q3` the rotation about
//! the upper arm and `q4` the elbow flexion. With `q3 = 0` (the paper's simplification) the arm lies in the
//! vertical plane through the shoulder and the hand, and the inverse kinematics has the closed form of a planar
//! two-link arm; the elbow is taken as `q4 in [0, pi]`. A hand farther than `l1 + l2` or nearer than
//! `|l1 - l2|` is out of reach: [`HumanArm::inverse_kinematics`] returns [`ArmError::OutOfReach`],
//! [`HumanArm::inverse_kinematics_clamped`] projects the point radially onto the reachable shell.
//!
//! Joint torques are `tau = J^T f` (eq. 11, `J` the 3x4 position Jacobian) and the ergonomic cost is
//! `tau^T Q tau` (eq. 15) with diagonal `Q`.
// Index loops mirror the matrix formulas of the paper; iterator chains would hide them.
#![allow(clippy::needless_range_loop)]

/// Errors of the arm model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// The hand is out of reach of the arm (distance from the shoulder in m).
    #[error("hand at {distance:.3} m from the shoulder is out of reach ({min:.3}..{max:.3} m)")]
    OutOfReach {
        /// Distance from the shoulder to the hand.
        distance: f64,
        /// Smallest reachable distance `|l1 - l2|`.
        min: f64,
        /// Largest reachable distance `l1 + l2`.
        max: f64,
    },
    /// A parameter is invalid.
    #[error("arm parameter `{field}` = {value} must be {range}")]
    Parameter {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        range: &'static str,
    },
}

/// The human arm model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HumanArm {
    /// Shoulder position in the robot base frame (m).
    pub shoulder: [f64; 3],
    /// Upper arm length `l1` (m), 0.45 by default.
    pub upper_arm: f64,
    /// Forearm length `l2` (m), 0.45 by default.
    pub forearm: f64,
}

impl Default for HumanArm {
    fn default() -> Self {
        Self {
            shoulder: [1.5, 0.15, 0.5],
            upper_arm: 0.45,
            forearm: 0.45,
        }
    }
}

/// The manipulability ellipsoid `{J J^T}`: semi-axes (sqrt of the eigenvalues, descending) and unit directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    /// Semi-axis lengths (m/rad), descending.
    pub axes: [f64; 3],
    /// `directions[k]` is the unit direction of `axes[k]`.
    pub directions: [[f64; 3]; 3],
}

/// Joint torques and their derivatives with respect to the hand position and the hand force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueJacobians {
    /// `tau = J^T f` (N m), eq. 11.
    pub torque: [f64; 4],
    /// `d tau / d x_H` (4x3), through the inverse kinematics with `q3 = 0`.
    pub wrt_position: [[f64; 3]; 4],
    /// `d tau / d f = J^T` (4x3).
    pub wrt_force: [[f64; 3]; 4],
}

/// The ergonomic cost of eq. 15 with its gradients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErgonomicCost {
    /// `tau^T Q tau`.
    pub value: f64,
    /// The joint torques.
    pub torque: [f64; 4],
    /// d cost / d hand position.
    pub grad_position: [f64; 3],
    /// d cost / d hand force.
    pub grad_force: [f64; 3],
}

type V3 = [f64; 3];

fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn scale(a: &V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// The joint axes (world frame) and the rotation of the upper arm frame.
struct Frames {
    /// Joint axes a1..a4.
    axes: [V3; 4],
    /// Hand relative to the shoulder.
    p: V3,
}

impl HumanArm {
    /// An arm with the given shoulder and segment lengths; lengths must be positive and finite.
    pub fn new(shoulder: [f64; 3], upper_arm: f64, forearm: f64) -> Result<Self, ArmError> {
        for (field, v) in [("upper_arm", upper_arm), ("forearm", forearm)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ArmError::Parameter {
                    field,
                    value: v,
                    range: "> 0 m and finite",
                });
            }
        }
        for v in shoulder {
            if !v.is_finite() {
                return Err(ArmError::Parameter {
                    field: "shoulder",
                    value: v,
                    range: "finite",
                });
            }
        }
        Ok(Self {
            shoulder,
            upper_arm,
            forearm,
        })
    }

    /// Smallest and largest reachable shoulder-hand distance.
    pub fn reach(&self) -> (f64, f64) {
        (
            (self.upper_arm - self.forearm).abs(),
            self.upper_arm + self.forearm,
        )
    }

    fn frames(&self, q: &[f64; 4]) -> Frames {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        let (s4, c4) = q[3].sin_cos();
        // R = Rz(q1) Ry(q2) Rx(q3), columns are the rotated unit vectors.
        let rz = [[c1, -s1, 0.0], [s1, c1, 0.0], [0.0, 0.0, 1.0]];
        let ry = [[c2, 0.0, s2], [0.0, 1.0, 0.0], [-s2, 0.0, c2]];
        let rx = [[1.0, 0.0, 0.0], [0.0, c3, -s3], [0.0, s3, c3]];
        let rzy = mat_mul(&rz, &ry);
        let r = mat_mul(&rzy, &rx);
        let w = [self.upper_arm + self.forearm * c4, 0.0, -self.forearm * s4];
        let p = mat_vec(&r, &w);
        let a1 = [0.0, 0.0, 1.0];
        let a2 = [rz[0][1], rz[1][1], rz[2][1]];
        let a3 = [rzy[0][0], rzy[1][0], rzy[2][0]];
        let a4 = [r[0][1], r[1][1], r[2][1]];
        Frames {
            axes: [a1, a2, a3, a4],
            p,
        }
    }

    /// Forward kinematics, eq. 10: the hand position for joint angles `q` (rad).
    pub fn forward_kinematics(&self, q: &[f64; 4]) -> [f64; 3] {
        let f = self.frames(q);
        [
            self.shoulder[0] + f.p[0],
            self.shoulder[1] + f.p[1],
            self.shoulder[2] + f.p[2],
        ]
    }

    /// The 3x4 position Jacobian `J_H(q)` of eq. 11 (`jacobian[row][joint]`).
    pub fn jacobian(&self, q: &[f64; 4]) -> [[f64; 4]; 3] {
        let f = self.frames(q);
        let elbow = scale(&f.axes[2], self.upper_arm);
        let cols = [
            cross(&f.axes[0], &f.p),
            cross(&f.axes[1], &f.p),
            cross(&f.axes[2], &f.p),
            cross(&f.axes[3], &sub(&f.p, &elbow)),
        ];
        let mut j = [[0.0; 4]; 3];
        for (k, c) in cols.iter().enumerate() {
            for r in 0..3 {
                j[r][k] = c[r];
            }
        }
        j
    }

    /// Closed-form inverse kinematics with `q3 = 0` and the hand at `hand` (the paper's `x^H = x`).
    pub fn inverse_kinematics(&self, hand: &[f64; 3]) -> Result<[f64; 4], ArmError> {
        let d = sub(hand, &self.shoulder);
        let r = dot(&d, &d).sqrt();
        let (min, max) = self.reach();
        if !(r >= min && r <= max) {
            return Err(ArmError::OutOfReach {
                distance: r,
                min,
                max,
            });
        }
        Ok(self.ik_unchecked(&d, r))
    }

    /// Like [`HumanArm::inverse_kinematics`], but a point out of reach is first moved along the line from the
    /// shoulder onto the reachable shell (1 mm inside it, away from the singular straight and folded arm).
    /// Returns the angles and whether the point was clamped.
    pub fn inverse_kinematics_clamped(&self, hand: &[f64; 3]) -> ([f64; 4], bool) {
        let mut d = sub(hand, &self.shoulder);
        let r = dot(&d, &d).sqrt();
        let (min, max) = self.reach();
        let lo = min + 1e-3;
        let hi = max - 1e-3;
        if r >= lo && r <= hi {
            return (self.ik_unchecked(&d, r), false);
        }
        let target = r.clamp(lo, hi);
        if r > 1e-12 {
            d = scale(&d, target / r);
        } else {
            d = [target, 0.0, 0.0];
        }
        (self.ik_unchecked(&d, target), true)
    }

    fn ik_unchecked(&self, d: &V3, r: f64) -> [f64; 4] {
        let (l1, l2) = (self.upper_arm, self.forearm);
        let q1 = d[1].atan2(d[0]);
        let h = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let c4 = ((r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let q4 = c4.acos();
        let s4 = q4.sin();
        // h + i z = l1 e^{-i q2} + l2 e^{-i (q2 + q4)}.
        let q2 = (-l2 * s4).atan2(l1 + l2 * c4) - d[2].atan2(h);
        [q1, q2, 0.0, q4]
    }

    /// Joint torques `tau = J_H^T f` (eq. 11) for a hand force `force` (N).
    pub fn joint_torques(&self, q: &[f64; 4], force: &[f64; 3]) -> [f64; 4] {
        let j = self.jacobian(q);
        let mut tau = [0.0; 4];
        for (k, t) in tau.iter_mut().enumerate() {
            *t = j[0][k] * force[0] + j[1][k] * force[1] + j[2][k] * force[2];
        }
        tau
    }

    /// Manipulability `sqrt(det(J J^T))` (Yoshikawa's measure; the ellipsoid of eq. 15 with `Q = I`).
    pub fn manipulability(&self, q: &[f64; 4]) -> f64 {
        let jjt = jjt(&self.jacobian(q));
        det3(&jjt).max(0.0).sqrt()
    }

    /// The manipulability ellipsoid: eigen-decomposition of `J J^T`.
    pub fn manipulability_ellipsoid(&self, q: &[f64; 4]) -> Ellipsoid {
        let (vals, vecs) = sym_eigen3(&jjt(&self.jacobian(q)));
        Ellipsoid {
            axes: [
                vals[0].max(0.0).sqrt(),
                vals[1].max(0.0).sqrt(),
                vals[2].max(0.0).sqrt(),
            ],
            directions: vecs,
        }
    }

    /// The torques and their derivatives with respect to the hand position (through the `q3 = 0` inverse
    /// kinematics) and the hand force, at angles `q` from [`HumanArm::inverse_kinematics`] (or its clamped form).
    ///
    /// The position derivative uses `dq/dx = (J_r^T J_r + l^2 I)^-1 J_r^T` over `(q1, q2, q4)` with a tiny
    /// `l` (1e-6 of the reach): exact away from singularities, bounded at them (hand above the shoulder, arm
    /// straight).
    pub fn torque_jacobians(&self, q: &[f64; 4], force: &[f64; 3]) -> TorqueJacobians {
        let fr = self.frames(q);
        let [a1, a2, a3, a4] = fr.axes;
        let p = fr.p;
        let l1 = self.upper_arm;
        let j = self.jacobian(q);
        let mut out = TorqueJacobians {
            torque: [0.0; 4],
            wrt_position: [[0.0; 3]; 4],
            wrt_force: [[0.0; 3]; 4],
        };
        for k in 0..4 {
            for r in 0..3 {
                out.wrt_force[k][r] = j[r][k];
            }
        }
        out.torque = self.joint_torques(q, force);
        // dq/dx over the reduced joints (q1, q2, q4).
        let jr = [
            [j[0][0], j[0][1], j[0][3]],
            [j[1][0], j[1][1], j[1][3]],
            [j[2][0], j[2][1], j[2][3]],
        ];
        let reach = l1 + self.forearm;
        let lam2 = (1e-6 * reach).powi(2);
        let mut jtj = [[0.0; 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                jtj[a][b] = (0..3).map(|r| jr[r][a] * jr[r][b]).sum::<f64>();
            }
            jtj[a][a] += lam2;
        }
        let inv = inv3(&jtj);
        // dq_red[m][j] = d q_m / d x_j.
        let mut dq = [[0.0; 3]; 3];
        for m in 0..3 {
            for jx in 0..3 {
                dq[m][jx] = (0..3).map(|b| inv[m][b] * jr[jx][b]).sum::<f64>();
            }
        }
        let ez = a1;
        let pf = cross(&p, force);
        let elbow = scale(&a3, l1);
        let pef = cross(&sub(&p, &elbow), force);
        for jx in 0..3 {
            let (dq1, dq2) = (dq[0][jx], dq[1][jx]);
            let mut ej = [0.0; 3];
            ej[jx] = 1.0;
            let ejf = cross(&ej, force);
            // Axis derivatives along dx_j (q3 stays 0, q4 moves no axis).
            let da2 = scale(&cross(&ez, &a2), dq1);
            let da3 = {
                let t1 = scale(&cross(&ez, &a3), dq1);
                let t2 = scale(&cross(&a2, &a3), dq2);
                [t1[0] + t2[0], t1[1] + t2[1], t1[2] + t2[2]]
            };
            let da4 = {
                let t1 = scale(&cross(&ez, &a4), dq1);
                let t2 = scale(&cross(&a2, &a4), dq2);
                [t1[0] + t2[0], t1[1] + t2[1], t1[2] + t2[2]]
            };
            out.wrt_position[0][jx] = dot(&a1, &ejf);
            out.wrt_position[1][jx] = dot(&da2, &pf) + dot(&a2, &ejf);
            out.wrt_position[2][jx] = dot(&da3, &pf) + dot(&a3, &ejf);
            let de = sub(&ej, &scale(&da3, l1));
            out.wrt_position[3][jx] = dot(&da4, &pef) + dot(&a4, &cross(&de, force));
        }
        out
    }

    /// The ergonomic cost `tau^T Q tau` of eq. 15 (diagonal `Q` = `weights`) for a force `force` at the hand
    /// position `hand`, with gradients w.r.t. both. Errors if the hand is out of reach.
    pub fn ergonomic_cost(
        &self,
        hand: &[f64; 3],
        force: &[f64; 3],
        weights: &[f64; 4],
    ) -> Result<ErgonomicCost, ArmError> {
        let q = self.inverse_kinematics(hand)?;
        let tj = self.torque_jacobians(&q, force);
        let mut value = 0.0;
        let mut gp = [0.0; 3];
        let mut gf = [0.0; 3];
        for k in 0..4 {
            let wt = weights[k] * tj.torque[k];
            value += wt * tj.torque[k];
            for r in 0..3 {
                gp[r] += 2.0 * wt * tj.wrt_position[k][r];
                gf[r] += 2.0 * wt * tj.wrt_force[k][r];
            }
        }
        Ok(ErgonomicCost {
            value,
            torque: tj.torque,
            grad_position: gp,
            grad_force: gf,
        })
    }
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn mat_vec(a: &[[f64; 3]; 3], v: &V3) -> V3 {
    [dot(&a[0], v), dot(&a[1], v), dot(&a[2], v)]
}

fn jjt(j: &[[f64; 4]; 3]) -> [[f64; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            m[a][b] = (0..4).map(|k| j[a][k] * j[b][k]).sum();
        }
    }
    m
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

fn inv3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let d = det3(m);
    let id = if d != 0.0 { 1.0 / d } else { 0.0 };
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (i1, i2) = ((j + 1) % 3, (j + 2) % 3);
            let (j1, j2) = ((i + 1) % 3, (i + 2) % 3);
            r[i][j] = (m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]) * id;
        }
    }
    r
}

/// Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations; eigenvalues descending.
fn sym_eigen3(m: &[[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = *m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let diag = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * diag.max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let vals = [
        a[order[0]][order[0]],
        a[order[1]][order[1]],
        a[order[2]][order[2]],
    ];
    let mut dirs = [[0.0; 3]; 3];
    for (k, &o) in order.iter().enumerate() {
        dirs[k] = [v[0][o], v[1][o], v[2][o]];
    }
    (vals, dirs)
}
